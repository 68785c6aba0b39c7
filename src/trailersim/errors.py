"""Exception types of trailersim.

Every error raised for bad input is a :class:`ValueError` subclass whose message names the
field (or the place), the offending value and what would be valid, so that the command line can
print it in one or two lines.
"""

from __future__ import annotations

__all__ = ["TrailersimError", "ParameterError", "PathError", "SettingsError", "ScenarioFileError",
           "StudyError", "OutputExistsError", "FolderError", "TrailersimWarning"]


class TrailersimError(Exception):
    """Base class of all errors raised by trailersim."""


class ParameterError(TrailersimError, ValueError):
    """An invalid vehicle parameter (names the field, the value and the valid range)."""


class PathError(TrailersimError, ValueError):
    """A path or reference that cannot be followed (names the time and position where)."""


class SettingsError(TrailersimError, ValueError):
    """An invalid controller, disturbance or simulation setting."""


class ScenarioFileError(TrailersimError, ValueError):
    """A scenario (or study) file that cannot be used; one line per problem.

    Each line reads ``<file>: <dotted.key>: <what is wrong> (got <value>; expected <...>)``.

    Attributes
    ----------
    problems : list of str
        The lines.
    """

    def __init__(self, problems, details=None):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        #: ``(dotted key, kind)`` per problem; kind is "unknown", "missing" or "value"
        self.details = list(details) if details is not None else [
            ("", "value") for _ in self.problems]
        super().__init__("\n".join(self.problems))


class StudyError(TrailersimError, ValueError):
    """A study that cannot be run as asked (an engine or scheduler problem)."""


class OutputExistsError(TrailersimError, ValueError):
    """The output folder holds something else, or cannot be written; nothing was written."""


class FolderError(TrailersimError, ValueError):
    """The folder is not one trailersim wrote (or its files are damaged)."""


class TrailersimWarning(UserWarning):
    """Input that is accepted but probably not what was meant (the command line prints it as one
    line, ``trailersim: warning: ...``)."""
