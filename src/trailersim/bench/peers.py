"""The peers of our MPC: the same controller written the way users of cvxpy and do-mpc write it.

Our :class:`~trailersim.control.mpc.LTVMPC` condenses the QP of eq. 27 by hand and hands
it to DAQP. A user of a modelling tool would write the same controller in that tool instead; this
module does so, for two tools, so that the benchmark can compare *moves* (are we solving the same
problem?) and *time per step* (what does the hand-condensed QP buy?) on the same inputs.

* :class:`CvxpyMPC` — cvxpy with :class:`cvxpy.Parameter`\\ s and DPP, built once. The cost and the
  constraints of eqs. 25–26 are cvxpy expressions in ΔU and ε; NumPy only fills the Parameters
  (the free response Ψξ and Θ, which depend on ``(vr, w1r)`` and so change every step, and
  ``ū(t−1)``). Same formulation as ours, so the moves agree to solver tolerance (Clarabel).
* :class:`DoMPC` — do-mpc: a discrete-time model (eq. 20) with time-varying parameters
  ``vr, w1r`` frozen over the horizon, the input ``ū`` itself as the decision variable, the Δū
  penalty as do-mpc's ``rterm``, the ū bounds as input bounds and the Δū bounds as nonlinear
  constraints, solved by IPOPT through CasADi. do-mpc has neither a control horizon nor Δū bounds;
  both are emulated exactly (see the class), so the problem is ours up to a constant in the cost.
* :func:`compare_peers` runs ours and every installed peer on the same recorded MPC inputs, and
  reports per-step wall times two ways — each controller alone over all the steps (isolated), and
  step by step interleaved with the others (the same load for all, but each step runs in caches
  that the others have just used: ours is ~4× slower so) — and the largest move difference.
* :func:`mpc_inputs_from_result` recovers those inputs from a closed-loop
  :class:`~trailersim.sim.SimulationResult`.

The peers are benchmark-only dependencies (the ``bench`` extra). They are imported inside the
functions that use them, never at module import time, so this module imports without them.
"""

from __future__ import annotations

import importlib
import time
import warnings
from typing import Any

import numpy as np

from trailersim.control.mpc import LTVMPC, MPCSettings
from trailersim.errors import SettingsError

__all__ = [
    "CLARABEL_TIGHT",
    "PEERS",
    "CvxpyMPC",
    "DoMPC",
    "compare_peers",
    "mpc_inputs_from_result",
    "peer_versions",
]

#: Peer names, as keys of :func:`compare_peers`' result.
PEERS = ("cvxpy", "do_mpc")

#: Clarabel tolerances used by :class:`CvxpyMPC` by default (Clarabel's own defaults: 1e-8).
CLARABEL_TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}

MPCInput = tuple[np.ndarray, np.ndarray, float, float]


def _dims(kind) -> tuple[int, int]:
    """(error states, inputs) of the MPC for a vehicle name or model."""
    from trailersim.model import vehicle_model

    m = vehicle_model(kind).n_u
    return m + 1, m


def _check_paper_formulation(settings: MPCSettings, who: str, allow_soft: bool) -> None:
    if settings.hitch_angle_limit is not None:
        raise SettingsError(
            f"{who} implements the MPC of eqs. 25–27 only: MPCSettings.hitch_angle_limit must be "
            "None (the hitch-angle limit is our extension and needs the reference hitch angle)"
        )
    if settings.soft_ubar_bounds and not allow_soft:
        raise SettingsError(
            f"{who} implements the paper's hard ū bounds only: set soft_ubar_bounds=False"
        )


# --------------------------------------------------------------------------------------------
# cvxpy
# --------------------------------------------------------------------------------------------
class CvxpyMPC:
    """The MPC of eqs. 25–27 in cvxpy, built once with Parameters (DPP), re-solved every step.

    Parameters
    ----------
    settings : MPCSettings, optional
        Horizons, weights and bounds (default: the paper's). ``soft_ubar_bounds`` is supported;
        ``hitch_angle_limit`` is not.
    kind : {"active", "passive"}
        As for :class:`~trailersim.control.mpc.LTVMPC`.
    solver : str
        A cvxpy solver name (default ``"CLARABEL"``, cvxpy's default QP solver, interior point).
    solver_options : dict, optional
        Passed to :meth:`cvxpy.Problem.solve`. Default for Clarabel: gap and feasibility
        tolerances 1e-10 (its defaults are 1e-8, which leave moves up to ~3e-6 from ours on
        large-error steps — too close to the 1e-5 the benchmark checks; 1e-10 gives ~1e-9 for
        ~10 % more time). Other solvers: their defaults. ``{}`` selects Clarabel's defaults.

    Notes
    -----
    Decision variables ``ΔU`` (Nc × m, row ``j`` is Δū(t+j)) and ``ε ≥ 0``. Parameters: the free
    response ``e = Ψ ξ(t)`` (Np n), ``Θ`` (Np n × Nc m) and ``ū(t−1)`` (m). Cost (eq. 25)::

        ‖√Q (e + Θ vec(ΔU))‖² + ‖ΔU √R‖² + ρ ε²

    constraints (eq. 26): ``Δū_min ≤ ΔU ≤ Δū_max`` row-wise and ``ū_min ≤ ū(t−1) + cumsum(ΔU) ≤
    ū_max``. Θ enters multiplied by a variable and nothing else, so the problem is DPP and cvxpy
    canonicalises it once; each :meth:`step` only refills the Parameters and re-solves.
    ``Ψ`` and ``Θ`` are computed with NumPy by ``LTVMPC.prediction_matrices`` — the
    part a cvxpy user would also compute in NumPy; the QP itself is not taken from our code.

    The constructor solves once at a zero state so that cvxpy's DPP compilation (tens of ms,
    done on the first solve) is part of the setup, not of the first :meth:`step`.
    """

    name = "cvxpy"

    def __init__(
        self,
        settings: MPCSettings | None = None,
        kind: str = "active",
        solver: str = "CLARABEL",
        solver_options: dict[str, Any] | None = None,
    ) -> None:
        import cvxpy as cp

        s = settings if settings is not None else MPCSettings()
        _check_paper_formulation(s, "CvxpyMPC", allow_soft=True)
        n, m = _dims(kind)
        self.settings, self.kind, self.n, self.m = s, kind, n, m
        self._pred = LTVMPC(s, model=kind)  # NumPy prediction matrices only
        Np, Nc = s.Np, s.Nc

        self.dU = cp.Variable((Nc, m), name="dU")
        self.eps = cp.Variable(nonneg=True, name="eps")
        self.e = cp.Parameter(Np * n, name="free_response")  # Ψ ξ(t), η_ref = 0
        self.Theta = cp.Parameter((Np * n, Nc * m), name="Theta")
        self.ubar_prev = cp.Parameter(m, name="ubar_prev")

        sqrtQ = np.sqrt(np.tile(np.asarray(s.Q[:n]), Np))
        sqrtR = np.sqrt(np.asarray(s.R[:m]))
        Y = self.e + self.Theta @ cp.vec(self.dU, order="C")  # eq. 24
        cost = (
            cp.sum_squares(cp.multiply(sqrtQ, Y))
            + cp.sum_squares(self.dU @ np.diag(sqrtR))
            + s.rho * cp.square(self.eps)
        )  # eq. 25
        U = cp.cumsum(self.dU, axis=0) + np.ones((Nc, 1)) @ cp.reshape(
            self.ubar_prev, (1, m), order="C"
        )  # ū(t+k) = ū(t−1) + Σ_{j≤k} Δū(t+j)
        # bounds as (Nc, m) constants: cvxpy's broadcast of an (m,) vector is an atom that its
        # C++ canonicalisation backend does not support (it would fall back to SciPy, warning)
        def rows(v):
            return np.tile(np.asarray(v[:m], dtype=float), (Nc, 1))

        slack = self.eps if s.soft_ubar_bounds else 0.0
        cons = [
            self.dU >= rows(s.dubar_min),  # eq. 26
            self.dU <= rows(s.dubar_max),
            rows(s.ubar_min) - slack <= U,
            rows(s.ubar_max) + slack >= U,
        ]
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        if not self.problem.is_dpp():  # pragma: no cover - a property of the formulation
            raise RuntimeError("CvxpyMPC: the problem is not DPP; it would be re-canonicalised")
        self.solver = solver
        if solver_options is None:
            solver_options = CLARABEL_TIGHT if solver.upper() == "CLARABEL" else {}
        self.solver_options = dict(solver_options)
        self.status = ""
        self.step(np.zeros(n), np.zeros(m), 0.0, 0.0)  # compile the DPP program now

    def step(self, qe, ubar_prev, vr: float, w1r: float) -> np.ndarray:
        """Fill the Parameters, solve, return the first move Δū*(t), shape (m,).

        Returns NaNs if the solver does not report an optimal solution (see :attr:`status`).
        """
        import cvxpy as cp

        qe = np.asarray(qe, dtype=float)
        up = np.asarray(ubar_prev, dtype=float)
        Psi, Theta = self._pred.prediction_matrices(vr, w1r)
        self.e.value = Psi @ np.concatenate([qe, up])
        self.Theta.value = Theta
        self.ubar_prev.value = up
        try:
            self.problem.solve(solver=self.solver, **self.solver_options)
        except cp.error.SolverError as exc:
            self.status = f"solver_error: {exc}"
            return np.full(self.m, np.nan)
        self.status = self.problem.status
        if self.status not in (cp.OPTIMAL,) or self.dU.value is None:
            return np.full(self.m, np.nan)
        return np.array(self.dU.value[0], dtype=float)


# --------------------------------------------------------------------------------------------
# do-mpc
# --------------------------------------------------------------------------------------------
class DoMPC:
    """The MPC of eqs. 25–27 in do-mpc (discrete-time model, IPOPT through CasADi).

    Parameters
    ----------
    settings : MPCSettings, optional
        Horizons, weights and bounds (default: the paper's). Neither ``soft_ubar_bounds`` nor
        ``hitch_angle_limit`` is supported.
    kind : {"active", "passive"}
        As for :class:`~trailersim.control.mpc.LTVMPC`.
    emulate_control_horizon : bool
        True (default): only the first ``Nc`` moves are free, as in ours (exact emulation, below).
        False: do-mpc's native formulation, a move at each of the ``Np`` steps — a different,
        less constrained problem whose moves differ from ours.
    nlpsol_opts : dict, optional
        Extra CasADi ``nlpsol``/IPOPT options (IPOPT's output is always suppressed).

    Notes
    -----
    The do-mpc model: states ``qe`` (n) and ``ubar_prev`` (m, the last applied input), input
    ``ubar`` (m), time-varying parameters ``vr``, ``w1r`` (the same value at every stage: the
    model is frozen over the horizon, eq. 23) and ``move`` (1 at stages k < Nc, else 0). With the
    effective input ``ū_eff = ubar_prev + move (ubar − ubar_prev)`` the dynamics are (eq. 20)::

        qe⁺ = qe + T (A(vr, w1r) qe + B ū_eff),   ubar_prev⁺ = ū_eff

    * cost: ``lterm = mterm = qeᵀ Q qe`` — do-mpc sums the stage cost over k = 0 … Np−1 and the
      terminal cost at Np, i.e. eq. 25's Σ_{i=1..Np} plus ‖qe(t)‖²_Q, a constant;
    * Δū penalty: ``set_rterm(ubar=R)``, do-mpc's Σ_k (u_k − u_{k−1})ᵀ R (u_k − u_{k−1}) with
      ``u_{−1} = mpc.u0``, which :meth:`step` sets to ū(t−1);
    * ū bounds: do-mpc input bounds (``mpc.bounds``);
    * Δū bounds: do-mpc has none; ``set_nl_cons`` on ``move (ubar − ubar_prev)`` (linear in the
      decision variables: ``move`` is a parameter).

    Control horizon (do-mpc has none; it moves at every stage): at stages k ≥ Nc, ``move = 0`` so
    ``ubar`` no longer acts on the dynamics and ``ubar_prev`` (hence ū) is held, as ours holds
    Δū = 0 after Nc moves. Those ``u_k`` then appear only in the rterm, whose minimum makes them
    equal to ``u_{Nc−1}`` (which satisfies the ū bounds), adding 0. So the NLP's minimiser in the
    first Nc inputs is exactly ours; moves differ only by IPOPT's tolerance.

    Warm start is do-mpc's own: each solve starts from the previous solution (not shifted).
    """

    name = "do_mpc"

    def __init__(
        self,
        settings: MPCSettings | None = None,
        kind: str = "active",
        emulate_control_horizon: bool = True,
        nlpsol_opts: dict[str, Any] | None = None,
    ) -> None:
        import casadi as ca

        with warnings.catch_warnings():
            # do-mpc warns at import about its optional features (ONNX, OPC UA, torch)
            warnings.simplefilter("ignore", UserWarning)
            import do_mpc

        s = settings if settings is not None else MPCSettings()
        _check_paper_formulation(s, "DoMPC", allow_soft=False)
        n, m = _dims(kind)
        self.settings, self.kind, self.n, self.m = s, kind, n, m
        self.emulate_control_horizon = bool(emulate_control_horizon)
        Np, Nc, T = s.Np, s.Nc, s.T

        model = do_mpc.model.Model("discrete", "SX")
        qe = model.set_variable("_x", "qe", shape=(n, 1))
        up = model.set_variable("_x", "ubar_prev", shape=(m, 1))
        u = model.set_variable("_u", "ubar", shape=(m, 1))
        vr = model.set_variable("_tvp", "vr")
        w1r = model.set_variable("_tvp", "w1r")
        move = model.set_variable("_tvp", "move")
        A = ca.SX.zeros(n, n)  # eq. 19
        A[0, 1] = w1r
        A[1, 0] = -w1r
        A[1, 2] = vr
        B = np.zeros((n, m))
        B[0, 0] = 1.0
        B[2, 1] = 1.0
        if n == 4:
            B[3, 2] = 1.0
        du = move * (u - up)
        u_eff = up + du
        model.set_rhs("qe", qe + T * (A @ qe + B @ u_eff))  # eq. 20
        model.set_rhs("ubar_prev", u_eff)
        model.setup()

        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = Np
        mpc.settings.t_step = T
        mpc.settings.n_robust = 0
        mpc.settings.store_full_solution = False
        mpc.settings.supress_ipopt_output()
        if nlpsol_opts:
            mpc.settings.nlpsol_opts.update(nlpsol_opts)
        # after model.setup(), expressions use the model's own symbols (model.x, model.u, ...)
        qe, up, u = model.x["qe"], model.x["ubar_prev"], model.u["ubar"]
        du = model.tvp["move"] * (u - up)
        Qd = np.diag(np.asarray(s.Q[:n]))
        cost = qe.T @ Qd @ qe
        mpc.set_objective(lterm=cost, mterm=cost)
        mpc.set_rterm(ubar=np.asarray(s.R[:m]).reshape(m, 1))
        mpc.bounds["lower", "_u", "ubar"] = np.asarray(s.ubar_min[:m])
        mpc.bounds["upper", "_u", "ubar"] = np.asarray(s.ubar_max[:m])
        mpc.set_nl_cons("dubar_upper", du, ub=np.asarray(s.dubar_max[:m]))
        mpc.set_nl_cons("dubar_lower", -du, ub=-np.asarray(s.dubar_min[:m]))

        self._vr = 0.0
        self._w1r = 0.0
        tvp = mpc.get_tvp_template()
        moves = [1.0 if (k < Nc or not self.emulate_control_horizon) else 0.0
                 for k in range(Np + 1)]

        def tvp_fun(_t):
            for k in range(Np + 1):
                tvp["_tvp", k, "vr"] = self._vr
                tvp["_tvp", k, "w1r"] = self._w1r
                tvp["_tvp", k, "move"] = moves[k]
            return tvp

        mpc.set_tvp_fun(tvp_fun)
        with warnings.catch_warnings():
            # do-mpc 5.1's own validity check calls numpy on casadi values (casadi >= 3.8 warns)
            warnings.filterwarnings("ignore", category=FutureWarning, module="casadi")
            mpc.setup()
        mpc.x0 = np.zeros((n + m, 1))
        mpc.u0 = np.zeros((m, 1))
        mpc.set_initial_guess()
        self.mpc = mpc
        self.status = ""

    def step(self, qe, ubar_prev, vr: float, w1r: float) -> np.ndarray:
        """Set the tvp and ū(t−1), call ``make_step``, return the first move Δū*(t), shape (m,).

        Returns NaNs if IPOPT does not report success (see :attr:`status`).
        """
        qe = np.asarray(qe, dtype=float)
        up = np.asarray(ubar_prev, dtype=float)
        self._vr, self._w1r = float(vr), float(w1r)
        self.mpc.u0 = up.reshape(-1, 1)  # the rterm's u_{−1}: the Δū penalty is relative to ū(t−1)
        u0 = self.mpc.make_step(np.concatenate([qe, up]).reshape(-1, 1))
        stats = self.mpc.solver_stats
        self.status = str(stats.get("return_status", ""))
        if not stats.get("success", False):
            return np.full(self.m, np.nan)
        return np.asarray(u0, dtype=float).ravel() - up


# --------------------------------------------------------------------------------------------
# inputs and comparison
# --------------------------------------------------------------------------------------------
def mpc_inputs_from_result(result, *, check: bool = True, tol: float = 1e-9) -> list[MPCInput]:
    """The MPC's inputs ``(qe, ū(t−1), vr, w1r)`` at each of its steps in a closed-loop run.

    Parameters
    ----------
    result : SimulationResult
        From :func:`trailersim.sim.simulate`.
    check : bool
        Replay the inputs through a fresh :class:`LTVMPC` and raise ``ValueError`` unless
        the moves equal ``result.dubar`` to ``tol`` (about 0.3 ms per step). This catches runs
        whose MPC did not see ``result.qe`` (measurement noise or delay) or whose QPs were
        forced to fail — not valid benchmark inputs.
    tol : float
        Tolerance of the check. Replaying with the same QP build as the run is bit-exact; the
        readable and compiled builds differ by ~1e-13.

    Returns
    -------
    list of tuple
        One ``(qe, ubar_prev, vr, w1r)`` per row of ``result.dubar``: MPC step k is plant sample
        ``j = k s``, ``s = T / plant_step`` the plant steps per sample; ``qe = result.qe[j, :n]``
        (n = 4 active, 3 passive), ``ū(t−1) = result.ubar[j − 1]`` (0 at k = 0: ū(−1) = 0), and
        ``(vr, w1r) = result.u_ref[j, :2]``.
    """
    sc = result.scenario
    n, m = _dims(sc.vehicle)
    steps_per_sample = round(sc.controller.mpc.T / sc.plant_step)
    out: list[MPCInput] = []
    for k in range(len(result.dubar)):
        j = k * steps_per_sample
        if j >= len(result.qe):
            break
        up = np.zeros(m) if k == 0 else np.array(result.ubar[j - 1, :m], dtype=float)
        out.append((
            np.array(result.qe[j, :n], dtype=float),
            up,
            float(result.u_ref[j, 0]),
            float(result.u_ref[j, 1]),
        ))
    if check:
        mpc = LTVMPC(sc.controller.mpc, model=sc.vehicle)
        for k, inp in enumerate(out):
            err = float(np.max(np.abs(mpc.step(*inp).dubar - result.dubar[k, :m])))
            if not err <= tol:
                raise ValueError(
                    f"mpc_inputs_from_result: replaying MPC step {k} gives a move {err:.3g} away "
                    "from result.dubar: this run's MPC did not see result.qe (measurement noise "
                    "or delay?) or its QP was forced to fail; it cannot be replayed"
                )
    return out


def peer_versions() -> dict[str, str | None]:
    """Installed versions of the peers and their solvers (None: not installed)."""
    from importlib import metadata

    out: dict[str, str | None] = {}
    for dist in ("cvxpy", "clarabel", "do-mpc", "casadi"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


_PEER_MODULES = {"cvxpy": ("cvxpy",), "do_mpc": ("casadi", "do_mpc")}


def _import_peer(name: str) -> str:
    """Import a peer's modules; return "" if they are installed, else the reason."""
    try:
        with warnings.catch_warnings():
            # do-mpc warns at import about its optional features (ONNX, OPC UA, torch)
            warnings.simplefilter("ignore", UserWarning)
            for mod in _PEER_MODULES[name]:
                importlib.import_module(mod)
    except ImportError as exc:
        return f"not installed ({exc}); install the 'bench' extra: pip install trailersim[bench]"
    return ""


def _make_peer(name: str, settings: MPCSettings, kind: str, options: dict[str, Any]):
    if name == "cvxpy":
        return CvxpyMPC(settings, kind, **options)
    if name == "do_mpc":
        return DoMPC(settings, kind, **options)
    raise ValueError(f"unknown peer {name!r}: choose from {PEERS}")


def _subsample(n_steps: int, max_steps: int | None) -> np.ndarray:
    if max_steps is None or max_steps >= n_steps:
        return np.arange(n_steps)
    if max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r} is invalid: must be >= 1 or None")
    return np.unique(np.linspace(0, n_steps - 1, max_steps).round().astype(int))


def _times_summary(times_s: list[float]) -> dict[str, float]:
    us = np.asarray(times_s) * 1e6
    return {
        "mpc_step_us_median": float(np.median(us)),
        "mpc_step_us_p99": float(np.percentile(us, 99)),
    }


def compare_peers(
    steps: list[MPCInput],
    settings: MPCSettings | None = None,
    kind: str = "active",
    *,
    peers: tuple[str, ...] = PEERS,
    max_steps: int | None = None,
    peer_options: dict[str, dict[str, Any]] | None = None,
    isolated: bool = True,
    repeats_ours: int = 5,
) -> dict[str, dict[str, Any]]:
    """Run ours and each installed peer on the same MPC inputs; time the steps, compare the moves.

    Parameters
    ----------
    steps : list of (qe, ubar_prev, vr, w1r)
        Recorded MPC inputs, in order (e.g. :func:`mpc_inputs_from_result`).
    settings : MPCSettings, optional
        The controller's settings (default: the paper's).
    kind : {"active", "passive"}
    peers : tuple of str
        Which peers to run (subset of :data:`PEERS`).
    max_steps : int, optional
        Use at most this many steps, evenly spaced over ``steps`` (first and last included).
    peer_options : dict, optional
        Constructor options per peer, e.g. ``{"do_mpc": {"emulate_control_horizon": False}}``.
    isolated : bool
        Also time each controller alone (a fresh instance over all the steps).
    repeats_ours : int
        Isolated passes of ours (the per-step median over them; ours takes ~1 % of a peer's time,
        so one pass would be at the mercy of a single interruption). Each peer runs once.

    Returns
    -------
    dict
        ``"ours"``: ``mpc_step_us_median``, ``mpc_step_us_p99`` (interleaved), ``isolated``
        (``mpc_step_us_median``, ``mpc_step_us_p99``, if ``isolated``), ``n_steps``, ``solver``.
        Each peer: if installed, ``available`` True, ``mpc_step_us_median``, ``mpc_step_us_p99``
        (interleaved), ``isolated`` (the same, alone), ``ratio_interleaved`` and
        ``ratio_isolated`` (peer ÷ ours, medians; ``ratio_isolated`` only if ``isolated``),
        ``ratio_p99_interleaved``, ``max_move_diff`` (max over steps of ‖Δū_peer − Δū_ours‖∞, NaN
        moves count as inf), ``failures`` (steps the peer did not solve), ``setup_s``
        (construction, excluded from the step times), ``n_steps``; otherwise ``available`` False
        and ``reason``.

    Notes
    -----
    The wall time of each step is ``time.perf_counter`` around ``step`` only. Interleaved: at each
    recorded step ours, then each peer, so all see the same load, but every step starts in caches
    the others have just filled — which costs ours, the smallest, the most. Isolated: each
    controller alone over the same steps, one after the other. Each controller keeps its own
    warm-start state across the steps it is given.
    """
    s = settings if settings is not None else MPCSettings()
    n, m = _dims(kind)
    peer_options = peer_options or {}
    idx = _subsample(len(steps), max_steps)
    if len(idx) == 0:
        raise ValueError("compare_peers: no steps given")

    out: dict[str, dict[str, Any]] = {}
    live: dict[str, Any] = {}
    for name in peers:
        if name not in PEERS:
            raise ValueError(f"unknown peer {name!r}: choose from {PEERS}")
        reason = _import_peer(name)  # import first: setup_s is the controller's, not the import's
        if reason:
            out[name] = {"available": False, "reason": reason}
            continue
        t0 = time.perf_counter()
        live[name] = _make_peer(name, s, kind, peer_options.get(name, {}))
        out[name] = {"available": True, "setup_s": time.perf_counter() - t0}

    ours = LTVMPC(s, model=kind, fast=True)  # the product's path (compiled QP build)
    qe0, up0, vr0, w1r0 = steps[int(idx[0])]
    LTVMPC(s, model=kind, fast=True).step(  # import/compile, untimed, on a throwaway one
        np.asarray(qe0, dtype=float)[:n], np.asarray(up0, dtype=float)[:m], vr0, w1r0
    )
    t_ours: list[float] = []
    t_peer: dict[str, list[float]] = {k: [] for k in live}
    diff: dict[str, float] = {k: 0.0 for k in live}
    fails: dict[str, int] = {k: 0 for k in live}
    for i in idx:
        qe, up, vr, w1r = steps[int(i)]
        qe = np.asarray(qe, dtype=float)[:n]
        up = np.asarray(up, dtype=float)[:m]
        t0 = time.perf_counter()
        ref = ours.step(qe, up, vr, w1r).dubar
        t_ours.append(time.perf_counter() - t0)
        for name, peer in live.items():
            t0 = time.perf_counter()
            du = peer.step(qe, up, vr, w1r)
            t_peer[name].append(time.perf_counter() - t0)
            if not np.all(np.isfinite(du)):
                fails[name] += 1
                diff[name] = float("inf")
            else:
                diff[name] = max(diff[name], float(np.max(np.abs(du - ref))))

    out["ours"] = {**_times_summary(t_ours), "n_steps": len(idx), "solver": s.solver}
    for name in live:
        summ = _times_summary(t_peer[name])
        out[name].update(summ)
        out[name].update({
            "ratio_interleaved": summ["mpc_step_us_median"] / out["ours"]["mpc_step_us_median"],
            "ratio_p99_interleaved": summ["mpc_step_us_p99"] / out["ours"]["mpc_step_us_p99"],
            "max_move_diff": diff[name],
            "failures": fails[name],
            "n_steps": len(idx),
        })
    if not isolated:
        return out
    inputs = [(np.asarray(q, dtype=float)[:n], np.asarray(u, dtype=float)[:m], vr, w1r)
              for q, u, vr, w1r in (steps[int(i)] for i in idx)]
    alone = np.empty((max(1, int(repeats_ours)), len(inputs)))
    for r in range(alone.shape[0]):
        alone[r] = _time_alone(LTVMPC(s, model=kind, fast=True), inputs)
    out["ours"]["isolated"] = _times_summary(np.median(alone, axis=0))
    for name in live:
        peer = _make_peer(name, s, kind, peer_options.get(name, {}))
        out[name]["isolated"] = _times_summary(_time_alone(peer, inputs))
        out[name]["ratio_isolated"] = (out[name]["isolated"]["mpc_step_us_median"]
                                       / out["ours"]["isolated"]["mpc_step_us_median"])
    return out


def _time_alone(controller, inputs: list[MPCInput]) -> list[float]:
    """Wall time of each ``controller.step`` over ``inputs``, nothing else in between [s]."""
    times = []
    for qe, up, vr, w1r in inputs:
        t0 = time.perf_counter()
        controller.step(qe, up, vr, w1r)
        times.append(time.perf_counter() - t0)
    return times
