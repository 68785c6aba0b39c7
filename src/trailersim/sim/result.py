"""The result of one closed-loop run: generic time series, the controller's own records, status."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

__all__ = ["SimulationResult", "Status", "CONTROLLER_RECORDS"]


class Status:
    """How a run ended (``SimulationResult.status``)."""

    OK = "ok"
    DIVERGED = "diverged"  # P left its reference by more than divergence_bound
    NAN = "nan"  # the state became NaN/inf
    SOLVER_FAILED = "solver_failed"  # the QP failed longer than the fallback bridges
    CONTROLLER_FAILED = "controller_failed"  # the controller raised or returned a bad command
    INTERRUPTED = "interrupted"  # Ctrl-C
    JACKKNIFED = "jackknifed"  # the hitch angle |φ − θ| passed Scenario.jackknife_angle
    COLLISION = "collision"  # a body overlapped an obstacle of Scenario.site (sim/collision.py)
    ALL = (OK, DIVERGED, NAN, SOLVER_FAILED, CONTROLLER_FAILED, INTERRUPTED, JACKKNIFED,
           COLLISION)

    @staticmethod
    def explain(status: str, t: float, divergence_bound: float = 0.0) -> str:
        """The message of a run that ended with ``status`` at time ``t`` (both engines)."""
        if status == Status.NAN:
            return f"the state became NaN/inf at t = {t:.3f} s"
        if status == Status.DIVERGED:
            return (f"P left its reference by more than divergence_bound = {divergence_bound} m "
                    f"at t = {t:.3f} s")
        if status == Status.INTERRUPTED:
            return f"interrupted by the user; the result holds the run up to t = {t:.3f} s"
        if status == Status.JACKKNIFED:
            return f"jackknifed: the hitch angle |φ − θ| passed jackknife_angle at t = {t:.3f} s"
        if status == Status.COLLISION:
            return f"collision at t = {t:.3f} s: a body overlapped an obstacle of the site"
        return "completed"


#: Plant steps between two rows of a time-series CSV (:meth:`SimulationResult.to_csv`; the run's
#: final sample is a row too).
CSV_EVERY = 10

#: Records of the paper's controller (Cascade of MPCPosture and SlidingModeTorque) that the result
#: exposes as attributes, read from ``result.info``: per plant step ``uc`` (desired velocities),
#: ``ubar`` (held MPC output), ``surface`` (sliding surfaces); per MPC step ``t_mpc``, ``dubar`` and
#: the QP statistics.
CONTROLLER_RECORDS = ("uc", "ubar", "surface", "t_mpc", "dubar", "qp_ok", "qp_status",
                      "qp_iterations", "qp_solve_time", "qp_slack", "qp_fallback")


@dataclass
class SimulationResult:
    """Time series of one closed-loop run (every plant step), with names and units.

    Attributes
    ----------
    scenario : Scenario
    status : str
        ``"ok"``, or why the run ended early (:class:`Status`): ``"diverged"``, ``"nan"``,
        ``"solver_failed"``, ``"controller_failed"``, ``"interrupted"``, ``"jackknifed"`` (the
        hitch angle passed ``scenario.jackknife_angle``; the last sample is the first beyond it),
        ``"collision"`` (a body overlapped an obstacle of ``scenario.site``; the last sample is
        the first overlapping one, the message names time, outline, obstacle and place).
    message : str
        Human-readable explanation of the status.
    t : ndarray, shape (N,)
        Time [s].
    q : ndarray, shape (N, n_q)
        Configuration ``[x1, y1, phi, theta]`` [m, m, rad, rad] (angles continuous); a train's
        ``[x1, y1, phi, theta1 … thetaN]`` (:meth:`trailer_points`, :meth:`hitch_angles`).
    u : ndarray, shape (N, n_u)
        Velocities ``[v, w1(, w2)]`` [m/s, rad/s(, rad/s)]; n_u = 3 active, 2 passive.
    q_ref : ndarray, shape (N, n_q)
        Reference ``[xr, yr, phir, thetar]`` (a train: every cart's heading).
    u_ref : ndarray, shape (N, n_trailers + 2)
        Reference velocities ``[vr, w1r, w2r]`` (a train: every cart's rate).
    trailer : ndarray, shape (N, 2)
        The trailer point K ``[x2, y2]`` [m] (a train: the last cart's, K_N).
    trailer_ref : ndarray, shape (N, 2)
        The reference trailer point K_r ``[x2r, y2r]`` [m].
    qe : ndarray, shape (N, n_q)
        Posture error (eq. 17) ``[ex, ey, ephi, etheta]`` in the reference frame, angles wrapped.
    tau : ndarray, shape (N, n_tau)
        Applied torques ``[tau_r, tau_l(, tau_m)]`` [N m] (after the actuator's limits).
    tau_d : ndarray, shape (N, 3)
        Disturbance as the active vehicle's generalised force (the plant receives its projection
        onto the model's coordinates).
    info : dict of ndarray
        The controller's own records (``controller.info()``). For the paper's controller:
        ``uc``, ``ubar``, ``surface`` (N rows), ``t_mpc``, ``dubar``, ``qp_ok``, ``qp_status``,
        ``qp_iterations``, ``qp_solve_time``, ``qp_slack``, ``qp_fallback`` (one row per MPC
        step); these are also attributes of the result (``result.ubar``).
    engine : str
        The engine that ran: ``"fast"`` (compiled kernels) or ``"reference"`` (the generic,
        readable loop).
    controller : str
        Which controller ran.
    compute_time : float
        Wall time of the loop [s].
    """

    scenario: object
    status: str
    message: str
    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    q_ref: np.ndarray
    u_ref: np.ndarray
    trailer: np.ndarray
    trailer_ref: np.ndarray
    qe: np.ndarray
    tau: np.ndarray
    tau_d: np.ndarray
    info: dict = field(default_factory=dict)
    engine: str = "reference"
    controller: str = ""
    compute_time: float = 0.0
    _natural: np.ndarray | None = field(default=None, repr=False, compare=False)
    # a train's every K_r,i (samples, N, 2), kept from the run's reference (None: one trailer,
    # or planned again on first use)
    _trailer_refs: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __getattr__(self, name: str):
        # the paper controller's records, kept in ``info``; only called when normal lookup fails
        if name in CONTROLLER_RECORDS:
            info = self.__dict__.get("info", {})
            if name in info:
                return info[name]
            raise AttributeError(
                f"this run's controller ({self.__dict__.get('controller', '?')}) records no "
                f"{name!r}; its records are result.info: {sorted(info)}")
        raise AttributeError(f"'SimulationResult' object has no attribute {name!r}")

    @property
    def model(self):
        """The plant's vehicle model."""
        return self.scenario.model

    @property
    def vehicle(self) -> str:
        """The vehicle's name."""
        return self.scenario.vehicle_name

    @property
    def natural_theta(self) -> np.ndarray:
        """Heading of the trailer a passive hitch would drag behind a tractor following P_r
        exactly (the passive trailer's natural reference, docs/model.md §10.5), starting at
        θr(0); computed on first use."""
        if self._natural is None:
            from trailersim.model.compiled import natural_trailer

            self._natural = natural_trailer(
                np.ascontiguousarray(self.t), np.ascontiguousarray(self.q_ref[:, 2]),
                np.ascontiguousarray(self.u_ref[:, 0]), float(self.q_ref[0, 3]),
                float(self.scenario.params.d))
        return self._natural

    @property
    def natural_trailer(self) -> np.ndarray:
        """Axle point of the natural reference, shape (N, 2) [m]."""
        th = self.natural_theta
        return self.q_ref[:, :2] - self.scenario.params.d * np.column_stack([np.cos(th),
                                                                              np.sin(th)])

    @property
    def ok(self) -> bool:
        """True when the run completed."""
        return self.status == Status.OK

    def metrics(self, **kwargs) -> dict:
        """The error indices and further measures
        (:func:`trailersim.analysis.metrics.compute_metrics`)."""
        from trailersim.analysis.metrics import compute_metrics

        return compute_metrics(self, **kwargs)

    def swept_path(self, **kwargs):
        """The swept-path analysis of the run (:func:`trailersim.analysis.swept.swept_path`)."""
        from trailersim.analysis.swept import swept_path

        return swept_path(self, **kwargs)

    def trailer_points(self) -> np.ndarray:
        """Every trailer's axle midpoint K_1 … K_N at every sample, shape (samples, N, 2) [m]
        (for one trailer, ``trailer[:, None]``)."""
        return self.model.trailer_points(self.q)

    def trailer_ref_points(self) -> np.ndarray:
        """Every cart's reference trailer point, shape (samples, N, 2) [m] (the planner's
        K_r,i: :class:`~trailersim.reference.train.TrainReference`)."""
        if self.model.n_trailers == 1:
            return self.trailer_ref[:, None]
        if self._trailer_refs is None:
            self._trailer_refs = self.scenario.make_reference().at(self.t).points
        return self._trailer_refs

    def hitch_angles(self) -> np.ndarray:
        """Every hitch angle φ − θ1, θ1 − θ2, … at every sample, shape (samples, N) [rad]."""
        return self.model.hitch_angles(self.q)

    def columns(self) -> dict[str, tuple[np.ndarray, str]]:
        """Named columns with units, for export: ``{name: (array (N,), unit)}``. A train's
        trailer columns ``x2, y2`` are its last cart's; every cart's K_i is ``xK{i}, yK{i}``."""
        model = self.model
        names_u = list(model.input_names)
        units_u = ["m/s"] + ["rad/s"] * (len(names_u) - 1)
        cols: dict[str, tuple[np.ndarray, str]] = {"t": (self.t, "s")}
        nq = self.q.shape[1]
        q_units = ["m", "m"] + ["rad"] * (nq - 2)
        for i, (n, un) in enumerate(zip(model.q_names, q_units)):
            cols[n] = (self.q[:, i], un)
        heads = ["theta"] if nq == 4 else [f"theta{i}" for i in range(1, nq - 2)]
        for i, (n, un) in enumerate(zip(["xr", "yr", "phir", *(h + "r" for h in heads)],
                                        q_units)):
            cols[n] = (self.q_ref[:, i], un)
        cols["x2"], cols["y2"] = (self.trailer[:, 0], "m"), (self.trailer[:, 1], "m")
        cols["x2r"], cols["y2r"] = (self.trailer_ref[:, 0], "m"), (self.trailer_ref[:, 1], "m")
        if model.n_trailers > 1:
            K = self.trailer_points()
            for i in range(K.shape[1]):
                cols[f"xK{i + 1}"], cols[f"yK{i + 1}"] = (K[:, i, 0], "m"), (K[:, i, 1], "m")
        for i, n in enumerate(["ex", "ey", "ephi", *("e" + h for h in heads)][: self.qe.shape[1]]):
            cols[n] = (self.qe[:, i], "m" if i < 2 else "rad")
        for i, (n, un) in enumerate(zip(names_u, units_u)):
            cols[n] = (self.u[:, i], un)
        ref_u = ["vr", *(f"w{i}r" for i in range(1, self.u_ref.shape[1]))]
        for i, (n, un) in enumerate(zip(ref_u, ["m/s"] + ["rad/s"] * (len(ref_u) - 1))):
            cols[n] = (self.u_ref[:, i], un)
        n_rows = self.t.size
        for key, fmt in (("uc", "{}c"), ("ubar", "ubar_{}")):
            rec = self.info.get(key)
            if rec is not None and rec.shape == (n_rows, len(names_u)):
                for i, (n, un) in enumerate(zip(names_u, units_u)):
                    cols[fmt.format(n)] = (rec[:, i], un)
        for i, n in enumerate(model.torque_names):
            cols[n] = (self.tau[:, i], "N m")
        for i in range(self.tau_d.shape[1]):
            cols[f"tau_d{i + 1}"] = (self.tau_d[:, i], "N m")
        if not model.steered_trailer and model.n_trailers == 1:
            cols["theta_natural"] = (self.natural_theta, "rad")
        return cols

    def to_csv(self, path, every: int = CSV_EVERY) -> FsPath:
        """Write the time series as CSV (every ``every``-th plant step, and always the run's
        final sample, e.g. the colliding one; header ``name [unit]``).

        The file is written atomically (a temporary file, then a rename).
        """
        import io

        from trailersim._atomic import atomic_write_text

        cols = self.columns()
        header = ",".join(f"{n} [{u}]" for n, (_, u) in cols.items())
        data = np.column_stack([a for a, _ in cols.values()])
        rows = np.arange(0, len(data), every)
        if rows.size and rows[-1] != len(data) - 1:  # the final sample: where the run ended
            rows = np.append(rows, len(data) - 1)
        data = data[rows]
        buf = io.StringIO()
        np.savetxt(buf, data, delimiter=",", header=header, comments="", fmt="%.9g")
        return atomic_write_text(path, buf.getvalue())

    def plot(self, kind: str = "trajectory", ax=None):
        """Plot via :mod:`trailersim.plotting` (``kind``: trajectory, errors, velocities, hitch,
        torques). Returns the figure."""
        from trailersim import plotting

        return plotting.plot_result(self, kind=kind, ax=ax)
