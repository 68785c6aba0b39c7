"""The file boundary: scenario and study files (TOML, waypoint CSV) in, checked objects out.

- :mod:`trailersim.files.inputs`: reading bytes from disk (TOML, waypoint CSV);
- :mod:`trailersim.files.schema`: the value-type language and the pydantic models generated from
  the dataclasses;
- :mod:`trailersim.files.scenario`: scenario files ↔ :class:`~trailersim.Scenario`.

Study files are read by :mod:`trailersim.batch.study_file` (they build batch objects; the file
layer knows nothing of studies).

Format: ``docs/scenarios.md``.
"""

from __future__ import annotations

from trailersim.errors import ScenarioFileError
from trailersim.files.inputs import (
    MAX_INPUT_BYTES,
    MAX_NESTING,
    MAX_SITE_FILE_BYTES,
    loads_json,
    loads_toml,
    read_toml,
    read_waypoints_csv,
)
from trailersim.files.scenario import (
    canonical_json,
    check_self_contained,
    dump_scenario,
    dumps_scenario,
    dumps_site_geojson,
    load_scenario,
    load_scenario_dict,
    loads_scenario_dict,
    scenario_from_dict,
    scenario_id,
    scenario_to_dict,
)
from trailersim.files.schema import DISTURBANCE_KINDS, PATH_KINDS

__all__ = [
    "ScenarioFileError",
    "read_toml",
    "loads_toml",
    "loads_json",
    "read_waypoints_csv",
    "MAX_INPUT_BYTES",
    "MAX_NESTING",
    "MAX_SITE_FILE_BYTES",
    "PATH_KINDS",
    "DISTURBANCE_KINDS",
    "load_scenario",
    "load_scenario_dict",
    "loads_scenario_dict",
    "check_self_contained",
    "scenario_from_dict",
    "scenario_to_dict",
    "dump_scenario",
    "dumps_scenario",
    "dumps_site_geojson",
    "canonical_json",
    "scenario_id",
]
