"""The optimal control problem of the nonlinear MPC, built stage by stage in CasADi (docs/nmpc.md).

:class:`NMPCProblem` writes the kinematic tracking problem of :class:`~trailersim.control.nmpc.
NonlinearMPC` as one NLP with the structure of an optimal control problem (multiple shooting),
hands it to ``casadi.nlpsol`` — FATROP (``structure_detection="auto"``) when CasADi has it, else
IPOPT — and solves it for a measured error and a reference preview, warm-started from the shifted
previous solution.

Variables, stage by stage (k = 0 … N−1, then the terminal state):

    x_k = [e_k; ū_{k−1}]   (e = [ex, ey, eφ, eθ], the posture error of eq. 17; ū_{−1} given)
    w_k = [ū_k (; s_k)]    (ū = u − u_r, the input's deviation from the reference; s_k ≥ 0 the
                            slack of the hitch-angle limit, when it is set)

Constraints of stage k, in this order (FATROP's structure detection reads a stage as its gap,
then its path constraints):

    x_{k+1} − [F(e_k, ū_k); ū_k] = 0,   x_0 = x̂_0 (k = 0 only),
    Δū_min ≤ ū_k − ū_{k−1} ≤ Δū_max,   −L − s_k ≤ φ_{k+1} − θ_{k+1} ≤ L + s_k (hitch limit),

the rate bound stage-local because ū_{k−1} is part of x_k (the augmentation of eqs. 21–22).
With ``obstacles`` (:class:`ObstacleRows`, docs/nmpc.md §9) each stage also has the site rows

    n_jᵀ c_j(x_{k+1}) + σ_k ≥ b_j,   j = 1 … D M,   σ_k ≥ 0 (one more entry of w_k),

c_j the world centre of body disc j at the knot (a function of e_{k+1} and the reference pose
there), (n_j, b_j) parameters chosen per step by the caller (an inactive row: n = 0, b = −1). F is
one RK4 step (or one Euler step) of the exact error kinematics (eq. 18 generalised, docs/nmpc.md
§2) over T with the reference at t_k, t_k + T/2, t_k + T, so the model is never frozen over the
horizon (unlike eq. 23).

CasADi is imported inside the functions that need it (the ``nmpc`` extra).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from trailersim.errors import SettingsError

__all__ = ["NMPCProblem", "NLPResult", "ObstacleRows", "casadi_module", "kinematics_function",
           "REF_FIELDS"]

#: The reference entries the problem takes at each half sample: speed, yaw rates, and the
#: reference's trailer-minus-tractor heading β = θr − φr [m/s, rad/s, rad/s, rad].
REF_FIELDS = ("v", "w1", "w2", "beta")
#: How far the interior-point solvers push the initial guess inside its bounds. Their defaults
#: (1e-2) move a warm start off the bounds it is active on; 1e-6 saves one iteration of five on
#: the paper's run (measured, docs/nmpc.md §5).
BOUND_PUSH = 1e-6
_NR = len(REF_FIELDS)


def casadi_module():
    """``import casadi``, or a one-line :class:`SettingsError` naming the extra to install."""
    try:
        import casadi
    except ImportError as exc:
        raise SettingsError(
            f"NonlinearMPC needs CasADi >= 3.6.7 ({exc}): install the extra, "
            "pip install 'trailersim[nmpc]'"
        ) from None
    return casadi


def _S_symbolic(model, q):
    """``S(q)`` of ``model`` as CasADi expressions: the model's own ``S`` if it accepts CasADi
    symbols, else the kinematics of docs/model.md §2 chosen by the model's capabilities."""
    ca = casadi_module()
    try:
        S = model.S(q)
        S = ca.SX(S) if not isinstance(S, ca.SX) else S
        if S.shape == (model.n_q, model.n_u):
            return S
    except Exception:  # noqa: BLE001 - a numeric-only S (the built-ins): use §2 below
        pass
    if model.n_q != 4:
        raise SettingsError(
            f"NonlinearMPC: vehicle {model.name!r} has n_q = {model.n_q}: the kinematics need the "
            "configuration [x1, y1, phi, theta] (or an S(q) that accepts CasADi symbols)")
    phi, theta = q[2], q[3]
    c, s = ca.cos(phi), ca.sin(phi)
    if model.steered_trailer and model.n_u == 3:  # active: θ̇ = w2 (eq. 3)
        return ca.vertcat(ca.horzcat(c, 0, 0), ca.horzcat(s, 0, 0), ca.horzcat(0, 1, 0),
                          ca.horzcat(0, 0, 1))
    if not model.steered_trailer and model.n_u == 2:  # passive: θ̇ = v sin(φ − θ)/d (§2)
        d = float(model.params.d)
        return ca.vertcat(ca.horzcat(c, 0), ca.horzcat(s, 0), ca.horzcat(0, 1),
                          ca.horzcat(ca.sin(phi - theta) / d, 0))
    raise SettingsError(
        f"NonlinearMPC: vehicle {model.name!r} (n_u = {model.n_u}, steered_trailer = "
        f"{model.steered_trailer}) has no known kinematics: give it an S(q) that accepts CasADi "
        "symbols")


def kinematics_function(model, check: bool = True):
    """``S(q) u`` of ``model`` as a CasADi Function ``(q, u) -> q̇``, checked against the model's
    numeric ``S`` at a few configurations (a :class:`SettingsError` if they differ)."""
    ca = casadi_module()
    q = ca.SX.sym("q", model.n_q)
    u = ca.SX.sym("u", model.n_u)
    S = _S_symbolic(model, q)
    fun = ca.Function("S_u", [q, u], [ca.mtimes(S, u)])
    if check:
        rng = np.random.default_rng(0)
        Sfun = ca.Function("S", [q], [S])
        for _ in range(4):
            qq = rng.uniform(-3.0, 3.0, model.n_q)
            err = float(np.max(np.abs(np.array(Sfun(qq)) - model.S(qq))))
            if not err <= 1e-12:
                raise SettingsError(
                    f"NonlinearMPC: the symbolic kinematics of vehicle {model.name!r} differ from "
                    f"its S(q) by {err:.3g} at q = {qq.round(3).tolist()}: give the model an S(q) "
                    "that accepts CasADi symbols")
    return fun


class ObstacleRows(NamedTuple):
    """The body discs the site rows of :class:`NMPCProblem` constrain (docs/nmpc.md §9).

    Attributes
    ----------
    centres : ndarray, shape (D, 2)
        Disc centres in their body's frame [m] (:func:`~trailersim.control.corridor.body_discs`).
    is_trailer : ndarray of bool, shape (D,)
        The disc rides on the trailer (else the tractor).
    rows_per_disc : int
        M, the most half-planes per disc and knot (the NLP has N D M site rows, built once).
    slack_weight, slack_linear : float
        The weight ``slack_weight σ² + slack_linear σ`` of each stage's site slack σ_k.
    """

    centres: np.ndarray
    is_trailer: np.ndarray
    rows_per_disc: int
    slack_weight: float
    slack_linear: float


class NLPResult(NamedTuple):
    """One solve of the NLP.

    Attributes
    ----------
    ok : bool
        The solver reported success and the solution is finite.
    status : str
        The solver's return status (``"forced_failure"`` for a failure injected by the caller,
        ``"exception: …"`` if the solver raised).
    iterations : int
        Solver iterations.
    solve_time : float
        Wall time of packing the inputs, the solve and reading the solution [s].
    ubar : ndarray, shape (N, m)
        The planned deviations ū_0 … ū_{N−1} from the reference inputs (NaN if not ``ok``).
    e : ndarray, shape (N + 1, 4)
        The predicted errors e_0 … e_N.
    slack : float
        The largest hitch-angle slack s_k [rad] (0 without the limit).
    site_slack : float
        The largest site slack σ_k [m] (0 without ``obstacles``).
    """

    ok: bool
    status: str
    iterations: int
    solve_time: float
    ubar: np.ndarray
    e: np.ndarray
    slack: float
    site_slack: float = 0.0


class NMPCProblem:
    """The NLP of the nonlinear MPC for one vehicle and one set of settings, built once.

    Parameters
    ----------
    settings : NMPCSettings
        Horizon, sample time, weights, bounds, solver and tolerance.
    model : VehicleModel
        The controller's model of the vehicle (its kinematics ``S(q)`` and trailer distance
        ``params.d``).
    obstacles : ObstacleRows, optional
        Add the site rows (module docstring); None: the NLP without them (unchanged).

    Notes
    -----
    :meth:`solve` takes the measured error e₀ (eq. 17), ū_{−1} and the reference at the 2N + 1
    half samples t + jT/2; it returns :class:`NLPResult` and keeps the solution, shifted by one
    sample, as the next initial guess (:meth:`reset` forgets it).
    """

    def __init__(self, settings, model, obstacles: ObstacleRows | None = None) -> None:
        ca = casadi_module()
        self.settings = s = settings
        self.model = model
        self.obstacles = obstacles
        self.m = m = model.n_u
        self.ne = ne = 4
        self.nx = nx = ne + m
        self.hitch = s.hitch_angle_limit is not None
        self.site = obstacles is not None
        self.nw = nw = m + (1 if self.hitch else 0) + (1 if self.site else 0)
        N, T = s.N, s.T
        d = float(model.params.d)
        Su = kinematics_function(model)

        # error kinematics in the frame of the reference tractor: q' = [ex, ey, eφ, eθ + β]
        e = ca.SX.sym("e", ne)
        ub = ca.SX.sym("ubar", m)
        r = ca.SX.sym("r", _NR)
        vr, w1r, w2r, beta = r[0], r[1], r[2], r[3]
        u = ub + ca.vertcat(vr, w1r, w2r)[:m]
        qd = Su(ca.vertcat(e[0], e[1], e[2], e[3] + beta), u)
        edot = ca.vertcat(qd[0] - vr + w1r * e[1], qd[1] - w1r * e[0], qd[2] - w1r, qd[3] - w2r)
        f = ca.Function("edot", [e, ub, r], [edot])

        r0, rh, r1 = ca.SX.sym("r0", _NR), ca.SX.sym("rh", _NR), ca.SX.sym("r1", _NR)
        if s.integrator == "rk4":
            k1 = f(e, ub, r0)
            k2 = f(e + 0.5 * T * k1, ub, rh)
            k3 = f(e + 0.5 * T * k2, ub, rh)
            k4 = f(e + T * k3, ub, r1)
            e_next = e + T / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        else:  # euler: the paper's first-order discretisation (eq. 20), used by the QP check
            e_next = e + T * f(e, ub, r0)
        F = ca.Function("F", [e, ub, r0, rh, r1], [e_next])
        #: One sample of the error kinematics, ``F(e, ū, r(t_k), r(t_k + T/2), r(t_k+1))``.
        self.step_function = F

        # the cost of a state e at a knot with reference heading offset β
        Q = np.asarray(s.Q, dtype=float)
        bk = ca.SX.sym("beta")
        eK = ca.vertcat(e[0] - d * (ca.cos(bk + e[3]) - ca.cos(bk)),  # K − K_r, reference frame
                        e[1] - d * (ca.sin(bk + e[3]) - ca.sin(bk)))
        lx = ca.Function("lx", [e, bk], [ca.dot(Q * e, e) + s.q_trailer * ca.dot(eK, eK)])
        hitch = ca.Function("hitch", [e, bk], [e[2] - e[3] - bk])  # φ − θ at the knot
        R = np.asarray(s.R[:m], dtype=float)
        Ru = np.asarray(s.R_u[:m], dtype=float)

        x0p = ca.SX.sym("x0", nx)
        refp = ca.SX.sym("ref", _NR * (2 * N + 1))
        params = [x0p, refp]
        if self.site:  # the reference pose at the knots 1 … N and the rows' (n, b)
            lc = np.asarray(obstacles.centres, dtype=float)
            trl = np.asarray(obstacles.is_trailer, dtype=bool)
            self.n_discs = D = lc.shape[0]
            self.rows_per_disc = M = int(obstacles.rows_per_disc)
            posep = ca.SX.sym("pose", 4 * N)
            rowp = ca.SX.sym("rows", 3 * N * D * M)  # per knot, disc, row: nx, ny, b
            params += [posep, rowp]
            pe = ca.SX.sym("pe", ne)
            pr = ca.SX.sym("pr", 4)  # xr, yr, φr, θr
            cr, sr = ca.cos(pr[2]), ca.sin(pr[2])
            Px = pr[0] + cr * pe[0] - sr * pe[1]  # eq. 17 inverted
            Py = pr[1] + sr * pe[0] + cr * pe[1]
            cen = []
            for j in range(D):
                ang = pr[3] + pe[3] if trl[j] else pr[2] + pe[2]
                ca_, sa = ca.cos(ang), ca.sin(ang)
                cx = Px + ca_ * lc[j, 0] - sa * lc[j, 1]
                cy = Py + sa * lc[j, 0] + ca_ * lc[j, 1]
                if trl[j]:  # K = P − d [cos θ, sin θ] (eq. 12)
                    cx, cy = cx - d * ca_, cy - d * sa
                cen += [cx, cy]
            #: The world disc centres ``(e, [xr, yr, φr, θr]) -> [c1x, c1y, …]`` [m].
            self.disc_function = ca.Function("discs", [pe, pr], [ca.vertcat(*cen)])

        def ref_at(j):
            return refp[_NR * j: _NR * (j + 1)]

        X = [ca.SX.sym(f"x{k}", nx) for k in range(N + 1)]
        W = [ca.SX.sym(f"w{k}", nw) for k in range(N)]
        z, g, self._g_eq = [], [], []
        J = 0
        self._rows = {"rate": [], "hitch": [], "site": []}
        for k in range(N):
            xk, wk = X[k], W[k]
            ek, uprev, uk = xk[:ne], xk[ne:], wk[:m]
            z += [xk, wk]
            du = uk - uprev
            J += ca.dot(R * du, du) + ca.dot(Ru * uk, uk)
            if k > 0:
                J += lx(ek, ref_at(2 * k)[3])
            e_next = F(ek, uk, ref_at(2 * k), ref_at(2 * k + 1), ref_at(2 * k + 2))
            # FATROP's structure detection reads each stage as: its gap, then its path rows
            g.append(X[k + 1] - ca.vertcat(e_next, uk))
            self._g_eq += [True] * nx
            if k == 0:
                g.append(xk - x0p)
                self._g_eq += [True] * nx
            self._rows["rate"].append(len(self._g_eq))
            g.append(du)
            self._g_eq += [False] * m
            if self.hitch:
                sk = wk[m]
                h = hitch(e_next, ref_at(2 * k + 2)[3])
                J += s.rho_hitch * (sk * sk + sk)
                self._rows["hitch"].append(len(self._g_eq))
                g.append(ca.vertcat(h - sk, h + sk))  # h − s ≤ L,  h + s ≥ −L
                self._g_eq += [False, False]
            if self.site:
                sg = wk[nw - 1]
                J += obstacles.slack_weight * sg * sg + obstacles.slack_linear * sg
                cen = self.disc_function(e_next, posep[4 * k: 4 * k + 4])
                base = 3 * k * D * M
                rows = []
                for j in range(D):
                    for i in range(M):
                        o = base + 3 * (j * M + i)
                        rows.append(rowp[o] * cen[2 * j] + rowp[o + 1] * cen[2 * j + 1] + sg
                                    - rowp[o + 2])
                self._rows["site"].append(len(self._g_eq))
                g.append(ca.vertcat(*rows))  # nᵀ c + σ − b ≥ 0
                self._g_eq += [False] * (D * M)
        J += s.terminal_weight * lx(X[N][:ne], ref_at(2 * N)[3])
        z.append(X[N])
        self.nz = nz = N * (nx + nw) + nx
        nlp = {"x": ca.vertcat(*z), "f": J, "g": ca.vertcat(*g), "p": ca.vertcat(*params)}
        self.solver_name = s.resolved_solver()
        self._nlp = nlp
        self.solver = ca.nlpsol("nmpc", self.solver_name, nlp, self._options())
        self.ng = ng = len(self._g_eq)

        # constant bounds: ū within [ubar_min, ubar_max], slacks ≥ 0, states free
        lbz, ubz = np.full(nz, -np.inf), np.full(nz, np.inf)
        for k in range(N):
            o = k * (nx + nw) + nx
            lbz[o: o + m], ubz[o: o + m] = s.ubar_min[:m], s.ubar_max[:m]
            if self.hitch:
                lbz[o + m] = 0.0
            if self.site:
                lbz[o + nw - 1] = 0.0
        self._lbz0, self._ubz0 = lbz, ubz
        lbg, ubg = np.zeros(ng), np.zeros(ng)
        for i in self._rows["rate"]:
            lbg[i: i + m], ubg[i: i + m] = s.dubar_min[:m], s.dubar_max[:m]
        for i in self._rows["hitch"]:
            L = s.hitch_angle_limit
            lbg[i], ubg[i] = -np.inf, L
            lbg[i + 1], ubg[i + 1] = -L, np.inf
        for i in self._rows["site"]:
            ubg[i: i + D * M] = np.inf
        self._lbg, self._ubg = lbg, ubg
        stride = nx + nw
        self._u_idx = np.array([k * stride + nx + i for k in range(N) for i in range(m)])
        self._e_idx = np.array([k * stride + i for k in range(N + 1) for i in range(ne)])
        self._s_idx = np.array([k * stride + nx + m for k in range(N)]) if self.hitch else None
        self._sg_idx = (np.array([k * stride + nx + nw - 1 for k in range(N)]) if self.site
                        else None)
        # the shift of a solution by one sample: stage k takes stage k + 1 (the last repeated)
        perm = np.arange(nz)
        for k in range(N):
            nxt = min(k + 1, N - 1)
            perm[k * stride: k * stride + nx] = np.arange((k + 1) * stride,
                                                          (k + 1) * stride + nx)
            perm[k * stride + nx: (k + 1) * stride] = np.arange(nxt * stride + nx,
                                                                (nxt + 1) * stride)
        self._shift = perm
        self._dm = ca.DM
        self._bounds = [ca.DM(lbz), ca.DM(ubz), ca.DM(lbg), ca.DM(ubg)]
        self.reset()

    # ------------------------------------------------------------------ solver
    def _options(self) -> dict:
        """nlpsol options: FATROP with its structure detected from the stage-wise ordering of
        the variables and constraints (``equality`` tags the gap and x_0 rows), else IPOPT; both
        with the tolerance ``tol``, the barrier ``mu_init`` and a bound push of
        :data:`BOUND_PUSH` (the warm start is not pushed off its active bounds)."""
        s = self.settings
        common = {"print_time": False, "error_on_fail": False}
        if self.solver_name == "fatrop":
            return {**common, "structure_detection": "auto", "expand": True,
                    "equality": list(self._g_eq),
                    "fatrop": {"print_level": 0, "tol": s.tol, "mu_init": s.mu_init,
                               "max_iter": s.max_iterations, "bound_push": BOUND_PUSH}}
        return {**common, "expand": True,
                "ipopt": {"print_level": 0, "sb": "yes", "tol": s.tol,
                          "mu_init": s.mu_init, "max_iter": s.max_iterations,
                          "warm_start_init_point": "yes", "warm_start_bound_push": BOUND_PUSH,
                          "warm_start_mult_bound_push": BOUND_PUSH}}

    def reset(self) -> None:
        """Forget the previous solution (the next solve starts cold)."""
        self._z = None
        self._lam = None

    def cold_guess(self, x0: np.ndarray, refs: np.ndarray) -> np.ndarray:
        """The initial guess without a previous solution: ū_{−1} held over the horizon, the
        errors rolled out from x̂_0 by Euler steps of eq. 18 with that input."""
        N, ne, nx = self.settings.N, self.ne, self.nx
        stride = nx + self.nw
        z = np.zeros(self.nz)
        x = np.array(x0, dtype=float)
        up = x[ne:].copy()
        for k in range(N):
            z[k * stride: k * stride + nx] = x
            z[k * stride + nx: k * stride + nx + self.m] = up
            x = x.copy()
            x[:ne] = self._euler(x[:ne], up, refs[2 * k])
        z[N * stride:] = x
        return z

    def _euler(self, e, up, ref):
        """One Euler step of the error kinematics (an initial guess only; eq. 18)."""
        vr, w1r, w2r, beta = ref
        u = up + np.array([vr, w1r, w2r])[: self.m]
        v, w1 = u[0], u[1]
        ex, ey, ephi, eth = e
        th_dot = u[2] if self.m == 3 else v * math.sin(ephi - eth - beta) / self.model.params.d
        return e + self.settings.T * np.array([v * math.cos(ephi) - vr + w1r * ey,
                                               v * math.sin(ephi) - w1r * ex, w1 - w1r,
                                               th_dot - w2r])

    def shifted_guess(self, x0: np.ndarray) -> np.ndarray:
        """The kept solution shifted by one sample (the last stage repeated), x̂_0 put first."""
        out = self._z[self._shift]
        out[: self.nx] = x0
        return out

    def _age(self) -> None:
        """A sample passed without a solution: shift the kept one, so that the next warm start
        stays aligned with the horizon."""
        if self._z is not None:
            self._z = self.shifted_guess(self._z[self._shift[: self.nx]])

    def guess_errors(self, e0, ubar_prev, refs) -> np.ndarray:
        """The errors e_0 … e_N of the next solve's initial guess, shape (N + 1, 4): the kept
        solution shifted by one sample, else the cold roll-out (where the site rows are chosen).
        """
        x0 = np.concatenate([e0, ubar_prev]).astype(float)
        z = self.shifted_guess(x0) if self._z is not None else self.cold_guess(x0, refs)
        return z[self._e_idx].reshape(self.settings.N + 1, self.ne)

    def solve(self, e0, ubar_prev, refs, *, u_bounds=None, warm: bool = True,
              force_failure: bool = False, site=None) -> NLPResult:
        """Solve the NLP for the error ``e0`` and ``ū_{−1}``.

        Parameters
        ----------
        e0 : array_like, shape (4,)
            Measured posture error (eq. 17), angles wrapped [m, m, rad, rad].
        ubar_prev : array_like, shape (m,)
            ū_{−1}, the deviation applied over the last sample.
        refs : ndarray, shape (2N + 1, 4)
            The reference at t + jT/2: ``[vr, w1r, w2r, θr − φr]`` (:data:`REF_FIELDS`).
        u_bounds : tuple of two ndarrays, shape (N, m), optional
            Per-stage bounds on ū (the absolute input limits minus the reference inputs),
            intersected with ``[ubar_min, ubar_max]``.
        warm : bool
            Start from the shifted previous solution when there is one (else cold).
        force_failure : bool
            Do not solve; report a failure (to exercise the caller's fallback).
        site : tuple of two ndarrays, optional
            With ``obstacles``: the reference pose ``[xr, yr, φr, θr]`` at the knots 1 … N,
            shape (N, 4), and the rows ``[nx, ny, b]``, shape (N, D, M, 3) (inactive rows
            ``[0, 0, −1]``); None: every row inactive.

        Returns
        -------
        NLPResult
            ``solve_time`` covers packing the inputs, the solver and reading the solution.
        """
        t0 = time.perf_counter()
        N, m = self.settings.N, self.m
        x0 = np.concatenate([e0, ubar_prev]).astype(float, copy=False)
        if force_failure:
            self._age()
            return self._failed("forced_failure", 0, t0)
        dm = self._dm
        lbx, ubx, lbg, ubg = self._bounds
        if u_bounds is not None:
            lbz, ubz = self._lbz0.copy(), self._ubz0.copy()
            i = self._u_idx
            lbz[i] = np.maximum(lbz[i], np.ravel(u_bounds[0]))
            ubz[i] = np.minimum(ubz[i], np.ravel(u_bounds[1]))
            lbz[i] = np.minimum(lbz[i], ubz[i])  # limits that leave no room: the upper one
            lbx, ubx = dm(lbz), dm(ubz)
        parts = [x0, np.ravel(refs)]
        if self.site:
            if site is None:
                N_, D, M = self.settings.N, self.n_discs, self.rows_per_disc
                site = (np.zeros((N_, 4)), np.tile([0.0, 0.0, -1.0], (N_, D, M, 1)))
            parts += [np.ravel(site[0]), np.ravel(site[1])]
        p = dm(np.concatenate(parts))
        ipopt = self.solver_name == "ipopt"
        if warm and self._z is not None:
            guess = self.shifted_guess(x0)
            lam_x, lam_g = self._lam if ipopt else (0, 0)
        else:
            guess = self.cold_guess(x0, refs)
            lam_x = lam_g = 0
        try:  # nlpsol's inputs in order: x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0
            out = self.solver.call([dm(guess), p, lbx, ubx, lbg, ubg, lam_x, lam_g])
        except RuntimeError as exc:  # an evaluation error inside the solver
            self._age()
            return self._failed(f"exception: {str(exc).splitlines()[-1][:160]}", 0, t0)
        st = self.solver.stats()
        z = out[0].full().ravel()  # outputs: x, f, g, lam_x, lam_g, lam_p
        status = str(st.get("return_status", ""))
        iters = int(st.get("iter_count", 0))
        if not (st.get("success", False) and np.all(np.isfinite(z))):
            self._age()
            return self._failed(status, iters, t0)
        self._z = z
        if ipopt:
            self._lam = (out[3], out[4])
        slack = float(z[self._s_idx].max()) if self.hitch else 0.0
        sg = float(z[self._sg_idx].max()) if self.site else 0.0
        return NLPResult(True, status, iters, time.perf_counter() - t0,
                         z[self._u_idx].reshape(N, m), z[self._e_idx].reshape(N + 1, self.ne),
                         slack, sg)

    def _failed(self, status: str, iterations: int, t0: float) -> NLPResult:
        N, m = self.settings.N, self.m
        return NLPResult(False, status, iterations, time.perf_counter() - t0,
                         np.full((N, m), np.nan), np.full((N + 1, self.ne), np.nan), 0.0)
