"""Polygons in the plane: the vehicle's outlines (:mod:`trailersim.geometry.outlines`, whose names
are importable from here) and the site's obstacles (:mod:`trailersim.geometry.site`)."""

from __future__ import annotations

from trailersim.geometry.outlines import (
    OUTLINE_NAMES,
    VehicleGeometry,
    VehicleLayout,
    cart_names,
    vehicle_outlines,
)

__all__ = ["VehicleGeometry", "VehicleLayout", "vehicle_outlines", "cart_names", "OUTLINE_NAMES"]
