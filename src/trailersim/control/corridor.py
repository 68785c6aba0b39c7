"""Corridor-aware posture MPC: the paper's LTV-MPC (eqs. 21–28) with the site's obstacles as
softened linear constraints on the predicted bodies (docs/corridors.md §2, docs/model.md §12).

Each body (tractor, trailer) is covered by ``circles`` discs along its length: the bounding box
of its outlines (body and wheels, :meth:`~trailersim.geometry.VehicleLayout.local_outlines`), cut
into ``circles`` equal pieces along the body's x axis, each covered by the disc through its
corners. At every MPC step:

1. the nominal prediction ``qe⁰(t+i) = [Ψ ξ + Θ ΔU⁰]_i`` (eq. 24; ``ΔU⁰`` the previous plan
   shifted by one sample, zero-padded) gives, with the reference ``q_r(t + iT)``, the world
   position ``p⁰`` of every disc centre (eq. 17 inverted; K = P − d [cos θ, sin θ], eq. 12) and
   its Jacobian ``J = ∂p/∂qe`` (2 × 4);
2. every obstacle edge (a segment of an obstacle's exterior ring) within ``activation`` of a disc
   and facing it gives the half-plane ``nᵀ p ≥ nᵀ c + r + margin`` (``c`` the edge's point
   nearest ``p⁰``, ``n = (p⁰ − c)/|p⁰ − c|``, ``r`` the disc's radius); a centre inside an
   obstacle takes its nearest edge's outward normal. The distance to a segment is convex, so the
   half-plane is a sufficient condition for the disc's clearance from that edge;
3. with ``p ≈ p⁰ + J Θ_i (ΔU − ΔU⁰)`` each half-plane is one row linear in ΔU, softened by one
   extra slack ``εc ≥ 0`` shared by all rows: ``nᵀ J Θ_i ΔU + εc ≥ nᵀ c + r + margin − nᵀ p⁰ +
   nᵀ J Θ_i ΔU⁰``, weighted ``slack_weight · εc² + slack_linear · εc`` (an exact penalty: no
   slack is used while the constraints can be met).

The QP stays dense in ``z = [ΔU; ε; εc]`` and is solved by the MPC's solver (DAQP by default)
on the rows that bind: first without the corridor rows, then with every corridor row that the
solution violates, until the solution meets them all (:meth:`CorridorQP._solve_screened`). The
optimum of fewer constraints that meets all of them is the whole QP's: it costs no more than
the whole QP's optimum and is feasible for it, and that optimum is unique (the Hessian is
positive definite). So the solution is the same within the solver's tolerance, with far fewer
rows (none on most steps of the aisles). After :data:`SCREEN_ROUNDS` such solves, or a failed
one, the whole QP is solved.

With a site, the paper's formulation and DAQP's C entry, the step is one compiled call
(:func:`~trailersim.control._corridor_kernel.corridor_step`: the paper's QP built by the fast
engine's kernel, the rows, the screened solve through ``daqp_quadprog``, the fallback);
otherwise it is the same in NumPy (:meth:`CorridorQP.build_qp`, :meth:`CorridorQP.corridor_rows`,
:func:`~trailersim.control.qp.solve_qp`), the readable reference (tested equal, step by step
and over the aisle's closed loop). docs/corridors.md §6 has the step's time.

Without a site (or with an empty one) the controller is :class:`~trailersim.control.cascade.
MPCPosture` exactly (tested). The slack, the number of rows and the nearest linearised clearance
are recorded every step (:meth:`CorridorMPC.info`: ``corridor_slack``, ``corridor_rows``,
``corridor_clearance``).

Only the paper's active vehicle (one steered trailer, error state ``[ex, ey, eφ, eθ]``) is
supported: the passive trailer's heading is not a state of the MPC's error model (§10.5).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from trailersim._validate import as_real, checked_replace
from trailersim.control.cascade import MPCPosture
from trailersim.control.mpc import LTVMPC, MPCSettings, MPCStep
from trailersim.control.qp import INF, solve_qp
from trailersim.errors import SettingsError

__all__ = ["CorridorSettings", "CorridorMPC", "CorridorQP", "body_discs", "site_edges",
           "disc_positions", "nearby_halfplanes", "MAX_ROWS"]

#: Most corridor rows of one QP (the nearest first are not sorted: a site this dense near the
#: vehicle needs a smaller ``activation``).
MAX_ROWS = 4000
#: Solves of a corridor QP with a subset of its rows before the whole QP is solved instead
#: (:meth:`CorridorQP._solve_screened`; each adds at least one row, the aisles need one or two).
SCREEN_ROUNDS = 4


def _positive(name: str, value, top: float, zero_ok: bool = False) -> float:
    v = as_real(value)
    if v is None or not math.isfinite(v) or v < 0 or (v == 0 and not zero_ok) or v > top:
        cond = ">= 0" if zero_ok else "> 0"
        raise SettingsError(f"CorridorSettings.{name} = {value!r} is invalid: must be a finite "
                            f"number {cond} and at most {top:g}")
    return v


@dataclass(frozen=True)
class CorridorSettings:
    """Settings of the corridor constraints (the ``[controller]`` table of kind ``"corridor"``).

    Attributes
    ----------
    margin : float
        Clearance the constraints ask of every disc beyond its radius [m] (default 0.03; the
        discs already cover the bodies, so this is the clearance planned for).
    circles : int
        Discs per body, 1 … 10 (default 3).
    activation : float
        An obstacle edge is constrained when its distance from a predicted disc is below
        ``radius + margin + activation`` [m] (default 0.25).
    slack_weight : float
        Quadratic weight of the corridor slack εc (default 1e5).
    slack_linear : float
        Linear weight of εc (default 1e4): an exact penalty, so the constraints hold whenever
        they can.
    """

    margin: float = 0.03
    circles: int = 3
    activation: float = 0.25
    slack_weight: float = 1e5
    slack_linear: float = 1e4

    def __post_init__(self) -> None:
        object.__setattr__(self, "margin", _positive("margin", self.margin, 1.0, zero_ok=True))
        c = self.circles
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 1 <= c <= 10:
            raise SettingsError(f"CorridorSettings.circles = {c!r} is invalid: must be an "
                                "integer in [1, 10] (discs per body)")
        object.__setattr__(self, "circles", int(c))
        object.__setattr__(self, "activation", _positive("activation", self.activation, 10.0))
        object.__setattr__(self, "slack_weight",
                           _positive("slack_weight", self.slack_weight, 1e12))
        object.__setattr__(self, "slack_linear",
                           _positive("slack_linear", self.slack_linear, 1e12, zero_ok=True))

    def replace(self, **changes) -> CorridorSettings:
        """A modified copy (validated); unknown fields are refused."""
        return checked_replace(self, changes)


def body_discs(layout, circles: int) -> dict[str, tuple[np.ndarray, float]]:
    """The covering discs of each body in its own frame: ``{body: (centres (circles, 2), r)}``.

    Each body's bounding box (all its outlines, wheels included) is cut into ``circles`` equal
    pieces along x; each piece is covered by the disc through its corners [m].
    """
    boxes: dict[str, list[np.ndarray]] = {}
    for body, corners in layout.local_outlines().values():
        boxes.setdefault(body, []).append(corners)
    out = {}
    for body, parts in boxes.items():
        pts = np.concatenate(parts)
        (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
        step = (x1 - x0) / circles
        cx = x0 + step * (np.arange(circles) + 0.5)
        centres = np.column_stack([cx, np.full(circles, (y0 + y1) / 2)])
        out[body] = (centres, float(math.hypot(step / 2, (y1 - y0) / 2)))
    return out


def site_edges(site) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every edge of the obstacles' exterior rings, each ring counter-clockwise:
    ``(a (E, 2), b (E, 2), outward unit normals (E, 2), obstacle index (E,))`` [m]."""
    A, B, O = [], [], []
    for k, o in enumerate(site.obstacles):
        ring = np.asarray(o.polygon, dtype=float)
        x, y = ring[:, 0], ring[:, 1]
        if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:  # clockwise: reverse
            ring = ring[::-1]
        A.append(ring)
        B.append(np.roll(ring, -1, axis=0))
        O.append(np.full(len(ring), k, dtype=np.int64))
    a, b = np.concatenate(A), np.concatenate(B)
    e = b - a
    n = np.column_stack([e[:, 1], -e[:, 0]]) / np.hypot(e[:, 0], e[:, 1])[:, None]
    return a, b, n, np.concatenate(O)


def disc_positions(qe: np.ndarray, qr: np.ndarray, lc: np.ndarray, is_trailer: np.ndarray,
                   d: float) -> tuple[np.ndarray, np.ndarray]:
    """World centres and Jacobians of body discs at posture errors about a reference.

    Parameters
    ----------
    qe : ndarray, shape (K, 4)
        Posture errors ``[ex, ey, eφ, eθ]`` (eq. 17) [m, m, rad, rad].
    qr : ndarray, shape (K, 4)
        Reference ``[xr, yr, φr, θr]`` at the same instants [m, m, rad, rad].
    lc : ndarray, shape (D, 2)
        Disc centres in their body's frame (:func:`body_discs`) [m].
    is_trailer : ndarray of bool, shape (D,)
        The disc belongs to the trailer (else the tractor).
    d : float
        Hitch length [m]: K = P − d [cos θ, sin θ] (eq. 12).

    Returns
    -------
    p : ndarray, shape (K, D, 2)
        Centres [m]: ``P + R(φ) c`` (tractor), ``P − d [cos θ, sin θ] + R(θ) c`` (trailer), with
        ``P = P_r + R(φr) [ex, ey]``, ``φ = φr + eφ``, ``θ = θr + eθ`` (eq. 17 inverted).
    J : ndarray, shape (K, D, 2, 4)
        ``∂p/∂qe``.
    """
    D = lc.shape[0]
    cr, sr = np.cos(qr[:, 2]), np.sin(qr[:, 2])
    px = qr[:, 0] + cr * qe[:, 0] - sr * qe[:, 1]
    py = qr[:, 1] + sr * qe[:, 0] + cr * qe[:, 1]
    ang = np.where(is_trailer[None, :], (qr[:, 3] + qe[:, 3])[:, None],
                   (qr[:, 2] + qe[:, 2])[:, None])  # (K, D): each disc's heading
    c, s = np.cos(ang), np.sin(ang)
    lx, ly = lc[:, 0], lc[:, 1]
    dx, dy = -s * lx - c * ly, c * lx - s * ly  # ∂/∂(heading) of R(ang) c
    p = np.empty((qr.shape[0], D, 2))
    p[..., 0] = px[:, None] + c * lx - s * ly
    p[..., 1] = py[:, None] + s * lx + c * ly
    J = np.zeros((qr.shape[0], D, 2, 4))
    J[:, :, 0, 0], J[:, :, 1, 0] = cr[:, None], sr[:, None]  # ∂/∂ex
    J[:, :, 0, 1], J[:, :, 1, 1] = -sr[:, None], cr[:, None]  # ∂/∂ey
    t = is_trailer
    p[:, t, 0] -= d * c[:, t]  # K = P − d [cos θ, sin θ] (eq. 12)
    p[:, t, 1] -= d * s[:, t]
    J[:, ~t, 0, 2], J[:, ~t, 1, 2] = dx[:, ~t], dy[:, ~t]
    J[:, t, 0, 3], J[:, t, 1, 3] = dx[:, t] + d * s[:, t], dy[:, t] - d * c[:, t]
    return p, J


def nearby_halfplanes(p0: np.ndarray, reach: np.ndarray, edges, union, margin: float,
                      activation: float):
    """The half-planes that keep discs off the obstacle edges near them (docs/corridors.md §2).

    Every edge within ``reach + margin + activation`` of a centre ``p0``, with the centre on its
    outer side, gives ``nᵀ p ≥ nᵀ c + reach + margin`` (``c`` the edge point nearest ``p0``,
    ``n = (p0 − c)/|p0 − c|``); a centre inside an obstacle (``union``, a prepared shapely
    geometry) is pushed out through its nearest edge (its outward normal).

    Parameters
    ----------
    p0 : ndarray, shape (M, 2)
        Disc centres [m].
    reach : ndarray, shape (M,)
        Their radii [m].
    edges : tuple
        :func:`site_edges` of the site.
    union : shapely geometry
        The union of the obstacles (prepared).
    margin, activation : float
        :class:`CorridorSettings` [m].

    Returns
    -------
    mi, ei : ndarray of int, shape (R,)
        The disc and the edge of each half-plane.
    nx, ny : ndarray, shape (R,)
        Its unit normal ``n``.
    gap : ndarray, shape (R,)
        ``nᵀ (p0 − c) − reach``: the disc's clearance from the edge (negative inside) [m]; the
        half-plane is ``nᵀ p ≥ nᵀ p0 − gap + margin``.
    """
    import shapely

    a, b, nrm, _ = edges
    e = b - a
    ex, ey = e[:, 0], e[:, 1]
    ee = ex * ex + ey * ey
    rx = p0[:, 0, None] - a[:, 0]  # (M, E)
    ry = p0[:, 1, None] - a[:, 1]
    tpar = np.clip((rx * ex + ry * ey) / ee, 0.0, 1.0)
    dxm, dym = rx - tpar * ex, ry - tpar * ey  # p0 − c
    dist = np.sqrt(dxm * dxm + dym * dym)
    pick = ((dist < (reach + margin + activation)[:, None])
            & (rx * nrm[:, 0] + ry * nrm[:, 1] >= 0.0))  # near, on the edge's outer side
    inside = shapely.contains_xy(union, p0[:, 0], p0[:, 1])
    if inside.any():
        pick[inside] = False
    mi, ei = np.nonzero(pick)
    dsel = dist[mi, ei]
    nx = dxm[mi, ei] / np.maximum(dsel, 1e-12)
    ny = dym[mi, ei] / np.maximum(dsel, 1e-12)
    gap = dsel - reach[mi]
    if inside.any():  # a centre inside: out through its nearest edge
        ii = np.flatnonzero(inside)
        kk = np.argmin(dist[ii], axis=1)
        mi, ei = np.concatenate([mi, ii]), np.concatenate([ei, kk])
        nx = np.concatenate([nx, nrm[kk, 0]])
        ny = np.concatenate([ny, nrm[kk, 1]])
        gap = np.concatenate([gap, -dist[ii, kk] - reach[ii]])
    return mi, ei, nx, ny, gap


class CorridorQP(LTVMPC):
    """The MPC of eqs. 21–28 with the corridor rows of the module docstring.

    Before each :meth:`step` the caller sets :attr:`future` (the reference ``[xr, yr, φr, θr]``
    at the Np predicted samples); without :attr:`edges` it is :class:`LTVMPC`.
    :attr:`screen_rounds` bounds the solves on a subset of the rows (0: the whole QP in one
    solve, the reference the screening is tested against). After a step, :attr:`last_rows` is
    the number of its corridor rows, :attr:`last_solved_rows` of those its last solve had,
    :attr:`last_clearance` and :attr:`last_slack` the records of :class:`CorridorMPC`.
    """

    screen_rounds: int = SCREEN_ROUNDS

    def configure(self, layout, site, corridor: CorridorSettings) -> None:
        """Take the site's edges and the bodies' discs; ``site`` None: no corridor."""
        self.corridor = corridor
        self.edges = site_edges(site) if site is not None and site.obstacles else None
        self._union = None
        if self.edges is not None:
            import shapely

            self._union = shapely.union_all(site.geometries())
            shapely.prepare(self._union)
        discs = body_discs(layout, corridor.circles)
        self._d = float(layout.hitch_lengths[0])
        (tc, tr), (kc, kr) = discs["tractor"], discs["trailer"]
        self._lc = np.concatenate([tc, kc])  # every disc's centre in its body's frame
        self._is_trailer = np.repeat([False, True], [len(tc), len(kc)])
        self._radii = np.repeat([tr, kr], [len(tc), len(kc)])
        self.future: np.ndarray | None = None
        s = self.settings
        if self.edges is not None:
            a, b, _, _ = self.edges
            # row buffers of the compiled step: one row per (disc, step, edge) at most
            ncm = s.Nc * self.m
            self._rmax = min(s.Np * len(self._lc) * len(a), MAX_ROWS)
            if self._compiled:  # the QP of the compiled step, rows filled in place
                # looked up once, here: importing trailersim (the registry names this module)
                # must not import numba; a per-step import costs as much as the build
                from trailersim.control import _corridor_kernel as ck
                from trailersim.control._mpc_kernels import FALLBACKS

                self._kernel, self._fallbacks = ck.corridor_step, FALLBACKS
                nz = self._nz
                self._hf = np.zeros((nz + 2, nz + 1))  # the Hessian over the linear term
                self._H2, self._f2 = self._hf[:nz + 1], self._hf[nz + 1]
                self._H2[nz, nz] = 2.0 * corridor.slack_weight
                self._f2[nz] = corridor.slack_linear
                self._A2 = np.zeros((ncm + self._rmax, nz + 1))
                self._A2[:ncm, :ncm] = self._Acum
                self._A2[ncm:, nz] = 1.0  # + εc
                self._bounds = np.array([  # upper over lower: z, then the rows
                    np.concatenate([self._ub, [INF], np.zeros(ncm), np.full(self._rmax, INF)]),
                    np.concatenate([self._lb, [0.0], np.zeros(ncm + self._rmax)])])
                self._bu2, self._bl2 = self._bounds[0], self._bounds[1]
                self._cand = np.zeros((self._rmax, ck.CAND_COLUMNS))  # the candidate rows
                self._consts = ck.pack_constants(s.T, s.rho, self._d, corridor.margin,
                                                 corridor.activation, self._Qd, self._Rd,
                                                 self._ubar_min, self._ubar_max, self._dlo,
                                                 self._dhi)
                self._edge_tab = ck.edge_table(a, b, self.edges[2], self.edges[3])
                self._disc_tab = ck.disc_table(self._lc, self._is_trailer, self._radii)
        self._corridor_native = None
        self._plan_in_buffer = False  # the compiled form keeps its plan in LTVMPC's buffer
        self.last_rows = 0
        self.last_solved_rows = 0
        self.last_clearance = math.nan

    def _discs(self, qe0: np.ndarray, qr: np.ndarray):
        """World centres (Np, D, 2), Jacobians (Np, D, 2, 4) of every disc (the tractor's, then
        the trailer's) at the nominal errors ``qe0`` (Np, 4) about the reference ``qr`` (Np, 4).
        """
        return disc_positions(qe0, qr, self._lc, self._is_trailer, self._d)

    def corridor_rows(self, qe, ubar_prev, vr, w1r, free=None, Theta=None):
        """The corridor rows ``(G (R, Nc m), lo (R,))`` of ``G ΔU + εc ≥ lo`` for this step
        (``free`` = Ψ ξ and ``Theta`` = Θ of eq. 24 when the caller has them)."""
        s, cs = self.settings, self.corridor
        n, m, Np, Nc = self.n, self.m, s.Np, s.Nc
        if Theta is None:
            Psi, Theta = self.prediction_matrices(vr, w1r)
            free = Psi @ np.concatenate([qe, ubar_prev])
        du0 = np.zeros(Nc * m)
        if self._plan is not None and self._plan.shape[0] > 1:
            du0[: (self._plan.shape[0] - 1) * m] = self._plan[1:].reshape(-1)
        qe0 = (free + Theta @ du0).reshape(Np, n)
        P, J = self._discs(qe0, self.future)
        D = P.shape[1]
        reach = np.tile(self._radii, Np)  # radius of each of the M = Np D discs
        mi, ei, nx, ny, gap = nearby_halfplanes(P.reshape(-1, 2), reach, self.edges, self._union,
                                                cs.margin, cs.activation)
        self.last_clearance = float(gap.min()) if mi.size else math.nan
        if mi.size == 0:
            return np.zeros((0, Nc * m)), np.zeros(0)
        Jr = J.reshape(-1, 2, n)[mi]  # (R, 2, n)
        nJ = nx[:, None] * Jr[:, 0] + ny[:, None] * Jr[:, 1]  # (R, n)
        step = mi // D
        G = (nJ[:, None, :] @ Theta.reshape(Np, n, Nc * m)[step])[:, 0]  # (R, Nc m)
        # nᵀ c + r + margin − nᵀ p0 = margin − gap
        lo = cs.margin - gap + G @ du0
        return G, lo

    def corridor_native(self):
        """DAQP's C entry on the compiled corridor QP (a
        :class:`~trailersim.control._daqp_native.NativeQP` of its arrays), or None where the
        step is the readable one (another solver, another formulation, no site, a DAQP whose
        layout is not checked)."""
        if not self._compiled or self.settings.solver != "daqp" or self.edges is None:
            return None
        if self._corridor_native is None:
            from trailersim.control import _daqp_native

            if not _daqp_native.native():
                return None
            qp = _daqp_native.NativeQP(self._H2, self._f2, self._A2, self._bu2, self._bl2,
                                       self.settings.max_iterations)
            # the kernel's arguments that are the same at every step
            self._fixed = (self._consts, self._edge_tab, self._disc_tab, self._cand, self._hf,
                           self._A2, self._bounds, qp.ptrs, qp.problem, qp.result, qp.x, qp.sense,
                           self._dubar, self._planbuf, self._planstate)
            self._corridor_native = qp
        return self._corridor_native

    def step(self, qe, ubar_prev, vr, w1r, hitch_ref=None, *, force_failure=False) -> MPCStep:
        """One MPC step with the corridor rows (the paper's step without a site): compiled
        through DAQP's C entry where :meth:`corridor_native` has one, else this readable form
        (the same equations and screening, in NumPy and :func:`solve_qp`)."""
        t0 = time.perf_counter()
        if self.edges is None:
            self.last_rows, self.last_solved_rows, self.last_clearance = 0, 0, math.nan
            return super().step(qe, ubar_prev, vr, w1r, hitch_ref, force_failure=force_failure)
        qe = np.asarray(qe, dtype=float)
        ubar_prev = np.asarray(ubar_prev, dtype=float)
        fut = self.future
        if type(fut) is not np.ndarray or fut.dtype != np.float64:
            if fut is None:
                raise ValueError("CorridorQP.step: set future (the reference [xr, yr, φr, θr] at "
                                 "the Np predicted samples) before each step")
            fut = self.future = np.asarray(fut, dtype=float)
        if qe.shape != (self.n,) or ubar_prev.shape != (self.m,) or fut.shape != (
                self.settings.Np, 4):
            raise ValueError(
                f"CorridorQP.step: qe must have shape ({self.n},), ubar_prev ({self.m},) and "
                f"future ({self.settings.Np}, 4), got {qe.shape}, {ubar_prev.shape} and "
                f"{fut.shape}")
        if self._corridor_native is not None or self.corridor_native() is not None:
            return self._step_native(qe, ubar_prev, vr, w1r, force_failure, t0)
        if self._plan_in_buffer:  # the compiled form ran before: its plan is the one kept
            self.sync_plan()
            self._plan_in_buffer = False
        s, cs, m = self.settings, self.corridor, self.m
        Hz, fz, lb, ub, A, bl, bu = self.build_qp(qe, ubar_prev, vr, w1r, hitch_ref)
        G, lo = self.corridor_rows(qe, ubar_prev, vr, w1r)
        nz = Hz.shape[0]
        H2 = np.zeros((nz + 1, nz + 1))
        H2[:nz, :nz] = Hz
        H2[nz, nz] = 2.0 * cs.slack_weight
        f2 = np.append(fz, cs.slack_linear)
        lb2, ub2 = np.append(lb, 0.0), np.append(ub, INF)
        self.last_rows = int(lo.size)
        if force_failure:
            ok, flag, iterations, self.last_solved_rows = False, -100, 0, 0
        else:
            res, iterations, self.last_solved_rows = self._solve_screened(
                H2, f2, lb2, ub2, A, bl, bu, G, lo)
            ok, flag = res.ok and bool(np.all(np.isfinite(res.x))), res.flag
        if ok:
            z = res.x
            self._plan = z[: s.Nc * m].reshape(s.Nc, m)
            dubar, slack, fallback = self._plan[0].copy(), float(z[nz - 1]), ""
            self.last_slack = float(z[nz])
        else:
            dubar, fallback = self.fallback_move(ubar_prev)
            slack, self.last_slack = 0.0, math.nan
        return MPCStep(ubar_prev + dubar, dubar, ok, flag, iterations,
                       time.perf_counter() - t0, slack, fallback)

    def _solve_screened(self, H2, f2, lb2, ub2, A, bl, bu, G, lo):
        """The corridor QP ``(H2, f2, lb2, ub2)`` with the paper's rows ``A`` and the corridor
        rows ``G ΔU + εc ≥ lo``, solved on the rows that bind (docs/corridors.md §2): without
        the corridor rows first, then with every row the solution violates, until none is;
        the whole QP after :attr:`screen_rounds` such solves or a failed one. Returns ``(result,
        iterations over every solve, rows of the last solve)``."""
        s = self.settings
        nA, nz = A.shape
        ncm = G.shape[1]
        keep = np.zeros(lo.size, dtype=bool)
        full, rounds, iterations = self.screen_rounds == 0, 0, 0
        while True:
            Gk, lk = (G, lo) if full else (G[keep], lo[keep])
            A2 = np.zeros((nA + lk.size, nz + 1))
            A2[:nA, :nz] = A
            A2[nA:, :ncm] = Gk
            A2[nA:, nz] = 1.0  # + εc
            res = solve_qp(H2, f2, lb2, ub2, A2, np.concatenate([bl, lk]),
                           np.concatenate([bu, np.full(lk.size, INF)]), solver=s.solver,
                           max_iterations=s.max_iterations)
            iterations += res.iterations
            ok = res.ok and bool(np.all(np.isfinite(res.x)))
            if ok and not full:
                new = ~keep & (G @ res.x[:ncm] + res.x[nz] < lo)
                if not new.any():
                    return res, iterations, lk.size
                keep |= new
            elif ok or full:
                return res, iterations, lk.size
            rounds += 1
            full = not ok or rounds >= self.screen_rounds

    def _step_native(self, qe, ubar_prev, vr, w1r, force_failure, t0) -> MPCStep:
        """The step in one compiled call (:func:`~trailersim.control._corridor_kernel.
        corridor_step`): the same equations and screening as :meth:`step`'s readable form."""
        ubar = ubar_prev.copy()
        (ok, flag, iterations, slack, self.last_slack, self.last_rows, self.last_solved_rows,
         self.last_clearance, fb) = self._kernel(
            qe, ubar_prev, float(vr), float(w1r), self.future, bool(force_failure),
            self.screen_rounds, ubar, *self._fixed)
        self._plan_in_buffer = True
        return MPCStep(ubar, self._dubar.copy(), ok, flag, iterations, time.perf_counter() - t0,
                       slack, self._fallbacks[fb])


class CorridorMPC(MPCPosture):
    """The posture MPC with corridor constraints from the scenario's site (module docstring).

    Parameters
    ----------
    settings : MPCSettings, optional
        The MPC's (the paper's by default).
    corridor : CorridorSettings, optional
        The corridor constraints' (defaults by default).

    Notes
    -----
    :meth:`info` adds to :class:`MPCPosture`'s records, per MPC step: ``corridor_slack`` (εc
    [m], 0 when every corridor row holds, NaN on a failed solve), ``corridor_rows`` (rows in the
    QP, whether its screened solve needed them or not) and ``corridor_clearance`` (the smallest
    clearance of a constrained disc in the nominal prediction [m], NaN when no edge was near);
    its ``qp_iterations`` are the solver's over every solve of the step.
    """

    def __init__(self, settings: MPCSettings | None = None,
                 corridor: CorridorSettings | None = None, fail_at=()) -> None:
        super().__init__(settings, fail_at)
        self.corridor = corridor if corridor is not None else CorridorSettings()
        if not isinstance(self.corridor, CorridorSettings):
            raise SettingsError(f"CorridorMPC corridor = {corridor!r} is invalid: give "
                                "CorridorSettings")

    def reset(self, scenario) -> None:
        from trailersim.geometry import VehicleLayout

        super().reset(scenario)
        model = scenario.make_vehicle(scenario.controller_params())
        site = scenario.site
        if site is not None and site.obstacles and (not model.steered_trailer
                                                     or model.n_q != 4):
            raise SettingsError(
                f"controller 'corridor' on vehicle {scenario.vehicle!r} is invalid: the corridor "
                "MPC constrains the steered trailer of the active vehicle (one trailer); use "
                "vehicle = \"active\" or another controller")
        # with a site, the paper's part of the QP is built by the compiled kernel (when the MPC's
        # formulation is the paper's); without one, exactly MPCPosture's (pure) controller
        self.mpc = CorridorQP(self.settings, model=model,
                              fast=site is not None and bool(site.obstacles))
        self.mpc.configure(VehicleLayout.for_scenario(scenario), site, self.corridor)
        self.mpc.last_slack = 0.0
        self._ref_q = None
        n = self.n_mpc
        self._rec["corridor_slack"] = np.full(n, np.nan)
        self._rec["corridor_rows"] = np.zeros(n, dtype=np.int64)
        self._rec["corridor_clearance"] = np.full(n, np.nan)

    def step(self, obs):
        """Set the reference over the horizon, then the MPC step of :class:`MPCPosture`."""
        k, Np, T = self.k, self.settings.Np, self.settings.T
        if self.mpc.edges is not None:
            if self._ref_q is None:  # the reference at every MPC sample and a horizon past them
                self._ref_q = np.asarray(obs.reference.at(
                    np.arange(self.n_mpc + Np + 1) * T).q, dtype=float)
            self.mpc.future = self._ref_q[k + 1: k + Np + 1]
        uc = super().step(obs)
        if k < self.n_mpc:
            r = self._rec
            r["corridor_slack"][k] = self.mpc.last_slack if self.mpc.edges is not None else 0.0
            r["corridor_rows"][k] = self.mpc.last_rows
            r["corridor_clearance"][k] = self.mpc.last_clearance
        return uc
