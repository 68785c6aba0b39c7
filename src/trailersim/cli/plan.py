"""``trailersim plan FILE.toml [--out DIR] [--run]``: plan a route from the file's ``[plan]``
start to its goal through its site, write it, and optionally drive it.

Writes ``plan.json`` (the plan's fields; with ``--run`` also ``executed``), ``planned.toml`` (a
scenario file ``trailersim run`` runs as it is), ``plan.png`` (the site, the route and the bodies
at intervals) and with ``--run`` the run folder ``run/`` (``animate`` and ``report`` read it).
Exit status 0 with a plan, 1 when none was found within the limits (``plan.json`` says why) or
the executed run did not end ``ok``, 2 on bad input (one line, before any search).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import click
import numpy as np

from trailersim.cli.common import nothing_written_unless_done
from trailersim.cli.types import SafePath, Seconds, fail
from trailersim.errors import TrailersimError

__all__ = ["plan"]


def _figure(result_plan, path: Path, executed_xy=None) -> Path:
    from trailersim.geometry import VehicleLayout
    from trailersim.plotting.plan import write_plan_figure

    base = result_plan.base
    q = result_plan.configurations
    layout = VehicleLayout.for_scenario(base)
    step = max(len(q) // 12, 1)
    picks = np.unique(np.r_[np.arange(0, len(q), step), len(q) - 1]) if len(q) else []
    outlines = layout.place(q[picks]) if len(q) else {}
    gears = (result_plan.route.direction(result_plan.times) if result_plan.route is not None
             else np.zeros(0))
    title = (f"{base.vehicle_name}: {result_plan.status}, {result_plan.length_m:.2f} m, "
             f"{result_plan.cusps} cusp(s), clearance {result_plan.min_clearance_m:.3f} m")
    return write_plan_figure(path, base.site, q[:, :2], gears, outlines, result_plan.start,
                             result_plan.goal, title=title, executed_xy=executed_xy)


@click.command()
@click.argument("plan_file", metavar="FILE.toml", type=SafePath(path_type=Path, dir_okay=False))
@click.option("--out", "out", type=SafePath(path_type=Path), default=None,
              help="Folder for plan.json, planned.toml, plan.png and with --run the run folder "
                   "run/ (default: results/<file name>).")
@click.option("--run", "execute", is_flag=True,
              help="Also drive the plan closed loop and record the run in <out>/run.")
@click.option("--time-limit", type=Seconds(), default=None,
              help="Wall-time bound of the search [s], overriding the file's.")
@click.option("--force", is_flag=True, help="Overwrite a different plan in --out.")
def plan(plan_file: Path, out: Path | None, execute: bool, time_limit: float | None,
         force: bool) -> None:
    """Plan a route from the [plan] start to its goal through the file's site (docs/planning.md)."""
    from trailersim._atomic import atomic_write_json
    from trailersim.files import dump_scenario, scenario_id
    from trailersim.files.plan import load_plan_file
    from trailersim.output.write import check_out_dir, finish_out_dir, run_record, write_run
    from trailersim.planning import plan as make_plan

    out = out if out is not None else Path("results") / plan_file.stem
    try:
        scenario, request = load_plan_file(plan_file)
        if time_limit is not None:
            request["time_limit"] = time_limit
        record = run_record("plan", plan_file=str(plan_file), scenario_id=scenario_id(scenario),
                            run=execute)
        check_out_dir(out, record, force)
        if execute:
            check_out_dir(out / "run", record, force)
    except TrailersimError as exc:
        fail(str(exc))
    with nothing_written_unless_done(out):
        try:
            result = make_plan(scenario, **request)
        except TrailersimError as exc:
            raise type(exc)(f"{plan_file}: {exc}") from None
    data = result.to_dict()
    click.echo(f"{plan_file}: {scenario.vehicle_name} vehicle: {result.status} in "
               f"{result.planning_time_s:.2f} s ({result.message})")
    executed_xy = None
    if result.status == "ok":
        click.echo(f"  route {result.length_m:.3f} m, {result.cusps} cusp(s), planned clearance "
                   f"{result.min_clearance_m:.4f} m, {result.stats['expanded']} states expanded "
                   f"on the {result.lattice}'s lattice")
        dump_scenario(result.scenario(), out / "planned.toml",
                      header=f"# planned by `trailersim plan {plan_file}`\n")
        if execute:
            ran = result.execute()
            data["executed"] = ran.to_dict()
            executed_xy = np.asarray(ran.result.q)[:, :2]
            metrics = ran.result.metrics()
            metrics["run"] = record
            dump_scenario(ran.result.scenario, out / "run" / "scenario.toml")
            write_run(out / "run", {scenario.vehicle_name: ran.result}, metrics, figures=None)
            click.echo(f"  executed: {ran.status}, final position error "
                       f"{ran.final_position_error_m:.4f} m, heading error "
                       f"{math.degrees(ran.final_heading_error_rad):.3f} deg, clearance "
                       f"{ran.min_clearance_m:.4f} m")
    elif execute:
        from trailersim.output.write import release_out_dir

        release_out_dir(out / "run")
    _figure(result, out / "plan.png", executed_xy)
    atomic_write_json(out / "plan.json", data)
    finish_out_dir(out)
    click.echo(f"wrote {out}/")
    if result.status != "ok":
        sys.exit(1)
    if execute and data["executed"]["status"] != "ok":
        click.echo(f"trailersim: warning: the executed run ended {data['executed']['status']}",
                   err=True)
        sys.exit(1)
