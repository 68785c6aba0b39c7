"""Controllers by name (control.registry, ``[controller]`` in scenario files) and
``trailersim compare``: the registry, the file-level errors, the CSV's columns."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import pytest
from click.testing import CliRunner

import trailersim as ts
from trailersim.cli import main
from trailersim.control.cascade import Cascade
from trailersim.control.dob import DOBSettings
from trailersim.control.registry import (
    CONTROLLERS,
    ControllerSpec,
    controller_from_spec,
    register_controller,
)
from trailersim.errors import ScenarioFileError, SettingsError
from trailersim.experiments.comparison import COLUMNS, parse_kinds
from trailersim.files import (
    dumps_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_id,
    scenario_to_dict,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(tmp_path, text: str):
    f = tmp_path / "s.toml"
    f.write_text("duration = 1.0\n" + text)
    return load_scenario(f)


def test_builtin_kinds_and_the_default():
    assert list(CONTROLLERS)[:2] == ["paper", "dob"]
    sc = ts.Scenario.paper()
    assert sc.controller == ControllerSpec("paper") and sc.controller.settings is None
    built = controller_from_spec(sc.controller, sc)  # the paper's cascade, built by its kind
    spec = sc.controller
    assert built.posture.settings is spec.mpc and built.torque.settings is spec.smc
    dob = ControllerSpec("dob")
    assert dob.settings == DOBSettings()
    assert ts.simulate(sc.replace(duration=0.5, controller=dob)).engine == "fast"


def test_spec_is_validated():
    with pytest.raises(SettingsError, match=r"ControllerSpec.kind = 'nope' is invalid: choose"):
        ControllerSpec("nope")
    with pytest.raises(SettingsError, match="takes no settings"):
        ControllerSpec("paper", DOBSettings())
    with pytest.raises(SettingsError, match="takes DOBSettings"):
        ControllerSpec("dob", ts.SMCSettings())
    with pytest.raises(SettingsError, match="Scenario.controller"):
        ts.Scenario.paper(controller="dob")


def test_file_reads_the_kind_and_its_settings_and_round_trips(tmp_path):
    sc = _load(tmp_path, '[controller]\nkind = "dob"\nbandwidth = 35\nknow_delay = false\n')
    assert sc.controller == ControllerSpec("dob", DOBSettings(bandwidth=35.0, know_delay=False))
    assert scenario_from_dict(scenario_to_dict(sc)) == sc
    assert 'kind = "dob"' in dumps_scenario(sc)
    # the paper's scenario keeps its id (the field is new, and default)
    assert scenario_id(ts.Scenario.paper()) == "1fe52be28f3b04d4"
    assert scenario_id(sc) != scenario_id(sc.replace(controller=ControllerSpec("paper")))


@pytest.mark.parametrize("table,line", [
    ('kind = "dob"\nbandwith = 3', "s.toml: controller.bandwith: unknown key (got 3; expected "
     "one of kind, bandwidth, know_limits, know_delay, move_margin; did you mean 'bandwidth'?)"),
    ('kind = "dob"\nknow_limits = 2', "s.toml: controller.know_limits: not true or false (got "
     "2; expected true or false)"),
    ('kind = "dob"\nbandwidth = "fast"', "s.toml: controller.bandwidth: not a number (got "
     "\"fast\"; expected a number)"),
    ('kind = "dob"\nbandwidth = -3', "s.toml: controller.bandwidth: DOBSettings.bandwidth = "
     "-3.0 is invalid: must be a number of 1/s in (0, 1000] (e.g. 20)"),
    ('kind = "dobb"', "s.toml: controller.kind: unknown kind (got \"dobb\"; expected one of "
     "'paper', 'dob'"),
    ('kind = "paper"\nbandwidth = 3', "s.toml: controller.bandwidth: unknown key (got 3; "
     "expected no other key: the controller 'paper' takes no settings"),
])
def test_file_errors_are_one_line_naming_field_value_and_fix(tmp_path, table, line):
    with pytest.raises(ScenarioFileError) as exc:
        _load(tmp_path, "[controller]\n" + table + "\n")
    text = str(exc.value)
    assert len(text.splitlines()) == 1
    assert text.endswith(line.split("s.toml: ", 1)[1]) or line.split("s.toml: ", 1)[1] in text


def test_controller_not_a_table(tmp_path):
    with pytest.raises(ScenarioFileError, match=r"controller: not a table \(got \"dob\"; "
                                                r"expected a table: kind = one of"):
        _load(tmp_path, 'controller = "dob"\n')


@dataclasses.dataclass(frozen=True)
class _HoldSettings:
    gain: float = 1.0

    def __post_init__(self):
        if not self.gain > 0:
            raise SettingsError(f"_HoldSettings.gain = {self.gain!r} is invalid: must be > 0")


def test_one_registration_adds_a_kind_to_files_compare_and_simulate(tmp_path):
    built = []

    def build(scenario, settings):
        built.append(settings.gain)
        spec = scenario.controller  # the paper's, on the generic loop
        return Cascade.paper(spec.mpc, spec.smc)

    register_controller("probe", build, _HoldSettings, "a test kind")
    try:
        sc = _load(tmp_path, '[controller]\nkind = "probe"\ngain = 2.5\n')
        assert sc.controller.settings == _HoldSettings(2.5)
        with pytest.raises(ScenarioFileError, match=r"controller.gain: _HoldSettings.gain"):
            _load(tmp_path, '[controller]\nkind = "probe"\ngain = -1\n')
        assert parse_kinds("probe,paper") == ["probe", "paper"]
        res = ts.simulate(sc)
        assert built == [2.5] and res.engine == "fast"
        fast = ts.simulate(sc.replace(controller=ControllerSpec("paper")))
        assert abs(res.q - fast.q).max() < 1e-9
    finally:
        CONTROLLERS.pop("probe")


@pytest.mark.parametrize("text,why", [("nmpc9", "unknown: nmpc9"), ("", "comma-separated"),
                                      ("paper,paper", "named twice")])
def test_parse_kinds_refuses(text, why):
    with pytest.raises(SettingsError, match=why):
        parse_kinds(text)


def test_compare_writes_the_csv_columns_and_the_figure(tmp_path):
    out = tmp_path / "cmp"
    r = CliRunner().invoke(main, ["compare", str(EXAMPLES / "paper.toml"), "--duration", "1.5",
                                  "--out", str(out)])
    assert r.exit_code == 0, r.output
    with open(out / "comparison.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0].keys()) == COLUMNS
    # every kind made for the active vehicle (hitch_cascade is the passive trailer's)
    assert [row["controller"] for row in rows] == [
        k for k, e in CONTROLLERS.items() if e.applies_to(load_scenario(
            EXAMPLES / "paper.toml").model)] == ["paper", "dob", "nmpc", "corridor",
                                                  "nmpc_corridor"]
    paper, dob = rows[0], rows[1]
    assert paper["engine"] == "fast" and dob["engine"] == "fast"
    assert all(row["status"] == "ok" for row in rows)
    for row in rows:
        assert float(row["ef"]) > 0 and float(row["peak_torque_Nm"]) > 0
        assert 0 < float(row["solve_time_median_ms"]) <= float(row["solve_time_p99_ms"])
    assert (out / "comparison.png").stat().st_size > 10_000
    assert load_scenario(out / "scenario.toml") == load_scenario(EXAMPLES / "paper.toml") \
        .replace(duration=1.5)


def test_compare_file_settings_go_to_their_kind_only(tmp_path):
    from trailersim.experiments.comparison import compare_controllers

    sc = _load(tmp_path, '[controller]\nkind = "dob"\nbandwidth = 5\n').replace(duration=0.3)
    pairs = compare_controllers(sc, ["dob", "paper"])
    assert pairs[0][1].scenario.controller.settings.bandwidth == 5.0
    assert pairs[1][1].scenario.controller == ControllerSpec("paper")


@pytest.mark.parametrize("args,msg", [
    (["--controllers", "paper,xyz"], "--controllers 'paper,xyz' is invalid"),
    (["--duration", "-1"], "--duration"),
])
def test_compare_bad_input_is_one_line(tmp_path, args, msg):
    r = CliRunner().invoke(main, ["compare", str(EXAMPLES / "paper.toml"), "--out",
                                  str(tmp_path / "o"), *args])
    assert r.exit_code == 2
    assert msg in r.output and not (tmp_path / "o" / "comparison.csv").exists()


def test_compare_bad_file_one_line_per_problem(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[controller]\nkind = "dob"\nbandwith = 3\nmove_margin = "x"\n')
    r = CliRunner().invoke(main, ["compare", str(f), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.startswith("trailersim: error:")]
    assert len(lines) == 2 and "controller.bandwith" in lines[0] and "move_margin" in lines[1]


def test_robustness_grid_takes_the_controller_as_a_column():
    from trailersim.experiments.robustness import default_cases, format_table, run_case

    one = default_cases(duration=0.5)
    two = default_cases(duration=0.5, controllers=("paper", "dob"))
    assert len(two) == 2 * len(one)
    assert {c.controller for c in two} == {"paper", "dob"}
    assert all(c.scenario.controller.kind == c.controller for c in two)
    picked = [c for c in two if c.name == "nominal" and c.path == "lotus"]
    rows = [run_case(c) for c in picked]
    assert [r["controller"] for r in rows] == ["paper", "dob"]
    assert all(r["status"] == "ok" for r in rows)
    table = format_table(rows)
    assert "dob" in table.splitlines()[0] and "\n  dob " in table


def test_robustness_cli_refuses_an_unknown_controller(tmp_path):
    r = CliRunner().invoke(main, ["robustness", "--controllers", "paper,none", "--out",
                                  str(tmp_path / "o")])
    assert r.exit_code == 2 and "--controllers 'paper,none' is invalid" in r.output
    assert not (tmp_path / "o").exists()


def test_ctrl_c_inside_a_simulation_stops_compare_with_130(tmp_path):
    from _helpers import interrupt_cli

    out = tmp_path / "o"
    code, stdout, err = interrupt_cli(["compare", EXAMPLES / "dob.toml", "--controllers",
                                       "dob,paper", "--duration", "4", "--out", out],
                                      simulation=1)
    assert code == 130, err
    assert "Traceback" not in err and err.splitlines()[-1].startswith("trailersim: interrupted")
    assert "running paper" not in err  # the next kind does not run
    assert not (out / "comparison.csv").exists() and stdout == ""


@pytest.mark.parametrize("example,kinds,bad", [
    ("paper.toml", "paper,hitch_cascade", "hitch_cascade is not made for the vehicle 'active'"),
    ("tugger_train.toml", "paper,nmpc", "nmpc is not made for the vehicle"),
])
def test_compare_refuses_a_kind_that_does_not_apply_before_the_first_run(tmp_path, example,
                                                                         kinds, bad):
    out = tmp_path / "o"
    r = CliRunner().invoke(main, ["compare", str(EXAMPLES / example), "--controllers", kinds,
                                  "--duration", "1", "--out", str(out)])
    assert r.exit_code == 2, r.output
    assert r.output.count("\n") == 1 and bad in r.output and "leave it out" in r.output
    assert "running" not in r.output and not out.exists()  # nothing ran, no folder claimed


def test_compare_says_when_it_leaves_out_the_files_own_kind(tmp_path, monkeypatch):
    for kind in [k for k in CONTROLLERS if k not in ("paper", "hitch_cascade")]:
        monkeypatch.delitem(CONTROLLERS, kind)  # a short comparison: the paper's kind only
    f = tmp_path / "s.toml"
    f.write_text('vehicle = "active"\nduration = 0.3\n[controller]\nkind = "hitch_cascade"\n')
    r = CliRunner().invoke(main, ["compare", str(f), "--out", str(tmp_path / "o"),
                                  "--no-figures"])
    assert r.exit_code == 0, r.output
    warnings = [ln for ln in r.output.splitlines() if ln.startswith("trailersim: warning:")]
    assert len(warnings) == 1 and "'hitch_cascade' is not made for the vehicle 'active'" in \
        warnings[0] and "left out (running paper)" in warnings[0]
