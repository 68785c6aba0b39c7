"""What the commands share: the output folder left as it was on a refusal or Ctrl-C, the Ctrl-C
convention, the check of a ``--duration``."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import click

from trailersim.cli.types import INTERRUPTED, fail
from trailersim.errors import SettingsError, TrailersimError

__all__ = ["nothing_written_unless_done", "interrupted", "check_duration", "with_duration"]


@contextlib.contextmanager
def nothing_written_unless_done(out: Path):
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
        interrupted(f"nothing was written to {out}/ (files there are untouched)")


def interrupted(message: str) -> None:
    """The Ctrl-C convention of every command: one line, exit status 130."""
    click.echo(f"trailersim: interrupted; {message}", err=True)
    sys.exit(INTERRUPTED)


def check_duration(duration: float) -> None:
    """Refuse a ``--duration`` the paper's scenario refuses (below one MPC sample, beyond the
    plant-step limit), before any work."""
    from trailersim.sim import Scenario

    try:
        Scenario.paper(duration=duration)
    except SettingsError as exc:
        raise SettingsError(f"--duration {duration:g}: {exc}") from None


def with_duration(scenario, duration: float | None):
    """``scenario`` with the ``--duration`` given (None: as it is); a duration the scenario
    refuses is a one-line error naming the option."""
    if duration is None:
        return scenario
    try:
        return scenario.replace(duration=duration)
    except SettingsError as exc:
        raise SettingsError(f"--duration {duration:g}: {exc}") from None
