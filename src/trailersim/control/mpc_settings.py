"""The settings of the LTV-MPC posture controller (:class:`MPCSettings`, eqs. 24–27 and the
project's options), validated on construction."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from trailersim._validate import MAX_ENTRIES, checked_replace
from trailersim._validate import finite_real as _finite_real
from trailersim._validate import real_array as _real_array
from trailersim.control.qp import DIRECT_SOLVERS, check_solver
from trailersim.errors import SettingsError

__all__ = ["MPCSettings", "QP_SOLVERS", "MAX_NP_NC"]


#: The solvers called directly; any qpsolvers backend or a callable is accepted too (see qp.py).
QP_SOLVERS = DIRECT_SOLVERS
_MAX_ITERATIONS = 2**31 - 1  # the solvers' iteration limit is a C int
_MAX_NP = 10_000  # prediction steps (1000 s at T = 0.1 s)
_MAX_NC = 1_000  # moves: a dense QP of 3000 variables
#: Largest ``Np * Nc``: the dense prediction matrix Θ has ``n m Np Nc`` entries (12 Np Nc for the
#: active vehicle, 9.6 MB at this bound) and its build costs ~``n m² Np Nc²`` operations.
MAX_NP_NC = 100_000


def _as_tuple(name: str, value, length: int) -> tuple[float, ...]:
    arr = _real_array(value)
    if arr is None:
        raise SettingsError(
            f"MPCSettings.{name} = {value!r} is invalid: give one real number or {length} real "
            "numbers"
        )
    arr = np.atleast_1d(arr)
    if arr.ndim != 1 or not (arr.size == 1 or length <= arr.size <= MAX_ENTRIES):
        raise SettingsError(
            f"MPCSettings.{name} = {value!r} is invalid: give one number or {length} numbers (a "
            f"train: one per entry, up to {MAX_ENTRIES}; docs/model.md §13.6)"
        )
    if not np.all(np.isfinite(arr)):
        raise SettingsError(f"MPCSettings.{name} = {value!r} is invalid: values must be finite")
    if arr.size == 1:
        arr = np.repeat(arr, length)
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class MPCSettings:
    """Settings of the LTV-MPC (:class:`LTVMPC`); defaults are the paper's (Section 6).

    Attributes
    ----------
    Np : int
        Prediction horizon, steps (paper: 15); ``1 <= Np <= 10000``.
    Nc : int
        Control horizon, moves (paper: 5); ``1 <= Nc <= Np`` and ``Nc <= 1000`` (the QP is dense
        in its ``3 Nc`` moves); ``Np * Nc <= MAX_NP_NC`` (100,000: the dense prediction Θ).
    T : float
        Sample time of the controller [s] (paper: 0.1).
    Q : float or tuple of 4 floats
        Weight on the predicted error ``[ex, ey, ephi, etheta]`` at every step (paper: 100 I).
        The passive vehicle uses the first three entries; a train one per coordinate, 4 entries
        sized to it by repeating the trailer's (docs/model.md §13.6), as R and the bounds.
    R : float or tuple of 3 floats
        Weight on the moves ``Δū = [Δv, Δw1, Δw2]`` (paper: I). Passive: first two entries.
    rho : float
        Weight of the slack variable ε in the cost ``ρ ε²`` (paper: 10).
    ubar_min, ubar_max : tuple of 3 floats
        Bounds on ``ū = [v cos ephi − vr, w1 − w1r, w2 − w2r]`` [m/s, rad/s, rad/s]
        (paper: ±1, ±1.2, ±1.2). Passive: first two entries.
    dubar_min, dubar_max : tuple of 3 floats
        Bounds on each move Δū [m/s, rad/s, rad/s per sample] (paper: ±0.5, ±1, ±1).
    soft_ubar_bounds : bool
        Soften the ū bounds with the slack ε (``ū_min − ε ≤ ū ≤ ū_max + ε``). Off in the paper.
    hitch_angle_limit : float or None
        If set, the predicted hitch angle ``φ − θ`` is kept within ±limit [rad], softened by ε
        (active vehicle only). Off (None) in the paper.
    solver : str or callable
        QP solver (:mod:`trailersim.control.qp`). DAQP (dual active set, exact to machine
        precision on this small dense QP) is the default, chosen by measurement (see
        docs/performance.md); "quadprog" is the Goldfarb–Idnani reference used to cross-check it;
        both are called directly. Any other name that qpsolvers finds installed
        (``qpsolvers.available_solvers``, e.g. "clarabel", "osqp") goes through
        ``qpsolvers.solve_qp``. In Python only (a scenario file holds a name), a callable
        ``solver(P, q, G, h, A, b, lb, ub) -> x or None`` with qpsolvers' conventions; a None, a
        NaN or an exception counts as a failed solve (the fallback of :class:`LTVMPC`).
    max_iterations : int
        Iteration limit passed to DAQP, in ``[1, 2**31 - 1]``.
    """

    Np: int = 15
    Nc: int = 5
    T: float = 0.1
    Q: float | tuple[float, ...] = 100.0
    R: float | tuple[float, ...] = 1.0
    rho: float = 10.0
    ubar_min: tuple[float, ...] = (-1.0, -1.2, -1.2)
    ubar_max: tuple[float, ...] = (1.0, 1.2, 1.2)
    dubar_min: tuple[float, ...] = (-0.5, -1.0, -1.0)
    dubar_max: tuple[float, ...] = (0.5, 1.0, 1.0)
    soft_ubar_bounds: bool = False
    hitch_angle_limit: float | None = None
    solver: str | Callable[..., np.ndarray | None] = "daqp"
    max_iterations: int = 1000

    def __post_init__(self) -> None:
        for name in ("Np", "Nc", "max_iterations"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
                raise SettingsError(
                    f"MPCSettings.{name} = {val!r} is invalid: must be an integer >= 1"
                )
        for name, top, why in (
            ("Np", _MAX_NP, "the prediction is built as dense matrices"),
            ("Nc", _MAX_NC, "the QP is dense in its 3 Nc moves"),
            ("max_iterations", _MAX_ITERATIONS, "the solvers take a C int"),
        ):
            if getattr(self, name) > top:
                raise SettingsError(
                    f"MPCSettings.{name} = {getattr(self, name)!r} is invalid: must be an integer "
                    f"in [1, {top}] ({why})"
                )
        if self.Np * self.Nc > MAX_NP_NC:
            raise SettingsError(
                f"MPCSettings.Np * Nc = {self.Np} * {self.Nc} = {self.Np * self.Nc} is invalid: "
                f"must be <= MAX_NP_NC = {MAX_NP_NC} (the prediction is a dense matrix of "
                "12 Np Nc numbers): shorten a horizon"
            )
        if self.Nc > self.Np:
            raise SettingsError(
                f"MPCSettings.Nc = {self.Nc} is invalid: the control horizon must not exceed "
                f"the prediction horizon Np = {self.Np}"
            )
        for name in ("T", "rho"):
            val = getattr(self, name)
            if not (_finite_real(val) and val > 0):
                raise SettingsError(
                    f"MPCSettings.{name} = {val!r} is invalid: must be a finite number > 0"
                )
            object.__setattr__(self, name, float(val))
        object.__setattr__(self, "Q", _as_tuple("Q", self.Q, 4))
        object.__setattr__(self, "R", _as_tuple("R", self.R, 3))
        if min(self.Q) < 0:
            raise SettingsError(f"MPCSettings.Q = {self.Q} is invalid: weights must be >= 0")
        if min(self.R) <= 0:
            raise SettingsError(
                f"MPCSettings.R = {self.R} is invalid: move weights must be > 0 "
                "(they keep the QP strictly convex)"
            )
        for lo_name, hi_name in (("ubar_min", "ubar_max"), ("dubar_min", "dubar_max")):
            lo = _as_tuple(lo_name, getattr(self, lo_name), 3)
            hi = _as_tuple(hi_name, getattr(self, hi_name), 3)
            object.__setattr__(self, lo_name, lo)
            object.__setattr__(self, hi_name, hi)
            for i, (a, b) in enumerate(zip(lo, hi)):
                if not a < b:
                    raise SettingsError(
                        f"MPCSettings.{lo_name}[{i}] = {a} and {hi_name}[{i}] = {b} are invalid: "
                        "the lower bound must be below the upper bound"
                    )
        for i, (a, b) in enumerate(zip(self.ubar_min, self.ubar_max)):
            if not (a <= 0 <= b):
                raise SettingsError(
                    f"MPCSettings.ubar_min[{i}] = {a}, ubar_max[{i}] = {b} are invalid: the range "
                    "must contain 0 (ū = 0 is the reference itself)"
                )
        for i, (a, b) in enumerate(zip(self.dubar_min, self.dubar_max)):
            if not (a <= 0 <= b):
                raise SettingsError(
                    f"MPCSettings.dubar_min[{i}] = {a}, dubar_max[{i}] = {b} are invalid: the "
                    "range must contain 0 (holding ū must always be allowed)"
                )
        if not isinstance(self.soft_ubar_bounds, bool):
            raise SettingsError(
                f"MPCSettings.soft_ubar_bounds = {self.soft_ubar_bounds!r} is invalid: must be "
                "True or False"
            )
        if self.hitch_angle_limit is not None:
            h = self.hitch_angle_limit
            if not (_finite_real(h) and 0 < h < math.pi):
                raise SettingsError(
                    f"MPCSettings.hitch_angle_limit = {h!r} is invalid: must be None or an "
                    "angle in (0, π) rad"
                )
            object.__setattr__(self, "hitch_angle_limit", float(h))
        check_solver(self.solver, "MPCSettings.solver")

    @classmethod
    def paper(cls) -> MPCSettings:
        """The paper's settings (Section 6): Np = 15, Nc = 5, T = 0.1 s, Q = 100 I, R = I, ρ = 10.
        """
        return cls()

    def replace(self, **changes) -> MPCSettings:
        """A modified copy (validated); unknown fields are refused."""
        return checked_replace(self, changes)
