"""The old names of renamed public classes: each is the very class under its new name.

A module that exported a class under its old name keeps answering to it through its module-level
``__getattr__`` (``from trailersim.control.mpc import MPCController`` runs unchanged), which
returns the class itself after a :class:`DeprecationWarning` naming the new one; ``isinstance``
checks against the old name stay true. The old names are in no ``__all__``.
"""

from __future__ import annotations

import warnings

#: old name -> new name, for every module whose namespace holds the new name
RENAMED = {
    "MPCController": "LTVMPC",  # the LTV-MPC algorithm, not a controller of the protocol
    "SMCController": "SlidingModeLaw",  # the law of eq. 33, not a controller of the protocol
}


def old_name(module: str, namespace: dict, name: str):
    """The class that ``module``'s old ``name`` now is (with a DeprecationWarning), for the
    module's ``__getattr__``; AttributeError as usual for any other name."""
    new = RENAMED.get(name)
    if new is None or new not in namespace:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    warnings.warn(f"{module}.{name} is deprecated: it was renamed {new} ({module}.{new}, the same "
                  "class)", DeprecationWarning, stacklevel=3)
    return namespace[new]
