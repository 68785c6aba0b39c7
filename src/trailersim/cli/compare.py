"""``trailersim compare SCENARIO.toml``: the registered controllers side by side on one scenario.

Registered on the ``trailersim`` group by :mod:`trailersim.cli`. Writes ``comparison.csv`` (one
row per controller, :data:`trailersim.experiments.comparison.COLUMNS`), ``comparison.png`` and the
scenario as run; bad input is one line, before any work (docs/robustness.md).
"""

from __future__ import annotations

import csv
import io
import math
import sys
import time
from pathlib import Path

import click

from trailersim.cli.types import SafePath
from trailersim.errors import PathError, TrailersimError

__all__ = ["compare"]


def fail(message: str, status: int = 2) -> None:
    """One line per problem (a scenario file may have several), ``trailersim: error: ...``."""
    for line in str(message).splitlines() or [""]:
        click.echo(f"trailersim: error: {line}", err=True)
    sys.exit(status)


def format_rows(rows: list[dict]) -> str:
    """The comparison table for the terminal."""
    head = (f"  {'controller':12s} {'status':10s} {'ef':>8s} {'er':>8s} {'em':>8s} "
            f"{'swept m':>8s} {'τ peak':>7s} {'P fin m':>9s} {'K fin m':>9s} {'solve ms':>13s}")

    def f(x, w=8, p=2):
        return f"{x:{w}.{p}f}" if isinstance(x, float) and math.isfinite(x) else f"{'—':>{w}s}"

    lines = ["IAE indices (eqs. 48-49), swept-path width, peak torque, final-window RMS "
             "distances, posture solve time median/p99", "", head]
    for r in rows:
        solve = f"{f(r.get('solve_time_median_ms'), 6, 3)}/{f(r.get('solve_time_p99_ms'), 6, 3)}"
        lines.append(
            f"  {r['controller']:12s} {r['status']:10s} {f(r.get('ef'))} {f(r.get('er'))} "
            f"{f(r.get('em'))} {f(r.get('swept_width_m'), 8, 3)} "
            f"{f(r.get('peak_torque_Nm'), 7, 3)} {f(r.get('final_rms_P_m'), 9, 4)} "
            f"{f(r.get('final_rms_K_m'), 9, 4)} {solve:>13s}")
    return "\n".join(lines)


def _csv_text(rows: list[dict]) -> str:
    from trailersim.experiments.comparison import COLUMNS

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(COLUMNS), extrasaction="ignore")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v)
                         for k, v in r.items()})
    return buf.getvalue()


@click.command()
@click.argument("scenario_path", metavar="SCENARIO.toml",
                type=SafePath(path_type=Path, dir_okay=False))
@click.option("--controllers", default=None, metavar="a,b,c",
              help="Controller kinds to run, comma-separated (default: every registered kind; "
                   "built in: paper, dob).")
@click.option("--out", "out", type=SafePath(path_type=Path), default=None,
              help="Folder for comparison.csv, comparison.png and scenario.toml "
                   "(default: results/compare_<file name>).")
@click.option("--duration", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Simulated time [s], overriding the file's.")
@click.option("--no-figures", is_flag=True, help="Skip comparison.png.")
@click.option("--force", is_flag=True, help="Overwrite a different comparison in --out.")
def compare(scenario_path: Path, controllers: str | None, out: Path | None,
            duration: float | None, no_figures: bool, force: bool) -> None:
    """Run the controllers side by side on the scenario of a TOML file (the kind its
    [controller] table names with the settings given there, the others with their defaults)."""
    from trailersim.cli.common import with_duration
    from trailersim.cli.study import interruptible_and_quiet
    from trailersim.control.registry import CONTROLLERS
    from trailersim.experiments.comparison import check_kinds, compare_controllers, parse_kinds
    from trailersim.files import dump_scenario, load_scenario, scenario_id
    from trailersim.output.write import check_out_dir, release_out_dir, run_record, writing

    out = out if out is not None else Path("results") / f"compare_{scenario_path.stem}"
    left_out = False
    try:
        kinds = parse_kinds(controllers)
        scenario = load_scenario(scenario_path)
        if controllers is None:  # every kind made for this vehicle
            kinds = [k for k in kinds if CONTROLLERS[k].applies_to(scenario.model)]
            left_out = scenario.controller.kind not in kinds
        check_kinds(scenario, kinds)  # every kind, before the first run
        scenario = with_duration(scenario, duration)
        run_id = run_record("compare", scenario=str(scenario_path),
                            scenario_id=scenario_id(scenario), controllers=kinds)
        check_out_dir(out, run_id, force)
    except TrailersimError as exc:
        fail(str(exc))
    if left_out:  # (after the checks: a refusal stays one line)
        click.echo(f"trailersim: warning: {scenario_path}: its controller kind "
                   f"{scenario.controller.kind!r} is not made for the vehicle "
                   f"{scenario.vehicle_name!r}: left out (running {', '.join(kinds)})", err=True)
    t0 = time.perf_counter()
    try:
        with interruptible_and_quiet():
            pairs = compare_controllers(
                scenario, kinds, progress=lambda k: click.echo(f"running {k} ...", err=True))
    except KeyboardInterrupt:
        release_out_dir(out)
        click.echo(f"trailersim: interrupted; nothing was written to {out}/", err=True)
        sys.exit(130)
    except PathError as exc:
        release_out_dir(out)
        fail(f"{scenario_path}: path: {exc}")
    except TrailersimError as exc:
        release_out_dir(out)
        fail(f"{scenario_path}: {exc}")
    rows = [r for r, _ in pairs]
    click.echo(format_rows(rows))

    def write() -> list[Path]:
        from trailersim._atomic import atomic_write_bytes, atomic_write_text

        paths = [dump_scenario(scenario, out / "scenario.toml")]
        if not no_figures:
            from trailersim.plotting import plot_comparison

            fig = plot_comparison(rows, [res for _, res in pairs])
            fig.savefig(png := io.BytesIO(), format="png", dpi=110)
            paths.append(atomic_write_bytes(out / "comparison.png", png.getvalue()))
        paths.append(atomic_write_text(out / "comparison.csv", _csv_text(rows)))  # last
        return paths

    try:
        paths = writing(out, write)
    except OSError as exc:
        fail(f"--out {out}: writing the results failed ({exc}); choose another folder")
    except KeyboardInterrupt:
        click.echo(f"trailersim: interrupted; the files written so far are kept in {out}/",
                   err=True)
        sys.exit(130)
    click.echo(f"\nran {len(rows)} controllers in {time.perf_counter() - t0:.1f} s; wrote "
               f"{len(paths)} files to {out}/")
    if not all(r["status"] == "ok" for r in rows):
        click.echo("trailersim: warning: a run ended early (its row says why)", err=True)
