"""Exception types of trailersim.

Every error raised for bad input is a :class:`ValueError` subclass whose message names the
field (or the place), the offending value and what would be valid, so that the command line can
print it in one or two lines.
"""

from __future__ import annotations

__all__ = ["TrailersimError", "ParameterError", "PathError", "SettingsError"]


class TrailersimError(Exception):
    """Base class of all errors raised by trailersim."""


class ParameterError(TrailersimError, ValueError):
    """An invalid vehicle parameter (names the field, the value and the valid range)."""


class PathError(TrailersimError, ValueError):
    """A path or reference that cannot be followed (names the time and position where)."""


class SettingsError(TrailersimError, ValueError):
    """An invalid controller, disturbance or simulation setting."""
