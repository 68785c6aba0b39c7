"""``trailersim bench``: the benchmark suite (trailersim.bench) as a table, and as JSON."""

from __future__ import annotations

from pathlib import Path

import click

from trailersim.bench.monte_carlo import MC_MAX_RUNS
from trailersim.cli.common import interrupted
from trailersim.cli.types import SafePath, fail
from trailersim.errors import TrailersimError

__all__ = ["bench"]


@click.command()
@click.option("--json", "json_path", type=SafePath(dir_okay=False, path_type=Path),
              default=None, help="Also write the measurements as JSON to this file.")
@click.option("--quick", is_flag=True, help="Fewer repetitions (a smoke test, noisier numbers).")
@click.option("--no-peers", is_flag=True, help="Skip cvxpy and do-mpc.")
@click.option("--no-cli", is_flag=True, help="Skip timing the command line in fresh processes.")
@click.option("--mc-runs", type=click.IntRange(1, MC_MAX_RUNS), default=None, metavar="N",
              help="Runs of the Monte Carlo figure (trailersim sweep --workers 2 of 80-s paper "
                   f"runs), 1 to {MC_MAX_RUNS:,}; default 1,000 (100 with --quick).")
@click.option("--mc-only", is_flag=True,
              help="Measure the Monte Carlo figure alone (with its floor).")
def bench(json_path: Path | None, quick: bool, no_peers: bool, no_cli: bool,
          mc_runs: int | None, mc_only: bool) -> None:
    """Measure the fast core: MPC step, the paper experiment, the CLI, batch throughput, a
    Monte Carlo through trailersim sweep beside its floor, and the same MPC in cvxpy and do-mpc
    (install them with: pip install '.[bench]')."""
    from trailersim._atomic import atomic_write_json
    from trailersim.bench.monte_carlo import format_mc_table, monte_carlo_figures
    from trailersim.bench.suite import _machine, format_table, run_benchmarks
    from trailersim.output.write import prepare_out_file

    if json_path is not None:
        try:
            prepare_out_file(json_path, "--json")
        except TrailersimError as exc:
            fail(str(exc))
    progress = lambda line: click.echo(line, err=True)  # noqa: E731
    try:
        if mc_only:
            result = {"machine": _machine(), "quick": quick,
                      **monte_carlo_figures(mc_runs or (100 if quick else 1000), progress)}
        else:
            result = run_benchmarks(quick=quick, peers=not no_peers, cli=not no_cli,
                                    progress=progress, mc_runs=mc_runs)
    except KeyboardInterrupt:
        interrupted("no measurements were written")
    click.echo(format_mc_table(result) if mc_only else format_table(result))
    if json_path is not None:
        atomic_write_json(json_path, result)
        click.echo(f"\nwrote {json_path}")
