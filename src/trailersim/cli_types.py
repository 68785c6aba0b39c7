"""Parameter types shared by the command-line modules."""

from __future__ import annotations

import click

__all__ = ["SafePath"]


class SafePath(click.Path):
    """``click.Path`` that turns the ValueError of an impossible path (an embedded NUL byte) into
    a usage error (exit status 2) instead of a traceback."""

    def convert(self, value, param, ctx):
        try:
            return super().convert(value, param, ctx)
        except ValueError as exc:
            self.fail(f"{value!r} is not a usable path ({exc})", param, ctx)
