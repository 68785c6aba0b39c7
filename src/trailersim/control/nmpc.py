"""A nonlinear MPC posture controller: the vehicle's exact kinematics, solved by FATROP or IPOPT.

:class:`NonlinearMPC` is a velocity-output controller of the protocol (:mod:`trailersim.control.
base`) that can take :class:`~trailersim.control.cascade.MPCPosture`'s place in a
:class:`~trailersim.control.cascade.Cascade` over the paper's sliding-mode torque layer. Every
``T`` it solves, over ``N`` samples,

    min  Σ_{k=1..N} (‖e_k‖²_Q + q_K ‖K_k − K_r,k‖²)  (the knot N weighted by ``terminal_weight``)
         + Σ_{k=0..N−1} (‖ū_k − ū_{k−1}‖²_R + ‖ū_k‖²_{R_u} + ρ_h (s_k² + s_k))
    s.t. e_{k+1} = F(e_k, ū_k; reference on [t_k, t_k+1])   (RK4 of the exact error kinematics)
         ū_min ≤ ū_k ≤ ū_max,   Δū_min ≤ ū_k − ū_{k−1} ≤ Δū_max,   u_min ≤ u_r,k + ū_k ≤ u_max,
         |φ_k+1 − θ_k+1| ≤ L + s_k,  s_k ≥ 0,   e_0 = ê(t) (eq. 17),  ū_{−1} the last move,

with ū = u − u_r the deviation of the inputs from the reference's — no linearisation (eq. 19), no
frozen model (eq. 23), the reference previewed over the horizon, the trailer point K in the cost.
The first ū is applied and held; between samples the torque layer tracks ``uc = u_r(t) + ū``.
The problem, solver, tolerance and warm start are written out in docs/nmpc.md; the NLP is built in
:mod:`trailersim.control.nmpc_ocp`.

CasADi (>= 3.6.7, which ships FATROP) is the ``nmpc`` extra, imported when a controller is reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from trailersim._validate import checked_replace, finite_real, real_array
from trailersim.control.base import ControllerFailure, Observation, calls_in_run
from trailersim.errors import PathError, SettingsError

__all__ = ["NMPCSettings", "NonlinearMPC", "reference_preview", "MAX_HORIZON", "NMPC_SOLVERS",
           "INTEGRATORS"]

#: Largest horizon N: the NLP has (7 + 3 + 1) N variables and its build grows with N.
MAX_HORIZON = 100
#: Largest iteration limit of one solve (each iteration factorises the whole horizon).
MAX_ITERATIONS = 1000
#: ``"auto"`` picks FATROP when ``casadi.has_nlpsol("fatrop")``, else IPOPT.
NMPC_SOLVERS = ("auto", "fatrop", "ipopt")
#: Discretisations of the kinematics over one sample.
INTEGRATORS = ("rk4", "euler")


def _vec(name: str, value, length: int, *, allow_inf: bool = False) -> tuple[float, ...]:
    arr = real_array(value)
    if arr is None or np.ndim(arr) > 1 or np.size(arr) not in (1, length):
        raise SettingsError(
            f"NMPCSettings.{name} = {value!r} is invalid: give one real number or {length}")
    arr = np.atleast_1d(arr)
    ok = ~np.isnan(arr) if allow_inf else np.isfinite(arr)
    if not np.all(ok):
        raise SettingsError(f"NMPCSettings.{name} = {value!r} is invalid: values must be "
                            + ("numbers (±inf allowed)" if allow_inf else "finite"))
    return tuple(float(x) for x in np.broadcast_to(arr, (length,)))


@dataclass(frozen=True)
class NMPCSettings:
    """Settings of :class:`NonlinearMPC` (docs/nmpc.md); the bounds and the move weight R default
    to the paper's MPC (Section 6), the error weights to a tuning measured on its experiment.

    Attributes
    ----------
    N : int
        Horizon, samples (default 15, the paper's Np); ``1 <= N <= MAX_HORIZON`` (100).
    T : float
        Sample time [s] (default 0.1, the paper's); a multiple of the plant step.
    Q : float or 4 floats
        Weights on the error ``[ex, ey, eφ, eθ]`` at the knots 1 … N [1/m², 1/m², 1/rad², 1/rad²]
        (default 300, 300, 1, 1: the positions matter, the headings follow; docs/nmpc.md §4).
    q_trailer : float
        Weight ``q_K`` on ``‖K − K_r‖²``, the trailer axle point against its reference [1/m²]
        (default 30).
    R : float or 3 floats
        Weights on the moves ``ū_k − ū_{k−1}`` [s²/m², s²/rad², s²/rad²]; > 0.
    R_u : float or 3 floats
        Weights on the deviations ``ū_k`` themselves (default 0, as the paper); >= 0.
    terminal_weight : float
        Factor on the cost of the last knot N (default 1: the paper's cost has none); > 0.
    ubar_min, ubar_max : 3 floats
        Bounds on ``ū = u − u_r`` [m/s, rad/s, rad/s] (the paper's ±1, ±1.2, ±1.2).
    dubar_min, dubar_max : 3 floats
        Bounds on each move ``ū_k − ū_{k−1}`` per sample (the paper's ±0.5, ±1, ±1).
    u_min, u_max : 3 floats or None
        Bounds on the commanded velocities ``u = u_r + ū`` at the knots [m/s, rad/s, rad/s]
        (±inf allowed per entry; None: none).
    hitch_angle_limit : float or None
        ``|φ − θ| <= L`` at the knots 1 … N [rad], softened by a slack per stage; ``0 < L < π``.
        Default 1.2 rad (69°): the lotus needs at most 0.77 rad. None switches it off.
    rho_hitch : float
        Weight of the slack, ``ρ_h (s² + s)`` [1/rad²]: large, so the limit holds whenever it can.
    integrator : {"rk4", "euler"}
        One RK4 step of the kinematics per sample with the reference at t_k, t_k + T/2, t_k+1;
        "euler" is the paper's first-order step (eq. 20), for comparisons with its QP.
    solver : {"auto", "fatrop", "ipopt"}
        NLP solver through ``casadi.nlpsol``; "auto": FATROP if CasADi has it, else IPOPT.
    tol : float
        The solver's convergence tolerance (its ``tol``: scaled KKT error), in [1e-12, 1e-2].
    mu_init : float
        Initial barrier parameter of the interior-point solver (small: warm starts), > 0.
    max_iterations : int
        Iteration limit of one solve, ``1 <= max_iterations <= MAX_ITERATIONS`` (1000); a solve
        that reaches it counts as failed.
    warm_start : bool
        Start each solve from the previous solution shifted by one sample (default); False
        starts every solve cold (ū_{−1} held, the errors rolled out), for comparisons.
    """

    N: int = 15
    T: float = 0.1
    Q: float | tuple[float, ...] = (300.0, 300.0, 1.0, 1.0)
    q_trailer: float = 30.0
    R: float | tuple[float, ...] = 1.0
    R_u: float | tuple[float, ...] = 0.0
    terminal_weight: float = 1.0
    ubar_min: tuple[float, ...] = (-1.0, -1.2, -1.2)
    ubar_max: tuple[float, ...] = (1.0, 1.2, 1.2)
    dubar_min: tuple[float, ...] = (-0.5, -1.0, -1.0)
    dubar_max: tuple[float, ...] = (0.5, 1.0, 1.0)
    u_min: tuple[float, ...] | None = None
    u_max: tuple[float, ...] | None = None
    hitch_angle_limit: float | None = 1.2
    rho_hitch: float = 1e4
    integrator: str = "rk4"
    solver: str = "auto"
    tol: float = 1e-6
    mu_init: float = 1e-3
    max_iterations: int = 100
    warm_start: bool = True

    def __post_init__(self) -> None:
        for name, top in (("N", MAX_HORIZON), ("max_iterations", MAX_ITERATIONS)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) \
                    or not 1 <= val <= top:
                raise SettingsError(
                    f"NMPCSettings.{name} = {val!r} is invalid: give an integer in [1, {top}] "
                    "(it multiplies the work of every step)")
            object.__setattr__(self, name, int(val))
        for name, lo in (("T", 0.0), ("terminal_weight", 0.0), ("rho_hitch", 0.0),
                         ("mu_init", 0.0)):
            val = getattr(self, name)
            if not (finite_real(val) and val > lo):
                raise SettingsError(
                    f"NMPCSettings.{name} = {val!r} is invalid: give a finite number > {lo:g}")
            object.__setattr__(self, name, float(val))
        if not (finite_real(self.q_trailer) and self.q_trailer >= 0):
            raise SettingsError(f"NMPCSettings.q_trailer = {self.q_trailer!r} is invalid: give "
                                "a finite number >= 0")
        object.__setattr__(self, "q_trailer", float(self.q_trailer))
        if not (finite_real(self.tol) and 1e-12 <= self.tol <= 1e-2):
            raise SettingsError(f"NMPCSettings.tol = {self.tol!r} is invalid: give a number in "
                                "[1e-12, 1e-2]")
        object.__setattr__(self, "tol", float(self.tol))
        for name, n, lo in (("Q", 4, 0.0), ("R", 3, None), ("R_u", 3, 0.0)):
            v = _vec(name, getattr(self, name), n)
            if (min(v) < 0) if lo is not None else (min(v) <= 0):
                raise SettingsError(
                    f"NMPCSettings.{name} = {v} is invalid: weights must be "
                    + (">= 0" if lo is not None else "> 0 (they keep the problem convex in ū)"))
            object.__setattr__(self, name, v)
        for lo_n, hi_n in (("ubar_min", "ubar_max"), ("dubar_min", "dubar_max")):
            lo, hi = _vec(lo_n, getattr(self, lo_n), 3), _vec(hi_n, getattr(self, hi_n), 3)
            for i, (a, b) in enumerate(zip(lo, hi)):
                if not a <= 0 <= b or a == b:
                    raise SettingsError(
                        f"NMPCSettings.{lo_n}[{i}] = {a}, {hi_n}[{i}] = {b} are invalid: give "
                        "lower < upper with 0 in between (the reference / holding ū is allowed)")
            object.__setattr__(self, lo_n, lo)
            object.__setattr__(self, hi_n, hi)
        if (self.u_min is None) != (self.u_max is None):
            raise SettingsError(f"NMPCSettings.u_min = {self.u_min!r}, u_max = {self.u_max!r} "
                                "are invalid: give both or neither")
        if self.u_min is not None:
            lo = _vec("u_min", self.u_min, 3, allow_inf=True)
            hi = _vec("u_max", self.u_max, 3, allow_inf=True)
            for i, (a, b) in enumerate(zip(lo, hi)):
                if not a < b:
                    raise SettingsError(f"NMPCSettings.u_min[{i}] = {a}, u_max[{i}] = {b} are "
                                        "invalid: the lower bound must be below the upper")
            object.__setattr__(self, "u_min", lo)
            object.__setattr__(self, "u_max", hi)
        h = self.hitch_angle_limit
        if h is not None:
            if not (finite_real(h) and 0 < h < math.pi):
                raise SettingsError(f"NMPCSettings.hitch_angle_limit = {h!r} is invalid: give "
                                    "None or an angle in (0, π) rad")
            object.__setattr__(self, "hitch_angle_limit", float(h))
        if not isinstance(self.warm_start, bool):
            raise SettingsError(f"NMPCSettings.warm_start = {self.warm_start!r} is invalid: "
                                "give True or False")
        for name, choices in (("integrator", INTEGRATORS), ("solver", NMPC_SOLVERS)):
            if getattr(self, name) not in choices:
                raise SettingsError(f"NMPCSettings.{name} = {getattr(self, name)!r} is invalid: "
                                    f"choose one of {choices}")

    def replace(self, **changes) -> NMPCSettings:
        """A modified copy (validated); unknown fields are refused."""
        return checked_replace(self, changes)

    def resolved_solver(self) -> str:
        """The NLP solver ``solver`` stands for on this installation ("fatrop" or "ipopt")."""
        from trailersim.control.nmpc_ocp import casadi_module

        ca = casadi_module()
        name = self.solver
        if name == "auto":
            name = "fatrop" if ca.has_nlpsol("fatrop") else "ipopt"
        if not ca.has_nlpsol(name):
            raise SettingsError(f"NMPCSettings.solver = {self.solver!r} is invalid: CasADi "
                                f"{ca.__version__} has no {name!r} plugin; choose 'auto'")
        return name


def reference_preview(reference, t: float, settings: NMPCSettings) -> np.ndarray:
    """The reference over the horizon at the 2N + 1 half samples ``t + jT/2``, rows
    ``[vr, w1r, w2r, θr − φr]`` [m/s, rad/s, rad/s, rad] (eqs. 10-16; past the span the reference
    is validated on, its formulas where they evaluate, else its end held)."""
    times = t + np.arange(2 * settings.N + 1) * (0.5 * settings.T)
    try:
        rs = reference.at(times)
    except PathError:
        rs = reference.at(np.minimum(times, reference.duration))
    return np.column_stack([rs.v, rs.w1, rs.w2, np.asarray(rs.theta) - np.asarray(rs.phi)])


class NonlinearMPC:
    """Nonlinear MPC posture controller (docs/nmpc.md), output ``"velocity"``, rate ``T``.

    Parameters
    ----------
    settings : NMPCSettings, optional
        Horizon, weights, bounds, solver, tolerance (defaults: see :class:`NMPCSettings`).
    fail_at : iterable of int, optional
        Sample indices at which the solve is treated as failed (to exercise the fallback), in
        addition to the scenario's ``faults.qp_failures`` and ``faults.qp_failure_rate``.

    Notes
    -----
    A failed solve (the solver's status, a non-finite solution, an exception, or a forced
    failure) is handled as :class:`~trailersim.control.cascade.MPCPosture` handles a failed QP:
    the previous plan shifted by one sample, clipped to the bounds; when none is left, ū is held.
    More than ``N + 5`` failures in a row end the run (status ``"solver_failed"``).

    :meth:`info` holds the records under the names the paper's controller uses, so that
    ``result.metrics()["qp"]`` summarises this solver too: per sample ``t_mpc``, ``dubar``,
    ``qp_ok``, ``qp_status`` (the NLP solver's return status, a string), ``qp_iterations``,
    ``qp_solve_time`` [s], ``qp_slack`` (largest hitch slack [rad]), ``qp_fallback``; per plant
    step ``ubar`` (the held deviation ū).

    Examples
    --------
    >>> import trailersim as ts
    >>> from trailersim.control.nmpc import NonlinearMPC
    >>> ctrl = ts.Cascade(NonlinearMPC(), ts.SlidingModeTorque())
    >>> res = ts.simulate(ts.Scenario.paper(duration=1.0), controller=ctrl)
    >>> res.status, bool(res.info["qp_ok"].all())
    ('ok', True)
    """

    output = "velocity"

    def __init__(self, settings: NMPCSettings | None = None, fail_at=()) -> None:
        self.settings = settings if settings is not None else NMPCSettings()
        if not isinstance(self.settings, NMPCSettings):
            raise SettingsError(
                f"NonlinearMPC settings = {settings!r} is invalid: give NMPCSettings")
        self.rate = self.settings.T
        try:
            self._fail_at = {int(k) for k in (fail_at or ())}
        except (TypeError, ValueError):
            raise SettingsError(f"NonlinearMPC fail_at = {fail_at!r} is invalid: give sample "
                                "indices (integers)") from None
        self._problems: dict = {}
        self.problem = None

    def reset(self, scenario) -> None:
        from trailersim.control.cascade import mpc_failure_steps
        from trailersim.control.nmpc_ocp import NMPCProblem

        s = self.settings
        model = scenario.make_vehicle(scenario.controller_params())
        key, obstacles = self._obstacle_rows(scenario, model)
        if key not in self._problems:  # building the NLP takes ~0.1 s: once per model
            if len(self._problems) >= 4:  # a study may vary the model: keep a few
                self._problems.clear()
            self._problems[key] = NMPCProblem(s, model, obstacles)
        self.problem = self._problems[key]
        self.problem.reset()
        self.m = model.n_u
        self.n_steps = calls_in_run(scenario, s.T)
        self.fails = mpc_failure_steps(scenario, self.n_steps, self._fail_at)
        self._lo = np.asarray(s.ubar_min[: self.m])
        self._hi = np.asarray(s.ubar_max[: self.m])
        self._dlo = np.asarray(s.dubar_min[: self.m])
        self._dhi = np.asarray(s.dubar_max[: self.m])
        self._umin = None if s.u_min is None else np.asarray(s.u_min[: self.m])
        self._umax = None if s.u_max is None else np.asarray(s.u_max[: self.m])
        self.ubar = np.zeros(self.m)  # ū(−1) = 0, as the paper's (docs/model.md §10.6)
        self._plan: np.ndarray | None = None
        self.k = 0
        self.consecutive = 0
        self._rec: dict[str, list] = {name: [] for name in (
            "t_mpc", "dubar", "qp_ok", "qp_status", "qp_iterations", "qp_solve_time", "qp_slack",
            "qp_fallback")}
        self._ubar_rec: list[np.ndarray] = []
        self._previews = None  # at the first sample (the run's reference is the observation's)

    def _all_previews(self, reference, h: float):
        """The reference previews of every sample of the run at once (one vectorised evaluation
        instead of one per sample): ``(times of the samples, previews)``, or None where the
        horizon runs past the reference's span (each sample then evaluates its own)."""
        s = self.settings
        steps_per_sample = int(round(s.T / h))
        # the samples' times, as the plant grid's
        ts = (np.arange(self.n_steps + 1) * steps_per_sample) * h
        times = ts[:, None] + np.arange(2 * s.N + 1) * (0.5 * s.T)
        try:
            rs = reference.at(times.ravel())
        except PathError:
            return None
        rows = np.column_stack([rs.v, rs.w1, rs.w2, np.asarray(rs.theta) - np.asarray(rs.phi)])
        return ts, rows.reshape(times.shape[0], times.shape[1], 4)

    def _preview(self, obs) -> np.ndarray:
        """The reference preview at ``obs`` (precomputed when the sample is the run's own)."""
        if self._previews is None:
            self._previews = self._all_previews(obs.reference, obs.dt) or ()
        pre, k = self._previews, self.k
        if pre and k < pre[0].size and pre[0][k] == obs.t:
            return pre[1][k]
        return reference_preview(obs.reference, obs.t, self.settings)

    def _obstacle_rows(self, scenario, model):
        """``(cache key, ObstacleRows or None)`` of the NLP for ``scenario``: none here (the
        site-aware subclass, :mod:`trailersim.control.nmpc_corridor`, adds them)."""
        return model, None

    def _site_rows(self, obs, e0, refs):
        """The site rows of this sample for :meth:`NMPCProblem.solve` (None: none)."""
        return None

    # ------------------------------------------------------------------ one sample
    def _input_bounds(self, refs: np.ndarray):
        if self._umin is None:
            return None
        ur = refs[0::2][: self.settings.N, : self.m]
        return self._umin - ur, self._umax - ur

    def _fallback(self) -> tuple[np.ndarray, str]:
        """The shifted previous plan, else ū held; clipped to the ū and move bounds."""
        if self._plan is not None and self._plan.shape[0] > 1:
            self._plan = self._plan[1:]
            nxt, how = self._plan[0].copy(), "shifted_plan"
        else:
            self._plan = None
            nxt, how = self.ubar.copy(), "hold"
        nxt = np.clip(nxt, self.ubar + self._dlo, self.ubar + self._dhi)
        return np.clip(nxt, self._lo, self._hi), how

    def step(self, obs: Observation) -> np.ndarray:
        """Solve the NLP for the measured error, hold the first ū, return ``uc = u_r + ū``."""
        if self.problem is None:
            raise ControllerFailure("controller_failed", "NonlinearMPC: reset(scenario) was not "
                                    "called before step()")
        k = self.k
        e0 = np.array(obs.model.posture_error(obs.q, obs.ref.q)[:4], dtype=float)
        refs = self._preview(obs)
        res = self.problem.solve(e0, self.ubar, refs, u_bounds=self._input_bounds(refs),
                                 warm=self.settings.warm_start, force_failure=k in self.fails,
                                 site=self._site_rows(obs, e0, refs))
        self.last_result = res
        if res.ok:
            self._plan = res.ubar
            new, how = res.ubar[0].copy(), ""
        else:
            new, how = self._fallback()
        rec = self._rec
        rec["t_mpc"].append(obs.t)
        rec["dubar"].append(new - self.ubar)
        rec["qp_ok"].append(res.ok)
        rec["qp_status"].append(res.status)
        rec["qp_iterations"].append(res.iterations)
        rec["qp_solve_time"].append(res.solve_time)
        rec["qp_slack"].append(res.slack)
        rec["qp_fallback"].append(how)
        self.ubar = new
        self.k = k + 1
        self.consecutive = 0 if res.ok else self.consecutive + 1
        if self.consecutive > self.settings.N + 5:  # the plan lasts N − 1 samples, then hold
            raise ControllerFailure(
                "solver_failed",
                f"the NMPC's NLP solver failed {self.consecutive} times in a row (last status "
                f"{res.status!r}) at t = {obs.t:.2f} s; the fallback (shifted plan, then hold) "
                "cannot bridge longer")
        return self._command(obs.ref.u)

    def _command(self, ref_u) -> np.ndarray:
        uc = np.asarray(ref_u, dtype=float)[: self.m] + self.ubar
        if self._umin is not None:
            uc = np.clip(uc, self._umin, self._umax)
        return uc

    def compiled_desired(self):
        """The compiled form of :meth:`desired` (``u_r + ū`` within the input bounds), while it
        is this class's own."""
        from trailersim.control.compiled import OFFSET, DesiredLaw, runs_own

        if not runs_own(self, NonlinearMPC, "desired", "_command"):
            return None
        inf = np.full(self.m, np.inf)
        return DesiredLaw(OFFSET, held=lambda: self.ubar,
                          umin=-inf if self._umin is None else np.asarray(self._umin, float),
                          umax=inf if self._umax is None else np.asarray(self._umax, float))

    def desired(self, obs: Observation, ucdot_mode: str = "exact"):
        """``uc = u_r(t) + ū`` and ``u̇c = u̇_r(t)`` (zero for ``ucdot_mode = "none"``), with the
        held ū and the reference at ``obs.t``: what the torque layer tracks between samples."""
        self._ubar_rec.append(self.ubar.copy())
        ucdot = (np.zeros(self.m) if ucdot_mode == "none"
                 else np.asarray(obs.ref.u_dot, dtype=float)[: self.m].copy())
        return self._command(obs.ref.u), ucdot

    def info(self) -> dict:
        r = self._rec
        out = {
            "t_mpc": np.asarray(r["t_mpc"], dtype=float),
            "dubar": (np.array(r["dubar"]) if r["dubar"] else np.empty((0, self.m))),
            "qp_ok": np.asarray(r["qp_ok"], dtype=bool),
            "qp_status": np.asarray(r["qp_status"], dtype=object),
            "qp_iterations": np.asarray(r["qp_iterations"], dtype=np.int64),
            "qp_solve_time": np.asarray(r["qp_solve_time"], dtype=float),
            "qp_slack": np.asarray(r["qp_slack"], dtype=float),
            "qp_fallback": np.asarray(r["qp_fallback"], dtype=object),
        }
        out["ubar"] = np.array(self._ubar_rec) if self._ubar_rec else np.empty((0, self.m))
        return out

    def __getstate__(self) -> dict:
        # the CasADi solvers are rebuilt by reset() (a study sends the controller to processes)
        state = dict(self.__dict__)
        state["_problems"], state["problem"] = {}, None
        return state

    def __repr__(self) -> str:
        s = self.settings
        return f"NonlinearMPC(N={s.N}, T={s.T:g}, solver={s.solver!r})"
