"""``trailersim bench``: the benchmark suite (trailersim.bench) as a table, and as JSON."""

from __future__ import annotations

from pathlib import Path

import click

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
        interrupted("no measurements were written")
    click.echo(format_table(result))
    if json_path is not None:
        atomic_write_json(json_path, result)
        click.echo(f"\nwrote {json_path}")
