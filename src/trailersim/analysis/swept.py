"""Swept-path analysis of a run: the envelope each body and wheel sweeps, its width around the
reference path, and the off-tracking of the wheels (docs/swept_path.md).

The envelopes are built from the samples of :mod:`trailersim.analysis.sampling` (the rule and
its error bound, docs/swept_path.md §2).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from trailersim.analysis.sampling import (
    DEFAULT_MAX_TURN,
    DEFAULT_STEP,
    DEFAULT_TOLERANCE,
    configurations,
    interval_hulls,
    sample_indices,
)
from trailersim.geometry import VehicleLayout

__all__ = ["swept_path", "SweptPath", "Width", "sample_indices", "DEFAULT_STEP",
           "DEFAULT_MAX_TURN", "DEFAULT_TOLERANCE"]

#: Spacing of the stations along the reference path at which the band width is taken [m], and
#: the longest boundary segment kept when the envelope is measured [m].
STATION = 0.05
_SEGMENT = 0.005


@dataclasses.dataclass(frozen=True)
class Width:
    """The largest width of a band around the reference path, and where it occurs.

    Attributes
    ----------
    value : float
        Width across the reference path [m]: the largest left offset of the envelope's boundary
        minus its largest right offset, among the boundary points whose foot on the path falls
        at one station (stations every :data:`STATION` m of the reference path).
    t : float
        When the wider side of the band there was swept [s] (the middle of the sampling
        interval whose hull is nearest its extreme point).
    x, y : float
        The station on the reference path [m].
    """

    value: float
    t: float
    x: float
    y: float


@dataclasses.dataclass(frozen=True, eq=False)
class SweptPath:
    """Result of :func:`swept_path`. Polygons are ``shapely`` geometries (world frame, m).

    Attributes
    ----------
    outlines : dict of str to shapely geometry
        The envelope of each outline (``"tractor"``, ``"trailer"``, each wheel, names of
        :func:`trailersim.geometry.vehicle_outlines`; a train's carts are ``"trailer1"`` …,
        their wheels ``"trailer1_wheel_front_left"`` …).
    body : shapely geometry
        The union of the bodies' envelopes (the tractor's and every cart's).
    envelope : shapely geometry
        The union of every outline's envelope (bodies and wheels).
    clearance_envelope : shapely geometry
        ``envelope`` grown by ``margin`` (AutoTURN's clearance envelope); ``envelope`` itself for
        margin 0.
    margin : float
        The clearance margin [m].
    start : float
        The envelopes cover the run from this time [s] on.
    sample_times : ndarray
        Times of the samples kept by the rule [s].
    step, max_turn, tolerance : float
        The sampling rule's parameters [m], [rad], [m].
    sampling_error : float
        ε, the measured chord deviation [m]: the envelope misses no swept point by more than
        this, and covers no point farther than ``ε + max_turn D / 4`` from the swept region
        (module docstring).
    width, body_width : Width
        Largest band width of ``envelope`` and of ``body`` around the reference path.
    offtracking : dict of str to float
        For each wheel, its centre's lateral offset from the reference path of P with the
        largest magnitude [m] (left of travel > 0), among the positions beside the path (a
        wheel behind the path's start or past its end is not off-tracking).
    clearance : trailersim.analysis.clearance.Clearance or None
        The site check of the whole run (None without a site or with an empty one).
    hulls : dict of str to ndarray of shapely polygons
        Per outline, the hull of each interval of the sampling rule (their union is the
        outline's envelope); ``hull_times`` (M, 2) holds each interval's start and end [s].
    reference : tuple of ndarray
        The reference path of P the widths are measured against: points (K, 2) [m], times [s].
    diameter : float
        D, the largest diameter of an outline [m].
    bodies : tuple of str
        The body outlines (``"tractor"`` and the carts,
        :attr:`trailersim.geometry.VehicleLayout.bodies`); the others are wheels.
    """

    outlines: dict
    body: object
    envelope: object
    clearance_envelope: object
    margin: float
    start: float
    sample_times: np.ndarray
    step: float
    max_turn: float
    tolerance: float
    sampling_error: float
    width: Width
    body_width: Width
    offtracking: dict
    hulls: dict = dataclasses.field(repr=False, default_factory=dict)
    hull_times: np.ndarray = dataclasses.field(repr=False, default=None)
    reference: tuple = dataclasses.field(repr=False, default=None)
    diameter: float = 0.0
    clearance: object = None
    bodies: tuple = ("tractor", "trailer")

    def envelope_between(self, t0: float = -math.inf, t1: float = math.inf,
                         outlines=None):
        """The envelope swept from ``t0`` to ``t1`` [s] (the intervals of the sampling rule that
        lie within them) by ``outlines`` (names; default all), e.g. to draw it building up."""
        import shapely

        names = tuple(self.hulls) if outlines is None else tuple(outlines)
        keep = (self.hull_times[:, 0] >= t0) & (self.hull_times[:, 1] <= t1)
        # outline by outline, then together: faster than one union of every hull
        return shapely.union_all([shapely.union_all(self.hulls[n][keep]) for n in names])

    def widths_from(self, t0: float) -> tuple[Width, Width]:
        """Largest band widths around the reference path of the envelope swept from ``t0`` on,
        of everything and of the bodies: the widths after a transient."""
        import shapely

        keep = self.hull_times[:, 0] >= t0
        per = {n: shapely.union_all(h[keep]) for n, h in self.hulls.items()}
        body = shapely.union_all([per[b] for b in self.bodies])
        everything = shapely.union_all([body] + [g for n, g in per.items()
                                                 if n not in self.bodies])
        hulls = {n: h[keep] for n, h in self.hulls.items()}
        times = self.hull_times[keep]
        return (_band_width(everything, *self.reference, *_flat(hulls, times)),
                _band_width(body, *self.reference, *_flat(hulls, times, self.bodies)))

    def band_width(self, outlines, t0: float = -math.inf) -> Width:
        """The largest band width around the reference path of the envelope swept by
        ``outlines`` (names of :attr:`outlines`) from ``t0`` [s] on, e.g. of a train's first i
        carts and its tractor: ``sp.band_width(sp.bodies[:i + 1])``."""
        import shapely

        names = tuple(outlines)
        unknown = [n for n in names if n not in self.hulls]
        if not names or unknown:
            raise ValueError(f"band_width: outlines {unknown or names!r} are invalid: give "
                             f"names of the run's outlines, {tuple(self.hulls)}")
        keep = self.hull_times[:, 0] >= t0
        hulls = {n: self.hulls[n][keep] for n in names}
        geom = shapely.union_all([shapely.union_all(h) for h in hulls.values()])
        return _band_width(geom, *self.reference, *_flat(hulls, self.hull_times[keep]))

    @property
    def outside_error(self) -> float:
        """Bound of the envelope's outward error [m]: ``ε + max_turn D / 4``, D the largest
        diameter of an outline."""
        return float(self.sampling_error + self.max_turn * self.diameter / 4.0)

    @property
    def area(self) -> float:
        """Area of ``envelope`` [m²]."""
        return float(self.envelope.area)

    def metrics(self) -> dict:
        """Flat numbers, the ``swept.*`` keys of the run's metrics (docs/swept_path.md §4)."""
        out = {
            "from_s": float(self.start),
            "samples": int(self.sample_times.size),
            "sampling_step_m": float(self.step),
            "sampling_error_m": float(self.sampling_error),
            "sampling_error_outside_m": float(self.outside_error),
            "margin_m": float(self.margin),
            "area_m2": float(self.envelope.area),
            "body_area_m2": float(self.body.area),
            "clearance_area_m2": float(self.clearance_envelope.area),
        }
        for name, geom in self.outlines.items():
            out[f"{name}_area_m2"] = float(geom.area)
        for prefix, w in (("", self.width), ("body_", self.body_width)):
            out[f"{prefix}max_width_m"] = w.value
            out[f"{prefix}max_width_t_s"] = w.t
            out[f"{prefix}max_width_x_m"] = w.x
            out[f"{prefix}max_width_y_m"] = w.y
        for name, off in self.offtracking.items():
            out[f"offtracking_{name}_m"] = float(off)
        return out


def _project(path_xy: np.ndarray, points: np.ndarray):
    """Signed offset (left > 0), station (arc length of the foot) and whether the foot falls
    inside a segment, for each point against the polyline ``path_xy``."""
    from scipy.spatial import cKDTree

    seg = np.diff(path_xy, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    _, idx = cKDTree(path_xy).query(points)
    best = np.full(points.shape[0], np.inf)
    off = np.zeros(points.shape[0])
    sta = np.zeros(points.shape[0])
    inside = np.zeros(points.shape[0], dtype=bool)
    for shift in (-1, 0):
        i0 = np.clip(idx + shift, 0, path_xy.shape[0] - 2)
        a, ab = path_xy[i0], seg[i0]
        l2 = np.maximum(seg_len[i0] ** 2, 1e-300)
        s_raw = np.einsum("ij,ij->i", points - a, ab) / l2
        s = np.clip(s_raw, 0.0, 1.0)
        rel = points - (a + s[:, None] * ab)
        dist = np.hypot(rel[:, 0], rel[:, 1])
        side = np.where(ab[:, 0] * rel[:, 1] - ab[:, 1] * rel[:, 0] >= 0, 1.0, -1.0)
        better = dist < best
        best[better] = dist[better]
        off[better] = (side * dist)[better]
        sta[better] = (cum[i0] + s * seg_len[i0])[better]
        ends = ((i0 == 0) & (s_raw < 0)) | ((i0 == path_xy.shape[0] - 2) & (s_raw > 1))
        inside[better] = ~ends[better]
    return off, sta, inside, cum


def _band_width(geom, path_xy: np.ndarray, path_t: np.ndarray, hulls=None,
                hull_times=None) -> Width:
    """Largest width of ``geom`` across the polyline ``path_xy`` (at times ``path_t``); its time
    is when the hull nearest the farther of the two extreme points was swept (``hulls``, their
    ``hull_times``), else when the reference passes the station."""
    import shapely

    pts = shapely.get_coordinates(shapely.segmentize(shapely.boundary(geom), _SEGMENT))
    if pts.shape[0] == 0 or path_xy.shape[0] < 2:
        return Width(0.0, float(path_t[0]), float(path_xy[0, 0]), float(path_xy[0, 1]))
    off, sta, inside, cum = _project(path_xy, pts)
    pts, off, sta = pts[inside], off[inside], sta[inside]
    if off.size == 0:
        return Width(0.0, float(path_t[0]), float(path_xy[0, 0]), float(path_xy[0, 1]))
    nbin = max(int(cum[-1] / STATION) + 1, 1)
    b = np.clip((sta / STATION).astype(int), 0, nbin - 1)
    hi = np.zeros(nbin)
    lo = np.zeros(nbin)
    np.maximum.at(hi, b, off)
    np.minimum.at(lo, b, off)
    k = int(np.argmax(hi - lo))
    s_mid = min((k + 0.5) * STATION, cum[-1])
    x = float(np.interp(s_mid, cum, path_xy[:, 0]))
    y = float(np.interp(s_mid, cum, path_xy[:, 1]))
    t = float(np.interp(s_mid, cum, path_t))
    if hulls is not None:
        in_bin = np.flatnonzero(b == k)
        far = in_bin[np.argmax(np.abs(off[in_bin]))]
        tree = shapely.STRtree(hulls)
        j = int(tree.nearest(shapely.Point(pts[far])))
        t = float(hull_times[j].mean())
    return Width(float(hi[k] - lo[k]), t, x, y)


def _flat(hulls: dict, hull_times: np.ndarray, names=None):
    """The hulls of ``names`` (default all) as one array, and the times of each."""
    names = tuple(hulls) if names is None else names
    return (np.concatenate([hulls[n] for n in names]),
            np.concatenate([hull_times] * len(names)))


def _reference_polyline(result, late: np.ndarray, stride: int = 10):
    """The reference path of P at the rows ``late``, every ``stride``-th sample and the last,
    without repeated points (a reference at rest)."""
    xy = np.concatenate([result.q_ref[late, :2][::stride], result.q_ref[late, :2][-1:]])
    tt = np.concatenate([result.t[late][::stride], result.t[late][-1:]])
    keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-9])
    return xy[keep], tt[keep]


def swept_path(result, *, start: float = 0.0, margin: float | None = None,
               step: float = DEFAULT_STEP, max_turn: float = DEFAULT_MAX_TURN,
               tolerance: float = DEFAULT_TOLERANCE) -> SweptPath:
    """The swept-path analysis of a run (docs/swept_path.md).

    Parameters
    ----------
    result : SimulationResult
        The run; its scenario gives the hitch lengths (``model.hitch_lengths``), the outlines
        of every body (:meth:`trailersim.geometry.VehicleLayout.for_scenario`: for one trailer
        ``scenario.vehicle_geometry``) and the site.
    start : float
        Time from which the envelopes, widths and off-tracking are taken [s] (default: the
        whole run, as the metrics take it; :meth:`SweptPath.widths_from` gives the widths
        after a later time); the site is checked over the whole run regardless.
    margin : float, optional
        Clearance margin [m] (default: the site's ``margin``, 0 without a site).
    step, max_turn, tolerance : float
        The sampling rule [m], [rad], [m] (module docstring); the defaults keep the envelope
        exact to 1 mm inside and 2.8 mm outside for the paper's vehicle.

    Returns
    -------
    SweptPath

    Raises
    ------
    ValueError
        For a step or turn that is not a positive number, a negative margin, or a start at or
        after the run's end.
    """
    import shapely

    sc = result.scenario
    for name, value in (("step", step), ("max_turn", max_turn), ("tolerance", tolerance)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"swept_path: {name} = {value!r} is invalid: give a positive "
                             "number")
    if margin is None:
        margin = sc.site.margin if sc.site is not None else 0.0
    if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0):
        raise ValueError(f"swept_path: margin = {margin!r} is invalid: give a clearance >= 0 m")
    t = np.asarray(result.t, dtype=float)
    if not (isinstance(start, (int, float)) and math.isfinite(start) and start < t[-1]
            or t.size == 1):
        raise ValueError(f"swept_path: start = {start!r} is invalid: give a time before the "
                         f"run's end ({t[-1]:g} s)")
    layout = VehicleLayout.for_scenario(sc)
    q = configurations(result.q, layout)
    bodies = layout.bodies
    sel, error = sample_indices(q, None, layout, step, max_turn, tolerance, with_error=True)
    first = int(np.searchsorted(t, start))
    sel = np.unique(np.concatenate([sel, [first]]))
    corners = layout.place(q[sel])
    late = sel >= first
    hulls = {name: interval_hulls(c[late]) for name, c in corners.items()}
    ts_ = t[sel[late]]
    hull_t = (np.column_stack([ts_[:-1], ts_[1:]]) if ts_.size > 1
              else np.array([[ts_[0], ts_[0]]]))
    outlines = {name: shapely.union_all(h) for name, h in hulls.items()}
    body = shapely.union_all([outlines[b] for b in bodies])
    envelope = shapely.union_all([body] + [g for n, g in outlines.items() if n not in bodies])
    clearance_env = envelope.buffer(margin) if margin > 0 else envelope
    late_rows = t >= t[first]
    # the whole reference path: the trailer at ``start`` is beside where P was before it
    path_xy, path_t = _reference_polyline(result, np.ones(t.size, dtype=bool))
    wheels = {n: c for n, c in layout.place(q[late_rows][::10]).items() if n not in bodies}
    offtracking = dict.fromkeys(wheels, 0.0)
    if wheels and path_xy.shape[0] > 1:  # beside the path only: not behind its start or past
        centres = np.stack([c.mean(axis=1) for c in wheels.values()])  # its end
        off, _, inside, _ = _project(path_xy, centres.reshape(-1, 2))
        off = np.where(inside, off, 0.0).reshape(len(wheels), -1)
        for n, o in zip(wheels, off):
            offtracking[n] = float(o[np.argmax(np.abs(o))])
    clearance = None
    if sc.site is not None and sc.site.obstacles:
        from trailersim.analysis.clearance import site_clearance

        clearance = site_clearance(result, sc.site, margin=margin, samples=sel,
                                   corners=corners, layout=layout)
    return SweptPath(
        hulls=hulls, hull_times=hull_t, reference=(path_xy, path_t),
        outlines=outlines, body=body, envelope=envelope, clearance_envelope=clearance_env,
        margin=float(margin), start=float(t[first]), sample_times=t[sel[late]],
        step=float(step), max_turn=float(max_turn),
        sampling_error=error, tolerance=float(tolerance),
        width=_band_width(envelope, path_xy, path_t, *_flat(hulls, hull_t)),
        body_width=_band_width(body, path_xy, path_t, *_flat(hulls, hull_t, bodies)),
        offtracking=offtracking, clearance=clearance,
        diameter=max(float(np.max(np.linalg.norm(c[:, None] - c[None], axis=-1)))
                     for _, c in layout.local_outlines().values()),
        bodies=bodies,
    )
