"""The LTV model-predictive control of the posture (Liu et al. 2020, Section 4, eqs. 17–29).

The kinematic tracking error ``qe = [ex, ey, ephi, etheta]`` (eq. 17, reference frame of the
tractor reference) obeys, linearised about the reference (eq. 19),

    qe_dot = A(t) qe + B ubar,   ubar = [v cos(ephi) − vr, w1 − w1r, w2 − w2r]

with ``A = [[0, w1r, 0, 0], [−w1r, 0, vr, 0], [0, 0, 0, 0], [0, 0, 0, 0]]`` and
``B = [[1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 1]]``, discretised as ``A_k = I + A T``,
``B_k = B T`` (eq. 20). The MPC works on increments of ``ubar`` with the augmented state
``xi = [qe; ubar(k−1)]`` (eqs. 21–23), predicts ``Np`` steps with ``Nc`` moves (eq. 24), and solves
the QP of eq. 27,

    min  ½ zᵀ blockdiag(H, 2ρ) z + [g; 0]ᵀ z,   z = [ΔU; ε]
    s.t. Δū_min ≤ Δū(t+k) ≤ Δū_max,
         ū_min ≤ ū(t−1) + Σ_{j≤k} Δū(t+j) ≤ ū_max,    k = 0 … Nc−1     (eq. 26)

with ``H = 2 (Θᵀ Q Θ + R)`` and ``g = 2 Θᵀ Q (Ψ ξ)``. The first move is applied (eq. 28) and the
desired velocities for the dynamic level follow from eq. 29 (see :func:`desired_velocities`).

The passive vehicle has no trailer input: the same MPC runs on ``(ex, ey, ephi)`` with
inputs ``(v, w1)`` (docs/model.md §10.5).

The slack ``ε`` (eq. 25) enters no constraint of the paper's formulation, so it is inert there.
Here it softens optional limits — the ū bounds (``soft_ubar_bounds``) and a bound on the predicted
hitch angle (``hitch_angle_limit``) — and is reported every step. Both are off by default, so the
paper's experiment stays the paper's.

References
----------
Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
eqs. 17–29.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from trailersim._renamed import old_name
from trailersim._validate import per_entry
from trailersim.control.mpc_settings import MAX_NP_NC, QP_SOLVERS, MPCSettings
from trailersim.control.qp import INF as _INF
from trailersim.control.qp import QPResult, solve_qp
from trailersim.errors import SettingsError

__all__ = [
    "MPCSettings",
    "LTVMPC",
    "MPCStep",
    "QPResult",
    "solve_qp",
    "error_model",
    "desired_velocities",
    "QP_SOLVERS",
    "MAX_NP_NC",
]


def __getattr__(name: str):
    return old_name(__name__, globals(), name)  # MPCController: LTVMPC, deprecated


def error_model(vr: float, w1r: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous linearised error model ``qe_dot = A qe + B ū`` (eq. 19).

    Parameters
    ----------
    vr, w1r : float
        Reference speed [m/s] and tractor yaw rate [rad/s] at the linearisation time.
    n : {4, 3}
        4 for the active vehicle (state ``[ex, ey, ephi, etheta]``, inputs ``[v, w1, w2]``),
        3 for the passive vehicle (state ``[ex, ey, ephi]``, inputs ``[v, w1]``).

    Returns
    -------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, n − 1)
    """
    A = np.zeros((n, n))
    A[0, 1] = w1r  # eq. 19
    A[1, 0] = -w1r
    A[1, 2] = vr
    B = np.zeros((n, n - 1))
    B[0, 0] = 1.0
    for i in range(1, n - 1):  # w1 turns ephi; each further input turns its heading (etheta)
        B[i + 1, i] = 1.0
    return A, B


def desired_velocities(
    ubar: np.ndarray, ref_u: np.ndarray, ephi: float, cos_min: float = 0.1
) -> np.ndarray:
    """Desired velocities for the dynamic level (eq. 29).

    ``vc = (ū1 + vr) / cos(ephi)``, ``w1c = ū2 + w1r``, ``w2c = ū3 + w2r``. The division by
    ``cos(ephi)`` is guarded (docs/model.md §10.7): ``cos(ephi)`` is kept at least ``cos_min`` in
    magnitude.
    """
    c = math.cos(ephi)
    if abs(c) < cos_min:
        c = math.copysign(cos_min, c)
    uc = np.asarray(ubar, dtype=float) + np.asarray(ref_u, dtype=float)
    uc[0] = uc[0] / c
    return uc


class MPCStep(NamedTuple):
    """Record of one MPC step.

    Attributes
    ----------
    ubar : ndarray, shape (m,)
        Applied ``ū(t) = ū(t−1) + Δū*(t)`` (eq. 28).
    dubar : ndarray, shape (m,)
        Applied move ``Δū*(t)``.
    ok : bool
        The solver returned an optimal solution (False: the fallback was used).
    status : int
        The solver's raw exit flag (DAQP: 1 optimal, negative: failure; −100 a forced failure;
        the flags of quadprog, qpsolvers and callables are in :mod:`trailersim.control.qp`).
    iterations : int
        Solver iterations.
    solve_time : float
        Wall time of build + solve [s].
    slack : float
        The slack ε at the optimum (0 unless a softened constraint is active).
    fallback : str
        "" if the QP was solved, "shifted_plan" or "hold" if a fallback move was used.
    """

    ubar: np.ndarray
    dubar: np.ndarray
    ok: bool
    status: int
    iterations: int
    solve_time: float
    slack: float
    fallback: str


@dataclass(init=False)
class LTVMPC:
    """The linear time-varying MPC of eqs. 21–28: builds and solves the QP, one step a sample.

    The algorithm, not a controller of the protocol: the posture controller that runs it at the
    MPC rate is :class:`~trailersim.control.cascade.MPCPosture`.

    Parameters
    ----------
    settings : MPCSettings
        Horizons, weights, bounds and solver.
    model : str or VehicleModel
        The vehicle (a registered name or a model): its ``n_u`` inputs ``[v, w1(, w2)]`` give the
        error state ``[ex, ey, ephi(, etheta)]``. Active: 4 states, 3 inputs; passive: 3 states
        and inputs ``[v, w1]`` (docs/model.md §10.5).
    fast : bool
        Build the QP with the compiled kernel (the paper's formulation only, see :attr:`compiled`).
    kind : str or VehicleModel, keyword only
        Deprecated: the former name of ``model`` (a DeprecationWarning).

    Notes
    -----
    The MPC keeps the previous optimal plan, used as a fallback (shifted by one sample,
    clipped to the bounds) if the solver fails; if no plan is left, ``ū`` is held (Δū = 0, which is
    always feasible). Every fallback is reported in :class:`MPCStep`.

    Examples
    --------
    >>> mpc = LTVMPC(MPCSettings.paper(), model="active")
    >>> step = mpc.step([0.1, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0], vr=0.12, w1r=0.1)
    >>> bool(step.ok), step.dubar.shape
    (True, (3,))
    """

    settings: MPCSettings = field(default_factory=MPCSettings)
    model: Any = "active"
    fast: bool = False

    def __init__(self, settings: MPCSettings | None = None, model: Any = None,
                 fast: bool = False, *, kind: Any = None) -> None:
        if kind is not None:
            name = type(self).__name__
            if model is not None:
                raise TypeError(f"{name}: give the vehicle once, as model= (kind= is its "
                                "deprecated name)")
            warnings.warn(f"{name}(kind=...) is deprecated: the vehicle argument is model=",
                          DeprecationWarning, stacklevel=2)
            model = kind
        self.settings = MPCSettings() if settings is None else settings
        self.model = "active" if model is None else model
        self.fast = fast
        self.__post_init__()

    @property
    def kind(self) -> Any:
        """Deprecated: the former name of :attr:`model`."""
        warnings.warn(f"{type(self).__name__}.kind is deprecated: the vehicle is .model",
                      DeprecationWarning, stacklevel=2)
        return self.model

    def __post_init__(self) -> None:
        from trailersim.model import vehicle_model

        model = vehicle_model(self.model)  # a registered name or a VehicleModel
        s = self.settings
        m = model.n_u  # inputs [v, w1(, w2)]; error state [ex, ey, ephi(, etheta)]
        n = m + 1
        if not model.steered_trailer and s.hitch_angle_limit is not None:
            raise SettingsError(
                "MPCSettings.hitch_angle_limit is set, but the passive vehicle's MPC has no "
                "trailer state to bound: set it to None for the passive vehicle"
            )
        self.n, self.m = n, m
        Np, Nc = s.Np, s.Nc
        # every per-entry setting sized to the vehicle (a train: the trailer's repeated, §13.6)
        Qd, Rd = per_entry(s.Q, n), per_entry(s.R, m)
        self._Qdiag = np.tile(Qd, Np)  # Q = blockdiag over the horizon
        self._Rdiag = np.tile(Rd, Nc)
        self._ubar_min = per_entry(s.ubar_min, m)
        self._ubar_max = per_entry(s.ubar_max, m)
        nz = Nc * m + 1  # z = [ΔU; ε]
        # simple bounds on z: the moves (eq. 26) and ε >= 0
        self._lb = np.concatenate([np.tile(per_entry(s.dubar_min, m), Nc), [0.0]])
        self._ub = np.concatenate([np.tile(per_entry(s.dubar_max, m), Nc), [_INF]])
        # cumulative-sum matrix 𝒜 = tril(ones(Nc)) ⊗ I_m (eq. 26)
        self._Acum = np.kron(np.tril(np.ones((Nc, Nc))), np.eye(m))
        self._nz = nz
        self._plan: np.ndarray | None = None
        # the compiled build covers the paper's formulation (hard ū bounds, no hitch limit)
        self._compiled = bool(self.fast) and not s.soft_ubar_bounds and s.hitch_angle_limit is None
        if self._compiled:
            ncm = Nc * m
            self._H = np.zeros((nz, nz))
            self._f = np.zeros(nz)
            self._A = np.ascontiguousarray(np.hstack([self._Acum, np.zeros((ncm, 1))]))
            self._bu_all = np.concatenate([self._ub, np.zeros(ncm)])
            self._bl_all = np.concatenate([self._lb, np.zeros(ncm)])
            self._Qd = np.ascontiguousarray(Qd)
            self._Rd = np.ascontiguousarray(Rd)
            self._G = np.zeros((Np, n, m))
            self._E = np.zeros((Np, n))
            self._bl_ws = self._bl_all[nz:]  # views: the cumulative bounds that the build fills
            self._bu_ws = self._bu_all[nz:]
            # looked up once: an import statement per step costs as much as the build itself
            import daqp

            from trailersim.control import _mpc_kernels

            self._daqp_solve = daqp.solve
            # the paper's vehicles' build covers n <= 4; a train's every further heading
            self._mpc_build = _mpc_kernels.mpc_build if n <= 4 else _mpc_kernels.mpc_build_train
            self._native = None  # DAQP's C entry on this workspace (native_qp)
            self._planbuf = np.zeros((Nc, m))  # the plan of the C entry's path, its state
            self._planstate = np.zeros(2, dtype=np.int64)  # [first row, rows left]
            self._dubar = np.zeros(m)
            self._dlo = np.ascontiguousarray(self._lb[:m])
            self._dhi = np.ascontiguousarray(self._ub[:m])
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan (start of a new run)."""
        self._plan = None
        if self._compiled:
            self._planstate[:] = 0

    def native_qp(self):
        """DAQP's C entry on the compiled workspace (a
        :class:`~trailersim.control._daqp_native.NativeQP`), or None where it is not usable
        (another solver, another formulation, a DAQP whose layout is not checked)."""
        if not self._compiled or self.settings.solver != "daqp":
            return None
        if self._native is None:
            from trailersim.control import _daqp_native

            if not _daqp_native.native():
                return None
            self._native = _daqp_native.NativeQP(self._H, self._f, self._A, self._bu_all,
                                                 self._bl_all, self.settings.max_iterations)
        return self._native

    @property
    def compiled(self) -> bool:
        """The QP is built by the compiled kernel (``fast`` and the paper's formulation)."""
        return self._compiled

    # -- prediction matrices (eqs. 21–24) -------------------------------------------------
    def prediction_matrices(self, vr: float, w1r: float) -> tuple[np.ndarray, np.ndarray]:
        """Ψ and Θ of the stacked prediction ``Y = Ψ ξ + Θ ΔU`` (eq. 24), frozen at (vr, w1r).

        Returns
        -------
        Psi : ndarray, shape (Np n, n + m)
        Theta : ndarray, shape (Np n, Nc m)
        """
        s = self.settings
        n, m, Np, Nc, T = self.n, self.m, s.Np, s.Nc, s.T
        A, B = error_model(vr, w1r, n)
        Ak = np.eye(n) + A * T  # eq. 20
        Bk = B * T
        Abar = np.zeros((n + m, n + m))  # eq. 22
        Abar[:n, :n] = Ak
        Abar[:n, n:] = Bk
        Abar[n:, n:] = np.eye(m)
        Bbar = np.vstack([Bk, np.eye(m)])
        Psi = np.empty((Np * n, n + m))
        CAB = np.empty((Np, n, m))  # C̄ Ā^i B̄, i = 0 … Np−1
        P = np.eye(n + m)
        for i in range(Np):
            CAB[i] = (P @ Bbar)[:n]
            P = Abar @ P
            Psi[i * n : (i + 1) * n] = P[:n]
        Theta = np.zeros((Np * n, Nc * m))
        for i in range(Np):  # η(t+i+1) depends on Δū(t+j), j ≤ i
            for j in range(min(i + 1, Nc)):
                Theta[i * n : (i + 1) * n, j * m : (j + 1) * m] = CAB[i - j]
        return Psi, Theta

    def build_qp(
        self,
        qe: np.ndarray,
        ubar_prev: np.ndarray,
        vr: float,
        w1r: float,
        hitch_ref: np.ndarray | None = None,
    ) -> tuple[np.ndarray, ...]:
        """The QP of eq. 27 for the current step.

        Returns ``(Hz, fz, lb, ub, A, bl, bu)`` in the form of :func:`solve_qp`.
        """
        s = self.settings
        n, m, Nc = self.n, self.m, s.Nc
        xi = np.concatenate([qe, ubar_prev])  # eq. 21
        Psi, Theta = self.prediction_matrices(vr, w1r)
        QTheta = self._Qdiag[:, None] * Theta
        H = 2.0 * (Theta.T @ QTheta)  # eq. 27
        H[np.diag_indices_from(H)] += 2.0 * self._Rdiag
        e = Psi @ xi  # η_ref = 0
        g = 2.0 * (QTheta.T @ e)
        nz = self._nz
        Hz = np.zeros((nz, nz))
        Hz[:-1, :-1] = H
        Hz[-1, -1] = 2.0 * s.rho
        fz = np.concatenate([g, [0.0]])
        # cumulative ū bounds (eq. 26)
        base = np.tile(ubar_prev, Nc)
        umin = np.tile(self._ubar_min, Nc) - base
        umax = np.tile(self._ubar_max, Nc) - base
        rows, bl, bu = [], [], []
        if s.soft_ubar_bounds:
            col = np.ones((Nc * m, 1))
            rows += [np.hstack([self._Acum, -col]), np.hstack([self._Acum, col])]
            bl += [np.full(Nc * m, -_INF), umin]
            bu += [umax, np.full(Nc * m, _INF)]
        else:
            rows.append(np.hstack([self._Acum, np.zeros((Nc * m, 1))]))
            bl.append(umin)
            bu.append(umax)
        if s.hitch_angle_limit is not None:
            if hitch_ref is None:
                raise SettingsError(
                    "hitch_angle_limit is set: pass hitch_ref, the reference hitch angle "
                    f"φr − θr at the {s.Np} predicted samples"
                )
            # predicted hitch angle j: (e_{2+j} − e_{3+j}) + its reference at t + i T, for every
            # hitch of the error state (one for the paper's vehicle, N for a train)
            nh = n - 3
            c = np.zeros((nh, n))
            for j in range(nh):
                c[j, 2 + j], c[j, 3 + j] = 1.0, -1.0
            Crow = np.kron(np.eye(s.Np), c)
            href = np.asarray(hitch_ref, dtype=float).reshape(s.Np, -1)[:, :nh].reshape(-1)
            hfree = Crow @ e + href
            HT = Crow @ Theta
            col = np.ones((s.Np * nh, 1))
            lim = s.hitch_angle_limit
            rows += [np.hstack([HT, -col]), np.hstack([HT, col])]
            bl += [np.full(s.Np * nh, -_INF), -lim - hfree]
            bu += [lim - hfree, np.full(s.Np * nh, _INF)]
        A = np.vstack(rows)
        return Hz, fz, self._lb, self._ub, A, np.concatenate(bl), np.concatenate(bu)

    def _build_compiled(self, qe, ubar_prev, vr, w1r) -> None:
        """Build the QP with the compiled kernel (same equations as :meth:`build_qp`) into the
        preallocated arrays that :meth:`step_prepared` solves."""
        s = self.settings
        self._mpc_build(float(vr), float(w1r), qe, ubar_prev, self.n, self.m, s.Np, s.Nc, s.T,
                        self._Qd, self._Rd, s.rho, self._ubar_min, self._ubar_max, self._H,
                        self._f, self._bl_ws, self._bu_ws, self._G, self._E)

    def workspace(self) -> dict:
        """The preallocated QP arrays of the compiled path, for a caller that builds the QP itself
        (the fast simulation engine fuses the build into its compiled loop)."""
        if not self._compiled:
            raise SettingsError("workspace() needs LTVMPC(fast=True) with the paper's "
                                "formulation (no soft bounds, no hitch limit)")
        return {"H": self._H, "f": self._f, "bl": self._bl_ws, "bu": self._bu_ws,
                "G": self._G, "E": self._E, "Qd": self._Qd, "Rd": self._Rd,
                "umin": self._ubar_min, "umax": self._ubar_max, "dlo": self._dlo,
                "dhi": self._dhi, "plan": self._planbuf, "plan_state": self._planstate,
                "dubar": self._dubar}

    def fallback_move(self, ubar_prev: np.ndarray) -> tuple[np.ndarray, str]:
        """The move used when the QP fails: the previous plan shifted by one sample, or, when no
        plan is left, holding ū (Δū = 0, always feasible); clipped to the bounds of eq. 26."""
        m = self.m
        if self._plan is not None and self._plan.shape[0] > 1:
            self._plan = self._plan[1:]
            dubar = self._plan[0].copy()
            fallback = "shifted_plan"
        else:
            self._plan = None
            dubar = np.zeros(m)
            fallback = "hold"
        dubar = np.clip(dubar, self._lb[:m], self._ub[:m])
        dubar = np.clip(dubar, self._ubar_min - ubar_prev, self._ubar_max - ubar_prev)
        return dubar, fallback

    def step_prepared(self, ubar_prev: np.ndarray, t0: float,
                      force_failure: bool = False) -> MPCStep:
        """Solve the QP already built in the workspace (compiled path) and apply the first move;
        ``t0`` is the ``time.perf_counter()`` at which the step (its build) began."""
        native = self.native_qp()
        if native is not None:
            return self._step_native(native, ubar_prev, t0, force_failure)
        if force_failure:
            flag, iterations = -100, 0
        else:
            z, _fval, flag, info = self._daqp_solve(self._H, self._f, self._A, self._bu_all,
                                                    self._bl_all,
                                                    iter_limit=self.settings.max_iterations)
            iterations = info["iterations"]
            if flag == 1:  # DAQP's optimum is finite
                m = self.m
                # z is DAQP's fresh array: the plan and the move are views of it, not copies
                self._plan = z[:-1].reshape(-1, m)
                dubar = z[:m]
                return MPCStep(ubar_prev + dubar, dubar, True, flag, iterations,
                               time.perf_counter() - t0, float(z[-1]), "")
        dubar, fallback = self.fallback_move(ubar_prev)
        return MPCStep(ubar_prev + dubar, dubar, False, flag, iterations,
                       time.perf_counter() - t0, 0.0, fallback)

    def sync_plan(self) -> None:
        """The plan left (``_plan``) from the C entry's plan buffer and its state."""
        first, left = self._planstate
        self._plan = self._planbuf[first:first + left] if left else None

    def _step_native(self, native, ubar_prev, t0: float, force_failure: bool) -> MPCStep:
        """:meth:`step_prepared` through DAQP's C entry, the fallback compiled with it."""
        from trailersim.control._mpc_kernels import FALLBACKS, mpc_solve_call

        ubar = ubar_prev.copy()
        ok, flag, iterations, slack, fb = mpc_solve_call(
            native.ptrs, native.result, native.x, native.sense, bool(force_failure), ubar,
            self._dubar, self._planbuf, self._planstate, self._dlo, self._dhi, self._ubar_min,
            self._ubar_max)
        self.sync_plan()
        return MPCStep(ubar, self._dubar.copy(), bool(ok), int(flag), int(iterations),
                       time.perf_counter() - t0, float(slack), FALLBACKS[fb])

    def step(
        self,
        qe,
        ubar_prev,
        vr: float,
        w1r: float,
        hitch_ref=None,
        *,
        force_failure: bool = False,
    ) -> MPCStep:
        """One MPC step: build and solve the QP, apply the first move (eq. 28).

        Parameters
        ----------
        qe : array_like, shape (n,)
            Tracking error (eq. 17) with angles wrapped to (−π, π] [m, m, rad(, rad)].
        ubar_prev : array_like, shape (m,)
            ``ū(t−1)``.
        vr, w1r : float
            Reference speed and yaw rate at time t (the model is frozen over the horizon, eq. 23).
        hitch_ref : array_like, shape (Np,) or (Np, n_trailers), optional
            Reference hitch angle(s) at the predicted samples (only with ``hitch_angle_limit``;
            a train: every hitch, each limited).
        force_failure : bool
            Treat the solver as failed (for testing the fallback).

        Returns
        -------
        MPCStep
        """
        t0 = time.perf_counter()
        if type(qe) is not np.ndarray or qe.dtype != np.float64:
            qe = np.asarray(qe, dtype=float)
        if type(ubar_prev) is not np.ndarray or ubar_prev.dtype != np.float64:
            ubar_prev = np.asarray(ubar_prev, dtype=float)
        if qe.shape != (self.n,) or ubar_prev.shape != (self.m,):
            raise ValueError(
                f"LTVMPC.step: qe must have shape ({self.n},) and ubar_prev ({self.m},) "
                f"for this vehicle, got {qe.shape} and {ubar_prev.shape}"
            )
        s = self.settings
        m = self.m
        if self._compiled and s.solver == "daqp":
            self._build_compiled(qe, ubar_prev, vr, w1r)
            return self.step_prepared(ubar_prev, t0, force_failure)
        qp = self.build_qp(qe, ubar_prev, vr, w1r, hitch_ref)
        res = solve_qp(*qp, solver=s.solver, max_iterations=s.max_iterations)
        ok = res.ok and not force_failure and bool(np.all(np.isfinite(res.x)))
        if ok:
            z = res.x
            plan = z[:-1].reshape(s.Nc, m)
            self._plan = plan
            dubar = plan[0].copy()
            slack = float(z[-1])
            fallback = ""
        else:
            slack = 0.0
            dubar, fallback = self.fallback_move(ubar_prev)
        ubar = ubar_prev + dubar  # eq. 28
        return MPCStep(
            ubar=ubar,
            dubar=dubar,
            ok=ok,
            status=res.flag if not force_failure else -100,
            iterations=res.iterations,
            solve_time=time.perf_counter() - t0,
            slack=slack,
            fallback=fallback,
        )
