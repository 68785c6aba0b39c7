"""Gain tuning (trailersim.batch.tuning, ``trailersim tune``): the search space, resuming,
best.toml, bad input, determinism. Short: a few trials of a few simulated seconds (the 200-trial
result on the full paper experiment is measured in docs/tuning.md)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from click.testing import CliRunner

import trailersim as ts
from trailersim.analysis.metrics import paper_indices
from trailersim.batch import tuning
from trailersim.batch.tuning import (
    SEARCH_SPACES,
    Evaluation,
    TuningTarget,
    best_trial,
    evaluate,
    parse_index,
    run_tuning,
)
from trailersim.cli import main
from trailersim.cli.tune import load_target
from trailersim.errors import SettingsError
from trailersim.files import load_scenario

optuna = pytest.importorskip("optuna")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DURATION = 3.0


def _target(kind="paper", duration=DURATION, **kw):
    sc = ts.Scenario.paper(duration=duration)
    if kind != "paper":
        sc = sc.replace(controller=ts.control.registry.ControllerSpec(kind))
    return TuningTarget((sc,), sc, kind, **kw)


def _storage(tmp_path, name="s.db"):
    return f"sqlite:///{tmp_path / name}"


def _params(study):
    return [(t.state.name, t.params) for t in study.trials
            if t.state.name in ("COMPLETE", "PRUNED")]


def test_search_spaces_hold_the_defaults_and_trials_stay_within_bounds(tmp_path):
    paper = SEARCH_SPACES["paper"]
    sc = ts.Scenario.paper()
    assert paper.current(sc) == {"Q_ex": 100.0, "Q_ey": 100.0, "Q_ephi": 100.0,
                                 "Q_etheta": 100.0, "R_dv": 1.0, "R_dw1": 1.0, "R_dw2": 1.0,
                                 "smc_surface": 15.0, "smc_switching": 10.0,
                                 "smc_reaching": 1.0}
    assert paper.within(paper.current(sc))
    assert SEARCH_SPACES["dob"].names == [*paper.names, "dob_bandwidth"]
    # apply puts every gain where the controller reads it
    values = {g.name: g.high for g in paper.gains}
    tuned = paper.apply(sc, values)
    mpc, smc = tuned.controller.mpc, tuned.controller.smc
    assert mpc.Q == (1e4,) * 4 and mpc.R == (1e2,) * 3
    assert smc.surface_gain == (100.0,) * 3 and smc.reaching_gain == (100.0,) * 3
    assert mpc.Np == sc.controller.mpc.Np and smc.known_disturbance is False
    res = run_tuning(_target(), 12, _storage(tmp_path), seed=3)
    trials = res.study.trials
    assert len(trials) == 12
    assert trials[0].params == paper.current(sc)  # the first trial: the scenario's own gains
    for t in trials:
        for g in paper.gains:
            assert g.low <= t.params[g.name] <= g.high
    assert len({t.params["Q_ey"] for t in trials}) == 12  # it searches


def test_dob_space_reaches_the_observer_bandwidth():
    dob = SEARCH_SPACES["dob"]
    sc = _target("dob").base
    assert dob.current(sc)["dob_bandwidth"] == 20.0
    values = {**dob.current(sc), "dob_bandwidth": 55.0, "smc_switching": 3.0}
    tuned = dob.apply(sc, values)
    spec = tuned.controller
    assert spec.settings.bandwidth == 55.0 and spec.smc.switching_gain == (3.0,) * 3


def test_interrupted_study_resumes_to_the_requested_total_with_the_same_trials(tmp_path,
                                                                               monkeypatch):
    full = run_tuning(_target(), 7, _storage(tmp_path, "full.db"), seed=1)
    calls = [0]
    real = tuning.evaluate

    def interrupting(target, values=None):
        calls[0] += 1
        if calls[0] == 5:  # the baseline, trials 0-2, then Ctrl-C inside trial 3
            raise KeyboardInterrupt
        return real(target, values)

    monkeypatch.setattr(tuning, "evaluate", interrupting)
    storage = _storage(tmp_path, "intr.db")
    with pytest.raises(KeyboardInterrupt):
        run_tuning(_target(), 7, storage, seed=1)
    monkeypatch.setattr(tuning, "evaluate", real)
    kept = optuna.load_study(study_name="tune", storage=storage)
    assert [t.state.name != "FAIL" for t in kept.trials] == [True] * 3 + [False]
    resumed = run_tuning(_target(), 7, storage, seed=1)
    assert resumed.ran == 4 and resumed.study._study_id == kept._study_id
    assert len(tuning._finished(resumed.study)) == 7
    assert _params(resumed.study) == _params(full.study)  # as if never interrupted
    again = run_tuning(_target(), 7, storage, seed=1)  # already complete: nothing to run
    assert again.ran == 0


def test_same_seed_same_trials_other_seed_other_trials(tmp_path):
    a = run_tuning(_target(), 6, _storage(tmp_path, "a.db"), seed=5)
    b = run_tuning(_target(), 6, _storage(tmp_path, "b.db"), seed=5)
    c = run_tuning(_target(), 6, _storage(tmp_path, "c.db"), seed=6)
    assert _params(a.study) == _params(b.study)
    assert [t.value for t in a.study.trials] == [t.value for t in b.study.trials]
    assert _params(a.study)[1:] != _params(c.study)[1:]


def test_a_failed_run_is_a_pruned_trial_and_the_torque_limit_is_a_constraint(tmp_path,
                                                                            monkeypatch):
    # gains that jackknife the paper experiment within a second (found by a search)
    bad = {"Q_ex": 1.31, "Q_ey": 3663.5, "Q_ephi": 1.93, "Q_etheta": 24.9, "R_dv": 15.0,
           "R_dw1": 24.9, "R_dw2": 3.43, "smc_surface": 45.9, "smc_switching": 18.2,
           "smc_reaching": 51.7}
    ev = evaluate(_target(duration=2.0), bad)
    assert ev.status == "jackknifed" and math.isnan(ev.value) and ev.peak_torque > 0
    real = tuning.evaluate
    fail_odd = [0]

    def flaky(target, values=None):
        fail_odd[0] += 1
        if values is not None and fail_odd[0] % 2:
            return Evaluation(math.nan, {}, math.nan, "diverged", "made up")
        return real(target, values)

    monkeypatch.setattr(tuning, "evaluate", flaky)
    res = run_tuning(_target(), 6, _storage(tmp_path), seed=0, )
    states = [t.state.name for t in res.study.trials]
    assert "PRUNED" in states and "COMPLETE" in states and len(states) == 6
    assert all(t.user_attrs["status"] == "diverged" for t in res.study.trials
               if t.state.name == "PRUNED")
    best = best_trial(res.study)
    assert best.user_attrs["peak_torque_Nm"] <= res.max_torque
    assert res.max_torque == res.baseline.peak_torque  # the default limit: the scenario's own
    for t in res.study.trials:  # infeasible trials are never the best
        if t.state.name == "COMPLETE" and t.user_attrs["peak_torque_Nm"] > res.max_torque:
            assert t.user_attrs["constraint"] > 0 and t.number != best.number


def test_objective_is_the_index_mean_over_a_studys_runs(tmp_path):
    study = tmp_path / "seeds.toml"
    study.write_text(f'name = "s"\n[base]\nfile = "{EXAMPLES / "paper.toml"}"\n'
                     f'duration = {DURATION}\n[[base.disturbance]]\nkind = "uniform_noise"\n'
                     'low = -0.05\nhigh = 0.05\nhold = 0.1\n[sweep]\nmode = "grid"\n'
                     '[[sweep.axis]]\nfield = "seed"\nlow = 0\nhigh = 1\ninteger = true\n')
    target = load_target(study, index="er")
    assert len(target.scenarios) == 2 and [s.seed for s in target.scenarios] == [0, 1]
    ev = evaluate(target)
    each = [paper_indices(ts.simulate(s))["iae"]["er"] for s in target.scenarios]
    assert each[0] != each[1]
    assert ev.value == pytest.approx(sum(each) / 2, rel=1e-12)


def test_cli_writes_best_toml_that_reproduces_the_best_trial(tmp_path):
    out = tmp_path / "t"
    args = ["tune", str(EXAMPLES / "paper.toml"), "--trials", "6", "--duration", str(DURATION),
            "--index", "er", "--out", str(out), "--seed", "2"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert r.output.count("trial ") >= 6 and "best" in r.output
    with open(out / "trials.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and rows[0]["state"] == "complete"
    assert set(SEARCH_SPACES["paper"].names) <= set(rows[0])
    feasible = [row for row in rows if row["state"] == "complete" and row["feasible"] == "True"]
    best = min(feasible, key=lambda row: float(row["value"]))
    sc = load_scenario(out / "best.toml")  # what trailersim run reads
    spec = sc.controller
    assert spec.mpc.Q[1] == float(best["Q_ey"]) and spec.smc.switching_gain[0] == float(
        best["smc_switching"])
    res = ts.simulate(sc)
    assert paper_indices(res)["iae"]["er"] == pytest.approx(float(best["value"]), rel=1e-12)
    # the rest of the file is the input's
    paper = ts.Scenario.paper().controller
    assert sc.replace(mpc=paper.mpc, smc=paper.smc) == \
        ts.Scenario.paper(duration=DURATION)
    # the same command again: the study is complete, nothing runs, the files stay
    r2 = CliRunner().invoke(main, args)
    assert r2.exit_code == 0 and "ran 0 trials" in r2.output
    # more trials: the same study continues
    r3 = CliRunner().invoke(main, [*args[:3], "8", *args[4:], "-q"])
    assert r3.exit_code == 0 and "ran 2 trials" in r3.output and "trial  " not in r3.output


@pytest.mark.parametrize("args,msg", [
    (["--trials", "10001"], "--trials"),
    (["--trials", "3", "--index", "ef+xx"], "--index 'ef+xx' is invalid"),
    (["--trials", "3", "--controller", "nmpc"], "--controller 'nmpc' is invalid"),
    (["--trials", "3", "--max-torque", "nan"], "--max-torque"),
    (["--trials", "3", "--storage", "study.db"], "--storage 'study.db' is invalid"),
    (["--trials", "3", "--seed", "-1"], "--seed"),
    (["--trials", "3", "--duration", "0"], "--duration"),
])
def test_cli_bad_input_is_one_line_before_any_run(tmp_path, args, msg):
    out = tmp_path / "o"
    r = CliRunner().invoke(main, ["tune", str(EXAMPLES / "paper.toml"), "--out", str(out),
                                  *args])
    assert r.exit_code == 2, r.output
    errors = [ln for ln in r.output.splitlines() if ln.startswith("trailersim: error:")]
    assert len(errors) == 1 and msg in errors[0]
    assert not (out / "study.db").exists()


def test_resuming_another_target_in_the_same_study_is_refused(tmp_path):
    out = tmp_path / "o"
    base = ["tune", str(EXAMPLES / "paper.toml"), "--trials", "2", "--duration", "1",
            "--out", str(out), "-q"]
    assert CliRunner().invoke(main, base).exit_code == 0
    r = CliRunner().invoke(main, [*base, "--index", "em"])
    assert r.exit_code == 2 and "another --study-name" in r.output
    r = CliRunner().invoke(main, [*base, "--max-torque", "3"])
    assert r.exit_code == 2 and "was started with a limit" in r.output
    r = CliRunner().invoke(main, [*base, "--study-name", "other", "--index", "em", "--out",
                                  str(tmp_path / "other"), "--storage",
                                  f"sqlite:///{out / 'study.db'}"])  # one storage, two studies
    assert r.exit_code == 0, r.output


def test_engine_refuses_bad_arguments(tmp_path):
    with pytest.raises(SettingsError, match="--trials"):
        run_tuning(_target(), 0, _storage(tmp_path))
    with pytest.raises(SettingsError, match="--seed"):
        run_tuning(_target(), 2, _storage(tmp_path), seed=-2)
    with pytest.raises(SettingsError, match="--max-torque"):
        _target(max_torque=-1.0)
    with pytest.raises(SettingsError, match="cannot be opened"):
        run_tuning(_target(), 2, "sqlite:///" + str(tmp_path / "no" / "such" / "dir.db"))
    assert parse_index("ef+er") == ("ef", "er")
    with pytest.raises(SettingsError, match="distinct"):
        parse_index("ef+ef")
    with pytest.raises(SettingsError, match="no search space"):
        tuning.search_space("hitch_cascade")


def test_ctrl_c_inside_a_simulation_stops_the_study_and_the_trial_is_drawn_again(tmp_path):
    from _helpers import interrupt_cli

    out = tmp_path / "o"
    args = ["tune", EXAMPLES / "dob.toml", "--trials", "2", "--duration", "4", "--out", out,
            "-q"]
    # simulation 1: the baseline's peak torque; 2: trial 0, the scenario's own gains
    code, _, err = interrupt_cli(args, simulation=2)
    assert code == 130, err
    assert "Traceback" not in err and "interrupted" in err.splitlines()[-1]
    study = optuna.load_study(study_name="dob", storage=f"sqlite:///{out / 'study.db'}")
    assert [t.state.name for t in study.trials] == ["FAIL"]  # not a finished (pruned) trial
    r = CliRunner().invoke(main, [*map(str, args[:3]), "1", *map(str, args[4:])])
    assert r.exit_code == 0, r.output
    study = optuna.load_study(study_name="dob", storage=f"sqlite:///{out / 'study.db'}")
    redo = study.trials[-1]
    assert redo.state.name == "COMPLETE"
    assert redo.params == SEARCH_SPACES["dob"].current(load_scenario(EXAMPLES / "dob.toml"))


def test_ctrl_c_while_optuna_stores_a_trial_is_exit_130_with_the_outputs(tmp_path, monkeypatch):
    import optuna.study._optimize as optimize

    real, calls = optimize._tell_with_warning, [0]

    def tell(**kw):  # Ctrl-C landing in the storage's commit of the second trial
        calls[0] += 1
        if calls[0] == 2:
            raise KeyboardInterrupt
        return real(**kw)

    monkeypatch.setattr(optimize, "_tell_with_warning", tell)
    out = tmp_path / "o"
    r = CliRunner().invoke(main, ["tune", str(EXAMPLES / "paper.toml"), "--trials", "3",
                                  "--duration", "1", "--out", str(out), "-q"])
    assert r.exit_code == 130, r.output
    assert "Traceback" not in r.output and "UnboundLocalError" not in r.output
    assert "interrupted" in r.output and "1 finished trials are kept" in r.output
    with open(out / "trials.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["state"] == "complete" and (out / "best.toml").is_file()


def test_a_scenario_whose_own_run_fails_needs_max_torque(tmp_path):
    out = tmp_path / "o"
    args = ["tune", str(EXAMPLES / "delay_100ms.toml"), "--trials", "1", "--duration", "1",
            "--out", str(out), "-q"]
    r = CliRunner().invoke(main, args)  # the paper's gains jackknife with a 100 ms delay
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and "jackknifed" in lines[0] and "give --max-torque" in lines[0]
    assert not (out / "trials.csv").exists()
    r = CliRunner().invoke(main, [*args, "--max-torque", "6.66"])
    assert r.exit_code in (0, 1) and "study holds" in r.output, r.output


def test_tune_messages_say_what_happened(tmp_path, monkeypatch):
    out = tmp_path / "o"
    base = ["tune", str(EXAMPLES / "paper.toml"), "--duration", "1", "--out", str(out), "-q"]
    assert CliRunner().invoke(main, [*base, "--trials", "3"]).exit_code == 0
    r = CliRunner().invoke(main, [*base, "--trials", "2"])
    assert r.exit_code == 0 and "ran 0 trials" in r.output and "the study holds 3)" in r.output
    # a read-only database: the database's reason, not Optuna's guess
    ro = f"sqlite:///file:{out / 'study.db'}?mode=ro&uri=true"
    r = CliRunner().invoke(main, [*base, "--trials", "4", "--storage", ro])
    assert r.exit_code == 2 and "readonly database" in r.output and "max length" not in r.output

    def collides(target, values=None):
        return Evaluation(math.nan, {}, 1.0, "collision", "collision at t = 0.5 s")

    monkeypatch.setattr(tuning, "evaluate", collides)
    r = CliRunner().invoke(main, [*base[:-3], "--out", str(tmp_path / "c"), "--trials", "2",
                                  "--max-torque", "5"])
    assert r.exit_code == 1 and "no trial completed its runs (2 pruned: collision 2)" in r.output
    assert "peak torque within" not in r.output

    def interrupted(target, values=None):
        if values is not None:
            raise KeyboardInterrupt
        return Evaluation(1.0, {"ef": 1.0, "er": 0.0, "em": 0.0}, 1.0, "ok")

    monkeypatch.setattr(tuning, "evaluate", interrupted)
    r = CliRunner().invoke(main, [*base[:-3], "--out", str(tmp_path / "i"), "--trials", "2"])
    assert r.exit_code == 130 and "trials.csv written" in r.output, r.output
    assert "best.toml written" not in r.output and not (tmp_path / "i" / "best.toml").exists()


def test_tune_out_and_storage_that_would_lose_work_are_refused(tmp_path):
    run = tmp_path / "run"
    assert CliRunner().invoke(main, ["run", str(EXAMPLES / "paper.toml"), "--out", str(run),
                                     "--duration", "0.5", "--no-figures"]).exit_code == 0
    base = ["tune", str(EXAMPLES / "paper.toml"), "--trials", "1", "--duration", "1", "-q"]

    def refused(args, *words):
        r = CliRunner().invoke(main, [*base, *args])
        assert r.exit_code == 2, r.output
        lines = r.output.strip().splitlines()
        assert len(lines) == 1 and all(w in lines[0] for w in words), lines

    refused(["--out", str(run)], "holds metrics.json", "choose another folder")
    assert not (run / "study.db").exists() and not (run / "trials.csv").exists()
    out = tmp_path / "t"
    for url in ("sqlite://", "sqlite:///:memory:"):
        refused(["--out", str(out), "--storage", url], "in-memory database", "resume")
    assert CliRunner().invoke(main, [*base, "--out", str(out)]).exit_code == 0
    before = (out / "trials.csv").read_bytes(), (out / "best.toml").read_bytes()
    refused(["--out", str(out), "--study-name", "second"], "holds trials.csv and best.toml of "
            "the study 'paper'", "another --out")
    assert ((out / "trials.csv").read_bytes(), (out / "best.toml").read_bytes()) == before


@pytest.mark.parametrize("existing", [False, True], ids=["new file", "existing tables"])
def test_two_processes_starting_together_share_one_storage_and_one_budget(tmp_path, existing):
    """Two ``trailersim tune`` processes on one SQLite file: neither fails creating the tables
    (a new file), and the study holds the requested trials, not one more (both would start the
    last one)."""
    import os
    import subprocess
    import sys

    import optuna

    storage = f"sqlite:///{tmp_path / 'shared.db'}"
    if existing:
        optuna.storages.RDBStorage(storage)
    env = {**os.environ, "PYTHONPATH": str(Path(ts.__file__).resolve().parents[1])}
    procs = [subprocess.Popen(
        [sys.executable, "-m", "trailersim.cli", "tune", str(EXAMPLES / "paper.toml"),
         "--trials", "3", "--duration", "0.5", "--storage", storage, "--study-name", "s",
         "--out", str(tmp_path / f"out{i}"), "-q"], env=env, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True) for i in range(2)]
    outputs = [p.communicate(timeout=170) for p in procs]
    for p, (_, err) in zip(procs, outputs):
        assert p.returncode == 0 and "error" not in err and "Traceback" not in err, err
    study = optuna.load_study(study_name="s", storage=storage)
    finished = [t for t in study.trials if t.state.name in ("COMPLETE", "PRUNED")]
    assert len(finished) == 3
    assert sum(t.params == finished[0].params for t in finished) == 1  # the baseline once
    for i in range(2):
        with open(tmp_path / f"out{i}" / "trials.csv", newline="") as fh:
            assert all(r["status"] != "surplus" for r in csv.DictReader(fh))


#: ``trailersim ARGS`` whose runs are a made-up evaluation of 0.15 s (a function of the gains),
#: started once the file ``GO`` exists: two processes begin their trials together.
_TOGETHER = """
import math, sys, time
from pathlib import Path
import trailersim.batch.tuning as tuning
def evaluate(target, values=None):
    time.sleep(0.15)
    x = sum(math.log(v) ** 2 for v in (values or {}).values()) if values else 50.0
    return tuning.Evaluation(x, {"ef": x, "er": 0.0, "em": 0.0}, 1.0, "ok")
tuning.evaluate = evaluate
from trailersim.cli import main
import optuna
print("ready", flush=True)
while not Path(sys.argv[1]).exists():
    time.sleep(0.005)
main(sys.argv[2:], prog_name="trailersim")
"""


def test_two_processes_on_one_study_draw_distinct_trials_and_the_study_is_their_union(
        tmp_path, monkeypatch):
    """Two ``trailersim tune`` processes resuming one study together: each draws from the
    sampler seeded by its trial's place (the trials finished, or running in the other process,
    before it), so no set of gains is drawn twice (seeded by the finished count alone, both
    drew the same first trial); the study holds the requested trials, those of both."""
    import os
    import subprocess
    import sys

    import optuna

    storage = f"sqlite:///{tmp_path / 'shared.db'}"
    scenario = str(EXAMPLES / "paper.toml")
    monkeypatch.setattr(tuning, "evaluate", lambda target, values=None: Evaluation(
        50.0, {"ef": 50.0, "er": 0.0, "em": 0.0}, 1.0, "ok"))
    first = CliRunner().invoke(main, ["tune", scenario, "--trials", "1", "--storage", storage,
                                      "--study-name", "s", "--out", str(tmp_path / "out0"),
                                      "-q"])  # the baseline: the two then start together
    assert first.exit_code == 0, first.output
    go = tmp_path / "go"
    env = {**os.environ, "PYTHONPATH": str(Path(ts.__file__).resolve().parents[1])}
    procs = [subprocess.Popen(
        [sys.executable, "-c", _TOGETHER, str(go), "tune", scenario, "--trials", "5",
         "--storage", storage, "--study-name", "s", "--out", str(tmp_path / f"out{i}"), "-q"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in (1, 2)]
    for p in procs:
        assert p.stdout.readline() == "ready\n"
    go.touch()
    outputs = [p.communicate(timeout=120) for p in procs]
    for p, (_, err) in zip(procs, outputs):
        assert p.returncode == 0 and "Traceback" not in err, err
    study = optuna.load_study(study_name="s", storage=storage)
    finished = [t for t in study.trials if t.state.name in ("COMPLETE", "PRUNED")]
    assert len(finished) == 5
    drawn = [tuple(sorted(t.params.items())) for t in finished]
    assert len(set(drawn)) == len(drawn), "a set of gains was drawn twice"
    by = {t.user_attrs["pid"] for t in finished[1:]}
    assert by == {p.pid for p in procs}  # both drew, and nothing else did
    rows = []
    for i in (1, 2):
        with open(tmp_path / f"out{i}" / "trials.csv", newline="") as fh:
            rows.append(list(csv.DictReader(fh)))
    last = max(rows, key=len)  # the process that ended last wrote the whole study
    assert [int(r["trial"]) for r in last] == [t.number for t in finished]


def test_a_damaged_study_database_is_one_line_naming_the_storage(tmp_path, monkeypatch):
    """A study.db cut short opens (SQLite reads the pages it has) and then fails reading its
    trials: one SettingsError naming --storage, not Optuna's StorageInternalError."""
    import shutil

    monkeypatch.setattr(tuning, "evaluate", lambda target, values=None: Evaluation(
        1.0 + sum(values.values()) if values else 50.0, {"ef": 1.0, "er": 0.0, "em": 0.0}, 1.0,
        "ok"))
    whole = tmp_path / "whole.db"
    run_tuning(_target(), 12, f"sqlite:///{whole}", "s")
    data = whole.read_bytes()
    outcomes = set()
    for cut in sorted({len(data) * j // 10 for j in range(1, 10)} | {len(data) - 2500}):
        db = tmp_path / f"cut{cut}.db"
        db.write_bytes(data[:cut])
        try:
            run_tuning(_target(), 14, f"sqlite:///{db}", "s")
            outcomes.add("ran")
        except SettingsError as exc:
            assert str(exc).startswith(f"--storage 'sqlite:///{db}'") and "\n" not in str(exc)
            outcomes.add("refused")
    assert "refused" in outcomes
    shutil.copy(whole, tmp_path / "again.db")  # (the whole file resumes)
    assert len(run_tuning(_target(), 14, f"sqlite:///{tmp_path / 'again.db'}", "s").study
               .trials) == 14
