"""``trailersim robustness``: the documented grid of faults on the paper's experiment and a figure
eight, for each controller kind named."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from trailersim.cli.common import check_duration, interrupted, nothing_written_unless_done
from trailersim.cli.types import SafePath, Seconds, fail
from trailersim.errors import TrailersimError

__all__ = ["robustness"]


@click.command()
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
        check_duration(duration)
        cases = default_cases(duration=duration, **extra)
        check_out_dir(out, run_id, force)
    except TrailersimError as exc:
        fail(str(exc))
    with nothing_written_unless_done(out), click.progressbar(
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
        interrupted(f"the files written so far are kept in {out}/; run the same command "
                     "again to complete them")
    except OSError as exc:
        fail(f"--out {out}: writing the results failed ({exc}); choose another folder")
    click.echo(f"\nwrote robustness.csv, robustness.json, robustness_summary.png to {out}/")
