"""Body outlines of the tractor-trailer: what a swept-path analysis, a site check and an
animation draw.

:class:`VehicleGeometry` holds the outlines of the two bodies and of the wheels, each in its body's
frame; :func:`vehicle_outlines` places them at configurations ``q = [x1, y1, φ, θ]``
(vectorised). The paper (Table 3) gives only the axle geometry — half track b, hitch length d,
wheel radius r — so the body sizes of :meth:`VehicleGeometry.for_params` are **assumptions**, sized
from b, d, r as a laboratory robot of that size would be (documented per field); give your own for
a real vehicle.

Frames: the tractor's origin is P (its axle midpoint, also the hitch), x forward along φ; the
trailer's origin is K (its axle midpoint), x forward along θ (towards P). A train
(docs/model.md §13) has N carts, cart i at K_i = K_{i−1} − d_i [cos θ_i, sin θ_i] (K_0 = P)
heading θ_i, each drawn with the trailer outlines (:class:`VehicleLayout`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from trailersim._validate import as_real
from trailersim.errors import ParameterError

__all__ = ["VehicleGeometry", "VehicleLayout", "vehicle_outlines", "cart_names", "OUTLINE_NAMES"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class VehicleGeometry:
    """Outlines of the bodies and wheels [m] (rectangles in each body's frame).

    Attributes
    ----------
    tractor_front, tractor_rear : float
        Tractor body from P forward to its front edge, and from P back to its rear edge [m].
    tractor_width : float
        Tractor body width [m].
    trailer_front, trailer_rear : float
        Trailer body from K forward (towards P) to its front edge, and from K back [m].
    trailer_width : float
        Trailer body width [m].
    wheel_diameter, wheel_width : float
        Every wheel's outline (tyre contact rectangle seen from above) [m].
    tractor_track, trailer_track : float
        Lateral distance between the wheel centres of each axle [m] (2 b in the paper's model).
    trailer_wheelbase : float
        Longitudinal distance between the trailer's front and rear wheel pairs, centred on K [m]
        (its four mecanum wheels; 0 draws one pair on the axle).
    """

    tractor_front: float
    tractor_rear: float
    tractor_width: float
    trailer_front: float
    trailer_rear: float
    trailer_width: float
    wheel_diameter: float
    wheel_width: float
    tractor_track: float
    trailer_track: float
    trailer_wheelbase: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = as_real(getattr(self, f.name))
            zero_ok = f.name in ("tractor_rear", "trailer_front", "trailer_rear",
                                 "trailer_wheelbase")
            if v is None or not math.isfinite(v) or v < 0 or (v == 0 and not zero_ok) or v > 100:
                cond = ">= 0" if zero_ok else "> 0"
                raise ParameterError(
                    f"VehicleGeometry.{f.name} = {getattr(self, f.name)!r} is invalid: must be a "
                    f"finite length {cond} and at most 100 m")
            object.__setattr__(self, f.name, v)
        for body in ("tractor", "trailer"):
            front, rear = getattr(self, f"{body}_front"), getattr(self, f"{body}_rear")
            if front + rear <= 0:
                raise ParameterError(
                    f"VehicleGeometry.{body}_front + {body}_rear = {front + rear:g} m is "
                    f"invalid: the {body} body needs a length; give {body}_front or "
                    f"{body}_rear > 0")

    @classmethod
    def for_params(cls, params, d: float | None = None) -> VehicleGeometry:
        """Assumed outlines for a vehicle of the paper's layout with half track ``b``, hitch
        length ``d`` and wheel radius ``r`` (``params``: a :class:`~trailersim.VehicleParams`;
        ``d`` [m], default ``params.d``: the hitch length the trailer is sized for, a train's
        cart i is sized for its own d_i).

        Assumptions (the paper gives none of these): wheels ``2r`` in diameter and ``r/2`` wide,
        centred at ``±b``; each body as wide as its track (``2b``), the wheels outside it; the
        tractor body ``4r`` long, centred ``l`` ahead of P (its centroid); the trailer body
        ``d/2`` long centred on K (its axle), its mecanum wheels in two pairs ``d/4`` apart.
        For Table 3 (b = 0.06 m, d = 0.4 m, r = 0.05 m, l = 0.03 m): tractor 0.20 × 0.12 m from
        0.07 m behind P to 0.13 m ahead, trailer 0.20 × 0.12 m, wheels 0.10 × 0.025 m.
        """
        b, r, l = params.b, params.r, params.l
        d = params.d if d is None else d
        half_tractor = 2.0 * r
        return cls(
            tractor_front=l + half_tractor,
            tractor_rear=max(half_tractor - l, 0.0),
            tractor_width=2.0 * b,
            trailer_front=d / 4.0,
            trailer_rear=d / 4.0,
            trailer_width=2.0 * b,
            wheel_diameter=2.0 * r,
            wheel_width=r / 2.0,
            tractor_track=2.0 * b,
            trailer_track=2.0 * b,
            trailer_wheelbase=d / 4.0,
        )

    def replace(self, **changes) -> VehicleGeometry:
        """A modified copy (validated)."""
        from trailersim._validate import checked_replace

        return checked_replace(self, changes)

    def local_outlines(self) -> dict[str, tuple[str, np.ndarray]]:
        """Every outline in its body's frame: ``{name: (body, corners (4, 2))}`` with ``body``
        ``"tractor"`` or ``"trailer"``, corners counter-clockwise."""

        def rect(x0, x1, y0, y1):
            return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)

        g = self
        hw, hd = g.wheel_width / 2.0, g.wheel_diameter / 2.0
        out = {
            "tractor": ("tractor", rect(-g.tractor_rear, g.tractor_front,
                                        -g.tractor_width / 2, g.tractor_width / 2)),
            "trailer": ("trailer", rect(-g.trailer_rear, g.trailer_front,
                                        -g.trailer_width / 2, g.trailer_width / 2)),
        }
        for side, sy in (("left", 1.0), ("right", -1.0)):
            y = sy * g.tractor_track / 2
            out[f"tractor_wheel_{side}"] = ("tractor", rect(-hd, hd, y - hw, y + hw))
        pairs = ((("front", g.trailer_wheelbase / 2), ("rear", -g.trailer_wheelbase / 2))
                 if g.trailer_wheelbase > 0 else (("", 0.0),))
        for where, x in pairs:
            for side, sy in (("left", 1.0), ("right", -1.0)):
                y = sy * g.trailer_track / 2
                name = f"trailer_wheel_{where + '_' if where else ''}{side}"
                out[name] = ("trailer", rect(x - hd, x + hd, y - hw, y + hw))
        return out



#: Names of the outlines :func:`vehicle_outlines` returns for one trailer with two wheel pairs,
#: in drawing order (a train's: :meth:`VehicleLayout.local_outlines`).
OUTLINE_NAMES = ("tractor", "trailer", "tractor_wheel_left", "tractor_wheel_right",
                 "trailer_wheel_front_left", "trailer_wheel_front_right",
                 "trailer_wheel_rear_left", "trailer_wheel_rear_right")


def cart_names(n: int) -> tuple[str, ...]:
    """The body names of ``n`` carts: ``("trailer",)`` for one, ``"trailer1"`` … ``"trailerN"``
    for a train (its outlines' names start with them: ``"trailer2_wheel_rear_left"``)."""
    return ("trailer",) if n == 1 else tuple(f"trailer{i}" for i in range(1, n + 1))


def _lengths(d) -> tuple[float, ...]:
    ds = (d,) if np.ndim(d) == 0 else tuple(np.asarray(d, dtype=float).ravel())
    values = tuple(as_real(v) for v in ds)
    if not values or any(v is None or not math.isfinite(v) or v <= 0 for v in values):
        raise ParameterError(f"hitch length(s) d = {d!r} are invalid: give a finite length > 0 "
                             "[m], or one per cart (model.hitch_lengths)")
    return tuple(float(v) for v in values)


@dataclasses.dataclass(frozen=True, eq=False)
class VehicleLayout:
    """The bodies of a tractor with N carts and their outlines, placed at configurations
    ``q = [x1, y1, φ, θ1 … θN]`` (N = 1: the paper's ``[x1, y1, φ, θ]``).

    Body ``"tractor"`` has its origin at P and heading φ; cart i (body
    ``cart_names(N)[i − 1]``) at K_i = K_{i−1} − d_i [cos θ_i, sin θ_i] (K_0 = P, eq. 12 for
    each hitch, docs/model.md §13) with heading θ_i, drawn with the trailer outlines of its
    geometry (each body and wheel of :meth:`VehicleGeometry.local_outlines`).

    Attributes
    ----------
    hitch_lengths : tuple of float
        d_1 … d_N [m] (``model.hitch_lengths``).
    geometries : tuple of VehicleGeometry
        One per cart (cart i's trailer outlines; the tractor's are the first's), or one for all.
    """

    hitch_lengths: tuple
    geometries: tuple
    _local: dict = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        d = _lengths(self.hitch_lengths)
        g = ((self.geometries,) if isinstance(self.geometries, VehicleGeometry)
             else tuple(self.geometries))
        if len(g) == 1:
            g = g * len(d)
        if len(g) != len(d) or not all(isinstance(x, VehicleGeometry) for x in g):
            raise ParameterError(
                f"VehicleLayout.geometries: got {len(g)} for {len(d)} cart(s); give one "
                "VehicleGeometry, or one per cart")
        object.__setattr__(self, "hitch_lengths", d)
        object.__setattr__(self, "geometries", g)
        carts = cart_names(len(d))
        tractor = {n: v for n, v in g[0].local_outlines().items() if v[0] == "tractor"}
        per_cart = []
        for cart, geo in zip(carts, g):
            per_cart.append({cart + n[len("trailer"):]: (cart, c)
                             for n, (b, c) in geo.local_outlines().items() if b == "trailer"})
        # bodies first, then the wheels (the drawing order of one trailer)
        items = list(tractor.items()) + [kv for o in per_cart for kv in o.items()]
        bodies = set(("tractor", *carts))
        local = dict([kv for kv in items if kv[0] in bodies]
                     + [kv for kv in items if kv[0] not in bodies])
        object.__setattr__(self, "_local", local)

    @classmethod
    def of(cls, d, geometry) -> VehicleLayout:
        """The layout for hitch length(s) ``d`` [m] (a number: one trailer) and ``geometry``
        (one :class:`VehicleGeometry`, or one per cart); a layout is returned as it is."""
        if isinstance(geometry, cls):
            return geometry
        return cls(_lengths(d), geometry)

    @classmethod
    def for_scenario(cls, scenario) -> VehicleLayout:
        """The layout of a :class:`~trailersim.Scenario`: its model's hitch lengths and its
        ``geometry`` for every cart, or, without one, :meth:`VehicleGeometry.for_params` of its
        ``params`` sized for each cart's own hitch length (identical to
        ``scenario.vehicle_geometry`` for one trailer)."""
        d = tuple(scenario.model.hitch_lengths)
        if scenario.geometry is not None:
            return cls(d, (scenario.geometry,))
        return cls(d, tuple(VehicleGeometry.for_params(scenario.params, di) for di in d))

    @property
    def n_trailers(self) -> int:
        """N, the number of carts."""
        return len(self.hitch_lengths)

    @property
    def bodies(self) -> tuple[str, ...]:
        """``("tractor", *cart_names(N))``."""
        return ("tractor", *cart_names(self.n_trailers))

    def local_outlines(self) -> dict[str, tuple[str, np.ndarray]]:
        """Every outline in its body's frame, ``{name: (body, corners (4, 2))}``: the bodies
        (tractor, carts in order), then the wheels (the tractor's, then each cart's)."""
        return dict(self._local)

    def frames(self, q) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Origin (..., 2) [m] and heading (...) [rad] of every body at configurations ``q``
        (..., 3 + N)."""
        q = self._check(q)
        th = q[..., 3:]
        steps = np.asarray(self.hitch_lengths)[:, None] * np.stack([np.cos(th), np.sin(th)],
                                                                    axis=-1)
        k = q[..., None, :2] - np.cumsum(steps, axis=-2)
        out = {"tractor": (q[..., :2], q[..., 2])}
        for i, cart in enumerate(cart_names(self.n_trailers)):
            out[cart] = (k[..., i, :], th[..., i])
        return out

    def place(self, q, names=None) -> dict[str, np.ndarray]:
        """The outlines ``names`` (default all) at configurations ``q`` (..., 3 + N), world
        frame [m]: ``{name: corners (..., 4, 2)}``."""
        frames = self.frames(q)
        out = {}
        for name in (self._local if names is None else names):
            body, local = self._local[name]
            (o, ang) = frames[body]
            c, s = np.cos(ang)[..., None], np.sin(ang)[..., None]
            X = o[..., 0, None] + c * local[:, 0] - s * local[:, 1]
            Y = o[..., 1, None] + s * local[:, 0] + c * local[:, 1]
            out[name] = np.stack([X, Y], axis=-1)
        return out

    def _check(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        n = 3 + self.n_trailers
        if q.shape[-1:] != (n,):
            raise ValueError(f"q must have shape (..., {n}) ([x1, y1, phi] and one heading per "
                             f"cart), got {q.shape}")
        return q


def vehicle_outlines(q, d, geometry) -> dict[str, np.ndarray]:
    """The outlines placed at configurations ``q``.

    Parameters
    ----------
    q : array_like, shape (..., 3 + N)
        Configurations ``[x1, y1, φ, θ1 … θN]`` [m, m, rad, rad…] (``[x1, y1, φ, θ]`` for one
        trailer).
    d : float or sequence of float
        Hitch length P → K [m] (``params.d``): K = P − d [cos θ, sin θ] (eq. 12); for a train
        one per cart (``model.hitch_lengths``).
    geometry : VehicleGeometry, sequence of VehicleGeometry or VehicleLayout
        The outlines (one for every cart, or one per cart).

    Returns
    -------
    dict of ndarray, shape (..., 4, 2)
        ``{name: corners}`` in the world frame [m], for every outline of
        :meth:`VehicleLayout.local_outlines` (of :meth:`VehicleGeometry.local_outlines` for one
        trailer).

    Examples
    --------
    >>> from trailersim import VehicleParams
    >>> g = VehicleGeometry.for_params(VehicleParams.paper())
    >>> box = vehicle_outlines([0.0, 0.0, 0.0, 0.0], 0.4, g)["trailer"]
    >>> box.min(axis=0).round(3).tolist(), box.max(axis=0).round(3).tolist()
    ([-0.5, -0.06], [-0.3, 0.06])
    >>> train = vehicle_outlines([0.0, 0.0, 0.0, 0.0, 0.0], [0.4, 0.4], g)
    >>> train["trailer2"].min(axis=0).round(3).tolist()
    [-0.9, -0.06]
    """
    return VehicleLayout.of(d, geometry).place(q)
