"""The collision screen's compiled geometry (:mod:`trailersim.sim.compiled.outlines`) against its
readable twin and the geometry module: the same corners and block boxes to the last bit, the
same first collision in runs that collide and runs that do not."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import trailersim as ts
from trailersim.experiments.aisles import aisle_90
from trailersim.geometry import VehicleLayout
from trailersim.sim.collision import CollisionCheck


def _check(sc, compiled, layout=None):
    layout = VehicleLayout.for_scenario(sc) if layout is None else layout
    return CollisionCheck(layout, sc.site, compiled=compiled)


@pytest.mark.parametrize("trailers", [1, 3])
def test_compiled_corners_and_boxes_are_the_readable_ones_bit_for_bit(trailers):
    sc = aisle_90(0.36)
    layout = VehicleLayout.of((0.4, 0.3, 0.5)[:trailers], sc.vehicle_geometry)
    fast, readable = _check(sc, True, layout), _check(sc, False, layout)
    rng = np.random.default_rng(7)
    q = np.column_stack([rng.uniform(-1, 3, 50), rng.uniform(-1, 3, 50),
                         rng.uniform(-np.pi, np.pi, (50, 1 + trailers))])
    corners = np.empty((50, len(fast._names), 4, 2))
    boxes = np.empty((len(fast._names), 4, 2))
    fast._place_block(q, fast._d, fast._local, fast._body, corners, boxes)
    ref = readable._corners(q)
    np.testing.assert_array_equal(corners, ref)
    np.testing.assert_array_equal(boxes, readable._block_boxes(ref))
    # and the corners are the geometry module's outlines, outline by outline
    placed = layout.place(q)
    for k, name in enumerate(fast._names):
        np.testing.assert_allclose(corners[:, k], placed[name], atol=1e-12, rtol=0)
    # every sampled corner lies in its outline's block box (the screen's premise)
    for k in range(len(fast._names)):
        e = boxes[k, 1] - boxes[k, 0]
        n = boxes[k, 3] - boxes[k, 0]
        rel = corners[:, k].reshape(-1, 2) - boxes[k, 0]
        for axis in (e, n):
            s = rel @ axis / (axis @ axis)
            assert s.min() >= -1e-9 and s.max() <= 1 + 1e-9


@pytest.mark.parametrize("width,controller,status", [(0.36, "corridor", "ok"),
                                                     (0.36, "paper", "collision"),
                                                     (0.30, "corridor", "collision")])
def test_both_screens_find_the_same_first_collision(width, controller, status):
    sc = aisle_90(width, "active", controller)
    res = ts.simulate(sc.replace(site=dataclasses.replace(sc.site, on_collision="continue")))
    q = np.asarray(res.q)
    fast, readable = _check(sc, True), _check(sc, False)
    firsts = []
    for lo in range(0, len(q), 100):
        a, b = fast.first(q, lo, lo + 100), readable.first(q, lo, lo + 100)
        assert a == b
        firsts.append(a)
    ran = ts.simulate(sc)
    assert ran.status == status
    hits = [f for f in firsts if f >= 0]
    if ran.status == "collision":
        assert hits and np.isclose(float(ran.t[-1]), float(res.t[hits[0]]))
    else:
        assert not hits
