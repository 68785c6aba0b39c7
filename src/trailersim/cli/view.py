"""``trailersim animate`` (an animation of a run folder) and ``trailersim report`` (its HTML page).

Registered on the ``trailersim`` group by :mod:`trailersim.cli`. Both read an output folder of
``trailersim run``, ``paper`` (or, for ``report``, ``sweep``); the output file is checked before
the work, every file is written atomically, bad input is one line (exit status 2).
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import click

from trailersim.cli.types import SafePath, fail
from trailersim.errors import TrailersimError

__all__ = ["animate", "report"]


#: Lowest ``--fps``: a frame every 10 s of simulated time (below, ffmpeg refuses the rate).
MIN_FPS = 0.1


class _Fps(click.ParamType):
    """Frames per second: a finite number in [MIN_FPS, 60]."""

    name = "fps"

    def convert(self, value, param, ctx):
        try:
            x = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number; give frames per second, e.g. 10", param, ctx)
        if not (MIN_FPS <= x <= 60):
            self.fail(f"{value!r} is not in [{MIN_FPS:g}, 60] frames per second; give e.g. 10",
                      param, ctx)
        return x


def _animate_folder(run_dir: Path, out: Path, fps: float) -> list[Path]:
    from trailersim.output.read import tracks_from_folder
    from trailersim.output.write import record_files
    from trailersim.plotting.animation import animate as make

    t0 = time.perf_counter()
    try:
        paths = make(tracks_from_folder(run_dir), out, fps=fps)
    except (OSError, subprocess.CalledProcessError) as exc:  # disk full, ffmpeg refused
        detail = getattr(exc, "stderr", None) or exc
        if isinstance(detail, bytes):
            detail = detail.decode(errors="replace")
        raise TrailersimError(f"--out {str(out)!r}: writing the animation failed ({detail}); "
                              "nothing was left half-written") from None
    record_files(run_dir, paths)
    click.echo(f"wrote {', '.join(str(p) for p in paths)} in {time.perf_counter() - t0:.1f} s")
    return paths


@click.command()
@click.argument("run_dir", metavar="RUN_DIR", type=SafePath(path_type=Path, file_okay=False))
@click.option("--fps", type=_Fps(), default=10.0, show_default=True,
              help="Frames per second; each frame advances 1/fps s of simulated time.")
@click.option("--out", "out", type=SafePath(path_type=Path, dir_okay=False), default=None,
              help="The MP4 file (the GIF goes beside it, .gif) [default: RUN_DIR/animation.mp4].")
def animate(run_dir: Path, fps: float, out: Path | None) -> None:
    """Animate a run folder of 'trailersim run' or 'paper' (the paper's vehicles side by side):
    an MP4 and a GIF of the bodies, wheels, trails and swept envelope."""
    from trailersim.output.read import tracks_from_folder as check
    from trailersim.output.write import prepare_out_file
    from trailersim.plotting.animation import ANIMATION_FILES

    out = out if out is not None else run_dir / ANIMATION_FILES[0]
    try:
        if out.suffix.lower() not in (".mp4", ".gif"):
            raise TrailersimError(f"--out {str(out)!r}: give a file name ending in .mp4 (the GIF "
                                  "is written beside it)")
        check(run_dir)  # a run or paper folder, readable
        prepare_out_file(out.with_suffix(".mp4"), "--out")
        _animate_folder(run_dir, out, fps)
    except TrailersimError as exc:
        fail(str(exc))


@click.command()
@click.argument("folder", metavar="DIR", type=SafePath(path_type=Path, file_okay=False))
@click.option("--no-animation", is_flag=True,
              help="Do not render the animation when the folder has none (the report then has "
                   "no animation).")
def report(folder: Path, no_animation: bool) -> None:
    """Write DIR/report.html: one self-contained page (figures, animation, interactive time
    series, indices, scenario, versions) of a run, paper or study folder; opens offline."""
    from trailersim.output.html_report import REPORT_FILE, non_finite_metrics, write_report
    from trailersim.output.read import read_folder
    from trailersim.output.write import prepare_out_file, record_files
    from trailersim.plotting.animation import ANIMATION_FILES

    try:
        f = read_folder(folder)
        prepare_out_file(folder / REPORT_FILE, "DIR")
        if f.kind != "study" and not no_animation and not (folder / ANIMATION_FILES[0]).is_file():
            _animate_folder(folder, folder / ANIMATION_FILES[0], 10.0)
        t0 = time.perf_counter()
        path = write_report(folder)
        record_files(folder, [path])
    except TrailersimError as exc:
        fail(str(exc))
    bad = non_finite_metrics(f.metrics)
    if bad:  # shown in the page too, but a number that is no number deserves a word here
        click.echo(f"trailersim: warning: {folder / 'metrics.json'}: {len(bad)} value(s) are not "
                   f"finite ({', '.join(f'{k} = {v}' for k, v in bad[:3])}"
                   f"{', ...' if len(bad) > 3 else ''}); the report shows them as they are",
                   err=True)
    click.echo(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB) in "
               f"{time.perf_counter() - t0:.1f} s; open it in a browser: file://{path.resolve()}")
