"""Swept-path analysis (trailersim.analysis.swept) and site clearance
(trailersim.analysis.clearance): the envelope against closed forms and against brute force, the
lotus comparison, the bay example."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

import trailersim as ts
from trailersim.analysis.clearance import site_clearance
from trailersim.batch.study import METRIC_NAMES
from trailersim.files import load_scenario
from trailersim.geometry import vehicle_outlines
from trailersim.geometry.site import Site
from trailersim.paths import Circle
from trailersim.sim.disturbance import NoDisturbance

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def paper_runs():
    return {v: ts.simulate(ts.Scenario.paper(vehicle=v)) for v in ("active", "passive")}


def _head(res, seconds: float):
    """The first ``seconds`` of a run, as a result of its own."""
    n = int(np.searchsorted(res.t, seconds))
    return ts.SimulationResult(**{**res.__dict__, "t": res.t[:n], "q": res.q[:n],
                                  "q_ref": res.q_ref[:n], "trailer": res.trailer[:n],
                                  "info": {}})


# ------------------------------------------------------------------------- steady circle


def _rectangle_radii(o, front, rear, width):
    """Smallest and largest distance from the point ``o`` (in the body's frame) of the
    rectangle [-rear, front] x [-width/2, width/2] (``o`` outside it)."""
    ox, oy = o
    dx = max(-rear - ox, 0.0, ox - front)
    dy = max(-width / 2 - oy, 0.0, oy - width / 2)
    far = max(math.hypot(cx - ox, cy - oy) for cx in (-rear, front)
              for cy in (-width / 2, width / 2))
    return math.hypot(dx, dy), far


def closed_form_width(R: float, d: float, g, vehicle: str) -> float:
    """Width of the annulus the two bodies sweep in a steady left turn of P on radius R.

    Every point turns about the centre O. In the tractor's frame O = (0, R). The passive
    trailer's axle K runs on the circle of radius sqrt(R² − d²) with its heading tangent to it
    (the steady hitch angle asin(d/R)), so O = (0, sqrt(R² − d²)) in its frame; the active
    trailer (exact planner) keeps K on P's circle, its axis the chord K→P of length d, so
    O = (d/2, sqrt(R² − d²/4)).
    """
    o_trailer = (0.0, math.sqrt(R * R - d * d)) if vehicle == "passive" else (
        d / 2, math.sqrt(R * R - d * d / 4))
    in1, out1 = _rectangle_radii((0.0, R), g.tractor_front, g.tractor_rear, g.tractor_width)
    in2, out2 = _rectangle_radii(o_trailer, g.trailer_front, g.trailer_rear, g.trailer_width)
    return max(out1, out2) - min(in1, in2)


@pytest.mark.parametrize("vehicle", ["passive", "active"])
def test_body_envelope_width_on_a_steady_circle_equals_the_closed_form(vehicle):
    R, v = 1.0, 0.25
    sc = ts.Scenario(vehicle=vehicle, planner="exact", path=Circle(radius=R, speed=v),
                     duration=2 * math.pi * R / v, initial_error=(0, 0, 0, 0),
                     disturbance=NoDisturbance())
    res = ts.simulate(sc)
    sp = ts.swept_path(res, start=10.0)  # the passive trailer has settled
    want = closed_form_width(R, sc.params.d, sc.vehicle_geometry, vehicle)
    assert abs(sp.body_width.value - want) <= 0.005, (sp.body_width.value, want)
    # the hitch angle is the steady one the closed form assumes
    hitch = res.q[res.t > 10.0, 2] - res.q[res.t > 10.0, 3]
    # passive: K's velocity along the trailer, asin(d/R); active: the chord K→P against the
    # tangent at P, asin(d/2R)
    steady = math.asin(sc.params.d / R) if vehicle == "passive" else math.asin(
        sc.params.d / (2 * R))
    assert np.max(np.abs(hitch - steady)) < 2e-3


# ------------------------------------------------------------------------- the sampling rule


def test_envelope_is_within_its_stated_bounds_of_the_brute_force_union(paper_runs):
    """Against the union of the outline at every recorded step of the first 3 s (the paper's
    start, where the tractor turns nearly on the spot): nothing swept lies farther than ε
    outside the envelope, and the envelope reaches no farther than ε + Δ D / 4 beyond it."""
    res = _head(paper_runs["active"], 3.0)
    n = res.t.size
    sp = ts.swept_path(res)
    assert sp.sampling_error <= sp.tolerance == 0.001
    assert sp.outside_error <= 0.005
    assert sp.sample_times.size < n / 10  # far fewer samples than steps
    g, d = res.scenario.vehicle_geometry, res.scenario.params.d
    for name in ("tractor", "trailer"):
        dense = shapely.union_all(shapely.polygons(vehicle_outlines(res.q[:n], d, g)[name]))
        env = sp.outlines[name]
        assert dense.difference(env.buffer(sp.sampling_error + 1e-5)).area < 1e-10
        assert env.difference(dense.buffer(sp.outside_error + 1e-5)).area < 1e-10
        # and the error is not vacuous: the hull-of-pairs envelope is not the dense union
        assert env.symmetric_difference(dense).area > 0


def test_sample_indices_refine_where_the_motion_leaves_the_chord(paper_runs):
    from trailersim.analysis.swept import sample_indices

    res = paper_runs["active"]
    g, d = res.scenario.vehicle_geometry, res.scenario.params.d
    coarse = sample_indices(res.q, d, g, tolerance=1.0)  # no refinement
    fine, err = sample_indices(res.q, d, g, tolerance=2e-4, with_error=True)
    assert fine.size > coarse.size and err <= 2e-4
    assert fine[0] == 0 and fine[-1] == res.t.size - 1


def test_swept_path_refuses_bad_options(paper_runs):
    res = paper_runs["active"]
    for kwargs, word in (({"step": 0}, "step"), ({"margin": -1.0}, "margin"),
                         ({"start": 1e3}, "start"), ({"tolerance": math.nan}, "tolerance")):
        with pytest.raises(ValueError, match=word):
            ts.swept_path(res, **kwargs)


# ------------------------------------------------------------------------- the lotus


def test_on_the_lotus_the_active_body_envelope_is_narrower(paper_runs):
    m = {v: r.metrics()["swept"] for v, r in paper_runs.items()}
    a, p = m["active"], m["passive"]
    # after the initial error has decayed (the paper's measures): about 0.18 m against 0.25 m
    assert a["body_max_width_after_transient_m"] < p["body_max_width_after_transient_m"] - 0.03
    assert a["max_width_after_transient_m"] < p["max_width_after_transient_m"]
    for key in ("sampling_error_m", "sampling_error_outside_m"):
        assert a[key] <= 0.005 and p[key] <= 0.005


def test_swept_metrics_are_flat_numbers_and_study_columns(paper_runs):
    m = paper_runs["passive"].metrics()
    assert "site" not in m  # no site, no site keys
    sw = m["swept"]
    assert all(isinstance(v, (int, float)) and math.isfinite(v) for v in sw.values())
    assert {f"swept.{k}" for k in sw} <= METRIC_NAMES
    assert sw["area_m2"] >= sw["body_area_m2"] > 0
    assert sw["body_area_m2"] >= max(sw["tractor_area_m2"], sw["trailer_area_m2"])
    assert "swept" not in paper_runs["passive"].metrics(swept=False)
    empty = paper_runs["passive"]
    empty = ts.SimulationResult(**{**empty.__dict__,
                                   "scenario": empty.scenario.replace(site=Site())})
    assert "site" not in empty.metrics()  # an empty site: nothing to check


def test_envelope_between_builds_up(paper_runs):
    sp = paper_runs["active"].swept_path()
    a10, a40 = sp.envelope_between(0, 10).area, sp.envelope_between(0, 40).area
    assert 0 < a10 < a40 < sp.envelope.area + 1e-9
    assert sp.envelope_between(0, math.inf).equals_exact(sp.envelope, 1e-9) or abs(
        sp.envelope_between().area - sp.envelope.area) < 1e-9


# ------------------------------------------------------------------------- the site


def test_clearance_is_exact_at_every_step_against_brute_force(paper_runs):
    res = _head(paper_runs["passive"], 18.0)
    site = Site([{"name": "box", "kind": "rack",
                  "polygon": [[0.4, 0.6], [0.9, 0.6], [0.9, 1.1], [0.4, 1.1]]},
                 {"name": "post", "kind": "wall",
                  "polygon": [[-2.2, 0.0], [-2.1, 0.0], [-2.1, 0.1], [-2.2, 0.1]]}])
    cl = site_clearance(res, site)
    g, d = res.scenario.vehicle_geometry, res.scenario.params.d
    union = shapely.union_all(site.geometries())
    brute = min(float(np.min(shapely.distance(shapely.polygons(c), union)))
                for c in vehicle_outlines(res.q, d, g).values())
    assert cl.min_clearance == pytest.approx(brute, abs=1e-12)
    if brute == 0:
        assert cl.conflicts
    tractor = shapely.polygons(vehicle_outlines(res.q, d, g)["tractor"])
    hit = shapely.intersects(tractor, site.obstacles[0].geometry) & ~shapely.touches(
        tractor, site.obstacles[0].geometry)
    spans = [c for c in cl.conflicts if c.outline == "tractor" and c.obstacle == "box"]
    assert sum(1 for c in spans) >= 1 and hit.any()
    assert spans[0].t_start == pytest.approx(res.t[np.argmax(hit)])


@pytest.fixture(scope="module")
def bay_runs():
    sc = load_scenario(EXAMPLES / "site_bay.toml")
    return {v: ts.simulate(sc.replace(vehicle=v)) for v in ("passive", "active")}


def test_site_bay_passive_trailer_strikes_the_rack_and_the_active_one_clears_it(bay_runs):
    m = {v: r.metrics() for v, r in bay_runs.items()}
    passive, active = m["passive"]["site"], m["active"]["site"]
    hits = [c for c in passive["conflicts"] if c["outline"] == "trailer"]
    assert hits and all(c["obstacle"] == "rack A" and c["kind"] == "rack" for c in hits)
    assert hits[0]["t_end_s"] > hits[0]["t_start_s"] and hits[0]["overlap_area_m2"] > 0
    assert passive["conflict_count"] >= 1 and passive["min_clearance_m"] == 0.0
    assert active["conflict_count"] == 0 and active["conflicts"] == []
    assert active["min_clearance_m"] > active["margin_m"] == 0.02
    assert m["active"]["swept"]["body_max_width_m"] < m["passive"]["swept"]["body_max_width_m"]
    json.dumps(m)  # metrics.json holds the conflicts list as it is
    numeric = {f"site.{k}" for k in passive if k != "conflicts"}
    assert numeric <= METRIC_NAMES


def test_clearance_measures_only_the_obstacles_near_the_vehicle(bay_runs, monkeypatch):
    """Obstacles far from the run (here 600 circles of 500 vertices, 50 m away) change neither
    the clearance nor the work: the geometries handed to shapely's distance and to the conflict
    test hold the same vertices as for the bay alone."""
    from trailersim.analysis import clearance

    res = bay_runs["passive"]
    bay = res.scenario.site
    far = [{"name": f"far {i}", "kind": "rack",
            "polygon": shapely.get_coordinates(shapely.Point(50.0 + 3 * (i % 30), 50.0 + 3 * (
                i // 30)).buffer(1.0, quad_segs=125)).tolist()} for i in range(600)]
    big = Site(list(bay.obstacles) + far, margin=bay.margin, on_collision=bay.on_collision)
    assert big.vertex_count - bay.vertex_count == 600 * 500

    measured = []
    distance, in_conflict = shapely.distance, clearance._in_conflict

    def counting_distance(a, b, **kw):
        measured.append(int(np.sum(shapely.get_num_coordinates(np.asarray(b, dtype=object)))))
        return distance(a, b, **kw)

    def counting_conflict(polys, obstacle, margin):
        measured.append(int(shapely.get_num_coordinates(obstacle)))
        return in_conflict(polys, obstacle, margin)

    monkeypatch.setattr(shapely, "distance", counting_distance)
    monkeypatch.setattr(clearance, "_in_conflict", counting_conflict)
    small = site_clearance(res, bay)
    work_bay, measured[:] = sum(measured), []
    large = site_clearance(res, big)
    assert sum(measured) == work_bay
    assert large == small and large.conflicts


def test_trajectory_figure_draws_the_site_and_the_conflicts(bay_runs):
    import matplotlib

    matplotlib.use("Agg")
    from trailersim.plotting import plot_trajectory

    res = bay_runs["passive"]
    fig = plot_trajectory(res)
    ax = fig.axes[0]
    from matplotlib.patches import PathPatch

    assert sum(isinstance(p, PathPatch) for p in ax.patches) == len(res.scenario.site.obstacles)
    labels = ax.get_legend_handles_labels()[1]
    assert {"wall", "rack", "keep-out", "swept envelope"} <= set(labels)
    assert any(lab.startswith("conflicts (") for lab in labels)
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_studies_compute_the_swept_analysis_when_they_report_it_or_have_a_site():
    import hashlib

    from trailersim.batch import study_from_dict
    from trailersim.batch.study import expand
    from trailersim.files.scenario import canonical_json

    axis = [{"field": "seed", "values": [0]}]
    plain = expand(study_from_dict({"name": "p", "base": {}, "sweep": {"axis": axis}}))[0]
    assert plain.metric_options["swept"] is False
    # a study that asks for no swept key keeps the run id it had before swept keys existed
    opts = {k: v for k, v in plain.metric_options.items() if k != "swept"}
    want = hashlib.sha256(canonical_json({"scenario": plain.scenario, "metrics": opts})
                          .encode()).hexdigest()[:16]
    assert plain.run_id == want
    named = expand(study_from_dict({"name": "n", "base": {}, "sweep": {"axis": axis},
                                    "report": {"metrics": ["swept.body_max_width_m"]}}))[0]
    assert named.metric_options["swept"] is True and named.run_id != plain.run_id
    bay = expand(study_from_dict({"name": "b", "base": str(EXAMPLES / "site_bay.toml"),
                                  "sweep": {"axis": axis}}))[0]
    assert bay.metric_options["swept"] is True
    from trailersim.batch import load_study

    example = expand(load_study(EXAMPLES / "study_site_bay.toml"))
    assert [s.scenario["vehicle"] for s in example] == ["passive", "active"]
    assert all(s.metric_options["swept"] and s.scenario["site"]["obstacles"] for s in example)
