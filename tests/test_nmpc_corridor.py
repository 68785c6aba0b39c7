"""The nonlinear MPC with the site's obstacles as constraints (docs/nmpc.md §9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import trailersim as ts
from trailersim.analysis.clearance import site_clearance
from trailersim.control.cascade import Cascade, SlidingModeTorque
from trailersim.errors import SettingsError
from trailersim.files import load_scenario

pytest.importorskip("casadi")

from trailersim.control.nmpc import NMPCSettings, NonlinearMPC, reference_preview  # noqa: E402
from trailersim.control.nmpc_corridor import NMPCCorridor, NMPCCorridorSettings  # noqa: E402
from trailersim.control.nmpc_ocp import NMPCProblem, ObstacleRows  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_without_a_site_the_nlp_and_the_run_are_the_nmpcs():
    sc = ts.Scenario.paper(duration=1.0)
    smc = sc.controller.smc
    plain = ts.simulate(sc, controller=Cascade(NonlinearMPC(), SlidingModeTorque(smc)))
    ctrl = NMPCCorridor()
    site = ts.simulate(sc, controller=Cascade(ctrl, SlidingModeTorque(sc.controller.smc)))
    assert not ctrl.problem.site and ctrl.problem.obstacles is None
    ref = NMPCProblem(NMPCSettings(), sc.make_vehicle())
    assert (ctrl.problem.nz, ctrl.problem.ng) == (ref.nz, ref.ng)
    np.testing.assert_array_equal(site.q, plain.q)
    np.testing.assert_array_equal(site.info["dubar"], plain.info["dubar"])
    assert np.all(site.info["corridor_rows"] == 0)


def test_a_wall_half_plane_holds_on_the_predicted_discs():
    """A wall 2 cm left of the reference tractor's front disc at knots 6 … N: the NLP moves the
    predicted discs behind it (the rows hold to the solver's tolerance), which the NLP without
    rows does not."""
    sc = ts.Scenario.paper(duration=5.0)
    model = sc.make_vehicle()
    s = NMPCSettings()
    lc = np.array([[0.05, 0.0], [-0.05, 0.0]])
    trl = np.array([False, True])
    prob = NMPCProblem(s, model, ObstacleRows(lc, trl, 1, 1e5, 1e4))
    ref = sc.make_reference()
    t = 2.0
    refs = reference_preview(ref, t, s)
    pose = np.asarray(ref.at(t + s.T * np.arange(1, s.N + 1)).q, dtype=float)[:, :4]
    rows = np.tile([0.0, 0.0, -1.0], (s.N, 2, 1, 1))
    c0 = np.array([prob.disc_function(np.zeros(4), p).full().ravel()[:2] for p in pose])
    nrm = np.column_stack([-np.sin(pose[:, 2]), np.cos(pose[:, 2])])  # left of the heading
    b = np.einsum("ij,ij->i", nrm, c0) + 0.02
    late = np.arange(s.N) >= 5  # from the 6th knot on: 2 cm sideways is reachable by then
    rows[late, 0, 0] = np.column_stack([nrm, b])[late]
    free = prob.solve(np.zeros(4), np.zeros(3), refs)  # rows inactive: tracks the reference
    res = prob.solve(np.zeros(4), np.zeros(3), refs, site=(pose, rows), warm=False)
    assert free.ok and res.ok and res.site_slack < 1e-6
    for k in np.flatnonzero(late):
        c_free = prob.disc_function(free.e[k + 1], pose[k]).full().ravel()[:2]
        c = prob.disc_function(res.e[k + 1], pose[k]).full().ravel()[:2]
        assert nrm[k] @ c >= b[k] - 1e-6
        assert nrm[k] @ c_free < b[k] - 0.015


def test_nmpc_corridor_passes_the_aisle_where_the_nmpc_collides():
    aisle = load_scenario(EXAMPLES / "aisle_90.toml")
    plain = ts.simulate(aisle.replace(controller=ts.ControllerSpec("nmpc")))
    assert plain.status == "collision" and "inner rack" in plain.message
    res = ts.simulate(aisle.replace(controller=ts.ControllerSpec("nmpc_corridor")))
    assert res.status == "ok"
    assert site_clearance(res, aisle.site).min_clearance >= 0.02
    assert np.all(res.info["qp_ok"]) and np.nanmax(res.info["corridor_rows"]) > 0
    assert np.nanmax(res.info["corridor_slack"]) < 1e-4


@pytest.mark.parametrize("field, value", [("margin", -0.1), ("circles", 0),
                                          ("rows_per_disc", 9), ("N", 0)])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(SettingsError, match=field):
        NMPCCorridorSettings(**{field: value})


def test_passive_vehicle_with_a_site_is_refused():
    aisle = load_scenario(EXAMPLES / "aisle_90.toml")
    sc = aisle.replace(vehicle="passive", controller=ts.ControllerSpec("nmpc_corridor"))
    with pytest.raises(SettingsError, match="nmpc_corridor"):
        ts.simulate(sc)
