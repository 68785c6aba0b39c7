"""The closed loop of Fig. 4: reference → MPC posture controller → SMC torque controller → vehicle.

:func:`simulate` runs a :class:`Scenario` and returns a :class:`SimulationResult`. The loop is
multi-rate:

- every ``T`` (0.1 s) the MPC measures the posture error ``qe`` (eq. 17) and updates ``ū``, held
  between samples (zero-order hold);
- every plant step ``h`` (1 ms) the desired velocities ``uc`` (eq. 29) are formed from the held
  ``ū`` and the current reference, the SMC computes the torque (eq. 33), the disturbance is
  sampled, and the plant ``M̄ u̇ + C̄ u + τd = N̄ τ``, ``q̇ = S u`` advances one RK4 step with
  torque and disturbance held over the step.

A numerical failure (a NaN state, a position error beyond ``divergence_bound``, the QP solver
failing for longer than the fallback can bridge) ends the run: the result keeps everything up to
that instant and says why in ``status`` and ``message``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

from trailersim._validate import checked_replace
from trailersim.control.mpc import MPCController, MPCSettings, desired_velocities
from trailersim.control.smc import SMCController, SMCSettings
from trailersim.disturbance import Disturbance, PaperDisturbance
from trailersim.errors import SettingsError
from trailersim.faults import Faults
from trailersim.params import VehicleParams
from trailersim.paths import Lotus, Path
from trailersim.reference import ReferenceTrajectory
from trailersim.vehicle import ActiveVehicle, PassiveVehicle, rk4_step

__all__ = ["Scenario", "SimulationResult", "simulate", "wrap_angle", "PAPER_INITIAL_ERROR"]

#: qe(0) of Section 6, in the reference frame (SPEC §9): [ex, ey, ephi, etheta] [m, m, rad, rad].
PAPER_INITIAL_ERROR = (-0.4, -0.2, math.pi / 5, math.pi / 20)

#: Longest run, in plant steps (every step is recorded: about 200 bytes each).
MAX_SAMPLES = 2e7

VEHICLES = ("active", "passive")
PLANNERS = ("paper", "exact")
INITIAL_VELOCITIES = ("reference", "rest")


def wrap_angle(a):
    """Wrap an angle (or array of angles) to (−π, π]."""
    if isinstance(a, float):
        w = (a + math.pi) % (2 * math.pi) - math.pi
        return math.pi if w == -math.pi else w
    w = np.remainder(np.asarray(a, dtype=float) + math.pi, 2 * math.pi) - math.pi
    w = np.where(w == -math.pi, math.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def _number(name: str, value, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SettingsError(f"Scenario.{name} = {value!r} is invalid: must be a number")
    shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
    try:
        value = float(value)
    except OverflowError:  # an int beyond the float range
        value = math.inf
    if not math.isfinite(value) or (positive and value <= 0) or (nonneg and value < 0):
        cond = " > 0" if positive else (" >= 0" if nonneg else "")
        raise SettingsError(f"Scenario.{name} = {shown} is invalid: must be a finite number{cond}")
    return value


def _choice(name: str, value, options: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in options:
        raise SettingsError(f"Scenario.{name} = {value!r} is invalid: choose one of {options}")


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs; immutable.

    Attributes
    ----------
    vehicle : {"active", "passive"}
        Active articulation (steering motor at the hitch, mecanum trailer wheels) or the
        traditional passive trailer.
    params : VehicleParams
        The plant's parameters (the controller uses the same unless ``model_params`` is given).
    path : Path
        Path of the tractor point P as a function of time (default: the lotus, eq. 46).
    planner : {"paper", "exact"}
        Reference planner: eq. 14, or the exact same-path planner.
    duration : float
        Simulated time [s] (paper: 80); at least one MPC sample, and rounded down to a whole
        number of MPC samples (``mpc.T``).
    initial_error : tuple of 4 floats
        ``qe(0) = [ex, ey, ephi, etheta]`` in the reference frame [m, m, rad, rad]
        (paper: [−0.4, −0.2, π/5, π/20]).
    initial_velocity : {"reference", "rest"}
        ``u(0)``: the reference velocities at t = 0, or zero (SPEC §10.6).
    mpc : MPCSettings
        Posture controller settings (paper defaults).
    smc : SMCSettings
        Torque controller settings (paper defaults, disturbance unknown).
    disturbance : Disturbance
        The disturbance ``τd(t)`` (default: eq. 47).
    seed : int
        Seed of every random draw of the run (disturbance noise).
    plant_step : float
        Step of the plant integrator and rate of the SMC [s] (default 1 ms); ``mpc.T`` must be an
        integer multiple of it.
    divergence_bound : float
        The run stops as diverged when the distance of P from its reference exceeds this [m].
    model_params : VehicleParams or None
        The controller's model of the vehicle, if different from the plant (model mismatch).
    faults : Faults
        Faults to inject (sensor noise and delay, actuator limits, model scaling, QP failures);
        none by default.
    """

    vehicle: str = "active"
    params: VehicleParams = field(default_factory=VehicleParams.paper)
    path: Path = field(default_factory=Lotus)
    planner: str = "paper"
    duration: float = 80.0
    initial_error: tuple[float, ...] = PAPER_INITIAL_ERROR
    initial_velocity: str = "reference"
    mpc: MPCSettings = field(default_factory=MPCSettings)
    smc: SMCSettings = field(default_factory=SMCSettings)
    disturbance: Disturbance = field(default_factory=PaperDisturbance)
    seed: int = 0
    plant_step: float = 1e-3
    divergence_bound: float = 5.0
    model_params: VehicleParams | None = None
    faults: Faults = field(default_factory=Faults)

    def __post_init__(self) -> None:
        if not isinstance(self.faults, Faults):
            raise SettingsError(f"Scenario.faults = {self.faults!r} is invalid: must be Faults")
        _choice("vehicle", self.vehicle, VEHICLES)
        _choice("planner", self.planner, PLANNERS)
        _choice("initial_velocity", self.initial_velocity, INITIAL_VELOCITIES)
        if not isinstance(self.params, VehicleParams):
            raise SettingsError(
                f"Scenario.params = {self.params!r} is invalid: must be a VehicleParams"
            )
        if self.model_params is not None and not isinstance(self.model_params, VehicleParams):
            raise SettingsError(
                f"Scenario.model_params = {self.model_params!r} is invalid: must be None or a "
                "VehicleParams"
            )
        if not isinstance(self.mpc, MPCSettings):
            raise SettingsError(f"Scenario.mpc = {self.mpc!r} is invalid: must be MPCSettings")
        if not isinstance(self.smc, SMCSettings):
            raise SettingsError(f"Scenario.smc = {self.smc!r} is invalid: must be SMCSettings")
        if not isinstance(self.disturbance, Disturbance):
            raise SettingsError(
                f"Scenario.disturbance = {self.disturbance!r} is invalid: must be a Disturbance"
            )
        if not hasattr(self.path, "evaluate"):
            raise SettingsError(
                f"Scenario.path = {self.path!r} is invalid: must be a trailersim.paths path"
            )
        object.__setattr__(self, "duration", _number("duration", self.duration, positive=True))
        h = _number("plant_step", self.plant_step, positive=True)
        object.__setattr__(self, "plant_step", h)
        if self.duration < self.mpc.T:
            raise SettingsError(
                f"Scenario.duration = {self.duration:g} s is invalid: it must be at least one "
                f"MPC sample (mpc.T = {self.mpc.T:g} s)"
            )
        samples = self.duration / h
        if samples > MAX_SAMPLES:
            raise SettingsError(
                f"Scenario.duration = {self.duration:g} s is too long for plant_step = {h:g} s: "
                f"{samples:.3g} samples exceed the limit of {MAX_SAMPLES:.0e} (every sample is "
                "recorded); shorten the run or split it"
            )
        ratio = self.mpc.T / h
        if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 * ratio or (
            round(ratio) < 1
        ):
            raise SettingsError(
                f"Scenario.plant_step = {h} is invalid: the MPC sample time T = {self.mpc.T} s "
                "must be an integer multiple of it (e.g. 1e-3 or 5e-4)"
            )
        object.__setattr__(
            self, "divergence_bound", _number("divergence_bound", self.divergence_bound,
                                              positive=True)
        )
        e0 = self.initial_error
        try:
            bad = isinstance(e0, (str, bytes)) or np.ndim(e0) != 1 or len(e0) != 4
        except (TypeError, ValueError):  # no length, or a ragged nesting
            bad = True
        if not bad:
            bad = any(isinstance(x, (bool, np.bool_)) or not isinstance(
                x, (int, float, np.integer, np.floating)) for x in e0)
        if not bad:
            try:
                e0 = tuple(float(x) for x in e0)
            except OverflowError:
                bad = True
        if bad or not all(math.isfinite(x) for x in e0):
            raise SettingsError(
                f"Scenario.initial_error = {self.initial_error!r} is invalid: give 4 finite "
                "numbers [ex, ey, ephi, etheta] (m, m, rad, rad)"
            )
        object.__setattr__(self, "initial_error", e0)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or (
            self.seed < 0
        ):
            raise SettingsError(
                f"Scenario.seed = {self.seed!r} is invalid: must be an integer >= 0"
            )

    @classmethod
    def paper(cls, vehicle: str = "active", **changes) -> Scenario:
        """The experiment of Section 6: lotus path, qe(0) = [−0.4, −0.2, π/5, π/20], 80 s,
        eq. 47's disturbance, the paper's MPC and SMC settings (disturbance unknown to the SMC
        unless ``smc=SMCSettings(known_disturbance=True)``)."""
        return cls(vehicle=vehicle).replace(**changes) if changes else cls(vehicle=vehicle)

    def replace(self, **changes) -> Scenario:
        """A modified copy (validated); unknown fields are refused."""
        return checked_replace(self, changes)

    def make_vehicle(self, params: VehicleParams | None = None):
        """The vehicle model of this scenario's kind with ``params`` (default: the plant's)."""
        cls = ActiveVehicle if self.vehicle == "active" else PassiveVehicle
        return cls(params if params is not None else self.params)

    def controller_params(self) -> VehicleParams:
        """The parameters of the controller's model: ``model_params`` (or the plant's), with the
        masses and inertias scaled by ``faults.model_mass_scale``."""
        base = self.model_params if self.model_params is not None else self.params
        return self.faults.model_params(base)

    def make_reference(self) -> ReferenceTrajectory:
        """The reference trajectory of this scenario (validated over the run, plus the MPC's
        look-ahead when the hitch-angle limit needs future reference values)."""
        horizon = self.duration
        if self.mpc.hitch_angle_limit is not None:
            horizon += self.mpc.Np * self.mpc.T
        return ReferenceTrajectory(self.path, self.params, planner=self.planner, duration=horizon)


@dataclass
class SimulationResult:
    """Time series of one closed-loop run (every plant step), with names and units.

    Attributes
    ----------
    scenario : Scenario
    status : str
        "ok", or why the run ended early: "diverged", "nan", "solver_failed", "interrupted".
    message : str
        Human-readable explanation of the status.
    t : ndarray, shape (N,)
        Time [s].
    q : ndarray, shape (N, 4)
        Configuration ``[x1, y1, phi, theta]`` [m, m, rad, rad] (angles continuous).
    u : ndarray, shape (N, m)
        Velocities ``[v, w1(, w2)]`` [m/s, rad/s(, rad/s)]; m = 3 active, 2 passive.
    q_ref : ndarray, shape (N, 4)
        Reference ``[xr, yr, phir, thetar]``.
    u_ref : ndarray, shape (N, 3)
        Reference velocities ``[vr, w1r, w2r]``.
    trailer : ndarray, shape (N, 2)
        The trailer point K ``[x2, y2]`` [m].
    trailer_ref : ndarray, shape (N, 2)
        The reference trailer point K_r ``[x2r, y2r]`` [m].
    qe : ndarray, shape (N, 4)
        Posture error (eq. 17) ``[ex, ey, ephi, etheta]`` in the reference frame, angles wrapped.
    uc : ndarray, shape (N, m)
        Desired velocities of eq. 29.
    ubar : ndarray, shape (N, m)
        The held MPC output ū.
    dubar : ndarray, shape (K, m)
        The MPC moves Δū, one per MPC step.
    tau : ndarray, shape (N, m)
        Torques ``[tau_r, tau_l(, tau_m)]`` [N m].
    tau_d : ndarray, shape (N, 3)
        Disturbance as the active vehicle's generalised force (for the passive vehicle the plant
        receives its projection).
    surface : ndarray, shape (N, m)
        Sliding surfaces s of the SMC.
    natural_theta : ndarray, shape (N,)
        Heading of the trailer a passive hitch would drag behind a tractor following P_r exactly
        (the passive trailer's natural reference, SPEC §10.5), starting at θr(0).
    natural_trailer : ndarray, shape (N, 2)
        Its axle point.
    t_mpc : ndarray, shape (K,)
        Times of the MPC steps [s].
    qp_ok, qp_status, qp_iterations, qp_solve_time, qp_slack, qp_fallback : ndarray, shape (K,)
        Per MPC step: solved, solver flag, iterations, build+solve wall time [s], slack ε, and the
        fallback used ("" when solved).
    compute_time : float
        Wall time of the loop [s].
    """

    scenario: Scenario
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
    uc: np.ndarray
    ubar: np.ndarray
    dubar: np.ndarray
    tau: np.ndarray
    tau_d: np.ndarray
    surface: np.ndarray
    t_mpc: np.ndarray
    qp_ok: np.ndarray
    qp_status: np.ndarray
    qp_iterations: np.ndarray
    qp_solve_time: np.ndarray
    qp_slack: np.ndarray
    qp_fallback: np.ndarray
    compute_time: float = 0.0
    _natural: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def natural_theta(self) -> np.ndarray:
        """Heading of the passive trailer's natural reference (computed on first use)."""
        if self._natural is None:
            self._natural = _natural_trailer(self.t, self.q_ref, self.u_ref,
                                             float(self.q_ref[0, 3]), self.scenario.params.d)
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
        return self.status == "ok"

    @property
    def vehicle(self) -> str:
        return self.scenario.vehicle

    def metrics(self, **kwargs) -> dict:
        """The error indices and further measures (:func:`trailersim.metrics.compute_metrics`)."""
        from trailersim.metrics import compute_metrics

        return compute_metrics(self, **kwargs)

    def columns(self) -> dict[str, tuple[np.ndarray, str]]:
        """Named columns with units, for export: ``{name: (array (N,), unit)}``."""
        m = self.u.shape[1]
        names_u = ["v", "w1", "w2"][:m]
        units_u = ["m/s", "rad/s", "rad/s"][:m]
        names_tau = ["tau_r", "tau_l", "tau_m"][:m]
        cols: dict[str, tuple[np.ndarray, str]] = {"t": (self.t, "s")}
        for i, (n, un) in enumerate(zip(["x1", "y1", "phi", "theta"], ["m", "m", "rad", "rad"])):
            cols[n] = (self.q[:, i], un)
        for i, (n, un) in enumerate(zip(["xr", "yr", "phir", "thetar"], ["m", "m", "rad", "rad"])):
            cols[n] = (self.q_ref[:, i], un)
        cols["x2"], cols["y2"] = (self.trailer[:, 0], "m"), (self.trailer[:, 1], "m")
        cols["x2r"], cols["y2r"] = (self.trailer_ref[:, 0], "m"), (self.trailer_ref[:, 1], "m")
        for i, n in enumerate(["ex", "ey", "ephi", "etheta"]):
            cols[n] = (self.qe[:, i], "m" if i < 2 else "rad")
        for i, (n, un) in enumerate(zip(names_u, units_u)):
            cols[n] = (self.u[:, i], un)
        for i, (n, un) in enumerate(zip(["vr", "w1r", "w2r"], ["m/s", "rad/s", "rad/s"])):
            cols[n] = (self.u_ref[:, i], un)
        for i, (n, un) in enumerate(zip(names_u, units_u)):
            cols[n + "c"] = (self.uc[:, i], un)
        for i, (n, un) in enumerate(zip(names_u, units_u)):
            cols["ubar_" + n] = (self.ubar[:, i], un)
        for i, n in enumerate(names_tau):
            cols[n] = (self.tau[:, i], "N m")
        for i in range(3):
            cols[f"tau_d{i + 1}"] = (self.tau_d[:, i], "N m")
        if self.vehicle == "passive":
            cols["theta_natural"] = (self.natural_theta, "rad")
        return cols

    def to_csv(self, path, every: int = 10) -> FsPath:
        """Write the time series as CSV (every ``every``-th plant step; header ``name [unit]``).

        The file is written atomically (a temporary file, then a rename).
        """
        from trailersim.io import atomic_write_text

        cols = self.columns()
        header = ",".join(f"{n} [{u}]" for n, (_, u) in cols.items())
        data = np.column_stack([a for a, _ in cols.values()])[::every]
        import io

        buf = io.StringIO()
        np.savetxt(buf, data, delimiter=",", header=header, comments="", fmt="%.9g")
        return atomic_write_text(path, buf.getvalue())

    def plot(self, kind: str = "trajectory", ax=None):
        """Plot via :mod:`trailersim.plotting` (``kind``: trajectory, errors, velocities, hitch,
        torques). Returns the figure."""
        from trailersim import plotting

        return plotting.plot_result(self, kind=kind, ax=ax)


def _posture_error(q, qr) -> tuple[float, float, float, float]:
    """qe = T (q − qr) with T = blockdiag(Γ(−φr), I2) (eq. 17), angle errors wrapped."""
    dx, dy = q[0] - qr[0], q[1] - qr[1]
    cr, sr = math.cos(qr[2]), math.sin(qr[2])
    return (
        cr * dx + sr * dy,
        -sr * dx + cr * dy,
        wrap_angle(q[2] - qr[2]),
        wrap_angle(q[3] - qr[3]),
    )


def _natural_trailer(t, q_ref, u_ref, theta0: float, d: float) -> np.ndarray:
    """θn' = vr sin(φr − θn) / d along the reference: the trailer a passive hitch drags behind a
    tractor on P_r (SPEC §10.5). RK4 over pairs of plant steps (the middle sample is the
    reference's midpoint), the middle sample itself by a second-order estimate."""
    from trailersim._kernels import natural_trailer

    return natural_trailer(np.ascontiguousarray(t), np.ascontiguousarray(q_ref[:, 2]),
                           np.ascontiguousarray(u_ref[:, 0]), float(theta0), float(d))


_REF_CACHE: dict = {}


def _reference_grid(sc: Scenario, t: np.ndarray):
    """The reference at the plant's time grid; cached per (path, d, planner, horizon, grid), since
    the active and the passive run of an experiment share it."""
    ref = None
    try:
        key = (sc.path, sc.params.d, sc.planner, sc.duration, sc.mpc.hitch_angle_limit is not None,
               sc.mpc.Np * sc.mpc.T, t.size, sc.plant_step)
        hash(key)
    except TypeError:
        key = None
    if key is not None and key in _REF_CACHE:
        return _REF_CACHE[key]
    ref = sc.make_reference()
    r = ref.at(t)
    arrays = (
        ref,
        np.ascontiguousarray(np.column_stack([r.x, r.y, r.phi, r.theta])),
        np.ascontiguousarray(np.column_stack([r.v, r.w1, r.w2])),
        np.ascontiguousarray(np.column_stack([r.v_dot, r.w1_dot, r.w2_dot])),
        np.ascontiguousarray(np.column_stack([r.x2, r.y2])),
    )
    for a in arrays[1:]:
        a.setflags(write=False)
    if key is not None:
        if len(_REF_CACHE) > 8:
            _REF_CACHE.clear()
        _REF_CACHE[key] = arrays
    return arrays


ENGINES = ("fast", "reference")
_COS_MIN = 0.1  # guard of eq. 29 (SPEC §10.7): |cos eφ| >= 0.1


def simulate(scenario: Scenario, *, engine: str = "fast",
             fail_mpc_at: set[int] | None = None) -> SimulationResult:
    """Run one closed-loop simulation of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        What to simulate.
    engine : {"fast", "reference"}
        "fast" (default): compiled kernels (numba) for the plant, the SMC and the QP build;
        "reference": the readable path through :class:`~trailersim.vehicle.ActiveVehicle`,
        :class:`~trailersim.control.smc.SMCController` and
        :meth:`~trailersim.control.mpc.MPCController.build_qp`. Both give the same trajectories
        (tested to 1e-9); the fast one is about 50 times quicker.
    fail_mpc_at : set of int, optional
        MPC step indices at which the QP is treated as failed, in addition to
        ``scenario.faults.qp_failures`` (to exercise the fallback).

    Returns
    -------
    SimulationResult
        The time series up to the end, or up to the failure (see ``status``). A numerical
        failure never raises: it ends the run and is reported.
    """
    if engine not in ENGINES:
        raise SettingsError(f"engine = {engine!r} is invalid: choose one of {ENGINES}")
    sc = scenario
    fast = engine == "fast"
    plant = sc.make_vehicle()
    model = sc.make_vehicle(sc.controller_params())
    active = sc.vehicle == "active"
    m = plant.n_u
    h = sc.plant_step
    T = sc.mpc.T
    K = int(round(T / h))
    n_mpc = int(math.floor(sc.duration / T + 1e-9))
    N = n_mpc * K + 1  # samples, t = 0 … n_mpc T
    t = np.arange(N) * h
    ref, q_ref, u_ref, udot_ref, trailer_ref = _reference_grid(sc, t)
    tau_d_all = np.ascontiguousarray(sc.disturbance.sample(t, sc.seed))
    hitch_limit = sc.mpc.hitch_angle_limit is not None
    if hitch_limit:
        tf = (np.arange(n_mpc)[:, None] + np.arange(1, sc.mpc.Np + 1)[None, :]) * T
        rf = ref.at(tf.ravel())
        hitch_future = (rf.phi - rf.theta).reshape(tf.shape)

    # faults: measurement noise and delay, QP failures (each its own seeded stream)
    fl = sc.faults
    NQ = np.zeros((N, 4))
    NU = np.zeros((N, m))
    if any(fl.q_noise_std) or any(fl.u_noise_std[:m]):
        rng = np.random.default_rng([sc.seed, 1])
        NQ = rng.normal(size=(N, 4)) * np.asarray(fl.q_noise_std)
        NU = rng.normal(size=(N, m)) * np.asarray(fl.u_noise_std[:m])
    delay = int(round(fl.measurement_delay / h))
    fails = set(fl.qp_failures) | set(fail_mpc_at or ())
    if fl.qp_failure_rate > 0:
        draws = np.random.default_rng([sc.seed, 2]).random(n_mpc)
        fails |= {int(k) for k in np.flatnonzero(draws < fl.qp_failure_rate)}
    tau_lim = np.asarray(fl.torque_limit[:m] if fl.torque_limit else np.full(m, np.inf))
    rate_lim = np.asarray(fl.torque_rate_limit[:m] if fl.torque_rate_limit else np.full(m, np.inf))

    mpc = MPCController(sc.mpc, kind=sc.vehicle, fast=fast)
    smc = SMCController(model, sc.smc)

    # initial state: qe(0) in the reference frame (SPEC §10.6)
    ex0, ey0, ephi0, eth0 = sc.initial_error
    c0, s0 = math.cos(q_ref[0, 2]), math.sin(q_ref[0, 2])
    x = np.empty(4 + m)
    x[:4] = (
        q_ref[0, 0] + c0 * ex0 - s0 * ey0,
        q_ref[0, 1] + s0 * ex0 + c0 * ey0,
        q_ref[0, 2] + ephi0,
        q_ref[0, 3] + eth0,
    )
    x[4:] = u_ref[0, :m] if sc.initial_velocity == "reference" else 0.0
    ubar = np.zeros(m)  # ū(−1) = 0
    tau_prev = np.zeros(m)

    # records (only the rows up to the last recorded sample are returned)
    Q = np.empty((N, 4))
    U = np.empty((N, m))
    UC = np.empty((N, m))
    UB = np.empty((N, m))
    TAU = np.empty((N, m))
    SURF = np.empty((N, m))
    QE = np.empty((N, 4))
    dub = np.full((n_mpc, m), np.nan)
    qp_ok = np.zeros(n_mpc, dtype=bool)
    qp_status = np.zeros(n_mpc, dtype=np.int64)
    qp_it = np.zeros(n_mpc, dtype=np.int64)
    qp_time = np.full(n_mpc, np.nan)
    qp_slack = np.full(n_mpc, np.nan)
    qp_fb = np.full(n_mpc, "", dtype=object)

    def measured(j: int) -> tuple[np.ndarray, np.ndarray]:
        """What the controllers see at sample j: the state ``delay`` steps ago, plus noise."""
        jd = j - delay
        if jd >= j or (jd < 0 and j == 0):
            base_q, base_u = x[:4], x[4:]
        else:
            base_q, base_u = Q[max(jd, 0)], U[max(jd, 0)]
        return base_q + NQ[j], base_u + NU[j]

    if fast:
        from trailersim import _kernels

        kp = np.asarray(plant._k, dtype=float)
        km = np.asarray(model._k, dtype=float)
        s_ = sc.smc
        gains = np.array([*s_.surface_gain, *s_.switching_gain, *s_.reaching_gain])
        ucdot_mode = {"exact": 0, "reference": 1, "none": 2}[s_.ucdot]
        tau_lim3 = np.concatenate([tau_lim, np.full(3 - m, np.inf)])
        rate_lim3 = np.concatenate([rate_lim, np.full(3 - m, np.inf)])
        integ = np.zeros(m)
        cs_ref = np.column_stack([np.cos(q_ref[:, 2]), np.sin(q_ref[:, 2])])

        def segment(j0: int, j1: int) -> tuple[int, int]:
            return _kernels.run_segment(
                active, j0, j1, N - 1, h, x, ubar, integ, tau_prev, kp, km, gains, ucdot_mode,
                s_.known_disturbance, _COS_MIN, fl.torque_limit is not None, tau_lim3,
                fl.torque_rate_limit is not None, rate_lim3, fl.limits_known, delay, NQ, NU,
                q_ref, cs_ref, u_ref, udot_ref, tau_d_all, Q, U, UC, UB, TAU, SURF, QE,
                sc.divergence_bound)
    else:
        def segment(j0: int, j1: int) -> tuple[int, int]:
            return _segment_reference(j0, j1)

    def _segment_reference(j0: int, j1: int) -> tuple[int, int]:
        """The readable loop: one plant step at a time through the public models."""
        nonlocal x
        for j in range(j0, j1):
            qm, um = measured(j)
            qr = q_ref[j]
            QE[j] = _posture_error(x, qr)
            ephi = wrap_angle(qm[2] - qr[2])
            uc = desired_velocities(ubar, u_ref[j, :m], ephi, _COS_MIN)  # eq. 29, guarded
            ucdot = SMCController.uc_derivative(
                sc.smc.ucdot, ubar[0], u_ref[j, 0], udot_ref[j, :m], ephi, um[1] - u_ref[j, 1],
                _COS_MIN,
            )
            tau_d = plant.project_disturbance(x[:4], tau_d_all[j])
            tau, s, eps = smc.compute(qm, um, uc, ucdot, tau_d)
            # actuator limits: rate, then magnitude
            lo, hi = tau_prev - rate_lim * h, tau_prev + rate_lim * h
            clipped = np.clip(np.clip(tau, lo, hi), -tau_lim, tau_lim)
            saturated = bool(np.any(clipped != tau))
            tau = clipped
            tau_prev[:] = tau
            if not (fl.limits_known and saturated):
                smc.integrate(eps, h)  # anti-windup: frozen while saturated, if told
            Q[j], U[j], UC[j], UB[j], TAU[j], SURF[j] = x[:4], x[4:], uc, ubar, tau, s
            if j == N - 1:
                return 0, j
            try:
                with np.errstate(all="ignore"):
                    qn, un = rk4_step(plant, x[:4], x[4:], tau, tau_d, h)
            except (ValueError, OverflowError):  # math.cos(inf) and the like: a NaN state
                return 1, j
            x = np.concatenate([qn, un])
            if not np.all(np.isfinite(x)):
                return 1, j
            if math.hypot(x[0] - q_ref[j + 1, 0], x[1] - q_ref[j + 1, 1]) > sc.divergence_bound:
                return 2, j
        return 0, j1 - 1

    fused = fast and mpc._compiled and sc.mpc.solver == "daqp"
    ws = mpc.workspace() if fused else None
    status, message = "ok", "completed"
    max_consecutive_failures = sc.mpc.Nc + 5  # the shifted plan lasts Nc − 1 steps, then hold
    consecutive = 0
    last = -1
    k_done = 0
    start = time.perf_counter()
    try:
        for k in range(n_mpc + 1):
            j0 = k * K
            if k < n_mpc:
                if fused:  # measurement, eq. 17 and the QP build in one compiled call
                    t_step = time.perf_counter()
                    _kernels.mpc_prepare(active, j0, x, Q, U, NQ, NU, delay, q_ref, u_ref, ubar,
                                         sc.mpc.Np, sc.mpc.Nc, T, ws["Qd"], ws["Rd"],
                                         sc.mpc.rho, ws["umin"], ws["umax"], ws["H"], ws["f"],
                                         ws["bl"], ws["bu"], ws["G"], ws["E"])
                    step = mpc.step_prepared(ubar, t_step, force_failure=k in fails)
                else:
                    qm, _ = measured(j0)
                    qe_m = _posture_error(qm, q_ref[j0])
                    step = mpc.step(
                        qe_m[: 4 if active else 3],
                        ubar,
                        float(u_ref[j0, 0]),
                        float(u_ref[j0, 1]),
                        hitch_future[k] if hitch_limit else None,
                        force_failure=k in fails,
                    )
                ubar[:] = step.ubar
                dub[k] = step.dubar
                qp_ok[k], qp_status[k] = step.ok, step.status
                qp_it[k], qp_time[k] = step.iterations, step.solve_time
                qp_slack[k], qp_fb[k] = step.slack, step.fallback
                k_done = k + 1
                consecutive = 0 if step.ok else consecutive + 1
                if consecutive > max_consecutive_failures:
                    status = "solver_failed"
                    message = (
                        f"the QP solver failed {consecutive} times in a row (last flag "
                        f"{step.status}) at t = {t[j0]:.2f} s; the fallback (shifted plan, "
                        "then hold) cannot bridge longer"
                    )
                    break
                j1 = j0 + K
            else:
                j1 = j0 + 1  # the final sample
            code, last = segment(j0, j1)
            if code == 1:
                status, message = "nan", f"the state became NaN/inf at t = {t[last + 1]:.3f} s"
                break
            if code == 2:
                status = "diverged"
                message = (
                    f"P left its reference by more than divergence_bound = "
                    f"{sc.divergence_bound} m at t = {t[last + 1]:.3f} s"
                )
                break
    except KeyboardInterrupt:
        status = "interrupted"
        # ``last`` is the end of the last completed segment: everything up to it is recorded
        message = (f"interrupted by the user; the result holds the run up to "
                   f"t = {t[max(last, 0)]:.3f} s")
    compute_time = time.perf_counter() - start

    n = last + 1
    Qn = Q[:n]
    d = sc.params.d
    trailer = Qn[:, :2] - d * np.column_stack([np.cos(Qn[:, 3]), np.sin(Qn[:, 3])])
    kk = k_done
    return SimulationResult(
        scenario=sc,
        status=status,
        message=message,
        t=t[:n],
        q=Qn,
        u=U[:n],
        q_ref=q_ref[:n],
        u_ref=u_ref[:n],
        trailer=trailer,
        trailer_ref=trailer_ref[:n],
        qe=QE[:n],
        uc=UC[:n],
        ubar=UB[:n],
        dubar=dub[:kk],
        tau=TAU[:n],
        tau_d=tau_d_all[:n],
        surface=SURF[:n],
        t_mpc=np.arange(kk) * T,
        qp_ok=qp_ok[:kk],
        qp_status=qp_status[:kk],
        qp_iterations=qp_it[:kk],
        qp_solve_time=qp_time[:kk],
        qp_slack=qp_slack[:kk],
        qp_fallback=qp_fb[:kk],
        compute_time=compute_time,
    )
