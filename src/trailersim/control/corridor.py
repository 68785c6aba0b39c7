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

The QP stays dense in ``z = [ΔU; ε; εc]`` and is solved by the MPC's solver (DAQP by default).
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
from trailersim.control.mpc import MPCController, MPCSettings, MPCStep
from trailersim.control.qp import INF, solve_qp
from trailersim.errors import SettingsError

__all__ = ["CorridorSettings", "CorridorMPC", "CorridorQP", "body_discs", "site_edges"]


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


def site_edges(site) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every edge of the obstacles' exterior rings, each ring counter-clockwise:
    ``(a (E, 2), b (E, 2), outward unit normals (E, 2))`` [m]."""
    A, B = [], []
    for o in site.obstacles:
        ring = np.asarray(o.polygon, dtype=float)
        x, y = ring[:, 0], ring[:, 1]
        if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:  # clockwise: reverse
            ring = ring[::-1]
        A.append(ring)
        B.append(np.roll(ring, -1, axis=0))
    a, b = np.concatenate(A), np.concatenate(B)
    e = b - a
    n = np.column_stack([e[:, 1], -e[:, 0]]) / np.hypot(e[:, 0], e[:, 1])[:, None]
    return a, b, n


class CorridorQP(MPCController):
    """The MPC of eqs. 21–28 with the corridor rows of the module docstring.

    Before each :meth:`step` the caller sets :attr:`future` (the reference ``[xr, yr, φr, θr]``
    at the Np predicted samples); without :attr:`edges` it is :class:`MPCController`.
    """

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
        self._tc, self._tr = discs["tractor"]
        self._kc, self._kr = discs["trailer"]
        self.future: np.ndarray | None = None
        self.last_rows = 0
        self.last_clearance = math.nan

    def _discs(self, qe0: np.ndarray, qr: np.ndarray):
        """World centres (M, 2), Jacobians (M, 2, 4), radii (M,), step index (M,) of every disc
        at the nominal errors ``qe0`` (Np, 4) about the reference ``qr`` (Np, 4)."""
        Np = qe0.shape[0]
        cr, sr = np.cos(qr[:, 2]), np.sin(qr[:, 2])
        P = qr[:, :2] + np.column_stack([cr * qe0[:, 0] - sr * qe0[:, 1],
                                         sr * qe0[:, 0] + cr * qe0[:, 1]])
        phi, th = qr[:, 2] + qe0[:, 2], qr[:, 3] + qe0[:, 3]
        out_p, out_j, out_r, out_i = [], [], [], []
        for centres, r, ang, trailer in ((self._tc, self._tr, phi, False),
                                         (self._kc, self._kr, th, True)):
            c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]  # (Np, 1)
            lx, ly = centres[:, 0][None, :], centres[:, 1][None, :]  # (1, k)
            px = P[:, 0, None] + c * lx - s * ly
            py = P[:, 1, None] + s * lx + c * ly
            dx, dy = -s * lx - c * ly, c * lx - s * ly  # ∂/∂(heading) of R(ang) c
            k = centres.shape[0]
            J = np.zeros((Np, k, 2, 4))
            J[:, :, 0, 0], J[:, :, 1, 0] = cr[:, None], sr[:, None]  # ∂/∂ex
            J[:, :, 0, 1], J[:, :, 1, 1] = -sr[:, None], cr[:, None]  # ∂/∂ey
            if trailer:  # K = P − d [cos θ, sin θ]
                px, py = px - self._d * c, py - self._d * s
                J[:, :, 0, 3], J[:, :, 1, 3] = dx + self._d * s, dy - self._d * c
            else:
                J[:, :, 0, 2], J[:, :, 1, 2] = dx, dy
            out_p.append(np.stack([px, py], axis=-1).reshape(-1, 2))
            out_j.append(J.reshape(-1, 2, 4))
            out_r.append(np.full(Np * k, r))
            out_i.append(np.repeat(np.arange(Np), k))
        return (np.concatenate(out_p), np.concatenate(out_j), np.concatenate(out_r),
                np.concatenate(out_i))

    def corridor_rows(self, qe, ubar_prev, vr, w1r):
        """The corridor rows ``(G (R, Nc m), lo (R,))`` of ``G ΔU + εc ≥ lo`` for this step."""
        s, cs = self.settings, self.corridor
        n, m, Np, Nc = self.n, self.m, s.Np, s.Nc
        Psi, Theta = self.prediction_matrices(vr, w1r)
        xi = np.concatenate([qe, ubar_prev])
        du0 = np.zeros(Nc * m)
        if self._plan is not None and self._plan.shape[0] > 1:
            du0[: (self._plan.shape[0] - 1) * m] = self._plan[1:].reshape(-1)
        qe0 = (Psi @ xi + Theta @ du0).reshape(Np, n)
        p0, J, r, step = self._discs(qe0, self.future)
        a, b, nrm = self.edges
        e = b - a  # (E, 2)
        rel = p0[:, None, :] - a[None, :, :]  # (M, E, 2)
        ee = np.einsum("ij,ij->i", e, e)
        tpar = np.clip(np.einsum("mej,ej->me", rel, e) / ee, 0.0, 1.0)
        c = a[None] + tpar[..., None] * e[None]
        diff = p0[:, None, :] - c
        dist = np.hypot(diff[..., 0], diff[..., 1])
        facing = np.einsum("mej,ej->me", rel, nrm) >= 0.0  # on the edge's outer side
        near = dist < (r + cs.margin + cs.activation)[:, None]
        import shapely

        inside = shapely.contains_xy(self._union, p0[:, 0], p0[:, 1])
        pick = near & facing & ~inside[:, None]
        mi, ei = np.nonzero(pick)
        normals = diff[mi, ei] / np.maximum(dist[mi, ei], 1e-12)[:, None]
        points = c[mi, ei]
        if inside.any():  # a centre inside an obstacle: out through its nearest edge
            for i in np.flatnonzero(inside):
                k = int(np.argmin(dist[i]))
                mi, ei = np.append(mi, i), np.append(ei, k)
                normals = np.vstack([normals, nrm[k]])
                points = np.vstack([points, c[i, k]])
        self.last_clearance = (float(np.min(dist[pick] - r[mi[: pick.sum()]])) if pick.any()
                               else math.nan)
        if mi.size == 0:
            return np.zeros((0, Nc * m)), np.zeros(0)
        nJ = np.einsum("rj,rjk->rk", normals, J[mi])  # (R, n)
        Th = Theta.reshape(Np, n, Nc * m)[step[mi]]  # (R, n, Nc m)
        G = np.einsum("rk,rkz->rz", nJ, Th)
        lo = (np.einsum("rj,rj->r", normals, points) + r[mi] + cs.margin
              - np.einsum("rj,rj->r", normals, p0[mi]) + G @ du0)
        return G, lo

    def step(self, qe, ubar_prev, vr, w1r, hitch_ref=None, *, force_failure=False) -> MPCStep:
        """One MPC step with the corridor rows (the paper's step without a site)."""
        if self.edges is None:
            self.last_rows, self.last_clearance = 0, math.nan
            return super().step(qe, ubar_prev, vr, w1r, hitch_ref, force_failure=force_failure)
        t0 = time.perf_counter()
        qe = np.asarray(qe, dtype=float)
        ubar_prev = np.asarray(ubar_prev, dtype=float)
        s, cs, m = self.settings, self.corridor, self.m
        Hz, fz, lb, ub, A, bl, bu = self.build_qp(qe, ubar_prev, vr, w1r, hitch_ref)
        G, lo = self.corridor_rows(qe, ubar_prev, vr, w1r)
        nz = Hz.shape[0]
        H2 = np.zeros((nz + 1, nz + 1))
        H2[:nz, :nz] = Hz
        H2[nz, nz] = 2.0 * cs.slack_weight
        f2 = np.append(fz, cs.slack_linear)
        lb2, ub2 = np.append(lb, 0.0), np.append(ub, INF)
        A2 = np.zeros((A.shape[0] + G.shape[0], nz + 1))
        A2[: A.shape[0], :nz] = A
        A2[A.shape[0]:, : G.shape[1]] = G
        A2[A.shape[0]:, nz] = 1.0
        bl2 = np.concatenate([bl, lo])
        bu2 = np.concatenate([bu, np.full(lo.size, INF)])
        self.last_rows = int(lo.size)
        res = solve_qp(H2, f2, lb2, ub2, A2, bl2, bu2, solver=s.solver,
                       max_iterations=s.max_iterations)
        ok = res.ok and not force_failure and bool(np.all(np.isfinite(res.x)))
        if ok:
            z = res.x
            self._plan = z[: s.Nc * m].reshape(s.Nc, m)
            dubar, slack, fallback = self._plan[0].copy(), float(z[nz - 1]), ""
            self.last_slack = float(z[nz])
        else:
            dubar, fallback = self.fallback_move(ubar_prev)
            slack, self.last_slack = 0.0, math.nan
        return MPCStep(ubar_prev + dubar, dubar, ok, res.flag if not force_failure else -100,
                       res.iterations, time.perf_counter() - t0, slack, fallback)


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
    QP) and ``corridor_clearance`` (the smallest clearance of a constrained disc in the nominal
    prediction [m], NaN when no edge was near).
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
        self.mpc = CorridorQP(self.settings, kind=model)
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
