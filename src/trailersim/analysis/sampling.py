"""The sampling rule of the swept path: which recorded configurations the envelopes (and the
clearance's first stage) are built from, with the error it leaves measured.

The sampling rule (docs/swept_path.md §2). Of the recorded plant steps, samples are kept so that
between two consecutive ones no body point moves more than ``step`` (plus one plant step's
movement; a point at distance ≤ ρ from its body's origin moves at most ``|Δorigin| + ρ |Δψ|``
per step, and these bounds are summed) and no body turns more than ``max_turn``. Then every
interval in which a body leaves its chord by more than ``tolerance`` is split at its worst step,
until none does. Each interval contributes the convex hull of each outline at its two ends
(``shapely.convex_hull`` of its 8 corners); an outline's envelope is the union of its hulls
(``shapely.union_all``). The error, for a rigid outline of diameter D:

- *inside* (swept but not covered) ≤ ε, the measured chord deviation
  (:attr:`trailersim.analysis.swept.SweptPath.sampling_error`): the largest distance, at a recorded
  step, of a body point from the point ``(1 − λ) A + λ B`` of its chord between the positions A, B
  at the interval's samples, λ chosen per step (least squares over the body's corners). That
  distance is a convex function of the point, so its largest value over a body is at a corner of the
  body's bounding rectangle, and the chord lies in the hull;
- *outside* (covered but not swept) ≤ ε + Δ D / 4, with Δ the interval's turn: a point
  ``(1 − μ) g_a p + μ g_b p'`` of the hull is within ``|(R_a − R_b) w| ≤ Δ |p − p'| / 4`` of the
  point μ of the chord of ``y = (1 − μ) p + μ p'``, and that is within ε of where y passes.

With the defaults (step 20 mm, max_turn 0.03 rad, tolerance 1 mm) and the paper's tractor
(D = 0.23 m) the envelope is exact to 1 mm inside and 2.8 mm outside.
"""

from __future__ import annotations

import numpy as np

from trailersim.geometry import VehicleLayout

__all__ = ["sample_indices", "interval_hulls", "configurations", "DEFAULT_STEP",
           "DEFAULT_MAX_TURN", "DEFAULT_TOLERANCE"]

#: Default largest movement of a body point between two samples [m], and largest turn [rad].
DEFAULT_STEP = 0.02
DEFAULT_MAX_TURN = 0.03
#: Default largest chord deviation of a body between two samples [m].
DEFAULT_TOLERANCE = 0.001


def _radii(layout: VehicleLayout) -> dict[str, float]:
    """Largest distance of an outline corner from its body's origin, per body [m]."""
    r = dict.fromkeys(layout.bodies, 0.0)
    for body, corners in layout.local_outlines().values():
        r[body] = max(r[body], float(np.max(np.hypot(corners[:, 0], corners[:, 1]))))
    return r


def _initial_samples(q, layout: VehicleLayout, step, max_turn) -> np.ndarray:
    n = q.shape[0]
    if n <= 2:
        return np.arange(n)
    rho = _radii(layout)
    inc = np.zeros(n - 1)
    for body, (o, ang) in layout.frames(q).items():
        dpos = np.hypot(*np.diff(o, axis=0).T)
        dang = np.abs(np.diff(ang))
        inc = np.maximum(inc, (dpos + rho[body] * dang) / step)
        inc = np.maximum(inc, dang / max_turn)
    level = np.floor(np.concatenate([[0.0], np.cumsum(inc)]))
    sel = np.flatnonzero(np.diff(level) > 0) + 1
    return np.unique(np.concatenate([[0], sel, [n - 1]]))


def _bounding_corners(layout: VehicleLayout) -> dict[str, np.ndarray]:
    """Corners of the bounding rectangle of each body's outlines, in its frame, (4, 2)."""
    out = {}
    local = layout.local_outlines().values()
    for body in layout.bodies:
        pts = np.concatenate([c for b, c in local if b == body])
        (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
        out[body] = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    return out


def _corner_paths(q, layout: VehicleLayout, corners) -> dict[str, np.ndarray]:
    """World positions of each body's bounding corners at every row, (N, 4, 2) [m]."""
    out = {}
    for body, (o, ang) in layout.frames(q).items():
        loc = corners[body]
        c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
        out[body] = np.stack([o[:, :1] + c * loc[:, 0] - s * loc[:, 1],
                              o[:, 1:] + s * loc[:, 0] + c * loc[:, 1]], axis=-1)
    return out


def configurations(q, layout: VehicleLayout) -> np.ndarray:
    """The columns ``[x1, y1, φ, θ1 … θN]`` of recorded configurations (N, >= 3 + N)."""
    q = np.asarray(q, dtype=float)
    n = 3 + layout.n_trailers
    if q.ndim != 2 or q.shape[1] < n:
        raise ValueError(f"q must have shape (steps, >= {n}) for {layout.n_trailers} cart(s), "
                         f"got {q.shape}")
    return q[:, :n]


def _deviation(paths: dict, rows, i0, i1) -> np.ndarray:
    """Chord deviation (module docstring) at ``rows`` of intervals ``[i0, i1]`` [m]."""
    dev = np.zeros(rows.size)
    for w in paths.values():
        x, a, b = w[rows], w[i0], w[i1]
        ab = b - a
        lam = np.sum((x - a) * ab, axis=(1, 2)) / np.maximum(np.sum(ab * ab, axis=(1, 2)),
                                                             1e-300)
        lam = np.clip(lam, 0.0, 1.0)[:, None, None]
        err = x - (a + lam * ab)
        dev = np.maximum(dev, np.max(np.hypot(err[..., 0], err[..., 1]), axis=1))
    return dev


def sample_indices(q, d, geometry, step: float = DEFAULT_STEP,
                   max_turn: float = DEFAULT_MAX_TURN, tolerance: float = DEFAULT_TOLERANCE,
                   *, with_error: bool = False):
    """Indices of the configurations the envelope is built from (the rule of the module
    docstring).

    Parameters
    ----------
    q : ndarray, shape (N, >= 3 + n)
        Configurations ``[x1, y1, φ, θ1 … θn, ...]`` at the recorded steps (n carts).
    d : float or sequence of float
        Hitch length [m], or one per cart (``model.hitch_lengths``); ignored when ``geometry``
        is a :class:`~trailersim.geometry.VehicleLayout`.
    geometry : VehicleGeometry, one per cart, or VehicleLayout
    step, max_turn, tolerance : float
        Largest movement [m] and turn [rad] between samples, largest chord deviation [m].
    with_error : bool
        Also return the measured chord deviation ε [m].

    Returns
    -------
    ndarray of int (and float)
        Sorted indices, the first and the last included.
    """
    layout = VehicleLayout.of(d, geometry)
    q = configurations(q, layout)
    sel = _initial_samples(q, layout, step, max_turn)
    if q.shape[0] <= 2:
        return (sel, 0.0) if with_error else sel
    paths = _corner_paths(q, layout, _bounding_corners(layout))
    rows = np.arange(q.shape[0])
    dev_all = np.zeros(q.shape[0])
    for _ in range(64):  # every pass splits each interval still above the tolerance
        j = np.clip(np.searchsorted(sel, rows, side="right") - 1, 0, sel.size - 2)
        dev = _deviation(paths, rows, sel[j], sel[j + 1])
        dev_all[rows] = dev
        bad = dev > tolerance
        if not bad.any():
            break
        jb, rb, db = j[bad], rows[bad], dev[bad]
        order = np.lexsort((-db, jb))  # by interval, the worst step first
        first = np.concatenate([[True], np.diff(jb[order]) > 0])
        split = np.unique(jb)
        rows = np.concatenate([np.arange(sel[k], sel[k + 1] + 1) for k in split])
        sel = np.unique(np.concatenate([sel, rb[order][first]]))
    else:  # pragma: no cover - a split always reduces an interval to fewer steps
        raise ValueError("swept_path: the sampling did not reach the tolerance in 64 passes")
    return (sel, float(dev_all.max())) if with_error else sel


def interval_hulls(corners: np.ndarray):
    """Convex hulls of the outline at consecutive samples: ``corners`` (S, 4, 2) → S − 1
    polygons (one polygon for S = 1)."""
    import shapely

    if corners.shape[0] == 1:
        return shapely.polygons(corners)
    pairs = np.concatenate([corners[:-1], corners[1:]], axis=1)
    return shapely.convex_hull(shapely.linestrings(pairs))
