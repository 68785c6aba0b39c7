"""A run folder as a CommonRoad scenario file (``trailersim export RUN_DIR --format commonroad``).

CommonRoad (commonroad-io, ``pip install 'trailersim[commonroad]'``) is the common language of
motion-planning benchmarks. The export writes one scenario XML of the run's trajectory and its
site, read back by commonroad-io's own reader with the same numbers (to the last digit written,
17 decimals; tests/test_commonroad.py checks 1e-9):

- every vehicle of the folder (``trailersim run``: one; ``trailersim paper``: passive and
  active) is two dynamic obstacles of type ``truck``: the **tractor** (id ``100 i + 1`` for the
  i-th vehicle, i = 1, 2, … in the order of their names) whose state position is the tractor
  point P ``(x1, y1)`` and orientation φ, and the **trailer** (id ``100 i + 2``) whose position
  is the trailer point K ``(x2, y2)`` and orientation θ; each a rectangle of its body's outline
  (docs/swept_path.md §1) placed by ``origin_x_shift`` so that the state's position is P (or
  K), not the rectangle's centre. The tractor's velocity is v and its yaw rate ω1; the trailer's
  velocity is K's speed along its heading, ``v cos(φ − θ)`` (docs/model.md §2). Headings are
  the run's continuous angles, not wrapped;
- the states are sampled at ``rate`` Hz (the scenario's ``dt = 1 / rate``), interpolated
  linearly in the folder's time series (every 10th plant step, 100 Hz, and the run's final
  sample); when the run ended between two steps (a collision at 8.874 s, say) its final sample
  is the state of the next step, so the export ends where the run ended;
- the site's obstacles (docs/swept_path.md §3) are static obstacles with polygon shapes of their
  outer boundary (walls ``building``, keep-out zones ``constructionZone``, racks ``unknown``);
- the scenario id is ``ZAM_Trailersim-1`` (``ZAM``: CommonRoad's country code of artificial
  scenarios); the file's ``source`` attribute names the vehicles and their obstacle ids.

There is no planning problem and no solution file: a CommonRoad solution is a trajectory of one
of CommonRoad's vehicle models for a planning problem; the nearest, the kinematic single track
with an on-axle trailer (``KST``), has a steering angle that a differential-drive tractor has
not (docs/commonroad.md).
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np

from trailersim.errors import TrailersimError

__all__ = ["sample_run", "commonroad_scenario", "export_commonroad", "read_commonroad",
           "DEFAULT_RATE"]

#: Default sampling rate of the export [Hz] (CommonRoad scenarios are usually at 10 Hz).
DEFAULT_RATE = 10.0
#: Lowest sampling rate [Hz]: a state every 10 s (below, ``1e-300`` wrote ``timeStepSize =
#: 1e300``).
MIN_RATE = 0.1

_SITE_TYPES = {"wall": "BUILDING", "keep_out": "CONSTRUCTION_ZONE", "rack": "UNKNOWN"}
_SOURCE = re.compile(r"(\w+)=(\d+)/(\d+)")


class ExportError(TrailersimError, ValueError):
    """A run folder or an option the export cannot use."""


def sample_run(folder, rate: float = DEFAULT_RATE) -> dict[str, dict[str, np.ndarray]]:
    """The states of every vehicle of a run folder at ``rate`` Hz.

    Returns
    -------
    dict
        ``{name: {"t", "q" (N, 4), "trailer" (N, 2), "v", "w1"}}``: time [s], ``[x1, y1, φ,
        θ]`` [m, m, rad, rad], K [m], v [m/s], ω1 [rad/s], interpolated linearly in the folder's
        time series at ``t = k / rate``; the run's final sample is always the last state (at the
        first step not before it).
    """
    from trailersim.output.read import read_folder

    f = folder if hasattr(folder, "series") else read_folder(folder)
    if f.kind == "study":
        raise ExportError(f"{str(f.path)!r}: is a study folder; export one run of it "
                          "('trailersim run') or the paper's experiment")
    for name, sc in f.scenarios.items():
        n = sc.model.n_trailers
        if n != 1:
            raise ExportError(f"{str(f.path)!r}: is a run of a train ({name}: {n} carts); the "
                              "CommonRoad export writes a tractor and one trailer: read the "
                              "carts from its timeseries CSV (xK1, yK1, theta1, ...) instead")
    out = {}
    for name, s in sorted(f.series.items()):
        t = np.asarray(s["t"], dtype=float)
        # the series' sampling step (its last row, the run's final sample, may be nearer)
        step = float(np.min(np.diff(t[:-1] if t.size > 2 else t))) if t.size > 1 else 0.0
        if not (isinstance(rate, (int, float)) and np.isfinite(rate) and rate >= MIN_RATE) or (
                step > 0 and rate * step > 1 + 1e-9):
            most = f"{1 / step:g}" if step > 0 else "any"
            raise ExportError(f"--rate {rate!r} is invalid: give a rate in Hz of at least "
                              f"{MIN_RATE:g} (a state every {1 / MIN_RATE:g} s) and at most the "
                              f"time series' {most} Hz")
        ts = np.arange(int(np.floor(t[-1] * rate + 1e-9)) + 1) / rate
        at = ts
        if t[-1] - ts[-1] > 1e-9:  # the run ended between two steps (a collision, say): its
            ts = np.append(ts, ts.size / rate)  # final sample is the state of the next step
            at = np.append(at, t[-1])

        def col(key, at=at, t=t, s=s):
            return np.interp(at, t, np.asarray(s[key], dtype=float))

        out[name] = {"t": ts, "q": np.column_stack([col(k) for k in ("x1", "y1", "phi",
                                                                      "theta")]),
                     "trailer": np.column_stack([col("x2"), col("y2")]),
                     "v": col("v"), "w1": col("w1")}
    return out


def commonroad_scenario(folder, rate: float = DEFAULT_RATE):
    """The CommonRoad scenario (a ``commonroad.scenario.scenario.Scenario``) of a run folder
    and the sampled states it holds (:func:`sample_run`; the i-th vehicle's obstacles are
    ``100 i + 1`` and ``100 i + 2``)."""
    from commonroad.geometry.obstacle_shapes.polygon_obstacle_shape import PolygonObstacleShape
    from commonroad.geometry.obstacle_shapes.rect_obstacle_shape import RectObstacleShape
    from commonroad.prediction.prediction import TrajectoryPrediction
    from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType, StaticObstacle
    from commonroad.scenario.scenario import Scenario, ScenarioID
    from commonroad.scenario.state import CustomState, InitialState
    from commonroad.scenario.trajectory import Trajectory

    from trailersim.output.read import read_folder

    f = folder if hasattr(folder, "series") else read_folder(folder)
    runs = sample_run(f, rate)
    sc = Scenario(dt=1.0 / rate, scenario_id=ScenarioID(country_id="ZAM",
                                                         map_name="Trailersim", map_id=1))

    def obstacle(oid, shape, pos, ang, vel, yaw):
        init = InitialState(time_step=0, position=pos[0].copy(), orientation=float(ang[0]),
                            velocity=float(vel[0]), acceleration=0.0,
                            yaw_rate=float(yaw[0]) if yaw is not None else 0.0, slip_angle=0.0)
        extra = (lambda k: {"yaw_rate": float(yaw[k])}) if yaw is not None else (lambda k: {})
        states = [CustomState(time_step=k, position=pos[k].copy(), orientation=float(ang[k]),
                              velocity=float(vel[k]), **extra(k)) for k in range(1, len(ang))]
        prediction = TrajectoryPrediction(Trajectory(1, states), shape) if states else None
        return DynamicObstacle(oid, ObstacleType.TRUCK, shape, init, prediction)

    for i, (name, r) in enumerate(runs.items(), start=1):
        g = f.scenarios[name].vehicle_geometry
        q = r["q"]
        tractor = RectObstacleShape(width=g.tractor_width, length=g.tractor_front + g.tractor_rear,
                                    origin_x_shift=(g.tractor_rear - g.tractor_front) / 2)
        trailer = RectObstacleShape(width=g.trailer_width, length=g.trailer_front + g.trailer_rear,
                                    origin_x_shift=(g.trailer_rear - g.trailer_front) / 2)
        sc.add_objects(obstacle(100 * i + 1, tractor, q[:, :2], q[:, 2], r["v"], r["w1"]))
        sc.add_objects(obstacle(100 * i + 2, trailer, r["trailer"], q[:, 3],
                                r["v"] * np.cos(q[:, 2] - q[:, 3]), None))
    site = next(iter(f.scenarios.values())).site
    for k, ob in enumerate(site.obstacles if site is not None else (), start=1):
        shape = PolygonObstacleShape(vertices=tuple(tuple(map(float, p)) for p in ob.polygon))
        init = InitialState(time_step=0, position=np.zeros(2), orientation=0.0, velocity=0.0,
                            acceleration=0.0, yaw_rate=0.0, slip_angle=0.0)
        sc.add_objects(StaticObstacle(k, getattr(ObstacleType, _SITE_TYPES[ob.kind]), shape,
                                      init))
    return sc, runs


def export_commonroad(run_dir, out=None, rate: float = DEFAULT_RATE) -> Path:
    """Write the CommonRoad scenario XML of ``run_dir`` to ``out`` (default
    ``RUN_DIR/commonroad.xml``), atomically; returns its path."""
    from commonroad.common.file_writer import (
        CommonRoadFileWriter,
        FileFormat,
        OverwriteExistingFile,
    )
    from commonroad.planning.planning_problem import PlanningProblemSet

    from trailersim._atomic import atomic_write_bytes

    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "commonroad.xml"
    sc, runs = commonroad_scenario(run_dir, rate)
    source = "trailersim export; vehicles (tractor/trailer ids): " + ", ".join(
        f"{name}={100 * i + 1}/{100 * i + 2}" for i, name in enumerate(runs, start=1))
    writer = CommonRoadFileWriter(sc, PlanningProblemSet(), author="trailersim",
                                  affiliation="", source=source, tags=set(),
                                  decimal_precision=17, file_format=FileFormat.XML)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "scenario.xml")
        writer.write_to_file(path, OverwriteExistingFile.ALWAYS)
        data = Path(path).read_bytes()
    return atomic_write_bytes(out, data)


def read_commonroad(path) -> dict[str, dict[str, np.ndarray]]:
    """Read an exported file back with commonroad-io: ``{name: {"t", "q", "trailer", "v",
    "w1"}}`` as :func:`sample_run` gives them (and ``"site"``: the static obstacles' vertices,
    by id)."""
    from commonroad.common.file_reader import CommonRoadFileReader

    sc, _ = CommonRoadFileReader(str(path)).open()
    source = sc.file_information.source or ""
    out: dict = {}
    for name, tid, kid in _SOURCE.findall(source.split(":", 1)[-1]):
        tractor, trailer = sc.obstacle_by_id(int(tid)), sc.obstacle_by_id(int(kid))
        ts_, tk = _states(tractor), _states(trailer)
        n = len(ts_)
        out[name] = {
            "t": np.arange(n) * sc.dt,
            "q": np.array([[*s.position, s.orientation, k.orientation] for s, k in zip(ts_, tk)]),
            "trailer": np.array([k.position for k in tk]),
            "v": np.array([s.velocity for s in ts_]),
            "w1": np.array([s.yaw_rate for s in ts_]),
        }
    out["site"] = {o.obstacle_id: np.array(o.obstacle_shape.vertices)
                   for o in sc.static_obstacles}
    return out


def _states(obstacle) -> list:
    traj = obstacle.prediction.trajectory.state_list if obstacle.prediction is not None else []
    return [obstacle.initial_state, *traj]
