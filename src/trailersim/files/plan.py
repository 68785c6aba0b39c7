"""Plan files: a scenario file with a ``[plan]`` table, read into the scenario and the request.

::

    vehicle = "active"

    [plan]
    start = [0.5, 0.4, 0.0]          # P [m] and the tractor heading [rad]
    goal = [1.5, -0.7, 1.5707963]
    start_hitch = 0.0                # optional, phi - theta [rad]
    goal_hitch = 0.0                 # optional
    goal_tolerance = [0.02, 0.035]   # [m, rad], optional
    time_limit = 10.0                # [s], optional
    smooth = false                   # optional: smooth the route found (CasADi)

    [plan.settings]                  # optional: any field of PlannerSettings
    min_radius = 0.4

    [site]
    ...

The rest of the file is an ordinary scenario file (docs/scenarios.md): the vehicle, its
geometry, the site, the controller's settings. Every problem is one line naming the file, the
key, the value and what is expected (:class:`~trailersim.errors.ScenarioFileError`).
"""

from __future__ import annotations

import dataclasses
import difflib
from pathlib import Path as FsPath

from trailersim.errors import ScenarioFileError, SettingsError
from trailersim.files.inputs import read_toml
from trailersim.files.scenario import scenario_from_dict
from trailersim.planning import PlannerSettings

__all__ = ["load_plan_file", "plan_request", "PLAN_KEYS"]

#: The keys of the ``[plan]`` table.
PLAN_KEYS = ("start", "goal", "start_hitch", "goal_hitch", "goal_tolerance", "time_limit",
             "smooth", "settings")


def _unknown(source: str, where: str, key: str, known) -> ScenarioFileError:
    close = difflib.get_close_matches(key, known, n=1)
    hint = f"; did you mean {close[0]!r}" if close else ""
    return ScenarioFileError(f"{source}: {where}.{key}: unknown key (expected one of "
                             f"{', '.join(known)}{hint})")


def plan_request(table, source: str = "<dict>") -> dict:
    """The keyword arguments of :func:`trailersim.planning.plan` from a ``[plan]`` table (the
    values are checked by ``plan`` itself, before any search; the keys and the settings here).
    """
    if not isinstance(table, dict):
        raise ScenarioFileError(f"{source}: plan: not a table (got {table!r:.60}; expected "
                                "[plan] with start and goal)")
    for key in table:
        if key not in PLAN_KEYS:
            raise _unknown(source, "plan", key, PLAN_KEYS)
    for key in ("start", "goal"):
        if key not in table:
            raise ScenarioFileError(f"{source}: plan.{key}: missing (expected [x, y, phi]: P "
                                    "[m] and the tractor heading [rad])")
    out = {k: v for k, v in table.items() if k != "settings"}
    settings = table.get("settings")
    if settings is not None:
        if not isinstance(settings, dict):
            raise ScenarioFileError(f"{source}: plan.settings: not a table (got "
                                    f"{settings!r:.60})")
        names = [f.name for f in dataclasses.fields(PlannerSettings)]
        for key in settings:
            if key not in names:
                raise _unknown(source, "plan.settings", key, names)
        values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in settings.items()}
        try:
            out["settings"] = PlannerSettings(**values)
        except SettingsError as exc:
            raise ScenarioFileError(f"{source}: plan.settings: {exc}") from None
    return out


def load_plan_file(path):
    """Read a plan file: ``(scenario, request)``, ``request`` the keyword arguments of
    :func:`trailersim.planning.plan` besides the scenario.

    Raises
    ------
    ScenarioFileError
    """
    path = FsPath(path)
    data = read_toml(path)
    if "plan" not in data:
        raise ScenarioFileError(f"{path}: plan: missing (expected a [plan] table with start and "
                                "goal, docs/planning.md)")
    request = plan_request(data.pop("plan"), str(path))
    scenario = scenario_from_dict(data, source=str(path), base_dir=path.parent)
    return scenario, request
