"""The compiled form of the built-in vehicles' dynamics: what a model hands the compiled engine.

:meth:`VehicleModel.compiled_plant() <trailersim.model.VehicleModel.compiled_plant>` returns a
:class:`CompiledPlant` — the model's constants packed for the kernels and an opaque family code
— or None. The code is read only by the functions of this module (and
:mod:`trailersim.model._train_kernels`, which they call): no other room branches on it.

The functions are the same equations as the readable methods — ``rhs`` and
:func:`~trailersim.model.rk4_step` (eqs. 3, 9), ``reduced_matrices`` (eq. 8),
``project_disturbance`` — written as scalar loops that numba compiles, in two groups of the same
signatures: the one-trailer vehicles' closed forms (Table 2, ``*_one``) and the trains', generic
in the number of carts N (docs/model.md §13, ``*_train``). tests/test_compiled_plant.py holds
every function to its readable twin.

Constants of the one-trailer vehicles: ``k = [m0, A, Iφ, Iθ, m1 l, b, r, d]``; of a train,
:func:`trailersim.model._train_kernels.pack`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from trailersim.model import _train_kernels as _tk

__all__ = ["CompiledPlant", "compiled_plant_of", "workspace", "natural_trailer", "wrap", "TWO_PI",
           "rk4", "force", "torque", "reduced", "project", "rk4_one",
           "force_one", "torque_one", "reduced_one", "project_one", "rk4_train", "force_train",
           "torque_train", "reduced_train", "project_train"]

TWO_PI = 2.0 * math.pi

# the families (private to the models: the engine passes them through unread)
_ONE_ACTIVE, _ONE_PASSIVE, _TRAIN_ACTIVE, _TRAIN_PASSIVE = 0, 1, 2, 3


@dataclass(frozen=True)
class CompiledPlant:
    """A vehicle model's dynamics in the form the compiled kernels take.

    Attributes
    ----------
    family : int
        Which compiled equations (opaque outside the models).
    group : {"closed_form", "train"}
        The set of compiled functions these equations belong to (the one-trailer closed forms,
        or a train's, generic in N): the compiled segment of that group runs them.
    k : ndarray
        The model's constants, packed.
    Nbar : ndarray, shape (n_u, n_tau)
        N̄ of eq. 8 (constant for every built-in vehicle).
    Nbar_inv : ndarray, shape (n_u, n_u)
        Its inverse (the torque law's).
    n_q, n_u, n_tau : int
        The sizes, checked against the model's.
    """

    family: int
    group: str
    k: np.ndarray
    Nbar: np.ndarray
    Nbar_inv: np.ndarray
    n_q: int
    n_u: int
    n_tau: int

    @property
    def train_marker(self):
        """What the compiled code is specialised on for this group: None for the one-trailer
        closed forms, 0 for a train's equations (``rk4`` … ``torque`` below)."""
        return None if self.group == "closed_form" else 0


def compiled_plant_of(model, family: int, constants) -> CompiledPlant:
    """Pack ``model`` (whose dynamics are those of ``family``) for the kernels; sizes checked."""
    nq, nu, ntau = int(model.n_q), int(model.n_u), int(model.n_tau)
    if family in (_ONE_ACTIVE, _ONE_PASSIVE):
        expect = (4, 3, 3) if family == _ONE_ACTIVE else (4, 2, 2)
        if (nq, nu, ntau) != expect:
            raise ValueError(f"{type(model).__name__}: sizes (n_q, n_u, n_tau) = {(nq, nu, ntau)} "
                             f"do not match its compiled dynamics {expect}")
    Nbar = np.ascontiguousarray(
        model.reduced_matrices(np.zeros(nq), np.zeros(nu))[2], dtype=float)
    if Nbar.shape != (nu, ntau):
        raise ValueError(f"{type(model).__name__}: N̄ has shape {Nbar.shape}, expected "
                         f"{(nu, ntau)}")
    k = np.ascontiguousarray(constants, dtype=float)
    group = "closed_form" if family in (_ONE_ACTIVE, _ONE_PASSIVE) else "train"
    return CompiledPlant(family, group, k, Nbar, np.ascontiguousarray(np.linalg.inv(Nbar)), nq, nu,
                         ntau)


def workspace(plant: CompiledPlant) -> tuple:
    """The scratch arrays every call below takes: ``(k1, k2, k3, k4, tmp, Mb, cu, rhs, W)``."""
    nx = plant.n_q + plant.n_u
    m = plant.n_u
    n = plant.n_q - 3
    return (np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx),
            np.zeros((m, m)), np.zeros(m), np.zeros(m), np.zeros((_tk.ROWS, n + 2)))


@njit(cache=True, inline="always", error_model="numpy")
def wrap(a):
    """An angle wrapped to (−π, π]."""
    w = (a + math.pi) % TWO_PI - math.pi
    if w == -math.pi:
        w = math.pi
    return w


# --------------------------------------------------------------------- one trailer (closed form)
@njit(cache=True, inline="always", error_model="numpy")
def _rhs_one(active, k, sphi, cphi, s, c, v, w1, w2, t0, t1, t2, d0, d1, d2, out):
    """Plant right-hand side (eqs. 3 and 9) from the sines and cosines of φ and of the hitch
    angle φ − θ; writes [ẋ1, ẏ1, φ̇, θ̇, v̇, ẇ1, (ẇ2)] into out."""
    m0, A, Iphi, Ith, m1l, b, r, d = k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7]
    out[0] = v * cphi
    out[1] = v * sphi
    out[2] = w1
    if active:
        f0 = (t0 + t1) / r + m1l * w1 * w1 - A * c * w2 * w2 - d0
        f1 = b * (t0 - t1) / r - t2 - m1l * w1 * v - d1
        f2 = t2 + A * c * w1 * v - d2
        beta = m0 * Ith - A * A * s * s
        out[3] = w2
        out[4] = (Ith * f0 + A * s * f2) / beta
        out[5] = f1 / Iphi
        out[6] = (A * s * f0 + m0 * f2) / beta
    else:
        thd = v * s / d
        f0 = (t0 + t1) / r - (Ith / d - 2.0 * A) * s * c * (w1 - thd) / d * v + m1l * w1 * w1 - d0
        f1 = b * (t0 - t1) / r - m1l * w1 * v - d1
        out[3] = thd
        out[4] = f0 / (m0 + (Ith / (d * d) - 2.0 * A / d) * s * s)
        out[5] = f1 / Iphi


#: Below this |δ| the sine and cosine of δ are their Taylor polynomials (to δ⁷ and δ⁸: the first
#: term left out is below 1e-21 of the result, far under one rounding).
_SMALL_TURN = 0.015625


@njit(cache=True, inline="always", error_model="numpy")
def _turned(s, c, delta):
    """``(sin(a + δ), cos(a + δ))`` from ``s = sin a``, ``c = cos a`` (angle addition)."""
    if abs(delta) < _SMALL_TURN:
        d2 = delta * delta
        sd = delta * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
        cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
    else:
        sd = math.sin(delta)
        cd = math.cos(delta)
    return s * cd + c * sd, c * cd - s * sd


@njit(cache=True, error_model="numpy")
def _rk4_one(active, k, x, tau, td, h, k1, k2, k3, k4, tmp):
    """One RK4 step of the plant state x = [q; u] in place, τ and τd held.

    The four trigonometric functions of the step are those of φ and of the hitch angle φ − θ at
    its start; each stage's angles are the start's turned by the stage's increment
    (:func:`_turned`), not evaluated afresh (docs/model.md §10)."""
    n = x.size
    t0 = tau[0]
    t1 = tau[1]
    t2 = tau[2] if active else 0.0
    d0 = td[0]
    d1 = td[1]
    d2 = td[2] if active else 0.0
    sphi = math.sin(x[2])
    cphi = math.cos(x[2])
    psi = x[2] - x[3]
    spsi = math.sin(psi)
    cpsi = math.cos(psi)
    _rhs_one(active, k, sphi, cphi, spsi, cpsi, x[4], x[5], x[6] if active else 0.0, t0, t1, t2,
             d0, d1, d2, k1)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * h * k1[i]
    sp, cp = _turned(sphi, cphi, 0.5 * h * k1[2])
    ss, cs = _turned(spsi, cpsi, 0.5 * h * (k1[2] - k1[3]))
    _rhs_one(active, k, sp, cp, ss, cs, tmp[4], tmp[5], tmp[6] if active else 0.0, t0, t1, t2,
             d0, d1, d2, k2)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * h * k2[i]
    sp, cp = _turned(sphi, cphi, 0.5 * h * k2[2])
    ss, cs = _turned(spsi, cpsi, 0.5 * h * (k2[2] - k2[3]))
    _rhs_one(active, k, sp, cp, ss, cs, tmp[4], tmp[5], tmp[6] if active else 0.0, t0, t1, t2,
             d0, d1, d2, k3)
    for i in range(n):
        tmp[i] = x[i] + h * k3[i]
    sp, cp = _turned(sphi, cphi, h * k3[2])
    ss, cs = _turned(spsi, cpsi, h * (k3[2] - k3[3]))
    _rhs_one(active, k, sp, cp, ss, cs, tmp[4], tmp[5], tmp[6] if active else 0.0, t0, t1, t2,
             d0, d1, d2, k4)
    for i in range(n):
        x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


# --------------------------------------------------------------------- the two groups
# Each group is one set of functions of the same signatures; the compiled segment is specialised
# on its plant's group (``CompiledPlant.train_marker``: see ``rk4`` … ``torque`` at the end), so
# a run compiles only its own group's equations. ``fam`` selects within a group (the steered or
# the towed trailer).
@njit(cache=True, inline="always", error_model="numpy")
def rk4_one(fam, k, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W):
    """One RK4 step of ``x = [q; u]`` in place (as :func:`~trailersim.model.rk4_step`), the
    torque ``τ`` and the reduced disturbance ``τd`` held over the step ``h``."""
    _rk4_one(fam == _ONE_ACTIVE, k, x, tau, td, h, k1, k2, k3, k4, tmp)


@njit(cache=True, inline="always", error_model="numpy")
def rk4_train(fam, k, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W):
    """:func:`rk4_one` for a train."""
    _tk.rk4(fam == _TRAIN_PASSIVE, k, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs,
            W)


@njit(cache=True, inline="always", error_model="numpy")
def _one_terms(k, x):
    """The one-trailer constants and the hitch terms at ``x = [q; u]``: ``(m0, A, Iφ, Iθ, m1 l,
    d, sin(φ − θ), cos(φ − θ), v, w1)``."""
    return (k[0], k[1], k[2], k[3], k[4], k[7], math.sin(x[2] - x[3]), math.cos(x[2] - x[3]),
            x[4], x[5])


@njit(cache=True, inline="always", error_model="numpy")
def force_one(fam, k, x, nq, a, F, Mb, cu, W):
    """``F = M̄(q) a + C̄(q, u) u`` at ``x = [q; u]`` (eq. 33's bracket without τ̂d)."""
    m0, A, Iphi, Ith, m1l, d, sp, cp, v, w1 = _one_terms(k, x)
    if fam == _ONE_ACTIVE:
        w2 = x[6]
        F[0] = m0 * a[0] - A * sp * a[2] - m1l * w1 * w1 + A * cp * w2 * w2
        F[1] = Iphi * a[1] + m1l * w1 * v
        F[2] = -A * sp * a[0] + Ith * a[2] - A * cp * w1 * v
    else:
        thd = v * sp / d
        F[0] = ((m0 + (Ith / (d * d) - 2.0 * A / d) * sp * sp) * a[0]
                + (Ith / d - 2.0 * A) * sp * cp * (w1 - thd) / d * v - m1l * w1 * w1)
        F[1] = Iphi * a[1] + m1l * w1 * v


@njit(cache=True, error_model="numpy")
def force_train(fam, k, x, nq, a, F, Mb, cu, W):
    """:func:`force_one` for a train."""
    m = F.size
    _tk.reduced_terms(fam == _TRAIN_PASSIVE, k, x, nq, Mb, cu, W)
    for i in range(m):
        acc = 0.0
        for c2 in range(m):
            acc += Mb[i, c2] * a[c2]
        F[i] = acc + cu[i]


@njit(cache=True, inline="always", error_model="numpy")
def torque_one(fam, k, Ninv, F, tau):
    """``τ = N̄⁻¹ F``, N̄⁻¹ in closed form: τm = F2, τr ± τl from rows 1-2."""
    b, r = k[5], k[6]
    if fam == _ONE_ACTIVE:
        tau[2] = F[2]
        tau[0] = 0.5 * (r * F[0] + r * (F[1] + F[2]) / b)
        tau[1] = 0.5 * (r * F[0] - r * (F[1] + F[2]) / b)
    else:
        tau[0] = 0.5 * (r * F[0] + r * F[1] / b)
        tau[1] = 0.5 * (r * F[0] - r * F[1] / b)


@njit(cache=True, error_model="numpy")
def torque_train(fam, k, Ninv, F, tau):
    """``τ = N̄⁻¹ F`` for a train."""
    m = F.size
    for i in range(m):
        acc = 0.0
        for c2 in range(m):
            acc += Ninv[i, c2] * F[c2]
        tau[i] = acc


@njit(cache=True, error_model="numpy")
def reduced_one(fam, k, x, nq, Mb, cu, W):
    """``M̄(q)`` into ``Mb`` and ``C̄(q, u) u`` into ``cu`` at ``x = [q; u]`` (eq. 8)."""
    m0, A, Iphi, Ith, m1l, d, s, c, v, w1 = _one_terms(k, x)
    if fam == _ONE_ACTIVE:
        w2 = x[6]
        Mb[0, 0] = m0
        Mb[0, 1] = 0.0
        Mb[0, 2] = -A * s
        Mb[1, 0] = 0.0
        Mb[1, 1] = Iphi
        Mb[1, 2] = 0.0
        Mb[2, 0] = -A * s
        Mb[2, 1] = 0.0
        Mb[2, 2] = Ith
        cu[0] = -m1l * w1 * w1 + A * w2 * c * w2
        cu[1] = m1l * w1 * v
        cu[2] = -A * w1 * c * v
    else:
        thd = v * s / d
        Mb[0, 0] = m0 + (Ith / d**2 - 2.0 * A / d) * s * s
        Mb[0, 1] = 0.0
        Mb[1, 0] = 0.0
        Mb[1, 1] = Iphi
        cu[0] = (Ith / d - 2.0 * A) * s * c * (w1 - thd) / d * v - m1l * w1 * w1
        cu[1] = m1l * w1 * v


@njit(cache=True, error_model="numpy")
def reduced_train(fam, k, x, nq, Mb, cu, W):
    """:func:`reduced_one` for a train."""
    _tk.reduced_terms(fam == _TRAIN_PASSIVE, k, x, nq, Mb, cu, W)


@njit(cache=True, inline="always", error_model="numpy")
def project_one(fam, k, x, taud, j, td):
    """The specified disturbance ``taud[j]`` (the active vehicle's generalised force) in the
    model's reduced coordinates at the configuration ``x[:n_q]``, into ``td``."""
    if fam == _ONE_ACTIVE:
        td[0] = taud[j, 0]
        td[1] = taud[j, 1]
        td[2] = taud[j, 2]
    else:
        td[0] = taud[j, 0] + taud[j, 2] * math.sin(x[2] - x[3]) / k[7]
        td[1] = taud[j, 1]


@njit(cache=True, error_model="numpy")
def project_train(fam, k, x, taud, j, td):
    """:func:`project_one` for a train: Sᵀ F, F = [τd1 cos φ, τd1 sin φ, τd2, τd3, 0…]."""
    n = int(k[2])
    cp = math.cos(x[2])
    sp = math.sin(x[2])
    td[0] = cp * (taud[j, 0] * cp) + sp * (taud[j, 0] * sp)
    td[1] = taud[j, 1]
    if fam == _TRAIN_PASSIVE:  # θ̇1 = v g_1, g_1 = sin(φ − θ1) / d_1
        td[0] += math.sin(x[2] - x[3]) / k[3 + 5 * (n + 1)] * taud[j, 2]
    else:
        td[2] = taud[j, 2]
        for i in range(3, td.size):
            td[i] = 0.0


@njit(cache=True, error_model="numpy")
def natural_trailer(t, phir, vr, theta0, d):
    """θn' = vr sin(φr − θn)/d along the reference, RK4 over pairs of samples (docs/model.md
    §10.5)."""
    n = t.size
    th = np.empty(n)
    th[0] = theta0
    j = 0
    while j + 2 < n:
        H = t[j + 2] - t[j]
        x = th[j]
        k1 = vr[j] * math.sin(phir[j] - x) / d
        k2 = vr[j + 1] * math.sin(phir[j + 1] - (x + 0.5 * H * k1)) / d
        k3 = vr[j + 1] * math.sin(phir[j + 1] - (x + 0.5 * H * k2)) / d
        k4 = vr[j + 2] * math.sin(phir[j + 2] - (x + H * k3)) / d
        th[j + 2] = x + H / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        th[j + 1] = x + 0.5 * H * (k1 + (k2 + k3) / 2.0)
        j += 2
    if j + 1 < n:
        H = t[j + 1] - t[j]
        th[j + 1] = th[j] + H * vr[j] * math.sin(phir[j] - th[j]) / d
    return th


# --------------------------------------------------------------------- by group (compiled only)
# ``rk4(train, …)`` … ``torque(train, …)``: the one-trailer function when ``train`` is None, the
# train's otherwise (``CompiledPlant.train_marker``). numba compiles a caller once per type of
# ``train`` and drops the branch that type rules out, so a run compiles only its own group.
@njit(cache=True, error_model="numpy")
def rk4(train, fam, k, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W):
    """:func:`rk4_one` (``train`` None) or :func:`rk4_train`."""
    if train is None:
        rk4_one(fam, k, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W)
    else:
        rk4_train(fam, k, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W)


@njit(cache=True, error_model="numpy")
def force(train, fam, k, x, nq, a, F, Mb, cu, W):
    """:func:`force_one` (``train`` None) or :func:`force_train`."""
    if train is None:
        force_one(fam, k, x, nq, a, F, Mb, cu, W)
    else:
        force_train(fam, k, x, nq, a, F, Mb, cu, W)


@njit(cache=True, error_model="numpy")
def reduced(train, fam, k, x, nq, Mb, cu, W):
    """:func:`reduced_one` (``train`` None) or :func:`reduced_train`."""
    if train is None:
        reduced_one(fam, k, x, nq, Mb, cu, W)
    else:
        reduced_train(fam, k, x, nq, Mb, cu, W)


@njit(cache=True, error_model="numpy")
def project(train, fam, k, x, taud, j, td):
    """:func:`project_one` (``train`` None) or :func:`project_train`."""
    if train is None:
        project_one(fam, k, x, taud, j, td)
    else:
        project_train(fam, k, x, taud, j, td)


@njit(cache=True, error_model="numpy")
def torque(train, fam, k, Ninv, F, tau):
    """:func:`torque_one` (``train`` None) or :func:`torque_train`."""
    if train is None:
        torque_one(fam, k, Ninv, F, tau)
    else:
        torque_train(fam, k, Ninv, F, tau)
