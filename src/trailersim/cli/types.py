"""Parameter types and the command group shared by the command-line modules.

Every usage error — click's own (an unknown option, a missing or malformed value) and
trailersim's — is printed as one line, ``trailersim: error: …``, with exit status 2; Ctrl-C
outside a command's own handling is one line and exit status 130.
"""

from __future__ import annotations

import errno
import math
import os
import sys

import click

__all__ = ["SafePath", "Seconds", "OneLineGroup", "fail", "INTERRUPTED"]

#: Exit status of an interrupted command (128 + SIGINT, the shell's convention).
INTERRUPTED = 130


def fail(message: str, status: int = 2) -> None:
    """Print ``trailersim: error: <message>`` as one line on stderr and exit with ``status``."""
    click.echo(f"trailersim: error: {' '.join(str(message).split())}", err=True)
    sys.exit(status)


class SafePath(click.Path):
    """``click.Path`` that turns the ValueError of an impossible path (an embedded NUL byte) into
    a usage error (exit status 2) instead of a traceback, and refuses a file name that ends with
    a slash (the name of a folder)."""

    def convert(self, value, param, ctx):
        if not self.dir_okay and isinstance(value, str) and value.endswith(("/", os.sep)):
            self.fail(f"{value!r} names a folder (it ends with a slash); give a file name",
                      param, ctx)
        try:
            return super().convert(value, param, ctx)
        except ValueError as exc:
            self.fail(f"{value!r} is not a usable path ({exc})", param, ctx)


class Seconds(click.ParamType):
    """A duration in seconds: a finite number > 0 (``nan``, ``inf`` and 0 are usage errors)."""

    name = "seconds"

    def convert(self, value, param, ctx):
        try:
            x = float(value)
        except (TypeError, ValueError, OverflowError):
            self.fail(f"{value!r} is not a number of seconds; give a finite number > 0, e.g. 80",
                      param, ctx)
        if not (math.isfinite(x) and x > 0):
            self.fail(f"{value!r} is not a finite number of seconds > 0; give e.g. 80", param,
                      ctx)
        return x


class OneLineGroup(click.Group):
    """A ``click.Group`` whose usage errors are one line, ``trailersim: error: …`` (exit 2), and
    whose Ctrl-C (outside a command's own handler) is one line (exit 130)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name or "trailersim", complete_var,
                              standalone_mode=False, **extra)
        except click.exceptions.NoArgsIsHelpError as exc:  # bare ``trailersim``: the help
            exc.show()
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else (prog_name or "trailersim")
            fail(f"{exc.format_message()} (see '{where} --help')")
        except click.exceptions.Abort:  # Ctrl-C (click turns KeyboardInterrupt into Abort)
            click.echo("trailersim: interrupted; files written so far are kept (rerun the "
                       "same command to redo the rest)", err=True)
            sys.exit(INTERRUPTED)
        except OSError as exc:  # stdout closed by a pipe reader (``trailersim ... | head``)
            if exc.errno != errno.EPIPE:
                raise
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)
