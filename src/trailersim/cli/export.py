"""``trailersim export RUN_DIR --format commonroad``: a run folder as a CommonRoad scenario file.

Registered on the ``trailersim`` group by :mod:`trailersim.cli`; the work is
:mod:`trailersim.bridges.commonroad`. The output file is checked before the work and written
atomically; bad input is one line (exit status 2).
"""

from __future__ import annotations

from pathlib import Path

import click

from trailersim.cli.types import SafePath, fail
from trailersim.errors import TrailersimError

__all__ = ["export"]

FORMATS = ("commonroad",)


@click.command()
@click.argument("run_dir", metavar="RUN_DIR", type=SafePath(path_type=Path, file_okay=False))
@click.option("--format", "fmt", type=click.Choice(FORMATS), required=True,
              help="The file format: commonroad (a CommonRoad scenario XML, via commonroad-io).")
@click.option("--rate", type=float, default=10.0, show_default=True,
              help="Sampling rate of the exported states [Hz] (0.1 to the time series' 100 "
                   "Hz).")
@click.option("--out", "out", type=SafePath(path_type=Path, dir_okay=False), default=None,
              help="The output file [default: RUN_DIR/commonroad.xml].")
def export(run_dir: Path, fmt: str, rate: float, out: Path | None) -> None:
    """Export a run folder of 'trailersim run' or 'paper': the tractors' and trailers'
    trajectories and the site, as a CommonRoad scenario (docs/commonroad.md)."""
    from trailersim.output.write import prepare_out_file, record_files

    out = out if out is not None else run_dir / "commonroad.xml"
    try:
        try:
            import commonroad  # noqa: F401
        except ImportError:
            raise TrailersimError("--format commonroad needs commonroad-io: pip install "
                                  "'trailersim[commonroad]'") from None
        from trailersim.bridges.commonroad import export_commonroad, sample_run

        runs = sample_run(run_dir, rate)  # a run or paper folder, a valid rate
        prepare_out_file(out, "--out")
        path = export_commonroad(run_dir, out, rate)
        record_files(run_dir, [path])  # in the run's manifest when written into its folder
    except (TrailersimError, OSError) as exc:
        fail(str(exc))
    n = sum(r["t"].size for r in runs.values())
    click.echo(f"wrote {path}: {len(runs)} vehicle(s), {n} states at {rate:g} Hz")
