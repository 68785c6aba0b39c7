"""Every cart of a train in the views: outlines (trailersim.geometry.VehicleLayout), the swept
envelope, band widths and site clearance (trailersim.analysis.swept,
trailersim.analysis.clearance), the figures, the animation and the report — and one trailer's
outputs as before."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from click.testing import CliRunner

import trailersim as ts
from trailersim.errors import ParameterError
from trailersim.geometry import OUTLINE_NAMES, VehicleGeometry, VehicleLayout, vehicle_outlines
from trailersim.geometry.site import Obstacle, Site
from trailersim.model.train import TrailerParams
from trailersim.paths import Circle

PAPER = ts.VehicleParams.paper()
GEOMETRY = VehicleGeometry.for_params(PAPER)  # tractor 0.13 ahead, 0.07 behind P, 0.12 wide


@pytest.fixture(scope="module")
def train_runs():
    """Two seconds of the paper's experiment with three carts, active and passive."""
    return {v: ts.simulate(ts.Scenario.paper(vehicle=v, trailers=3, duration=2.0))
            for v in ("active", "passive")}


# ------------------------------------------------------------------------- outlines


def _box(corners):
    return corners.min(axis=0).round(9).tolist() + corners.max(axis=0).round(9).tolist()


def test_outlines_of_a_three_cart_train_at_a_known_configuration():
    """q = [0, 0, 0, 0, π/2, π], d = (0.4, 0.3, 0.5): K1 = (−0.4, 0), K2 = K1 − 0.3 (0, 1) =
    (−0.4, −0.3), K3 = K2 − 0.5 (−1, 0) = (0.1, −0.3); cart i is d_i/2 long (d_i/4 either side
    of K_i, for_params sized for its own d_i) and 0.12 m wide."""
    sc = ts.Scenario.paper(vehicle="passive", trailers=[
        TrailerParams.paper().replace(d=d) for d in (0.4, 0.3, 0.5)])
    layout = VehicleLayout.for_scenario(sc)
    assert layout.hitch_lengths == (0.4, 0.3, 0.5)
    assert layout.bodies == ("tractor", "trailer1", "trailer2", "trailer3")
    out = layout.place([0.0, 0.0, 0.0, 0.0, math.pi / 2, math.pi])
    assert _box(out["tractor"]) == [-0.07, -0.06, 0.13, 0.06]
    # cart 1 along x: x in K1x ± 0.1; cart 2 along y: y in K2y ± 0.075, x in K2x ± 0.06;
    # cart 3 backwards along −x: x in K3x ± 0.125
    assert _box(out["trailer1"]) == [-0.5, -0.06, -0.3, 0.06]
    assert _box(out["trailer2"]) == [-0.46, -0.375, -0.34, -0.225]
    assert _box(out["trailer3"]) == [-0.025, -0.36, 0.225, -0.24]
    # cart 3's front left wheel: d/8 = 0.0625 ahead of K3 (towards −x), 0.06 to its left
    # (towards −y), 0.1 × 0.025 m
    wheel = out["trailer3_wheel_front_left"]
    assert wheel.mean(axis=0) == pytest.approx([0.1 - 0.0625, -0.3 - 0.06])
    assert _box(wheel) == [-0.0125, -0.3725, 0.0875, -0.3475]
    # corners counter-clockwise (positive area) for every outline, as the tractor's
    for name, c in out.items():
        x, y = c[:, 0], c[:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0, name
    # 1 tractor + 3 carts, 2 tractor wheels + 4 per cart; bodies first
    assert len(out) == 4 + 2 + 12
    assert list(out)[:4] == list(layout.bodies)
    # the body origins are the model's K_i
    K = sc.model.trailer_points(np.array([0.0, 0.0, 0.0, 0.0, math.pi / 2, math.pi]))
    frames = layout.frames([0.0, 0.0, 0.0, 0.0, math.pi / 2, math.pi])
    for i, cart in enumerate(layout.bodies[1:]):
        assert frames[cart][0] == pytest.approx(K[i], abs=1e-15)


def test_a_given_geometry_draws_every_cart_with_it():
    g = GEOMETRY.replace(trailer_front=0.2, trailer_rear=0.05, trailer_width=0.3)
    sc = ts.Scenario.paper(vehicle="active", trailers=2, geometry=g)
    out = VehicleLayout.for_scenario(sc).place(np.zeros(5))
    assert _box(out["trailer1"]) == [-0.45, -0.15, -0.2, 0.15]
    assert _box(out["trailer2"]) == [-0.85, -0.15, -0.6, 0.15]


def test_one_trailer_keeps_its_names_and_corners():
    layout = VehicleLayout.for_scenario(ts.Scenario.paper())
    assert tuple(layout.local_outlines()) == OUTLINE_NAMES
    assert layout.bodies == ("tractor", "trailer")
    for name, (body, corners) in GEOMETRY.local_outlines().items():
        assert layout.local_outlines()[name][0] == body
        np.testing.assert_array_equal(layout.local_outlines()[name][1], corners)
    q = np.array([[0.3, -0.2, 0.4, 0.1], [1.0, 2.0, -3.0, -2.5]])
    one, listed = vehicle_outlines(q, 0.4, GEOMETRY), vehicle_outlines(q, [0.4], [GEOMETRY])
    # by hand: K = P − d (cos θ, sin θ), the trailer box centred on it
    k = q[:, :2] - 0.4 * np.column_stack([np.cos(q[:, 3]), np.sin(q[:, 3])])
    np.testing.assert_allclose(one["trailer"].mean(axis=1), k, atol=1e-15)
    for name in OUTLINE_NAMES:
        np.testing.assert_array_equal(one[name], listed[name])


def test_bad_layouts_are_one_line_naming_what_to_give():
    with pytest.raises(ParameterError, match=r"got 2 for 3 cart\(s\); give one"):
        VehicleLayout((0.4, 0.4, 0.4), (GEOMETRY, GEOMETRY))
    with pytest.raises(ParameterError, match=r"d = \[0.4, -1.0\] are invalid: give a finite"):
        vehicle_outlines(np.zeros(5), [0.4, -1.0], GEOMETRY)
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 6\)"):
        vehicle_outlines(np.zeros(5), [0.4] * 3, GEOMETRY)


# ------------------------------------------------------------------------- swept path


def test_the_envelope_holds_every_cart_at_every_step(train_runs):
    """Every outline of every cart, placed at every recorded step, lies in its envelope to the
    measured sampling error (docs/swept_path.md §2)."""
    for res in train_runs.values():
        sp = res.swept_path()
        assert sp.bodies == ("tractor", "trailer1", "trailer2", "trailer3")
        assert len(sp.outlines) == 18
        placed = VehicleLayout.for_scenario(res.scenario).place(res.q[::3])
        for name, corners in placed.items():
            grown = sp.outlines[name].buffer(sp.sampling_error + 1e-7)
            assert shapely.covered_by(shapely.polygons(corners), grown).all(), name
        assert sp.outlines["trailer3"].difference(sp.body).area < 1e-12
        m = sp.metrics()
        assert {"trailer3_area_m2", "offtracking_trailer3_wheel_rear_left_m"} <= set(m)
        assert "trailer_area_m2" not in m
        # the last cart lags: its envelope lies off the tractor's
        assert sp.outlines["trailer3"].difference(sp.outlines["tractor"]).area > 0.05


def _steady_circle(R: float, d: tuple, site=None, steps: int = 3001):
    """A passive train in its steady left turn, P once round the circle of radius R: cart i at
    the hitch angle asin(d_i / r_{i−1}), its axle on the circle r_i = sqrt(r_{i−1}² − d_i²)."""
    sc = ts.Scenario.paper(vehicle="passive", path=Circle(radius=R, speed=0.2),
                           trailers=[TrailerParams.paper().replace(d=x) for x in d], site=site)
    t = np.linspace(0.0, 2 * math.pi * R / 0.2, steps)
    phi = 0.2 / R * t + math.pi / 2
    heads, r = [phi], [R]
    for di in d:
        heads.append(heads[-1] - math.asin(di / r[-1]))
        r.append(math.sqrt(r[-1] ** 2 - di**2))
    q = np.column_stack([R * np.cos(phi - math.pi / 2), R * np.sin(phi - math.pi / 2), *heads])
    n = t.size
    res = ts.SimulationResult(
        scenario=sc, status="ok", message="", t=t, q=q, u=np.zeros((n, 2)), q_ref=q.copy(),
        u_ref=np.zeros((n, 2 + len(d))), trailer=sc.model.trailer_point(q),
        trailer_ref=sc.model.trailer_point(q), qe=np.zeros_like(q), tau=np.zeros((n, 2)),
        tau_d=np.zeros((n, 3)))
    return res, r


def _rectangle_radii(o, front, rear, width):
    """Smallest and largest distance from ``o`` (outside it) of [-rear, front] × ±width/2."""
    ox, oy = o
    dx = max(-rear - ox, 0.0, ox - front)
    dy = max(-width / 2 - oy, 0.0, oy - width / 2)
    far = max(math.hypot(cx - ox, cy - oy) for cx in (-rear, front)
              for cy in (-width / 2, width / 2))
    return math.hypot(dx, dy), far


def test_a_passive_train_on_a_circle_sweeps_a_band_that_widens_with_every_cart():
    """Every body turns about the centre O: at (0, R) in the tractor's frame and at (0, r_i) in
    cart i's (its axle K_i on the circle r_i = sqrt(r_{i−1}² − d_i²), heading tangent). The
    bodies up to cart i sweep the annulus from the nearest to the farthest body point."""
    R, d = 1.0, (0.4, 0.3, 0.35)
    res, r = _steady_circle(R, d)
    K = res.trailer_points()
    for i in range(3):
        np.testing.assert_allclose(np.hypot(K[:, i, 0], K[:, i, 1]), r[i + 1], atol=1e-12)
    assert r[1:] == pytest.approx([math.sqrt(0.84), math.sqrt(0.75), math.sqrt(0.6275)])
    sp = res.swept_path()
    radii = [_rectangle_radii((0.0, R), GEOMETRY.tractor_front, GEOMETRY.tractor_rear,
                              GEOMETRY.tractor_width)]
    radii += [_rectangle_radii((0.0, ri), di / 4, di / 4, GEOMETRY.trailer_width)
              for ri, di in zip(r[1:], d)]
    widths = []
    for i in range(4):
        inner = min(a for a, _ in radii[:i + 1])
        outer = max(b for _, b in radii[:i + 1])
        w = sp.band_width(sp.bodies[:i + 1]).value
        assert w == pytest.approx(outer - inner, abs=1.5e-3), sp.bodies[i]
        widths.append(w)
    assert np.all(np.diff(widths) > 0.04)  # each cart runs ~5–7 cm inside the one ahead
    assert sp.body_width.value == pytest.approx(widths[-1], abs=1e-9)
    with pytest.raises(ValueError, match="band_width: outlines"):
        sp.band_width(["trailer"])


def test_the_site_is_checked_against_every_cart():
    """A post inside the circle at radius 0.75–0.77 m: only the last cart (its body from
    r_3 − 0.06 = 0.732 m out) and its inner wheels reach it; the carts ahead pass outside."""
    post = Obstacle("post", "keep_out", ((-0.77, -0.01), (-0.75, -0.01), (-0.75, 0.01),
                                         (-0.77, 0.01)))
    res, _ = _steady_circle(1.0, (0.4, 0.3, 0.35), site=Site(obstacles=(post,)))
    clear = res.swept_path().clearance
    assert clear.min_clearance == 0.0 and clear.outline.startswith("trailer3")
    hit = {c.outline for c in clear.conflicts}
    assert "trailer3" in hit and all(o.startswith("trailer3") for o in hit)
    # the exact check: the body overlaps the post at the recorded steps of the conflict
    body = next(c for c in clear.conflicts if c.outline == "trailer3")
    rows = (res.t >= body.t_start) & (res.t <= body.t_end)
    polys = shapely.polygons(VehicleLayout.for_scenario(res.scenario).place(
        res.q[rows], ["trailer3"])["trailer3"])
    assert shapely.intersects(polys, shapely.Polygon(post.polygon)).all()


# ------------------------------------------------------------------------- figures


def _labels(fig):
    return [line.get_label() for ax in fig.axes for line in ax.get_lines()]


def test_the_figures_draw_every_cart(train_runs, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from trailersim import plotting

    act, pas = train_runs["active"], train_runs["passive"]
    fig = plotting.plot_trajectory(pas)
    labels = _labels(fig)
    assert {"cart 1 K1", "cart 2 K2", "cart 3 K3", "references K_r,i"} <= set(labels)
    K = pas.trailer_points()
    line = next(ln for ln in fig.axes[0].get_lines() if ln.get_label() == "cart 3 K3")
    np.testing.assert_allclose(line.get_xydata(), K[:, 2])
    fig = plotting.plot_hitch_angle(act)
    assert {"train: φ − θ1", "train: θ1 − θ2", "train: θ2 − θ3",
            "reference θ2r − θ3r"} <= set(_labels(fig))
    line = next(ln for ln in fig.axes[0].get_lines() if ln.get_label() == "train: θ2 − θ3")
    np.testing.assert_allclose(line.get_ydata(), act.hitch_angles()[:, 2])
    # v, w1 and a yaw rate per cart; the passive run's yaw rates from its model
    fig = plotting.plot_velocity_errors([act, pas])
    assert len(fig.axes) == 5 and all(len(ax.get_lines()) >= 2 for ax in fig.axes)
    w4 = [ln for ln in fig.axes[4].get_lines() if ln.get_label().endswith("w4r − w4")]
    yaw = pas.model.trailer_yaw_rates(pas.q, pas.u)[:, 2]
    np.testing.assert_allclose(w4[-1].get_ydata(), pas.u_ref[:, 4] - yaw)
    fig = plotting.plot_torques(act)
    assert _labels(fig)[:5] == ["τr", "τl", "τm1", "τm2", "τm3"]
    plt.close("all")
    written = plotting.run_figures(act, tmp_path, prefix="train", dpi=40)
    assert len(written) == 7 and all(p.stat().st_size > 1000 for p in written)


def test_one_trailer_figures_keep_their_channels():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from trailersim import plotting

    res = ts.simulate(ts.Scenario.paper(duration=0.5))
    assert _labels(plotting.plot_hitch_angle(res))[:2] == ["reference φr − θr", "active: φ − θ"]
    assert _labels(plotting.plot_torques(res))[:3] == ["τr", "τl", "τm"]
    fig = plotting.plot_velocity_errors([res])
    assert [ax.get_ylabel() for ax in fig.axes] == ["e_v [m/s]", "e_w1 [rad/s]", "e_w2 [rad/s]"]
    assert "trailer K" in _labels(plotting.plot_trajectory(res))
    plt.close("all")


# ------------------------------------------------------------------------- animation, report


def test_the_animation_draws_every_cart_where_the_run_puts_it(train_runs):
    from trailersim.plotting.animation import _Scene, tracks_from_results

    tracks = tracks_from_results(train_runs)
    assert [tr.n_trailers for tr in tracks] == [3, 3] and tracks[0].q.shape[1] == 6
    scene = _Scene(tracks)
    t = 1.5
    rgba = np.asarray(scene.frame(t))
    h = rgba.shape[0]
    for tr, pan in zip(tracks, scene.panels):
        assert len(pan["bodies"].get_paths()) == 18 and len(pan["trails_k"]) == 3
        q, _ = scene._state(tr, t)
        frames = tr.layout.frames(q)
        for cart in tr.layout.bodies[1:]:  # the cart's (blue) body is drawn around its K_i
            x, y = pan["ax"].transData.transform(frames[cart][0])
            r, g, b = rgba[int(round(h - y)), int(round(x)), :3].astype(int)
            assert b > r + 40, (tr.name, cart, (r, g, b))


def test_a_train_folder_animates_and_reports(tmp_path):
    from trailersim.cli import main
    from trailersim.output.read import tracks_from_folder

    toml = tmp_path / "train.toml"
    toml.write_text('duration = 1.0\n[vehicle]\nkind = "passive"\ntrailers = 3\n')
    out = tmp_path / "run"
    run = CliRunner()
    for args in (["run", str(toml), "--out", str(out)], ["report", str(out)]):
        res = run.invoke(main, args)
        assert res.exit_code == 0, res.output
    (track,) = tracks_from_folder(out)
    assert track.q.shape[1] == 6 and track.layout.hitch_lengths == (0.4, 0.4, 0.4)
    html = (out / "report.html").read_text(encoding="utf-8")
    for name in ("cart 3 K3", "θ2 − θ3", "reference θ2r − θ3r"):  # as plotly's JSON has them
        assert json.dumps(f"passive_train: {name}") in html
