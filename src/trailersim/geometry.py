"""Body outlines of the tractor-trailer: what a swept-path analysis, a site check and an
animation draw.

:class:`VehicleGeometry` holds the outlines of the two bodies and of the wheels, each in its body's
frame; :func:`vehicle_outlines` places them at configurations ``q = [x1, y1, φ, θ]``
(vectorised). The paper (Table 3) gives only the axle geometry — half track b, hitch length d,
wheel radius r — so the body sizes of :meth:`VehicleGeometry.for_params` are **assumptions**, sized
from b, d, r as a laboratory robot of that size would be (documented per field); give your own for
a real vehicle.

Frames: the tractor's origin is P (its axle midpoint, also the hitch), x forward along φ; the
trailer's origin is K (its axle midpoint), x forward along θ (towards P).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from trailersim._validate import as_real
from trailersim.errors import ParameterError

__all__ = ["VehicleGeometry", "vehicle_outlines", "OUTLINE_NAMES"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class VehicleGeometry:
    """Outlines of the bodies and wheels [m] (rectangles in each body's frame).

    Attributes
    ----------
    tractor_front, tractor_rear : float
        Tractor body from P forward to its front edge, and from P back to its rear edge [m].
    tractor_width : float
        Tractor body width [m].
    trailer_front, trailer_rear : float
        Trailer body from K forward (towards P) to its front edge, and from K back [m].
    trailer_width : float
        Trailer body width [m].
    wheel_diameter, wheel_width : float
        Every wheel's outline (tyre contact rectangle seen from above) [m].
    tractor_track, trailer_track : float
        Lateral distance between the wheel centres of each axle [m] (2 b in the paper's model).
    trailer_wheelbase : float
        Longitudinal distance between the trailer's front and rear wheel pairs, centred on K [m]
        (its four mecanum wheels; 0 draws one pair on the axle).
    """

    tractor_front: float
    tractor_rear: float
    tractor_width: float
    trailer_front: float
    trailer_rear: float
    trailer_width: float
    wheel_diameter: float
    wheel_width: float
    tractor_track: float
    trailer_track: float
    trailer_wheelbase: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = as_real(getattr(self, f.name))
            zero_ok = f.name in ("tractor_rear", "trailer_front", "trailer_rear",
                                 "trailer_wheelbase")
            if v is None or not math.isfinite(v) or v < 0 or (v == 0 and not zero_ok) or v > 100:
                cond = ">= 0" if zero_ok else "> 0"
                raise ParameterError(
                    f"VehicleGeometry.{f.name} = {getattr(self, f.name)!r} is invalid: must be a "
                    f"finite length {cond} and at most 100 m")
            object.__setattr__(self, f.name, v)
        for body in ("tractor", "trailer"):
            front, rear = getattr(self, f"{body}_front"), getattr(self, f"{body}_rear")
            if front + rear <= 0:
                raise ParameterError(
                    f"VehicleGeometry.{body}_front + {body}_rear = {front + rear:g} m is "
                    f"invalid: the {body} body needs a length; give {body}_front or "
                    f"{body}_rear > 0")

    @classmethod
    def for_params(cls, params) -> VehicleGeometry:
        """Assumed outlines for a vehicle of the paper's layout with half track ``b``, hitch
        length ``d`` and wheel radius ``r`` (``params``: a :class:`~trailersim.VehicleParams`).

        Assumptions (the paper gives none of these): wheels ``2r`` in diameter and ``r/2`` wide,
        centred at ``±b``; each body as wide as its track (``2b``), the wheels outside it; the
        tractor body ``4r`` long, centred ``l`` ahead of P (its centroid); the trailer body
        ``d/2`` long centred on K (its axle), its mecanum wheels in two pairs ``d/4`` apart.
        For Table 3 (b = 0.06 m, d = 0.4 m, r = 0.05 m, l = 0.03 m): tractor 0.20 × 0.12 m from
        0.07 m behind P to 0.13 m ahead, trailer 0.20 × 0.12 m, wheels 0.10 × 0.025 m.
        """
        b, d, r, l = params.b, params.d, params.r, params.l
        half_tractor = 2.0 * r
        return cls(
            tractor_front=l + half_tractor,
            tractor_rear=max(half_tractor - l, 0.0),
            tractor_width=2.0 * b,
            trailer_front=d / 4.0,
            trailer_rear=d / 4.0,
            trailer_width=2.0 * b,
            wheel_diameter=2.0 * r,
            wheel_width=r / 2.0,
            tractor_track=2.0 * b,
            trailer_track=2.0 * b,
            trailer_wheelbase=d / 4.0,
        )

    def replace(self, **changes) -> VehicleGeometry:
        """A modified copy (validated)."""
        from trailersim._validate import checked_replace

        return checked_replace(self, changes)

    def local_outlines(self) -> dict[str, tuple[str, np.ndarray]]:
        """Every outline in its body's frame: ``{name: (body, corners (4, 2))}`` with ``body``
        ``"tractor"`` or ``"trailer"``, corners counter-clockwise."""

        def rect(x0, x1, y0, y1):
            return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)

        g = self
        hw, hd = g.wheel_width / 2.0, g.wheel_diameter / 2.0
        out = {
            "tractor": ("tractor", rect(-g.tractor_rear, g.tractor_front,
                                        -g.tractor_width / 2, g.tractor_width / 2)),
            "trailer": ("trailer", rect(-g.trailer_rear, g.trailer_front,
                                        -g.trailer_width / 2, g.trailer_width / 2)),
        }
        for side, sy in (("left", 1.0), ("right", -1.0)):
            y = sy * g.tractor_track / 2
            out[f"tractor_wheel_{side}"] = ("tractor", rect(-hd, hd, y - hw, y + hw))
        pairs = ((("front", g.trailer_wheelbase / 2), ("rear", -g.trailer_wheelbase / 2))
                 if g.trailer_wheelbase > 0 else (("", 0.0),))
        for where, x in pairs:
            for side, sy in (("left", 1.0), ("right", -1.0)):
                y = sy * g.trailer_track / 2
                name = f"trailer_wheel_{where + '_' if where else ''}{side}"
                out[name] = ("trailer", rect(x - hd, x + hd, y - hw, y + hw))
        return out


#: Names of the outlines :func:`vehicle_outlines` returns for a geometry with two trailer wheel
#: pairs, in drawing order.
OUTLINE_NAMES = ("tractor", "trailer", "tractor_wheel_left", "tractor_wheel_right",
                 "trailer_wheel_front_left", "trailer_wheel_front_right",
                 "trailer_wheel_rear_left", "trailer_wheel_rear_right")


def vehicle_outlines(q, d: float, geometry: VehicleGeometry) -> dict[str, np.ndarray]:
    """The outlines placed at configurations ``q``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Configurations ``[x1, y1, φ, θ]`` [m, m, rad, rad].
    d : float
        Hitch length P → K [m] (``params.d``): K = P − d [cos θ, sin θ] (eq. 12).
    geometry : VehicleGeometry

    Returns
    -------
    dict of ndarray, shape (..., 4, 2)
        ``{name: corners}`` in the world frame [m], for every outline of
        :meth:`VehicleGeometry.local_outlines`.

    Examples
    --------
    >>> from trailersim import VehicleParams
    >>> g = VehicleGeometry.for_params(VehicleParams.paper())
    >>> box = vehicle_outlines([0.0, 0.0, 0.0, 0.0], 0.4, g)["trailer"]
    >>> box.min(axis=0).round(3).tolist(), box.max(axis=0).round(3).tolist()
    ([-0.5, -0.06], [-0.3, 0.06])
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"q must have shape (..., 4), got {q.shape}")
    x, y, phi, theta = (q[..., i] for i in range(4))
    origins = {
        "tractor": (x, y, phi),
        "trailer": (x - d * np.cos(theta), y - d * np.sin(theta), theta),
    }
    out = {}
    for name, (body, local) in geometry.local_outlines().items():
        ox, oy, ang = origins[body]
        c, s = np.cos(ang)[..., None], np.sin(ang)[..., None]
        X = ox[..., None] + c * local[:, 0] - s * local[:, 1]
        Y = oy[..., None] + s * local[:, 0] + c * local[:, 1]
        out[name] = np.stack([X, Y], axis=-1)
    return out
