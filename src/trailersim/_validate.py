"""Shared checks of user-supplied numbers (used by every validating ``__post_init__``)."""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

__all__ = ["as_real", "real_array", "finite_real", "checked_replace", "per_entry",
           "MAX_ENTRIES"]

#: Most entries a per-coordinate setting (a weight, a bound, a noise level per q, u or τ entry)
#: may hold: room for the largest train (3 + 20 coordinates), far from a typo of 10**6 numbers.
MAX_ENTRIES = 32


def real_array(value) -> np.ndarray | None:
    """``value`` (a number or a nested sequence of numbers) as a new float array; None if it is
    anything else: a str, None, a bool or complex entry, a ragged nesting, or an entry beyond
    the float range."""
    if isinstance(value, np.ndarray) and value.dtype.kind in "iuf":
        return value.astype(float)
    if isinstance(value, (str, bytes)):
        return None
    try:
        obj = np.asarray(value, dtype=object)
        if not all(
            isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_)) for x in obj.flat
        ):
            return None
        return obj.astype(float)
    except (TypeError, ValueError, OverflowError):
        return None


def as_real(value) -> float | None:
    """The one number check of trailersim: ``float(value)`` for a real number that is not a bool
    (NaN for an integer beyond the float range, so that it fails every finiteness test); None for
    anything else (a str, None, a complex, an array). Each caller words its own error."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return None
    try:
        return float(value)
    except OverflowError:  # an int beyond the float range
        return math.nan


def finite_real(value) -> bool:
    """A real number (not a bool) that is finite."""
    v = as_real(value)
    return v is not None and math.isfinite(v)


def checked_replace(obj, changes: dict):
    """``dataclasses.replace(obj, **changes)`` (so ``__post_init__`` validates the copy), refusing
    a field the dataclass does not have with a :class:`SettingsError` that lists the valid ones."""
    from trailersim.errors import SettingsError

    valid = {f.name for f in dataclasses.fields(obj) if f.init}
    unknown = sorted(set(changes) - valid)
    if unknown:
        raise SettingsError(
            f"{type(obj).__name__} has no field {unknown[0]!r}; valid fields: {sorted(valid)}"
        )
    return dataclasses.replace(obj, **changes)


def per_entry(values, n: int) -> np.ndarray:
    """A per-coordinate setting sized to a vehicle with ``n`` such entries (docs/model.md §13.6):
    its first ``n`` entries (the passive vehicle reads the first ones of the active vehicle's
    settings), or, when it is shorter — given for one trailer, e.g. the paper's 4 weights for a
    train of 3 carts — its last (trailer) entry repeated for every further trailer.

    >>> per_entry((100.0, 100.0, 100.0, 50.0), 6).tolist()
    [100.0, 100.0, 100.0, 50.0, 50.0, 50.0]
    """
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size >= n:
        return arr[:n].copy()
    return np.concatenate([arr, np.full(n - arr.size, arr[-1])])
