"""Writing a run's outputs: metrics.json, CSV time series and figures, into one folder.

Used by ``trailersim paper`` (and every other command that runs simulations). Every file is
written atomically, and a folder holding a different run is never overwritten without ``force``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from trailersim import __version__
from trailersim.errors import TrailersimError

__all__ = ["OutputExistsError", "check_out_dir", "write_run", "run_record"]


class OutputExistsError(TrailersimError, ValueError):
    """The output folder holds something else; nothing was written."""


def run_record(command: str, **settings) -> dict:
    """What identifies a run (and is needed to rerun it): command, package version, settings."""
    return {"command": command, "version": __version__, **settings}


def check_out_dir(out, run_id: dict, force: bool = False) -> None:
    """Refuse to overwrite a different run (or foreign files) in ``out`` unless ``force``.

    A folder that is missing, empty, or holds the same run (same ``run`` record in its
    metrics.json) is accepted.

    Raises
    ------
    OutputExistsError
        Naming the folder, what it holds and the fix.
    """
    try:
        out = Path(out)
        exists = out.exists()
        if exists and out.is_dir():
            entries = [p for p in out.iterdir() if not p.name.startswith(".")]
    except (OSError, ValueError) as exc:  # e.g. an embedded NUL, a name too long, no access
        raise OutputExistsError(f"--out {str(out)!r}: cannot be used as an output folder "
                                f"({exc}); choose another path") from None
    if not exists:
        parent = out.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise OutputExistsError(
                f"--out {out}: cannot be created: {parent} is not a writable folder; choose "
                "another path"
            )
        return
    if force:
        return
    if not out.is_dir():
        raise OutputExistsError(f"--out {out}: exists and is not a folder; choose another path")
    if not entries:
        return
    previous = out / "metrics.json"
    if previous.is_file():
        try:
            old = json.loads(previous.read_text()).get("run")
        except (json.JSONDecodeError, OSError, AttributeError, UnicodeDecodeError):
            old = None
        if old == run_id:
            return
        raise OutputExistsError(
            f"--out {out}: holds the results of a different run ({old}); pass --force to "
            "overwrite them, or choose another folder"
        )
    raise OutputExistsError(
        f"--out {out}: is not empty and holds no trailersim run; pass --force or choose "
        "another folder"
    )


def write_run(out, results: dict, metrics: dict, figures: str | None = "generic") -> list[Path]:
    """Write the outputs of one or more simulations into ``out``.

    Parameters
    ----------
    out : path
        Folder (created if missing).
    results : dict of str to SimulationResult
        E.g. ``{"active": ..., "passive": ...}``; each gets ``timeseries_<name>.csv``.
    metrics : dict
        Written as ``metrics.json`` (last, so a complete metrics.json marks a complete run).
    figures : {"paper", "generic", None}
        "paper": Figs. 5–12 of the paper (needs "active" and "passive"); "generic": the
        standard figures of each run (``<name>_trajectory.png``, ...); None: no figures.

    Returns
    -------
    list of Path
        The files written.
    """
    from trailersim.io import atomic_write_json

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:
        raise OutputExistsError(f"--out {out}: cannot create the folder ({exc}); choose another "
                                "path") from None
    paths = [res.to_csv(out / f"timeseries_{name}.csv") for name, res in results.items()]
    if figures == "paper":
        from trailersim.plotting import paper_figures

        paths += paper_figures(results["active"], results["passive"], out)
    elif figures == "generic":
        from trailersim.plotting import run_figures

        for name, res in results.items():
            paths += run_figures(res, out, prefix=name)
    paths.append(atomic_write_json(out / "metrics.json", metrics))
    return paths
