"""Error indices of the paper (eqs. 48–49) and further measures of a closed-loop run.

The paper defines (Section 6) ``|e|`` as "the absolute value of the area between the error curve
and the time axis". That reads two ways which differ a lot on oscillating errors
(docs/model.md §10.1), so both are reported, named plainly:

- ``signed_area``: ``|∫ e dt|``, the absolute value of the signed area;
- ``iae``: ``∫ |e| dt``, the integral of the absolute error.

Position errors are world-frame: ``x1 − xr, y1 − yr`` for the tractor point P, ``x2 − x2r,
y2 − y2r`` for the trailer point K; heading errors are wrapped to (−π, π]. The indices are

    ef = 100 |ex1| + 100 |ey1| + 10 |eφ|          (eq. 48, tractor)
    er = 100 |ex2| + 100 |ey2| + 10 |eθ|          (eq. 48, trailer)
    em = 100 (|ev| + |ew1| + |ew2|)              (eq. 49, velocities)

with velocity errors against the reference, ``u_r − u`` (Table 5 is most consistent with
``∫ |u_r − u| dt``); ``em_smc`` is the same index for the SMC's own error ``uc − u``. For the
passive vehicle ``w2`` is the trailer's actual yaw rate ``θ̇ = v sin(φ − θ) / d``, compared with
``w2r``, and ``em_smc`` has no w2 term (the passive SMC has no third channel).

Beyond the paper: RMS, largest and final-window errors, the hitch-angle error, the trailer's
largest distance from the reference path, the swept-path width, peak torques, the MPC's
largest ``|ū|`` and ``|Δū|``, QP statistics, — for the passive trailer — the errors against
its natural reference (the trailer a passive hitch drags behind a tractor that follows P_r
exactly, docs/model.md §10.5), and the swept-path and site results (docs/swept_path.md).
"""

from __future__ import annotations

import numpy as np

from trailersim.model import wrap_angle

__all__ = ["compute_metrics", "cart_metrics", "paper_indices", "path_offsets", "PathOffsets",
           "ERROR_KEYS", "index_weights"]

ERROR_KEYS = ("x1", "y1", "phi", "x2", "y2", "theta", "v", "w1", "w2")

#: The weights g1 … g6 of eq. 48 and the factor of eq. 49.
index_weights = {"position": 100.0, "angle": 10.0, "velocity": 100.0}


def _trapz(y: np.ndarray, t: np.ndarray, dt: np.ndarray | None = None) -> float:
    """The trapezoidal integral of ``y`` over ``t``; ``dt``: ``np.diff(t)``, if already
    computed (a run's dozens of integrals share it)."""
    if y.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * (np.diff(t) if dt is None else dt)))


def _from(t: np.ndarray, start: float) -> slice:
    """The samples at ``t >= start`` of a run's time grid (ascending), as a slice: indexing with
    it is a view where the boolean mask would copy."""
    return slice(int(np.searchsorted(t, start, side="left")), None)


def _abs_max(a: np.ndarray) -> np.ndarray:
    """``np.nanmax(np.abs(a), axis=0)`` of an (N, m) record, column by column (a reduction over
    the first axis of a C-ordered array is about 20 times slower), NaN-aware only for a column
    that holds a NaN (the records of a run that ends well hold none)."""
    out = np.empty(a.shape[1])
    for i in range(a.shape[1]):
        col = np.abs(a[:, i])
        m = col.max()
        out[i] = np.nanmax(col) if np.isnan(m) else m
    return out


def _indices(areas: dict[str, float]) -> dict[str, float]:
    gp, ga, gv = index_weights["position"], index_weights["angle"], index_weights["velocity"]
    out = dict(areas)
    out["ef"] = gp * areas["x1"] + gp * areas["y1"] + ga * areas["phi"]  # eq. 48
    out["er"] = gp * areas["x2"] + gp * areas["y2"] + ga * areas["theta"]
    out["em"] = gv * (areas["v"] + areas["w1"] + areas["w2"])  # eq. 49
    return out


def error_signals(result) -> dict[str, np.ndarray]:
    """The world-frame error signals of a run, keyed by :data:`ERROR_KEYS` (plus hitch).

    A train's trailer entries (x2, y2, theta, w2, hitch) are its last cart's, K_N (as
    ``result.trailer``); :func:`cart_metrics` measures every cart."""
    q, qr = result.q, result.q_ref
    u, ur = result.u, result.u_ref
    model = result.model
    # passive: θ̇ = v sin(φ − θ)/d (docs/model.md §2)
    w2 = model.trailer_yaw_rates(q, u)[:, -1] if model.n_trailers > 1 else (
        model.trailer_yaw_rate(q, u))
    return {
        "x1": q[:, 0] - qr[:, 0],
        "y1": q[:, 1] - qr[:, 1],
        "phi": wrap_angle(q[:, 2] - qr[:, 2]),
        "x2": result.trailer[:, 0] - result.trailer_ref[:, 0],
        "y2": result.trailer[:, 1] - result.trailer_ref[:, 1],
        "theta": wrap_angle(q[:, -1] - qr[:, -1]),
        "v": ur[:, 0] - u[:, 0],
        "w1": ur[:, 1] - u[:, 1],
        "w2": ur[:, -1] - w2,
        "hitch": wrap_angle((q[:, -2] - q[:, -1]) - (qr[:, -2] - qr[:, -1])),
    }


def cart_metrics(result, late, ref_path,
                 off_p: np.ndarray) -> tuple[list[dict], dict]:
    """Every cart of a train, measured (docs/trains.md), and the train.

    ``late``: the samples after the transient (a slice or a boolean mask of the samples);
    ``ref_path``: the tractor's reference path, an (M, 2) polyline or its :class:`PathOffsets`.

    For cart i: ``off_tracking_m`` (the largest distance of K_i from the tractor's reference path
    after the transient, the swept-path tools' off-tracking), ``offset_range_m`` (the band its
    signed offsets span), ``er_iae`` (eq. 48 for K_i and θ_i against the cart's reference),
    ``hitch_max_rad`` and ``hitch_error_max_rad`` (its hitch angle, and against the reference,
    after the transient). For the train: the largest off-tracking, the band P (its offsets
    ``off_p``) and every K_i span, Σ er_i.
    """
    t, q, qr = result.t, result.q, result.q_ref
    K = result.trailer_points()
    Kr = result.trailer_ref_points()
    hitch = result.hitch_angles()
    hitch_ref = qr[:, 2:-1] - qr[:, 3:]
    gp, ga = index_weights["position"], index_weights["angle"]
    measure = ref_path if isinstance(ref_path, PathOffsets) else PathOffsets(ref_path)
    out, offsets = [], [off_p]
    for i in range(K.shape[1]):
        off = measure(K[late, i][::_OFFSET_STRIDE])
        offsets.append(off)
        ex, ey = K[:, i, 0] - Kr[:, i, 0], K[:, i, 1] - Kr[:, i, 1]
        eth = wrap_angle(q[:, 3 + i] - qr[:, 3 + i])
        eh = wrap_angle(hitch[:, i] - hitch_ref[:, i])
        out.append({
            "off_tracking_m": float(np.max(np.abs(off))) if off.size else 0.0,
            "offset_range_m": float(off.max() - off.min()) if off.size else 0.0,
            "er_iae": gp * _trapz(np.abs(ex), t) + gp * _trapz(np.abs(ey), t)
            + ga * _trapz(np.abs(eth), t),
            "hitch_max_rad": float(np.max(np.abs(wrap_angle(hitch[late, i])))),
            "hitch_error_max_rad": float(np.max(np.abs(eh[late]))),
        })
    band = np.concatenate(offsets)
    train = {
        "n_trailers": len(out),
        "max_off_tracking_m": max(c["off_tracking_m"] for c in out),
        "swept_path_width_m": float(band.max() - band.min()) if band.size else 0.0,
        "er_iae_sum": float(sum(c["er_iae"] for c in out)),
    }
    return out, train


def paper_indices(result, e: dict | None = None) -> dict[str, dict[str, float]]:
    """The paper's indices of a run (eqs. 48–49) both ways: ``{"signed_area": {...}, "iae":
    {...}}``, each with the areas of every error of :data:`ERROR_KEYS` and ``ef``, ``er``,
    ``em``. ``e``: the run's :func:`error_signals`, if already computed. The cheap part of
    :func:`compute_metrics` (the Gymnasium environments report it at every episode's end)."""
    t = result.t
    e = error_signals(result) if e is None else e
    dt = np.diff(t)
    signed = {k: abs(_trapz(e[k], t, dt)) for k in ERROR_KEYS}
    iae = {k: _trapz(np.abs(e[k]), t, dt) for k in ERROR_KEYS}
    return {"signed_area": _indices(signed), "iae": _indices(iae)}


def path_offsets(path_xy: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Signed lateral offset of ``points`` from the polyline ``path_xy`` (left of travel > 0).

    Parameters
    ----------
    path_xy : ndarray, shape (M, 2)
        Densely sampled path, in the direction of travel.
    points : ndarray, shape (N, 2)
        Points to measure.

    Returns
    -------
    ndarray, shape (N,)
        Distance to the nearest point of the polyline [m], signed by the side.
    """
    return PathOffsets(path_xy)(points)


class PathOffsets:
    """:func:`path_offsets` from one polyline, its search tree built once for every set of
    points measured against it (a run measures P, K and every cart of a train)."""

    def __init__(self, path_xy: np.ndarray) -> None:
        from scipy.spatial import cKDTree

        self.path_xy = np.asarray(path_xy, dtype=float)
        self.tree = cKDTree(self.path_xy)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        path_xy = self.path_xy
        points = np.asarray(points, dtype=float)
        _, idx = self.tree.query(points)
        best = np.full(points.shape[0], np.inf)
        signed = np.zeros(points.shape[0])
        # project on the two segments adjacent to the nearest vertex
        for shift in (-1, 0):
            i0 = np.clip(idx + shift, 0, path_xy.shape[0] - 2)
            a, b = path_xy[i0], path_xy[i0 + 1]
            ab = b - a
            L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
            s = np.clip(np.einsum("ij,ij->i", points - a, ab) / L2, 0.0, 1.0)
            foot = a + s[:, None] * ab
            rel = points - foot
            dist = np.hypot(rel[:, 0], rel[:, 1])
            side = np.sign(ab[:, 0] * rel[:, 1] - ab[:, 1] * rel[:, 0])
            better = dist < best
            best[better] = dist[better]
            signed[better] = (side * dist)[better]
        return signed


_OFFSET_STRIDE = 10


def compute_metrics(result, transient: float = 20.0, final_window: float = 10.0,
                    swept: bool = True, swept_path=None) -> dict:
    """Metrics of one run.

    Parameters
    ----------
    result : SimulationResult
        The run.
    transient : float
        Time [s] after which the swept-path width, the offsets and the hitch error are measured
        (the initial error of the paper's experiment takes tens of seconds to vanish,
        docs/model.md §11.6). A run that ends before it is measured over its whole length, and the
        result then has ``after_transient_from_s = 0`` and a ``notes`` entry saying so.
    final_window : float
        Length [s] of the final window over which ``final_window_rms`` is taken.
    swept : bool
        Add the swept-path analysis of the whole run (``swept``,
        :func:`trailersim.analysis.swept.swept_path`, with the band widths after the transient too;
        about 0.3 s for the paper's run) and, when the scenario has a site, its clearance
        (``site``, :mod:`trailersim.analysis.clearance`).
    swept_path : SweptPath, optional
        The run's swept-path analysis (:func:`trailersim.analysis.swept.swept_path` with its
        defaults) when the caller has it already (computed otherwise).

    Returns
    -------
    dict
        ``signed_area`` and ``iae``: ``{x1, y1, phi, x2, y2, theta, v, w1, w2, ef, er, em}``;
        ``em_smc``: ``{signed_area, iae}``; ``rms``, ``max_abs``, ``final_window_rms`` per error;
        ``hitch_error_rms_rad``, ``hitch_error_max_rad``; ``swept_path_width_m``,
        ``max_trailer_offset_m``, ``max_tractor_offset_m``; ``max_abs_ubar``, ``max_abs_dubar``,
        ``peak_torque_Nm`` (one number per input); ``qp``: ``{solves, failures, fallbacks,
        median_solve_us, p99_solve_us, max_iterations, max_slack}``; for the passive vehicle
        ``natural``: the trailer errors against its natural reference; ``swept``: flat numbers
        of :meth:`trailersim.analysis.swept.SweptPath.metrics` (docs/swept_path.md §4); with a site,
        ``site``: flat numbers and the ``conflicts`` list of
        :meth:`trailersim.analysis.clearance.Clearance.metrics`; and ``status``, ``duration_s``,
        ``transient_s``.
    """
    t = result.t
    dt = np.diff(t)
    e = error_signals(result)
    indices = paper_indices(result, e)
    info = result.info
    # a run no longer than the transient has no "after the transient": the measures that
    # skip it are taken over the whole run instead, and the result says so (not the last
    # sample only)
    short = not t[-1] > transient
    late = _from(t, 0.0 if short else transient)
    fw = _from(t, t[-1] - final_window)
    # offsets from the reference path: the polyline through every 10th reference sample (chord
    # error ~ (v 10 h)² / 8R, below 1e-6 m at the paper's speeds), measured every 10th sample
    k = _OFFSET_STRIDE
    ref_path = np.concatenate([result.q_ref[::k, :2], result.q_ref[-1:, :2]])
    measure = PathOffsets(ref_path)
    off_p = measure(result.q[late, :2][::k])
    off_k = measure(result.trailer[late][::k])
    train = cart_metrics(result, late, measure, off_p) if result.model.n_trailers > 1 else None
    both = np.concatenate([off_p, off_k])
    out = {
        "status": result.status,
        "duration_s": float(t[-1]),
        "transient_s": float(transient),
        "signed_area": indices["signed_area"],
        "iae": indices["iae"],
        "rms": {k: float(np.sqrt(np.mean(e[k] ** 2))) for k in ERROR_KEYS},
        "max_abs": {k: float(np.max(np.abs(e[k]))) for k in ERROR_KEYS},
        "final_window_rms": {k: float(np.sqrt(np.mean(e[k][fw] ** 2))) for k in ERROR_KEYS},
        "hitch_error_rms_rad": float(np.sqrt(np.mean(e["hitch"][late] ** 2))),
        "hitch_error_max_rad": float(np.max(np.abs(e["hitch"][late]))),
        "swept_path_width_m": float(both.max() - both.min()) if both.size else 0.0,
        "max_trailer_offset_m": float(np.max(np.abs(off_k))) if off_k.size else 0.0,
        "max_tractor_offset_m": float(np.max(np.abs(off_p))) if off_p.size else 0.0,
        "peak_torque_Nm": [float(x) for x in _abs_max(result.tau)],
    }
    if train is not None:  # a train: every cart, and the train's band (P and every K_i)
        out["carts"], out["train"] = train
    if "uc" in info and info["uc"].shape == result.u.shape:  # a velocity-level controller
        eps = info["uc"] - result.u
        out["em_smc"] = {
            "signed_area": 100.0 * sum(abs(_trapz(eps[:, i], t, dt))
                                       for i in range(eps.shape[1])),
            "iae": 100.0 * sum(_trapz(np.abs(eps[:, i]), t, dt) for i in range(eps.shape[1])),
        }
    for key in ("ubar", "dubar"):
        if info.get(key) is not None and np.size(info[key]):
            out[f"max_abs_{key}"] = [float(x) for x in _abs_max(info[key])]
    if "qp_ok" in info:  # the MPC's solver statistics
        sol = info["qp_solve_time"][np.isfinite(info["qp_solve_time"])]
        out["qp"] = {
            "solves": int(info["qp_ok"].size),
            "failures": int(np.sum(~info["qp_ok"])),
            "fallbacks": int(np.sum(info["qp_fallback"] != "")),
            "median_solve_us": float(np.median(sol) * 1e6) if sol.size else None,
            "p99_solve_us": float(np.percentile(sol, 99) * 1e6) if sol.size else None,
            "max_iterations": int(info["qp_iterations"].max()) if info["qp_iterations"].size
            else 0,
            "max_slack": float(np.nanmax(info["qp_slack"])) if info["qp_slack"].size else 0.0,
        }
    if short:
        out["after_transient_from_s"] = 0.0
        out["notes"] = [
            f"the run ({float(t[-1]):g} s) is not longer than the transient ({transient:g} s): "
            "hitch_error_*, swept_path_width_m and max_*_offset_m are taken over the whole run"
        ]
    # a towed trailer: its natural reference (one trailer; a passive train's carts are measured
    # against the same-path plan in ``carts``)
    if not result.model.steered_trailer and result.model.n_trailers == 1:
        ex2 = result.trailer[:, 0] - result.natural_trailer[:, 0]
        ey2 = result.trailer[:, 1] - result.natural_trailer[:, 1]
        eth = wrap_angle(result.q[:, 3] - result.natural_theta)
        nat = {}
        for name, fn in (("signed_area", lambda y: abs(_trapz(y, t, dt))),
                         ("iae", lambda y: _trapz(np.abs(y), t, dt))):
            a = {"x2": fn(ex2), "y2": fn(ey2), "theta": fn(eth)}
            a["er"] = 100.0 * a["x2"] + 100.0 * a["y2"] + 10.0 * a["theta"]
            nat[name] = a
        nat["final_window_rms_theta"] = float(np.sqrt(np.mean(eth[fw] ** 2)))
        out["natural"] = nat
    if swept:
        _add_swept(out, result, 0.0 if short else float(transient), swept_path)
    return out


def _add_swept(out: dict, result, start: float, sp=None) -> None:
    """The ``swept`` and ``site`` entries (docs/swept_path.md §4); a note instead when the run's
    configurations are not all finite (a run ended by NaN)."""
    if not np.all(np.isfinite(result.q)) or result.t.size < 2:
        out.setdefault("notes", []).append(
            "no swept-path analysis: the run's configurations are not all finite")
        return
    from trailersim.analysis.swept import swept_path

    sp = swept_path(result) if sp is None else sp
    out["swept"] = m = sp.metrics()
    late = sp.widths_from(start) if start > 0 else (sp.width, sp.body_width)
    for prefix, w in zip(("", "body_"), late):
        m[f"{prefix}max_width_after_transient_m"] = w.value
        m[f"{prefix}max_width_after_transient_t_s"] = w.t
    if sp.clearance is not None:
        out["site"] = sp.clearance.metrics(result.scenario.site)
