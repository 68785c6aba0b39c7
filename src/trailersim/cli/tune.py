"""``trailersim tune SCENARIO_OR_STUDY.toml --trials N``: a controller's gains searched by Optuna.

Registered on the ``trailersim`` group by :mod:`trailersim.cli`; the engine is
:mod:`trailersim.batch.tuning`. Writes into ``--out`` the study (``study.db``, unless ``--storage``
names another), ``trials.csv`` and ``best.toml`` (the input scenario with the best gains, for
``trailersim run``). Bad input is one line, before any run; Ctrl-C keeps the finished trials and
the same command resumes (docs/tuning.md).
"""

from __future__ import annotations

import csv
import io
import math
import sys
import time
from pathlib import Path

import click

from trailersim.cli.types import INTERRUPTED, SafePath
from trailersim.errors import SettingsError, TrailersimError

__all__ = ["tune", "load_target"]


def _fail(message: str, status: int = 2) -> None:
    for line in str(message).splitlines() or [""]:
        click.echo(f"trailersim: error: {line}", err=True)
    sys.exit(status)


def _with_kind(scenario, kind: str | None):
    from trailersim.control.registry import ControllerSpec

    if kind is None or scenario.controller.kind == kind:
        return scenario
    return scenario.replace(controller=ControllerSpec(kind))


def load_target(path: Path, kind: str | None = None, index: str = "ef+er",
                max_torque: float | None = None, duration: float | None = None):
    """The :class:`~trailersim.batch.tuning.TuningTarget` of a scenario file or a study file (a file
    with a ``[sweep]`` table: the mean over its runs). ``kind``: the controller tuned (default:
    the file's ``[controller]`` kind, "paper" when absent).

    Raises
    ------
    TrailersimError
        One line per problem of the file or the options.
    """
    from trailersim.batch.tuning import MAX_RUNS_PER_TRIAL, TuningTarget, parse_index, search_space
    from trailersim.cli.common import with_duration
    from trailersim.files import load_scenario, scenario_from_dict
    from trailersim.files.inputs import read_toml

    parse_index(index)
    if kind is not None:
        search_space(kind)
    if "sweep" in read_toml(path):
        from trailersim.batch import expand, load_study

        study = load_study(path)
        if study.run_count > MAX_RUNS_PER_TRIAL:
            raise SettingsError(f"{path}: the study has {study.run_count:,} runs: a trial runs "
                                f"at most {MAX_RUNS_PER_TRIAL:,}; use fewer seeds or paths")
        base = scenario_from_dict(study.base, source=f"{path}: base",
                                  base_dir=path.parent)
        runs = [scenario_from_dict(s.scenario, source=f"{path}: run {s.index}")
                for s in expand(study)]
    else:
        base = load_scenario(path)
        runs = [base]
    kind = kind if kind is not None else base.controller.kind
    search_space(kind)
    base, runs = with_duration(base, duration), [with_duration(r, duration) for r in runs]
    return TuningTarget(tuple(_with_kind(r, kind) for r in runs), _with_kind(base, kind), kind,
                        index, max_torque)


#: The file in ``--out`` naming the study whose trials.csv and best.toml the folder holds.
_MARK = ".trailersim-tune.json"
#: Files of other commands' outputs (a run, the paper's, a study, a comparison, robustness).
_OTHERS = ("metrics.json", "robustness.json", "summary.csv", "runs.jsonl", "results.csv",
           "comparison.csv", ".trailersim-files.json")


def _check_storage(storage: str) -> None:
    if "://" not in storage:
        raise SettingsError(f"--storage {storage!r} is invalid: give an Optuna storage URL "
                            "such as sqlite:///study.db or postgresql://user@host/db")
    head, _, rest = storage.partition("://")
    if head.split("+")[0] == "sqlite" and (rest in ("", "/") or ":memory:" in rest
                                           or "mode=memory" in rest):
        raise SettingsError(f"--storage {storage!r} is invalid: an in-memory database ends with "
                            "the command, so the study could not resume; give a file, e.g. "
                            "sqlite:///study.db")


def _check_out(out: Path, study_name: str) -> None:
    """Refuse a folder of another command's output, or one holding another study's files."""
    import json

    if not out.is_dir():
        return
    other = [n for n in _OTHERS if (out / n).exists()]
    if other:
        raise SettingsError(f"--out {str(out)!r}: holds {other[0]}, the output of another "
                            "command (a run or a study), not a tuning's; choose another folder")
    for name in ("trials.csv", "best.toml", _MARK):
        if (out / name).is_dir():  # (else writing it would fail after the trials)
            raise SettingsError(f"--out {str(out)!r}: {name} is a folder, where the tuning "
                                "writes a file; remove it or choose another folder")
    try:
        with (out / _MARK).open("rb") as fh:
            name = json.loads(fh.read(10_000).decode("utf-8")).get("study_name")
    except (OSError, ValueError, AttributeError):
        return  # none yet (or unreadable: this study's name is written anew)
    if name != study_name:
        raise SettingsError(f"--study-name {study_name!r}: --out {str(out)!r} holds trials.csv "
                            f"and best.toml of the study {name!r}; give this study another "
                            "--out (both may share one --storage)")


def _f(x, w: int = 8, p: int = 2) -> str:
    return f"{x:{w}.{p}f}" if isinstance(x, (int, float)) and math.isfinite(x) else f"{'—':>{w}s}"


def _progress_line(trial, done: int, total: int, best, index: str) -> str:
    a = trial.user_attrs
    state = a.get("status", trial.state.name.lower())
    if trial.state.name == "COMPLETE" and a.get("constraint", 1.0) > 0:
        state = "over τ"
    head = f"trial {trial.number:5d} ({done}/{total})"
    best_txt = f"best {_f(best.value, 0)} (#{best.number})" if best is not None else "best —"
    return (f"{head}  {index} {_f(trial.value if trial.value is not None else math.nan)}  "
            f"τ peak {_f(a.get('peak_torque_Nm', math.nan), 6, 3)} N m  {state:10s}  {best_txt}")


def _csv_text(rows: list[dict], gains: list[str]) -> str:
    from trailersim.batch.tuning import TRIAL_COLUMNS

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=[*TRIAL_COLUMNS, *gains], extrasaction="ignore")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v)
                         for k, v in r.items()})
    return buf.getvalue()


def _write_best(path: Path, target, best, study_name: str, limit: float) -> Path:
    """best.toml: the input scenario with the best trial's gains, a comment first (a large
    site beside it, as every scenario file trailersim writes)."""
    from trailersim.files import dump_scenario

    scenario = target.space.apply(target.base, dict(best.params))
    a = best.user_attrs
    head = (f"# trailersim tune: the best trial (#{best.number}) of the study {study_name!r}\n"
            f"# {target.index} = {best.value:.6g} (mean over {len(target.scenarios)} run(s)); "
            f"IAE ef {a['ef']:.4g}, er {a['er']:.4g}, em {a['em']:.4g};\n"
            f"# peak torque {a['peak_torque_Nm']:.4g} N m (limit {limit:.4g}).\n"
            "#   trailersim run best.toml\n\n")
    return dump_scenario(scenario, path, header=head)


def _write_outputs(out: Path, result, target, study_name: str) -> list[Path]:
    from trailersim._atomic import atomic_write_text
    from trailersim.batch.tuning import best_trial, trials_rows

    study = result.study
    paths = [atomic_write_text(out / "trials.csv",
                               _csv_text(trials_rows(study), target.space.names))]
    best = best_trial(study)
    if best is not None:
        paths.append(_write_best(out / "best.toml", target, best, study_name,
                                 result.max_torque))
    return paths


def _summary(result, target) -> str:
    from trailersim.batch.tuning import best_trial

    b, base = best_trial(result.study), result.baseline
    lines = [f"{'':18s} {target.index:>10s} {'ef':>8s} {'er':>8s} {'em':>8s} {'τ peak N m':>11s}"]

    def row(name, value, ind, peak):
        return (f"{name:18s} {_f(value, 10)} {_f(ind.get('ef', math.nan))} "
                f"{_f(ind.get('er', math.nan))} {_f(ind.get('em', math.nan))} {_f(peak, 11, 3)}")

    lines.append(row("scenario's gains", base.value, base.indices, base.peak_torque))
    if b is None:
        from collections import Counter

        trials = [t for t in result.study.trials if t.state.name in ("COMPLETE", "PRUNED")]
        if any(t.state.name == "COMPLETE" for t in trials):
            lines.append(f"no trial kept the peak torque within {result.max_torque:.4g} N m")
        else:  # every trial's run ended early: the torque is not what stopped them
            why = Counter(t.user_attrs.get("status", "pruned") for t in trials)
            lines.append(f"no trial completed its runs ({len(trials)} pruned: "
                         + ", ".join(f"{k} {n}" for k, n in why.most_common()) + ")")
        return "\n".join(lines)
    lines.append(row(f"best (trial {b.number})", b.value, b.user_attrs,
                     b.user_attrs["peak_torque_Nm"]))
    if math.isfinite(base.value) and base.value > 0:
        lines.append(f"\n{target.index}: {100 * (1 - b.value / base.value):.1f} % below the "
                     f"scenario's gains, peak torque limit {result.max_torque:.4g} N m")
    return "\n".join(lines)


class _Torque(click.ParamType):
    name = "N m"

    def convert(self, value, param, ctx):
        try:
            x = float(value)
        except (TypeError, ValueError, OverflowError):
            x = math.nan
        if not (math.isfinite(x) and x > 0):
            self.fail(f"{value!r} is not a finite torque > 0 [N m]; give e.g. 6.66", param, ctx)
        return x


@click.command()
@click.argument("path", metavar="SCENARIO_OR_STUDY.toml",
                type=SafePath(path_type=Path, dir_okay=False))
@click.option("--trials", type=click.IntRange(1, 10_000), required=True,
              help="Finished trials the study should hold (a resumed study runs the rest), "
                   "1 to 10,000.")
@click.option("--storage", default=None, metavar="URL",
              help="Optuna storage URL (default: sqlite:///OUT/study.db); an RDB server "
                   "(postgresql://..., mysql://...) shares one study between machines.")
@click.option("--study-name", default=None,
              help="Name of the study in the storage (default: the file's name).")
@click.option("--out", "out", type=SafePath(path_type=Path, file_okay=False), default=None,
              help="Folder for study.db, trials.csv and best.toml (default: "
                   "results/tune_<file name>).")
@click.option("--controller", "kind", default=None, metavar="KIND",
              help="Controller kind whose gains are tuned (default: the file's [controller] "
                   "kind; with a search space: paper, dob).")
@click.option("--index", default="ef+er", show_default=True,
              help="The objective: an IAE index of eqs. 48-49 (ef, er, em, or an error's: x1, "
                   "y1, phi, x2, y2, theta, v, w1, w2) or a sum such as ef+er.")
@click.option("--max-torque", type=_Torque(), default=None,
              help="Peak-torque limit [N m] (default: the peak torque of the file's own gains "
                   "on the same runs).")
@click.option("--seed", type=click.IntRange(min=0, max=2**31 - 1), default=0,
              show_default=True, help="Seed of the TPE sampler (the same seed: the same trials).")
@click.option("--duration", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Simulated time of every run [s], overriding the file's.")
@click.option("-q", "--quiet", is_flag=True, help="No line per trial.")
def tune(path: Path, trials: int, storage: str | None, study_name: str | None, out: Path | None,
         kind: str | None, index: str, max_torque: float | None, seed: int,
         duration: float | None, quiet: bool) -> None:
    """Search a controller's gains with Optuna (TPE) to minimise an IAE index of a scenario, or
    its mean over a study's runs, with the peak torque no higher than a limit; resumable."""
    from trailersim.batch.tuning import run_tuning
    from trailersim.output.write import prepare_out_dir

    try:
        import optuna  # noqa: F401
    except ImportError:
        _fail("trailersim tune needs Optuna: pip install 'trailersim[tune]' (or pip install "
              "optuna)")
    out = out if out is not None else Path("results") / f"tune_{path.stem}"
    study_name = study_name if study_name is not None else path.stem
    try:
        if not study_name.strip() or len(study_name) > 200:
            raise SettingsError(f"--study-name {study_name!r} is invalid: give a name of 1 to "
                                "200 characters")
        if storage is not None:
            _check_storage(storage)
        target = load_target(path, kind, index, max_torque, duration)
        _check_out(out, study_name)
        prepare_out_dir(out)
        from trailersim._atomic import atomic_write_json

        atomic_write_json(out / _MARK, {"study_name": study_name})
    except OSError as exc:
        _fail(f"--out {str(out)!r}: cannot be written ({exc}); choose another folder")
    except TrailersimError as exc:
        _fail(str(exc))
    storage = storage if storage is not None else f"sqlite:///{(out / 'study.db').resolve()}"
    t0 = time.perf_counter()

    def progress(trial, done, total, best):
        if not quiet:
            click.echo(_progress_line(trial, done, total, best, target.index), err=True)

    from trailersim.cli.study import interruptible_and_quiet

    try:
        with interruptible_and_quiet():
            result = run_tuning(target, trials, storage, study_name, seed, progress=progress)
    except TrailersimError as exc:
        _fail(str(exc))
    except KeyboardInterrupt:
        _interrupted(out, target, storage, study_name)
        return
    click.echo(_summary(result, target))
    try:
        paths = _write_outputs(out, result, target, study_name)
    except OSError as exc:
        _fail(f"--out {out}: writing the results failed ({exc}); choose another folder")
    import optuna

    from trailersim.batch.tuning import _finished

    running = len(result.study.get_trials(deepcopy=False,
                                          states=(optuna.trial.TrialState.RUNNING,)))
    elsewhere = f", {running} running in another process" if running else ""
    click.echo(f"\nran {result.ran} trials in {time.perf_counter() - t0:.1f} s (the study holds "
               f"{len(_finished(result.study))}{elsewhere}); wrote "
               f"{', '.join(p.name for p in paths)} to "
               f"{out}/; the study is {study_name!r} in {storage}")
    if len(paths) < 2:
        sys.exit(1)


def _interrupted(out: Path, target, storage: str, study_name: str) -> None:
    """Ctrl-C: the finished trials are in the storage; write trials.csv and best.toml of them."""
    import optuna

    from trailersim.batch.tuning import TuningResult, _finished

    msg = "the interrupted trial is dropped"
    try:
        study = optuna.load_study(study_name=study_name, storage=storage)
        done = len(_finished(study))
        result = TuningResult(study, None, study.user_attrs.get("max_torque_Nm", math.nan), 0)
        paths = _write_outputs(out, result, target, study_name)
        msg += (f"; {done} finished trials are kept, {' and '.join(p.name for p in paths)} "
                f"written to {out}/" + ("" if len(paths) > 1 else " (no feasible trial yet, "
                                        "so no best.toml)"))
    except Exception:  # nothing more to save
        pass
    click.echo(f"trailersim: interrupted; {msg}; run the same command again to resume",
               err=True)
    sys.exit(INTERRUPTED)
