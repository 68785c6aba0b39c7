"""``trailersim paper``: the experiment of Section 6, both vehicles, Tables 4 and 5 beside the
paper's values, metrics, time series and Figs. 5–12."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from trailersim.cli.common import check_duration, interrupted, nothing_written_unless_done
from trailersim.cli.types import SafePath, Seconds, fail
from trailersim.errors import TrailersimError

__all__ = ["paper"]


@click.command()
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
        check_duration(duration)
        check_out_dir(out, run_id, force)
    except TrailersimError as exc:
        fail(str(exc))
    with nothing_written_unless_done(out):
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
        interrupted(f"the files written so far are kept in {out}/; run the same command "
                     "again to complete them")
    click.echo(f"\nsimulated 2 × {duration:g} s in {compute:.1f} s; wrote {len(paths)} files to "
               f"{out}/")
    for res in (run.active, run.passive):
        if not res.ok:
            click.echo(f"warning: the {res.vehicle} run ended early: {res.status}: "
                       f"{res.message} (partial results kept)", err=True)
    if not run.ok:
        sys.exit(1)
