"""Trains in the closed loop (docs/trains.md): planning every cart, the paper's
cascade sized to N + 2 inputs, the passive train under the tractor-only controller, and the
per-cart results. The closed forms are the steady circle's: the active train's hitches are the
same-path angles, the passive train's carts run on r_i = √(r_{i−1}² − d_i²)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import trailersim as ts
from trailersim._validate import per_entry
from trailersim.errors import PathError, SettingsError
from trailersim.model import TrailerParams, TrainVehicle, with_trailers
from trailersim.paths import Circle, Lotus
from trailersim.reference.train import TrainReference
from trailersim.sim.disturbance import NoDisturbance

R, V = 1.5, 0.15


def _circle(kind: str, trailers, duration: float, planner: str = "exact") -> ts.Scenario:
    return ts.Scenario.paper(vehicle=kind, trailers=trailers, duration=duration,
                             path=Circle(radius=R, speed=V), disturbance=NoDisturbance(),
                             initial_error=(0.0, 0.0, 0.0, 0.0), planner=planner)


# ---------------------------------------------------------------------------- planning


@pytest.mark.parametrize("planner", ["exact", "paper"])
def test_train_reference_on_a_circle_is_the_same_path_plan(planner):
    d = (0.4, 0.5, 0.3)
    ref = TrainReference(Circle(radius=R, speed=V), d, planner, 30.0)
    r = ref.at(np.linspace(0.0, 30.0, 301))
    beta = [math.asin(di / (2 * R)) for di in d]
    want = [beta[0], beta[0] + beta[1], beta[1] + beta[2]]
    np.testing.assert_allclose(r.hitches, np.broadcast_to(want, r.hitches.shape), atol=1e-9)
    np.testing.assert_allclose(np.hypot(r.points[..., 0], r.points[..., 1]), R, atol=1e-9)
    chords = np.linalg.norm(np.diff(np.concatenate(
        [np.stack([r.x, r.y], -1)[:, None], r.points], axis=1), axis=1), axis=-1)
    np.testing.assert_allclose(chords, np.broadcast_to(d, chords.shape), atol=1e-12)


@pytest.mark.parametrize("planner", ["exact", "paper"])
def test_train_reference_rates_are_the_derivatives_of_its_angles(planner):
    ref = TrainReference(Lotus(), (0.4, 0.35, 0.45), planner, 80.0)
    t = np.linspace(1.0, 79.0, 157)
    h = 1e-5
    a, b, r = ref.at(t + h), ref.at(t - h), ref.at(t)
    np.testing.assert_allclose((a.thetas - b.thetas) / (2 * h), r.ws, atol=1e-7)
    np.testing.assert_allclose((a.ws - b.ws) / (2 * h), r.ws_dot, atol=1e-6)
    # and the chord of every cart is its hitch length
    K = np.concatenate([np.stack([r.x, r.y], -1)[:, None], r.points], axis=1)
    np.testing.assert_allclose(np.linalg.norm(np.diff(K, axis=1), axis=-1),
                               np.broadcast_to((0.4, 0.35, 0.45), (t.size, 3)), atol=1e-12)


def test_exact_train_reference_puts_every_cart_on_the_path():
    ref = TrainReference(Lotus(), (0.4, 0.4, 0.4), "exact", 80.0)
    r = ref.at(np.linspace(0.0, 80.0, 801))
    # the lotus, densely, also before t = 0 (where the last carts are at the start)
    path = Lotus().evaluate(np.linspace(-20.0, 80.0, 1_000_001))[:, 0]
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(path).query(r.points.reshape(-1, 2))
    assert dist.max() < 2e-5  # the sampling of the dense path (1e-4 s at 0.2 m/s)


def test_one_trailer_reference_is_the_single_planners():
    sc = ts.Scenario.paper(vehicle=TrainVehicle(trailers=1), duration=5.0)
    ref = sc.make_reference()
    assert isinstance(ref, ts.ReferenceTrajectory)  # the paper's planner itself


def test_a_cart_the_planner_refuses_is_named():
    with pytest.raises(PathError, match="cart 2"):
        TrainReference(Circle(radius=0.3, speed=0.1), (0.4, 0.7), "paper", 10.0)


# ---------------------------------------------------------------------------- settings


def test_per_entry_settings_repeat_the_trailers_entry():
    assert per_entry((100.0, 100.0, 100.0, 50.0), 6).tolist() == [100.0] * 3 + [50.0] * 3
    assert per_entry((1.0, 2.0, 3.0), 2).tolist() == [1.0, 2.0]
    sc = ts.Scenario.paper(vehicle="active", trailers=3,
                           faults=ts.Faults(q_noise_std=(0.0, 0.0, 0.0, 0.01)))
    assert sc.model.n_q == 6 and len(sc.initial_error) == 4  # sized at use (§13.6)
    ts.Scenario.paper(vehicle="active", trailers=2, initial_error=(0, 0, 0, 0, 0.1))
    with pytest.raises(SettingsError, match="initial_error"):
        ts.Scenario.paper(vehicle="active", trailers=3, initial_error=(0, 0, 0, 0, 0.1))
    with pytest.raises(SettingsError, match="trailers"):
        with_trailers(_NoTrain(), 2)


class _NoTrain(ts.model.ActiveVehicle):
    name = "no_train"
    train_class = None


def test_scenario_paper_with_trailers_builds_the_kind_of_vehicle_asked():
    assert ts.Scenario.paper(vehicle="active", trailers=1).model == ts.model.ActiveVehicle()
    sc = ts.Scenario.paper(vehicle="passive", trailers=[TrailerParams.paper().replace(d=0.5)] * 2)
    assert sc.model.name == "passive_train" and sc.model.hitch_lengths == (0.5, 0.5)


# ---------------------------------------------------------------------------- closed loop


def test_active_train_on_a_circle_keeps_every_cart_on_it():
    res = ts.simulate(_circle("active", 3, 15.0))
    assert res.ok
    K = res.trailer_points()
    assert K.shape == (res.t.size, 3, 2) and res.q.shape[1] == 6
    np.testing.assert_allclose(np.hypot(K[-1, :, 0], K[-1, :, 1]), R, atol=0.01)
    b = math.asin(0.4 / (2 * R))
    np.testing.assert_allclose(res.hitch_angles()[-1], [b, 2 * b, 2 * b], atol=1e-3)


def test_passive_train_settles_on_the_closed_form_radii():
    res = ts.simulate(_circle("passive", 3, 40.0))
    assert res.ok
    K = res.trailer_points()[-1]
    r, want = R, []
    for _ in range(3):
        r = math.sqrt(r * r - 0.4 ** 2)
        want.append(r)
    np.testing.assert_allclose(np.hypot(K[:, 0], K[:, 1]), want, atol=1e-3)
    np.testing.assert_allclose(np.hypot(*res.q[-1, :2]), R, atol=1e-3)  # the tractor on it


def test_train_results_name_every_cart():
    res = ts.simulate(_circle("active", 2, 2.0))
    cols = res.columns()
    for name in ("theta1", "theta2", "theta1r", "theta2r", "xK1", "yK2", "w3", "w3r", "tau_m2",
                 "etheta2"):
        assert name in cols, name
    m = res.metrics(swept=False)
    assert len(m["carts"]) == 2 and m["train"]["n_trailers"] == 2
    assert set(m["carts"][0]) >= {"off_tracking_m", "er_iae", "hitch_max_rad"}
    assert len(m["peak_torque_Nm"]) == 4


def test_a_train_jackknifes_at_any_hitch():
    sc = _circle("active", 2, 2.0).replace(jackknife_angle=0.2)  # the second hitch is 0.27 rad
    res = ts.simulate(sc)
    assert res.status == "jackknifed" and "θ1 − θ2" in res.message


def test_on_the_lotus_every_active_cart_tracks_and_passive_carts_cut_more_each():
    """The lotus claim of docs/trains.md: 3 carts, the paper's experiment (eq. 47 unknown, qe(0) of
    Section 6), every active cart within 3 cm of the path after the transient; the passive carts'
    off-tracking grows with the cart's index."""
    active = ts.simulate(ts.Scenario.paper(vehicle="active", trailers=3))
    passive = ts.simulate(ts.Scenario.paper(vehicle="passive", trailers=3))
    assert active.scenario.planner == "exact"  # a train's default (docs/trains.md)
    assert active.ok and passive.ok
    on = [c["off_tracking_m"] for c in active.metrics(swept=False)["carts"]]
    off = [c["off_tracking_m"] for c in passive.metrics(swept=False)["carts"]]
    assert max(on) <= 0.03, on
    assert off[0] < off[1] < off[2], off
    assert min(off) > 3 * max(on)


# ---------------------------------------------------------------------------- files


def test_vehicle_tables_in_scenario_files_read_and_write_back(tmp_path):
    from trailersim.files import dump_scenario, load_scenario

    f = tmp_path / "train.toml"
    f.write_text('duration = 2.0\n[params]\nm2 = 0.8\n[vehicle]\nkind = "passive"\n'
                 '[[vehicle.trailers]]\nd = 0.5\n[[vehicle.trailers]]\nm2 = 1.0\n')
    sc = load_scenario(f)
    assert sc.model.name == "passive_train" and sc.model.hitch_lengths == (0.5, 0.4)
    assert [c.m2 for c in sc.model.carts] == [0.8, 1.0]  # unset fields: the [params] trailer
    back = dump_scenario(sc, tmp_path / "back.toml")
    assert load_scenario(back) == sc
    f.write_text('[vehicle]\nkind = "active"\ntrailers = 3\n')
    sc = load_scenario(f)
    assert sc.model == TrainVehicle(trailers=3)
    assert "trailers = 3" in (dump_scenario(sc, tmp_path / "b3.toml")).read_text()


@pytest.mark.parametrize("body, words", [
    ('[vehicle]\nkind = "active"\ntrailers = 30\n', "trailers = 30 is outside 1..20"),
    ('[vehicle]\nkind = "tram"\n', 'kind = "tram" is not one of'),
    ('[vehicle]\nkind = "active"\ncarts = 2\n', "unknown key 'carts'"),
    ('[vehicle]\nkind = "active"\n[[vehicle.trailers]]\ndd = 1\n', "trailers[0].dd: unknown key"),
    ('[vehicle]\nkind = "active"\n[[vehicle.trailers]]\nd = -1\n', "TrailerParams.d = -1.0"),
])
def test_vehicle_table_errors_name_the_key_and_the_value(tmp_path, body, words):
    from trailersim.errors import ScenarioFileError
    from trailersim.files import load_scenario

    f = tmp_path / "bad.toml"
    f.write_text(body)
    with pytest.raises(ScenarioFileError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert words in msg and "vehicle" in msg and len(msg.splitlines()) == 1, msg


def test_the_tugger_example_file_is_a_three_cart_train():
    from pathlib import Path

    from trailersim.files import load_scenario

    sc = load_scenario(Path(__file__).parent.parent / "examples" / "tugger_train.toml")
    assert sc.model.n_trailers == 3 and sc.planner == "exact"
