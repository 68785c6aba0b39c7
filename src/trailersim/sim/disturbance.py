"""Disturbance torques: the paper's eq. 47 and a small composable set.

A disturbance is the active vehicle's generalised force ``τd = [τd1, τd2, τd3]`` of eq. 9
(``[N m]`` after the ``1/r`` scaling of N̄: the same units as ``N̄ τ``), a function of time. Every
disturbance here is vectorised: ``dist.sample(t, seed)`` takes an array of times, shape ``(N,)``,
and returns shape ``(N, 3)``; ``dist(t, seed)`` is the same for one time, shape ``(3,)``.
For the passive vehicle the simulator projects it with
:meth:`trailersim.model.PassiveVehicle.project_disturbance`.

Random components are seeded and held piecewise constant over ``hold`` seconds, so the same seed
gives the same draws whatever the simulation's time step (which makes step-halving tests
meaningful). A component whose ``seed`` is ``None`` takes the seed the simulation passes (the
scenario's seed); inside a :class:`Sum`, term *i* gets the derived seed ``[seed, i]`` so that two
noise terms never share a stream.

Compose with ``+`` (a :class:`Sum`), ``*`` by a number (:class:`Scaled`) and :class:`Window`:

>>> d = Window(Constant((0.1, 0.0, 0.0)) + Sinusoid((0.0, 0.05, 0.0), omega=1.0), 5.0, 10.0)
>>> d(7.0).shape
(3,)
>>> float(d(2.0)[0])
0.0
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from trailersim._validate import as_real
from trailersim._validate import real_array as _real_array
from trailersim.errors import SettingsError

__all__ = [
    "Disturbance",
    "NoDisturbance",
    "PaperDisturbance",
    "Constant",
    "Step",
    "Ramp",
    "Sinusoid",
    "UniformNoise",
    "Window",
    "Sum",
    "Scaled",
    "MIN_HOLD_S",
    "MAX_DRAWS",
]


def _vec3(owner: str, name: str, value) -> tuple[float, float, float]:
    arr = _real_array(value)
    arr = np.full(3, np.nan) if arr is None else np.atleast_1d(arr)
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise SettingsError(
            f"{owner}.{name} = {value!r} is invalid: give one or three finite numbers "
            "(the generalised forces τd1, τd2, τd3)"
        )
    return tuple(float(x) for x in arr)  # type: ignore[return-value]


def _finite(owner: str, name: str, value, positive: bool = False, inf_ok: bool = False) -> float:
    out = as_real(value)
    if out is None:
        raise SettingsError(f"{owner}.{name} = {value!r} is invalid: must be a number")
    if math.isnan(out) or (math.isinf(out) and not inf_ok) or (positive and out <= 0):
        raise SettingsError(
            f"{owner}.{name} = {value!r} is invalid: must be a "
            + ("number (inf allowed, NaN not)" if inf_ok else "finite number")
            + (" > 0" if positive else "")
        )
    return out


def _seed(owner: str, value) -> None:
    """A seed is None (the scenario's) or an integer >= 0 (numpy's default_rng)."""
    if value is None:
        return
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or value < 0:
        raise SettingsError(
            f"{owner}.seed = {value!r} is invalid: must be None (use the scenario's seed) or an "
            "integer >= 0"
        )


#: Shortest ``hold`` of a random component [s]: a thousandth of the default plant step (1 ms).
#: A shorter hold is finer than any plant step worth running, and its draw index overflows.
MIN_HOLD_S = 1e-6
#: Most random draws (of 3 numbers) one ``sample`` call may generate: the draws up to the last
#: time asked for are generated in order (so they do not depend on the times asked for), in
#: blocks, about 1 s for the limit; the memory is that of the times asked for.
MAX_DRAWS = 100_000_000
_BLOCK = 1 << 20


def _hold(owner: str, value) -> float:
    hold = _finite(owner, "hold", value, positive=True)
    if hold < MIN_HOLD_S:
        raise SettingsError(
            f"{owner}.hold = {value!r} s is invalid: must be at least {MIN_HOLD_S:g} s (a "
            "hold shorter than the plant step only costs draws nobody sees); use e.g. 0.01"
        )
    return hold


def _uniform_draws(seed, t: np.ndarray, hold: float, start: float = 0.0,
                   owner: str = "UniformNoise") -> np.ndarray:
    """Uniform [0, 1) draws, shape (N, 3), piecewise constant over ``hold`` from ``start``.

    Sample k covers [start + k hold, start + (k+1) hold). Draws are taken in order from a fresh
    generator, so they do not depend on which times are asked for. At most :data:`MAX_DRAWS`
    draws are generated (in blocks: the memory is that of ``t``).

    Raises
    ------
    SettingsError
        When the last time asked for needs more than :data:`MAX_DRAWS` draws.
    """
    if seed is None:
        seed = 0
    kf = np.maximum(np.floor((t - start) / hold + 1e-9), 0.0)
    n = int(kf.max()) + 1 if kf.size else 0
    if n > MAX_DRAWS:
        span = float(np.max(t)) - start
        raise SettingsError(
            f"{owner}.hold = {hold:g} s over {span:g} s (from {start:g} s) needs {n:.3g} random "
            f"draws, more than the limit of {MAX_DRAWS:.0e}; use a hold of at least "
            f"{span / MAX_DRAWS:.3g} s"
        )
    k = kf.astype(np.int64)
    rng = np.random.default_rng(seed)
    if n <= _BLOCK:
        return rng.random((n, 3))[k]
    out = np.empty((k.size, 3))
    order = np.argsort(k, kind="stable")
    ks = k[order]
    for lo in range(0, n, _BLOCK):
        block = rng.random((min(_BLOCK, n - lo), 3))
        i0, i1 = np.searchsorted(ks, [lo, lo + block.shape[0]])
        out[order[i0:i1]] = block[ks[i0:i1] - lo]
    return out


class Disturbance:
    """Base class: a generalised disturbance force ``τd(t)`` of the active vehicle."""

    def sample(self, t, seed=None) -> np.ndarray:
        """Values at the times ``t`` (array, shape (N,)), shape (N, 3)."""
        raise NotImplementedError

    def __call__(self, t: float, seed=None) -> np.ndarray:
        return self.sample(np.array([float(t)]), seed)[0]

    def __add__(self, other: Disturbance) -> Sum:
        if not isinstance(other, Disturbance):
            return NotImplemented
        left = self.terms if isinstance(self, Sum) else (self,)
        right = other.terms if isinstance(other, Sum) else (other,)
        return Sum(left + right)

    def __mul__(self, factor: float) -> Scaled:
        return Scaled(self, factor)

    __rmul__ = __mul__


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """No disturbance: ``τd = 0``."""

    def sample(self, t, seed=None) -> np.ndarray:
        return np.zeros((np.size(t), 3))


@dataclass(frozen=True)
class PaperDisturbance(Disturbance):
    """The disturbance of eq. 47.

    For ``start <= t <= end`` (paper: 30 s and 40 s)::

        τd1 = 0.1  + 0.2 sin(0.05 t) + 0.02 ρ1
        τd2 = 0.05 + 0.1 sin(0.05 t) + 0.01 ρ2
        τd3 = 0.05 + 0.1 sin(0.05 t) + 0.01 ρ3

    and zero otherwise, with ``ρ_i`` uniform on [0, 1] (MATLAB ``rand``). The paper does not say
    how often ρ is drawn (docs/model.md §10.6); here it is drawn every ``hold`` seconds from
    ``start`` (default 0.01 s) with a seeded generator.

    Attributes
    ----------
    seed : int or None
        Seed of the ρ draws (None: the scenario's seed).
    hold : float
        Time between draws [s], at least :data:`MIN_HOLD_S`; the draws from ``start`` to the
        last time asked for are at most :data:`MAX_DRAWS`.
    start, end : float
        The window [s].
    """

    seed: int | None = None
    hold: float = 0.01
    start: float = 30.0
    end: float = 40.0

    def __post_init__(self) -> None:
        _seed("PaperDisturbance", self.seed)
        object.__setattr__(self, "hold", _hold("PaperDisturbance", self.hold))
        _finite("PaperDisturbance", "start", self.start)
        _finite("PaperDisturbance", "end", self.end)
        if not self.end > self.start:
            raise SettingsError(
                f"PaperDisturbance.end = {self.end} is invalid: must be after start = {self.start}"
            )

    def sample(self, t, seed=None) -> np.ndarray:
        t = np.asarray(t, dtype=float).reshape(-1)
        out = np.zeros((t.size, 3))
        inside = (t >= self.start) & (t <= self.end)
        ti = t[inside]
        rho = _uniform_draws(self.seed if self.seed is not None else seed, ti, self.hold,
                             self.start, owner="PaperDisturbance")
        s = np.sin(0.05 * ti)  # eq. 47
        out[inside, 0] = 0.1 + 0.2 * s + 0.02 * rho[:, 0]
        out[inside, 1] = 0.05 + 0.1 * s + 0.01 * rho[:, 1]
        out[inside, 2] = 0.05 + 0.1 * s + 0.01 * rho[:, 2]
        return out


@dataclass(frozen=True)
class Constant(Disturbance):
    """A constant force ``value`` (3 numbers, or one for all three)."""

    value: tuple[float, ...] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _vec3("Constant", "value", self.value))

    def sample(self, t, seed=None) -> np.ndarray:
        return np.tile(np.asarray(self.value), (np.size(t), 1))


@dataclass(frozen=True)
class Step(Disturbance):
    """``value`` from ``time`` on, zero before."""

    value: tuple[float, ...] = (0.0, 0.0, 0.0)
    time: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _vec3("Step", "value", self.value))
        _finite("Step", "time", self.time)

    def sample(self, t, seed=None) -> np.ndarray:
        t = np.asarray(t, dtype=float).reshape(-1)
        return (t >= self.time)[:, None] * np.asarray(self.value)


@dataclass(frozen=True)
class Ramp(Disturbance):
    """``slope (t − start)`` from ``start`` on, zero before [force per second]."""

    slope: tuple[float, ...] = (0.0, 0.0, 0.0)
    start: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "slope", _vec3("Ramp", "slope", self.slope))
        _finite("Ramp", "start", self.start)

    def sample(self, t, seed=None) -> np.ndarray:
        t = np.asarray(t, dtype=float).reshape(-1)
        return np.maximum(t - self.start, 0.0)[:, None] * np.asarray(self.slope)


@dataclass(frozen=True)
class Sinusoid(Disturbance):
    """``offset + amplitude sin(omega t + phase)`` (omega in rad/s)."""

    amplitude: tuple[float, ...] = (0.0, 0.0, 0.0)
    omega: float = 1.0
    phase: float = 0.0
    offset: tuple[float, ...] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", _vec3("Sinusoid", "amplitude", self.amplitude))
        object.__setattr__(self, "offset", _vec3("Sinusoid", "offset", self.offset))
        _finite("Sinusoid", "omega", self.omega)
        _finite("Sinusoid", "phase", self.phase)

    def sample(self, t, seed=None) -> np.ndarray:
        t = np.asarray(t, dtype=float).reshape(-1)
        s = np.sin(self.omega * t + self.phase)[:, None]
        return np.asarray(self.offset) + s * np.asarray(self.amplitude)


@dataclass(frozen=True)
class UniformNoise(Disturbance):
    """Uniform noise on ``[low, high]`` per component, redrawn every ``hold`` seconds (seeded;
    ``hold`` at least :data:`MIN_HOLD_S`, at most :data:`MAX_DRAWS` draws from t = 0 to the last
    time asked for)."""

    low: tuple[float, ...] = (0.0, 0.0, 0.0)
    high: tuple[float, ...] = (0.0, 0.0, 0.0)
    hold: float = 0.01
    seed: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "low", _vec3("UniformNoise", "low", self.low))
        object.__setattr__(self, "high", _vec3("UniformNoise", "high", self.high))
        object.__setattr__(self, "hold", _hold("UniformNoise", self.hold))
        _seed("UniformNoise", self.seed)
        for i, (lo, hi) in enumerate(zip(self.low, self.high)):
            if lo > hi:
                raise SettingsError(
                    f"UniformNoise.low[{i}] = {lo} is invalid: must not exceed high[{i}] = {hi}"
                )

    def sample(self, t, seed=None) -> np.ndarray:
        t = np.asarray(t, dtype=float).reshape(-1)
        rho = _uniform_draws(self.seed if self.seed is not None else seed, t, self.hold)
        lo, hi = np.asarray(self.low), np.asarray(self.high)
        return lo + (hi - lo) * rho


@dataclass(frozen=True)
class Window(Disturbance):
    """``inner`` for ``start <= t <= end``, zero outside."""

    inner: Disturbance = NoDisturbance()
    start: float = 0.0
    end: float = math.inf

    def __post_init__(self) -> None:
        if not isinstance(self.inner, Disturbance):
            raise SettingsError(f"Window.inner = {self.inner!r} is invalid: must be a Disturbance")
        _finite("Window", "start", self.start)
        _finite("Window", "end", self.end, inf_ok=True)
        if not (self.end > self.start):
            raise SettingsError(
                f"Window.end = {self.end} is invalid: must be after start = {self.start}"
            )

    def sample(self, t, seed=None) -> np.ndarray:
        t = np.asarray(t, dtype=float).reshape(-1)
        out = self.inner.sample(t, seed)
        out[~((t >= self.start) & (t <= self.end))] = 0.0
        return out


@dataclass(frozen=True)
class Sum(Disturbance):
    """The sum of ``terms``; term *i* gets the derived seed ``[seed, i]``."""

    terms: tuple[Disturbance, ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.terms, (Disturbance, str, bytes)):
            raise SettingsError(
                f"Sum.terms = {self.terms!r} is invalid: give a sequence of Disturbances "
                "(or add them with +)"
            )
        try:
            object.__setattr__(self, "terms", tuple(self.terms))
        except TypeError:
            raise SettingsError(
                f"Sum.terms = {self.terms!r} is invalid: give a sequence of Disturbances"
            ) from None
        for i, term in enumerate(self.terms):
            if not isinstance(term, Disturbance):
                raise SettingsError(f"Sum.terms[{i}] = {term!r} is invalid: must be a Disturbance")

    def sample(self, t, seed=None) -> np.ndarray:
        t = np.asarray(t, dtype=float).reshape(-1)
        out = np.zeros((t.size, 3))
        base = 0 if seed is None else seed
        for i, term in enumerate(self.terms):
            out += term.sample(t, [base, i])
        return out


@dataclass(frozen=True)
class Scaled(Disturbance):
    """``factor`` times ``inner``."""

    inner: Disturbance = NoDisturbance()
    factor: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.inner, Disturbance):
            raise SettingsError(f"Scaled.inner = {self.inner!r} is invalid: must be a Disturbance")
        _finite("Scaled", "factor", self.factor)

    def sample(self, t, seed=None) -> np.ndarray:
        return self.factor * self.inner.sample(t, seed)
