"""Scenario files: TOML → validated models → Scenario, and back (trailersim.files)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from trailersim.analysis.metrics import path_offsets
from trailersim.cli.study import run
from trailersim.control.mpc import MPCSettings
from trailersim.control.smc import SMCSettings
from trailersim.errors import PathError
from trailersim.files import (
    DISTURBANCE_KINDS,
    PATH_KINDS,
    ScenarioFileError,
    dump_scenario,
    load_scenario,
    read_waypoints_csv,
    scenario_from_dict,
    scenario_id,
    scenario_to_dict,
)
from trailersim.model.params import VehicleParams
from trailersim.paths import Circle, FigureEight, LaneChange, StraightLine, Waypoints
from trailersim.sim import Scenario, simulate
from trailersim.sim.disturbance import (
    Constant,
    NoDisturbance,
    PaperDisturbance,
    Scaled,
    Sinusoid,
    Step,
    UniformNoise,
    Window,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENARIO_EXAMPLES = ["paper", "warehouse_route", "s_bend_limit", "big_vehicle", "site_bay"]


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _arrays(result) -> dict[str, np.ndarray]:
    """The time series of a result, wall-time fields left out."""
    out = {}
    for f in dataclasses.fields(result):
        value = getattr(result, f.name)
        if isinstance(value, np.ndarray):
            out[f.name] = value
    for name, value in result.info.items():  # the controller's records
        if isinstance(value, np.ndarray) and name != "qp_solve_time":
            out["info." + name] = value
    return out


# ------------------------------------------------------------------------------- round trips


def test_paper_example_is_the_papers_scenario():
    assert load_scenario(EXAMPLES / "paper.toml") == Scenario.paper()


def test_round_trip_of_the_paper_scenario_gives_the_identical_run(tmp_path):
    scenario = Scenario.paper(duration=2.0)
    path = dump_scenario(scenario, tmp_path / "paper.toml")
    back = load_scenario(path)
    assert back == scenario
    assert scenario_id(back) == scenario_id(scenario)
    a, b = simulate(scenario), simulate(back)
    assert a.status == b.status == "ok"
    arrays_a, arrays_b = _arrays(a), _arrays(b)
    assert arrays_a.keys() == arrays_b.keys() and len(arrays_a) > 15
    for name, value in arrays_a.items():
        assert value.shape == arrays_b[name].shape, name
        if value.dtype == object:
            assert (value == arrays_b[name]).all(), name
        else:  # bit for bit
            assert np.array_equal(value, arrays_b[name], equal_nan=True), name


@pytest.mark.parametrize("scenario", [
    Scenario(vehicle="passive", path=Circle(radius=2.0, speed=0.3, center=(1.0, -1.0),
                                            clockwise=True), duration=12.5, seed=3),
    Scenario(path=StraightLine(speed=0.4, heading=0.3), planner="exact",
             initial_velocity="rest",
             disturbance=Window(Constant((0.1, 0.0, 0.02)), 1.0, 4.0) + Step(0.05, time=2.0)
             + Scaled(UniformNoise(-0.01, 0.01, hold=0.05, seed=4), 2.0)),
    Scenario(path=FigureEight(size=3.0, period=60.0), mpc=MPCSettings(Q=(100, 100, 10, 10),
             R=(1, 2, 3), hitch_angle_limit=1.0, soft_ubar_bounds=True),
             smc=SMCSettings(surface_gain=(10, 15, 20), known_disturbance=True,
                             ucdot="reference"),
             disturbance=Sinusoid(amplitude=0.1, omega=0.5), divergence_bound=2.0),
    Scenario(path=LaneChange(speed=0.3, offset=1.0, length=4.0),
             params=VehicleParams.paper().replace(d=0.5, m2=1.0),
             model_params=VehicleParams.paper().replace(m1=1.8), disturbance=NoDisturbance(),
             plant_step=5e-4, initial_error=(0.1, 0.0, 0.0, 0.0)),
    Scenario(disturbance=Scaled(Window(PaperDisturbance(seed=5, hold=0.02), 10.0, 20.0), 3.0)),
], ids=["passive-circle", "line-sum", "figure8-settings", "lane-change-params", "scaled-window"])
def test_round_trip_of_other_scenarios(scenario):
    data = scenario_to_dict(scenario)
    back = scenario_from_dict(data)
    # Scaled(Window(x)) is written as one term and read back as Window(Scaled(x)): the same
    # function of time, another nesting
    if isinstance(scenario.disturbance, Scaled):
        t = np.linspace(0.0, 30.0, 301)
        assert np.array_equal(back.disturbance.sample(t, 1), scenario.disturbance.sample(t, 1))
        back = back.replace(disturbance=scenario.disturbance)
    assert back == scenario
    assert scenario_to_dict(back) == data


def test_round_trip_of_faults_mirrors_the_faults_dataclass():
    """Every field of the scenario's `faults` section comes from the dataclass itself."""
    faults_cls = type(Scenario().faults)
    names = [f.name for f in dataclasses.fields(faults_cls)]
    assert scenario_to_dict(Scenario())["faults"].keys() <= set(names)
    with pytest.raises(ScenarioFileError, match=r"faults\.nope: unknown key"):
        scenario_from_dict({"faults": {"nope": 1}})


def test_waypoints_round_trip_gives_the_same_path(tmp_path):
    pts = [[0.0, 0.0], [2.0, 0.0], [3.0, 1.0], [3.0, 3.0]]
    scenario = scenario_from_dict({"path": {"kind": "waypoints", "points": pts, "speed": 0.25},
                                   "duration": "path"})
    assert isinstance(scenario.path, Waypoints)
    assert scenario.duration == pytest.approx(scenario.path.length / 0.25)
    back = load_scenario(dump_scenario(scenario, tmp_path / "w.toml"))
    t = np.linspace(-1.0, scenario.duration + 1.0, 57)
    assert np.array_equal(back.path.evaluate(t), scenario.path.evaluate(t))
    assert back.replace(path=scenario.path) == scenario


def test_kinds_are_derived_from_the_modules():
    assert set(PATH_KINDS) == {"lotus", "circle", "line", "figure_eight", "lane_change",
                               "waypoints", "route"}
    assert {"paper", "none", "constant", "step", "ramp", "sinusoid",
            "uniform_noise"} <= set(DISTURBANCE_KINDS)


def test_every_settings_field_is_a_key():
    """The mpc and smc sections take exactly the fields of MPCSettings and SMCSettings."""
    mpc = {f.name: getattr(MPCSettings(), f.name) for f in dataclasses.fields(MPCSettings)}
    smc = {f.name: getattr(SMCSettings(), f.name) for f in dataclasses.fields(SMCSettings)}
    mpc = {k: list(v) if isinstance(v, tuple) else v for k, v in mpc.items() if v is not None}
    smc = {k: list(v) if isinstance(v, tuple) else v for k, v in smc.items()}
    assert scenario_from_dict({"mpc": mpc, "smc": smc}) == Scenario()


# ------------------------------------------------------------------------------- examples


@pytest.mark.parametrize("name", SCENARIO_EXAMPLES)
def test_every_example_loads_and_runs(name):
    scenario = load_scenario(EXAMPLES / f"{name}.toml")
    result = simulate(scenario.replace(duration=2.0))
    assert result.status == "ok", result.message
    assert result.t[-1] == pytest.approx(2.0)


def test_warehouse_route_reads_its_waypoints_csv():
    scenario = load_scenario(EXAMPLES / "warehouse_route.toml")
    pts = read_waypoints_csv(EXAMPLES / "warehouse_route.csv")
    assert np.array_equal(scenario.path.points, pts)
    assert scenario.duration == pytest.approx(scenario.path.duration)  # duration = "path"
    assert scenario.planner == "exact"


def test_s_bend_at_the_limit_is_followed():
    """Tightest radius 1.8 % above d/2: planner 'paper' accepts it and the vehicle follows it;
    the planned trailer point leaves the path in the bends (eq. 14 at high curvature)."""
    scenario = load_scenario(EXAMPLES / "s_bend_limit.toml")
    d = scenario.params.d
    t = np.linspace(0.0, scenario.duration, 250_001)
    deriv = scenario.path.evaluate(t)
    v, a = deriv[:, 1], deriv[:, 2]
    curvature = np.abs(v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / np.hypot(*v.T) ** 3
    assert d / 2 < 1 / curvature.max() < 1.02 * d / 2
    result = simulate(scenario)
    assert result.status == "ok", result.message
    bend = (result.t > 9.0) & (result.t < 16.0)
    err_p = np.hypot(*(result.q[bend, :2] - result.q_ref[bend, :2]).T)
    err_k = np.hypot(*(result.trailer[bend] - result.trailer_ref[bend]).T)
    assert err_p.max() < 0.05 and err_k.max() < 0.05  # both points tracked through the bends
    assert np.degrees(np.max(np.abs(result.q_ref[:, 2] - result.q_ref[:, 3]))) > 75
    k_ref_off = np.abs(path_offsets(result.q_ref[:, :2], result.trailer_ref[bend]))
    assert k_ref_off.max() > 0.3  # K_r cuts the bends by over 30 cm


def test_s_bend_past_the_limit_is_refused_by_the_planner(tmp_path):
    data = scenario_to_dict(load_scenario(EXAMPLES / "s_bend_limit.toml"))
    data["path"]["length"] = 0.98  # tightest radius 0.1994 m < d/2 = 0.2 m
    data["duration"] = "path"  # the shorter route's own length
    scenario = scenario_from_dict(data)
    with pytest.raises(PathError, match=r"turning radius 0\.199\d m .* not above d/2 = 0\.2 m"):
        simulate(scenario)
    # and the command says so in one line, naming the file
    text = (EXAMPLES / "s_bend_limit.toml").read_text().replace("length = 1.0 ", "length = 0.98 ")
    path = _write(tmp_path, text, "tighter.toml")
    res = CliRunner().invoke(run, [str(path), "--out", str(tmp_path / "out"), "--no-figures"])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"trailersim: error: {path}: path: the path's turning radius")


def test_big_vehicle_converges():
    scenario = load_scenario(EXAMPLES / "big_vehicle.toml")
    assert scenario.params.d == 1.2 and scenario.params.m1 == 30.0
    result = simulate(scenario.replace(duration=10.0))
    assert result.status == "ok"
    err = np.hypot(*(result.q[:, :2] - result.q_ref[:, :2]).T)
    assert err[0] == pytest.approx(math.hypot(1.2, 0.6))
    assert err[-1] < 0.05
    err_k = np.hypot(*(result.trailer[-1] - result.trailer_ref[-1]))
    assert err_k < 0.05


# ------------------------------------------------------------------------------- errors


def test_unknown_key_names_file_key_and_suggestion(tmp_path):
    path = _write(tmp_path, "duration = 2.0\n[mpc]\nNp = 10\nQq = 50\n")
    with pytest.raises(ScenarioFileError) as info:
        load_scenario(path)
    (line,) = info.value.problems
    assert line.startswith(f"{path}: mpc.Qq: unknown key (got 50; expected one of Np, Nc")
    assert "did you mean 'Q'?" in line


def test_misspelt_top_level_key_is_an_error(tmp_path):
    path = _write(tmp_path, "durration = 2.0\n")
    with pytest.raises(ScenarioFileError, match=r"s\.toml: durration: unknown key .*'duration'"):
        load_scenario(path)


def test_every_problem_is_one_line(tmp_path):
    path = _write(tmp_path, 'vehicle = 3\nseed = 1.5\n[params]\nd = "long"\nm9 = 1\n'
                            '[path]\nkind = "circle"\nradius = 2\n')
    with pytest.raises(ScenarioFileError) as info:
        load_scenario(path)
    problems = info.value.problems
    assert str(info.value) == "\n".join(problems)
    keys = [p.split(": ")[1] for p in problems]
    assert sorted(keys) == sorted(["vehicle", "seed", "params.d", "params.m9", "path.speed"])
    assert all(p.startswith(f"{path}: ") for p in problems)
    assert any("params.d: not a number (got \"long\"; expected a number)" in p for p in problems)
    assert any("path.speed: missing (expected a number)" in p for p in problems)


@pytest.mark.parametrize("text, key, fragment", [
    ("[mpc]\nQ = -1\n", "mpc.Q", "weights must be >= 0"),
    ("[mpc]\nNc = 20\n", "mpc.Nc", "must not exceed"),
    ("[params]\nd = -0.4\n", "params.d", "finite number > 0"),
    ("[path]\nkind = \"circle\"\nradius = -1\nspeed = 1\n", "path.radius", "must be > 0"),
    ("[path]\nkind = \"star\"\n", "path.kind", "unknown kind (got \"star\"; expected one of"),
    ("[path]\nradius = 1\n", "path.kind", "missing"),
    ("[[disturbance]]\nkind = \"constant\"\nvalue = [1, 2]\n", "disturbance.0.value",
     "give one or three"),
    ("[[disturbance]]\nkind = \"paper\"\nwindow = [5, 1]\n", "disturbance.0.window",
     "start is not before end"),
    ("[smc]\nucdot = \"fast\"\n", "smc.ucdot", "choose one of"),
    ("[faults]\nmeasurement_delay = -1.0\n", "faults.measurement_delay", "[0, 10]"),
    ("initial_error = [1, 2]\n", "initial_error", "give 4 finite numbers"),
    ("plant_step = 0.03\n", "plant_step", "integer multiple"),
    ("duration = \"path\"\n[path]\nkind = \"line\"\nspeed = 1.0\n", "duration", "unbounded"),
    ("mpc = 5\n", "mpc", "not a table"),
    ("[params]\npreset = \"truck\"\n", "params.preset", "expected one of \"paper\""),
])
def test_bad_values_name_the_key(tmp_path, text, key, fragment):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioFileError) as info:
        load_scenario(path)
    (line,) = info.value.problems
    assert line.startswith(f"{path}: {key}: "), line
    assert fragment in line


def test_toml_syntax_error_names_file_and_line(tmp_path):
    path = _write(tmp_path, "duration = 2.0\n[mpc\nQ = 1\n")
    with pytest.raises(ScenarioFileError, match=r"s\.toml: line 2: invalid TOML"):
        load_scenario(path)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ScenarioFileError, match=r"nope\.toml: no such file"):
        load_scenario(tmp_path / "nope.toml")


# ------------------------------------------------------------------------------- waypoints CSV


@pytest.mark.parametrize("text", [
    "x,y\n0,0\n1,0\n2,1\n",
    "0,0\n1,0\n2,1\n",
    "# route\nY, X, z\n0, 0, 9\n\n0, 1, 9\n1, 2, 9\n",
])
def test_waypoints_csv_with_or_without_header(tmp_path, text):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "r.csv").write_text(text)
    path = _write(tmp_path / "sub", '[path]\nkind = "waypoints"\ncsv = "r.csv"\nspeed = 0.5\n')
    scenario = load_scenario(path)  # the CSV is relative to the TOML file
    assert np.array_equal(scenario.path.points, [[0, 0], [1, 0], [2, 1]])


def test_waypoints_csv_errors_name_the_files_and_line(tmp_path):
    (tmp_path / "r.csv").write_text("x,y\n0,0\n1,zero\n")
    path = _write(tmp_path, '[path]\nkind = "waypoints"\ncsv = "r.csv"\nspeed = 0.5\n')
    with pytest.raises(ScenarioFileError, match=r"s\.toml: path\.csv: .*r\.csv: line 3: not a "
                                                 r"point \(got '1,zero'"):
        load_scenario(path)
    path = _write(tmp_path, '[path]\nkind = "waypoints"\ncsv = "none.csv"\nspeed = 0.5\n')
    with pytest.raises(ScenarioFileError, match=r"path\.csv: cannot read the waypoints file"):
        load_scenario(path)
    path = _write(tmp_path, '[path]\nkind = "waypoints"\ncsv = "r.csv"\npoints = [[0, 0], '
                            '[1, 1]]\nspeed = 0.5\n')
    with pytest.raises(ScenarioFileError, match="both points and csv"):
        load_scenario(path)


# ------------------------------------------------------------------------------- forms


def test_disturbance_forms():
    assert scenario_from_dict({"disturbance": []}).disturbance == NoDisturbance()
    one = scenario_from_dict({"disturbance": {"kind": "step", "value": 0.1, "time": 2.0}})
    assert one.disturbance == Step(0.1, time=2.0)
    two = scenario_from_dict({"disturbance": [{"kind": "paper"},
                                              {"kind": "constant", "value": 0.1,
                                               "window": [1.0, 2.0], "scale": 2.0}]})
    assert two.disturbance == PaperDisturbance() + Window(Scaled(Constant(0.1), 2.0), 1.0, 2.0)
    assert scenario_from_dict({}).disturbance == PaperDisturbance()  # the Scenario default


def test_scenario_id_changes_with_any_field():
    base = Scenario.paper()
    assert scenario_id(base) == scenario_id(Scenario.paper())
    assert scenario_id(base) != scenario_id(base.replace(seed=1))
    assert scenario_id(base) != scenario_id(base.replace(mpc=MPCSettings(Q=100.0001)))


def test_run_command_writes_the_outputs(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(run, [str(EXAMPLES / "paper.toml"), "--out", str(out),
                                   "--duration", "1", "--no-figures"])
    assert res.exit_code == 0, res.output
    assert "trailer index er" in res.output
    assert {p.name for p in out.iterdir()} == {"metrics.json", "timeseries_active.csv",
                                               "scenario.toml", ".trailersim-files.json"}
    assert load_scenario(out / "scenario.toml") == Scenario.paper(duration=1.0)
    # the same run again is accepted, another one is refused without --force
    again = CliRunner().invoke(run, [str(EXAMPLES / "paper.toml"), "--out", str(out),
                                     "--duration", "1", "--no-figures"])
    assert again.exit_code == 0
    other = CliRunner().invoke(run, [str(EXAMPLES / "paper.toml"), "--out", str(out),
                                     "--duration", "2", "--no-figures"])
    assert other.exit_code == 2 and "pass --force" in other.output


def test_run_command_reports_bad_files_in_one_line_each(tmp_path):
    path = _write(tmp_path, "[mpc]\nQq = 1\nNp = \"x\"\n")
    res = CliRunner().invoke(run, [str(path), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 2
    assert all(line.startswith(f"trailersim: error: {path}: mpc.") for line in lines)
    assert not (tmp_path / "o").exists()
