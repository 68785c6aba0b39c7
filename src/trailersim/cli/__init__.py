"""The ``trailersim`` command line.

``trailersim paper`` runs the experiment of Section 6 for both vehicles, prints Tables 4 and 5
beside the paper's values and writes metrics, time series and Figs. 5–12.

Bad input is reported in one line, ``trailersim: error: …``, without a traceback, with exit
status 2, before any work (the output folder included: it is created and proved writable first);
Ctrl-C is one line and exit status 130 (see docs/robustness.md).
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

import click

from trailersim._version import __version__
from trailersim.cli.types import INTERRUPTED, OneLineGroup, SafePath, Seconds, fail
from trailersim.errors import SettingsError, TrailersimError

__all__ = ["main"]

@contextlib.contextmanager
def _nothing_written_unless_done(out: Path):
    """Around the work of a command whose output folder is prepared but not yet written: a
    refusal or Ctrl-C leaves the folder as it was (one line; exit 2 or 130)."""
    from trailersim.output.write import release_out_dir

    try:
        yield
    except TrailersimError as exc:
        release_out_dir(out)
        fail(str(exc))
    except KeyboardInterrupt:
        release_out_dir(out)
        _interrupted(f"nothing was written to {out}/ (files there are untouched)")


def _interrupted(message: str) -> None:
    """The Ctrl-C convention of every command: one line, exit status 130."""
    click.echo(f"trailersim: interrupted; {message}", err=True)
    sys.exit(INTERRUPTED)


def _check_duration(duration: float) -> None:
    """Refuse a ``--duration`` the paper's scenario refuses (below one MPC sample, beyond the
    plant-step limit), before any work."""
    from trailersim.sim import Scenario

    try:
        Scenario.paper(duration=duration)
    except SettingsError as exc:
        raise SettingsError(f"--duration {duration:g}: {exc}") from None


@click.group(name="trailersim", cls=OneLineGroup,
             context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="trailersim")
def main() -> None:
    """Trajectory planning, MPC/SMC tracking control and simulation of active- and
    passive-articulated tractor-trailer vehicles (Liu et al., European Journal of Control, 2020)."""


@main.command()
@click.option("--out", "out", type=SafePath(path_type=Path), default=Path("results/paper"),
              show_default=True, help="Folder for metrics.json, the CSV time series and figures.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the random part of the disturbance (eq. 47).")
@click.option("--known-disturbance", is_flag=True,
              help="Use the paper's torque law with the true disturbance (τ̂d = τd); by default "
                   "the controller does not know it.")
@click.option("--duration", type=Seconds(), default=80.0,
              show_default=True, help="Simulated time [s] (the paper: 80).")
@click.option("--no-figures", is_flag=True, help="Skip Figs. 5–12.")
@click.option("--animate", "animation", is_flag=True,
              help="Also write animation.mp4 and animation.gif (passive and active side by side).")
@click.option("--force", is_flag=True, help="Overwrite a different run in --out.")
def paper(out: Path, seed: int, known_disturbance: bool, duration: float, no_figures: bool,
          animation: bool, force: bool) -> None:
    """Run the paper's experiment (Section 6) for both vehicles and print Tables 4 and 5."""
    from trailersim.experiments.paper import format_tables, run_paper
    from trailersim.output.write import check_out_dir, run_record, write_run

    run_id = run_record("paper", seed=seed, known_disturbance=known_disturbance,
                        duration=duration)
    t0 = time.perf_counter()
    try:
        _check_duration(duration)
        check_out_dir(out, run_id, force)
    except TrailersimError as exc:
        fail(str(exc))
    with _nothing_written_unless_done(out):
        run = run_paper(seed=seed, known_disturbance=known_disturbance, duration=duration)
    compute = time.perf_counter() - t0
    metrics = dict(run.metrics)
    metrics["run"] = run_id
    metrics["compute_time_s"] = {"active": run.active.compute_time,
                                 "passive": run.passive.compute_time, "total": compute}
    click.echo(format_tables(metrics))
    try:
        paths = write_run(out, {"active": run.active, "passive": run.passive}, metrics,
                          figures=None if no_figures else "paper", animation=animation)
    except TrailersimError as exc:
        fail(str(exc))
    except OSError as exc:  # the disk filled, the folder was removed meanwhile ...
        fail(f"--out {out}: writing the results failed ({exc}); choose another folder")
    except KeyboardInterrupt:
        _interrupted(f"the files written so far are kept in {out}/; run the same command "
                     "again to complete them")
    click.echo(f"\nsimulated 2 × {duration:g} s in {compute:.1f} s; wrote {len(paths)} files to "
               f"{out}/")
    for res in (run.active, run.passive):
        if not res.ok:
            click.echo(f"warning: the {res.vehicle} run ended early: {res.status}: "
                       f"{res.message} (partial results kept)", err=True)
    if not run.ok:
        sys.exit(1)


@main.command()
@click.option("--out", "out", type=SafePath(path_type=Path),
              default=Path("results/robustness"), show_default=True,
              help="Folder for robustness.csv, robustness.json and robustness_summary.png.")
@click.option("--duration", type=Seconds(), default=80.0,
              show_default=True, help="Simulated time of every case [s].")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Processes (default: all cores).")
@click.option("--controllers", default="paper", show_default=True, metavar="a,b,c",
              help="Controller kinds to run every case with (a column of the table).")
@click.option("--force", is_flag=True, help="Overwrite a different run in --out.")
def robustness(out: Path, duration: float, workers: int | None, controllers: str,
               force: bool) -> None:
    """Run the documented grid of faults (model mismatch, sensor noise and delay, torque limits,
    larger disturbances, QP failures) on the paper's experiment and on a figure eight."""
    import csv
    import io

    from trailersim._atomic import atomic_write_bytes, atomic_write_json, atomic_write_text
    from trailersim.experiments.comparison import parse_kinds
    from trailersim.experiments.robustness import (
        CONVERGED_K_M,
        CONVERGED_P_M,
        FINAL_WINDOW_S,
        default_cases,
        format_table,
        run_robustness,
    )
    from trailersim.output.write import check_out_dir, release_out_dir, run_record, writing

    try:
        kinds = parse_kinds(controllers)
    except TrailersimError as exc:
        fail(str(exc))
    extra = {} if kinds == ["paper"] else {"controllers": kinds}  # the paper's id unchanged
    run_id = run_record("robustness", duration=duration, **extra)
    try:
        _check_duration(duration)
        cases = default_cases(duration=duration, **extra)
        check_out_dir(out, run_id, force)
    except TrailersimError as exc:
        fail(str(exc))
    with _nothing_written_unless_done(out), click.progressbar(
            length=len(cases), label="cases", file=sys.stderr) as bar:
        done = [0]

        def progress(i, n):
            bar.update(i - done[0])
            done[0] = i

        from trailersim.cli.study import Terminated, interruptible_and_quiet

        try:
            with interruptible_and_quiet():
                rows = run_robustness(cases, workers=workers, progress=progress)
        except Terminated:
            release_out_dir(out)
            click.echo(f"\ntrailersim: terminated; nothing was written to {out}/ (files there "
                       "are untouched)", err=True)
            sys.exit(143)
    click.echo(format_table(rows))

    def write() -> list[Path]:
        buf = io.StringIO()
        keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in ("path", "case"), k))
        writer = csv.DictWriter(buf, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
        paths = [atomic_write_text(out / "robustness.csv", buf.getvalue())]
        from trailersim.plotting import plot_summary

        fig = plot_summary(rows if len(kinds) == 1 else [  # one bar per path and controller
            {**r, "path": f"{r['path']} · {r['controller']}"} for r in rows],
            converged_K_m=CONVERGED_K_M, final_window_s=FINAL_WINDOW_S)
        fig.savefig(png := io.BytesIO(), format="png", dpi=110)
        paths.append(atomic_write_bytes(out / "robustness_summary.png", png.getvalue()))
        clean = [{k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()}
                 for r in rows]
        paths.append(atomic_write_json(out / "robustness.json", {  # last: marks completion
            "run": run_id,
            "criteria": {"converged_P_rms_m": CONVERGED_P_M, "converged_K_rms_m": CONVERGED_K_M,
                         "final_window_s": FINAL_WINDOW_S},
            "cases": clean,
        }))
        return paths

    try:
        writing(out, write)
    except KeyboardInterrupt:
        _interrupted(f"the files written so far are kept in {out}/; run the same command "
                     "again to complete them")
    except OSError as exc:
        fail(f"--out {out}: writing the results failed ({exc}); choose another folder")
    click.echo(f"\nwrote robustness.csv, robustness.json, robustness_summary.png to {out}/")


@main.command()
@click.option("--json", "json_path", type=SafePath(dir_okay=False, path_type=Path),
              default=None, help="Also write the measurements as JSON to this file.")
@click.option("--quick", is_flag=True, help="Fewer repetitions (a smoke test, noisier numbers).")
@click.option("--no-peers", is_flag=True, help="Skip cvxpy and do-mpc.")
@click.option("--no-cli", is_flag=True, help="Skip timing the command line in fresh processes.")
def bench(json_path: Path | None, quick: bool, no_peers: bool, no_cli: bool) -> None:
    """Measure the fast core: MPC step, the paper experiment, the CLI, batch throughput, and the
    same MPC in cvxpy and do-mpc (install them with: pip install '.[bench]')."""
    from trailersim._atomic import atomic_write_json
    from trailersim.bench.suite import format_table, run_benchmarks
    from trailersim.output.write import prepare_out_file

    if json_path is not None:
        try:
            prepare_out_file(json_path, "--json")
        except TrailersimError as exc:
            fail(str(exc))
    try:
        result = run_benchmarks(quick=quick, peers=not no_peers, cli=not no_cli,
                                progress=lambda line: click.echo(line, err=True))
    except KeyboardInterrupt:
        _interrupted("no measurements were written")
    click.echo(format_table(result))
    if json_path is not None:
        atomic_write_json(json_path, result)
        click.echo(f"\nwrote {json_path}")


def _register_study_commands() -> None:
    from trailersim.cli.compare import compare
    from trailersim.cli.export import export
    from trailersim.cli.study import run, sweep
    from trailersim.cli.tune import tune
    from trailersim.cli.view import animate, report

    main.add_command(run)
    main.add_command(sweep)
    main.add_command(animate)
    main.add_command(report)
    main.add_command(export)
    main.add_command(compare)
    main.add_command(tune)


_register_study_commands()
