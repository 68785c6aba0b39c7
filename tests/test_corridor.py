"""The corridor-aware MPC and the collision status (docs/corridors.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import trailersim as ts
from trailersim.analysis.clearance import site_clearance
from trailersim.control.cascade import Cascade, SlidingModeTorque
from trailersim.control.corridor import CorridorMPC, CorridorQP, CorridorSettings
from trailersim.errors import SettingsError
from trailersim.files import load_scenario
from trailersim.geometry import VehicleLayout

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def aisle():
    return load_scenario(EXAMPLES / "aisle_90.toml")


def test_without_a_site_the_corridor_mpc_is_the_papers():
    sc = ts.Scenario.paper(duration=3.0)
    # the same law on the same engine, to the last bit (the readable one: no fused MPC step)
    spec = sc.controller
    paper = ts.simulate(sc, controller=Cascade.paper(spec.mpc, spec.smc), engine="reference")
    corr = ts.simulate(sc, controller=Cascade(CorridorMPC(spec.mpc), SlidingModeTorque(spec.smc)),
                       engine="reference")
    assert corr.status == paper.status == "ok"
    np.testing.assert_array_equal(corr.q, paper.q)
    np.testing.assert_array_equal(corr.info["dubar"], paper.info["dubar"])
    assert np.all(corr.info["corridor_rows"] == 0) and np.all(corr.info["corridor_slack"] == 0)


def test_disc_jacobian_matches_finite_differences(aisle):
    model = aisle.make_vehicle()
    qp = CorridorQP(aisle.controller.mpc, model=model)
    qp.configure(VehicleLayout.for_scenario(aisle), aisle.site, CorridorSettings())
    qr = np.array([[1.0, 0.2, 0.7, 0.4], [1.1, 0.3, 0.8, 0.5]])
    qe = np.array([[0.01, -0.02, 0.05, -0.1], [0.0, 0.03, -0.02, 0.2]])
    p, J = qp._discs(qe, qr)
    assert p.shape == (2, 6, 2) and J.shape == (2, 6, 2, 4)
    for k in range(4):
        dq = np.zeros(4)
        dq[k] = 1e-6
        p2 = qp._discs(qe + dq, qr)[0]
        np.testing.assert_allclose((p2 - p) / 1e-6, J[..., k], atol=1e-5)
    # the trailer's discs lie on its axis, d behind P: K = P − d [cos θ, sin θ] (eq. 12)
    P = qr[:, :2] + np.column_stack([np.cos(qr[:, 2]) * qe[:, 0] - np.sin(qr[:, 2]) * qe[:, 1],
                                     np.sin(qr[:, 2]) * qe[:, 0] + np.cos(qr[:, 2]) * qe[:, 1]])
    th = qr[:, 3] + qe[:, 3]
    K = P - 0.4 * np.column_stack([np.cos(th), np.sin(th)])
    np.testing.assert_allclose(p[:, 3:].mean(axis=1), K, atol=1e-12)
    assert np.all(qp._radii > 0.0725)  # a disc covers the 0.145 m wide body (wheels included)


def test_passive_vehicle_collides_and_the_run_keeps_what_ran(aisle):
    sc = aisle.replace(vehicle="passive", controller=ts.ControllerSpec("paper"))
    fast = ts.simulate(sc)
    ref = ts.simulate(sc, engine="reference")
    for res in (fast, ref):
        assert res.status == ts.Status.COLLISION == "collision"
        assert "inner rack" in res.message and f"t = {res.t[-1]:.3f} s" in res.message
        assert res.t[-1] < sc.duration - 1.0  # cut at the first overlapping sample
        assert site_clearance(res, sc.site).min_clearance == 0.0
    assert fast.t.size == ref.t.size  # both engines stop at the same sample


def test_corridor_mpc_passes_where_the_papers_collides(aisle):
    paper = ts.simulate(aisle.replace(controller=ts.ControllerSpec("paper")))
    assert paper.status == "collision"
    res = ts.simulate(aisle)  # [controller] kind = "corridor"
    assert res.status == "ok"
    assert site_clearance(res, aisle.site).min_clearance >= 0.02
    assert np.nanmax(res.info["corridor_rows"]) > 0
    assert res.info["corridor_slack"].shape == res.info["qp_ok"].shape


def test_no_site_no_collision_check():
    res = ts.simulate(ts.Scenario.paper(duration=1.0))
    assert res.status == "ok"


@pytest.mark.parametrize("field, value", [("margin", -0.1), ("circles", 0), ("circles", 2.5),
                                          ("activation", 0.0), ("slack_weight", float("nan"))])
def test_bad_corridor_settings_name_the_field(field, value):
    with pytest.raises(SettingsError, match=f"CorridorSettings.{field} = "):
        CorridorSettings(**{field: value})


def test_corridor_refuses_the_passive_vehicle_with_a_site(aisle):
    with pytest.raises(SettingsError, match="active vehicle"):
        ts.simulate(aisle.replace(vehicle="passive"))


def test_compiled_rows_equal_the_numpy_rows(aisle):
    model = aisle.make_vehicle()
    qe, up = np.array([0.01, 0.03, 0.02, -0.05]), np.zeros(3)
    mpc = aisle.controller.mpc
    future = aisle.make_reference().at(np.arange(1, mpc.Np + 1) * mpc.T + 8.5).q
    rows = []
    for fast in (False, True):
        qp = CorridorQP(aisle.controller.mpc, model=model, fast=fast)
        qp.configure(VehicleLayout.for_scenario(aisle), aisle.site, CorridorSettings())
        qp.future = future
        st = qp.step(qe, up, 0.2, 0.4)
        rows.append((st, qp.last_rows, qp.last_clearance))
    (a, ra, ca), (b, rb, cb) = rows
    assert ra == rb > 0 and abs(ca - cb) < 1e-12
    np.testing.assert_allclose(a.dubar, b.dubar, atol=1e-9)


def test_on_collision_continue_runs_through_and_round_trips(aisle):
    from trailersim.files.scenario import scenario_from_dict, scenario_to_dict

    site = ts.Site(aisle.site.obstacles, margin=0.02, on_collision="continue")
    sc = aisle.replace(vehicle="passive", controller=ts.ControllerSpec("paper"), site=site)
    res = ts.simulate(sc)
    assert res.status == "ok" and site_clearance(res, site).conflicts
    assert scenario_from_dict(scenario_to_dict(sc)).site.on_collision == "continue"
    assert "on_collision" not in scenario_to_dict(aisle)["site"]  # the default is not written
    with pytest.raises(SettingsError, match="Site.on_collision = 'halt' is invalid"):
        ts.Site(aisle.site.obstacles, on_collision="halt")


def test_slalom_corridor_keeps_two_centimetres_where_the_papers_keeps_two_millimetres():
    sc = load_scenario(EXAMPLES / "aisle_slalom.toml")
    paper = ts.simulate(sc.replace(controller=ts.ControllerSpec("paper")))
    res = ts.simulate(sc)
    assert paper.status == res.status == "ok"
    assert site_clearance(paper, sc.site).min_clearance < 0.01
    assert site_clearance(res, sc.site).min_clearance >= 0.02


def test_bay_corridor_passes_where_the_papers_and_the_passive_strike_rack_a():
    bay = load_scenario(EXAMPLES / "aisle_bay.toml")
    for sc in (bay.replace(controller=ts.ControllerSpec("paper")),
               bay.replace(vehicle="passive", controller=ts.ControllerSpec("paper"))):
        res = ts.simulate(sc)
        assert res.status == "collision" and "rack 'rack A'" in res.message
    res = ts.simulate(bay)  # [controller] kind = "corridor"
    assert res.status == "ok"
    assert site_clearance(res, bay.site).min_clearance >= 0.02


def test_the_colliding_conflict_reports_the_overlap_of_the_collision():
    """The passive trailer strikes the aisle's rack at its last sample: its conflict's overlap
    area is that overlap (the status message's 0.000519 mm²), not 0 from a sampling that missed
    the last step."""
    from pathlib import Path

    from trailersim.control.registry import ControllerSpec
    from trailersim.files import load_scenario

    sc = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "aisle_90.toml")
    res = ts.simulate(sc.replace(vehicle="passive", controller=ControllerSpec("paper")))
    assert res.status == "collision" and "overlap 0.000519 mm²" in res.message
    import shapely

    from trailersim.geometry import vehicle_outlines

    # the overlap at the last sample, from the outlines and the site's polygons directly
    outlines = vehicle_outlines(res.q[-1], res.model.hitch_lengths,
                                res.scenario.vehicle_geometry)
    overlap = max(float(shapely.area(shapely.intersection(shapely.Polygon(c), g)))
                  for c in outlines.values() for g in res.scenario.site.geometries())
    assert overlap > 0
    conflicts = res.metrics()["site"]["conflicts"]
    last = [c for c in conflicts if c["t_end_s"] == pytest.approx(float(res.t[-1]))]
    assert last and max(c["overlap_area_m2"] for c in last) == pytest.approx(overlap, rel=1e-9)
