"""The nonlinear MPC with the site's obstacles as constraints (docs/nmpc.md §9).

:class:`NMPCCorridor` is :class:`~trailersim.control.nmpc.NonlinearMPC` whose NLP
(:class:`~trailersim.control.nmpc_ocp.NMPCProblem` with :class:`~trailersim.control.nmpc_ocp.
ObstacleRows`) has, at every knot k = 1 … N and for every body disc j, up to ``rows_per_disc``
half-planes

    n_jᵀ c_j(e_k) + σ ≥ n_jᵀ c + r_j + margin,

c_j(e_k) the disc's world centre, a nonlinear function of the predicted error and the reference
pose at the knot (eq. 17 inverted, K = P − d [cos θ, sin θ], eq. 12), σ ≥ 0 a slack per stage
weighted ``slack_weight σ² + slack_linear σ``. The half-planes are those of the corridor MPC
(:func:`~trailersim.control.corridor.nearby_halfplanes`, the same discs,
:func:`~trailersim.control.corridor.body_discs`), chosen each sample from the discs of the
initial guess (the previous solution shifted by one sample), nearest first; they are NLP
parameters of a fixed count, so the NLP is built once. Without a site (or an empty one) the
controller is :class:`NonlinearMPC` with its NLP unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from trailersim.control.corridor import (
    CorridorSettings,
    body_discs,
    disc_positions,
    nearby_halfplanes,
    site_edges,
)
from trailersim.control.nmpc import NMPCSettings, NonlinearMPC
from trailersim.errors import PathError, SettingsError

__all__ = ["NMPCCorridorSettings", "NMPCCorridor"]

_CORRIDOR_FIELDS = tuple(f.name for f in fields(CorridorSettings))


@dataclass(frozen=True)
class NMPCCorridorSettings(NMPCSettings):
    """:class:`~trailersim.control.nmpc.NMPCSettings` and the site rows' (``[controller] kind =
    "nmpc_corridor"``).

    Attributes
    ----------
    margin, circles, activation, slack_weight, slack_linear
        As :class:`~trailersim.control.corridor.CorridorSettings` (and validated by it): the
        clearance asked beyond the discs [m] (0.03), discs per body (3), the distance within
        which an edge is constrained [m] (0.25), the slack's weights (1e5, 1e4).
    rows_per_disc : int
        Most half-planes per disc and knot, 1 … 8 (default 2: a disc near a corner sees two
        edges); the nearest are kept.
    """

    margin: float = 0.03
    circles: int = 3
    activation: float = 0.25
    slack_weight: float = 1e5
    slack_linear: float = 1e4
    rows_per_disc: int = 2

    def __post_init__(self) -> None:
        super().__post_init__()
        cs = self.corridor()
        for name in _CORRIDOR_FIELDS:
            object.__setattr__(self, name, getattr(cs, name))
        m = self.rows_per_disc
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or not 1 <= m <= 8:
            raise SettingsError(f"NMPCCorridorSettings.rows_per_disc = {m!r} is invalid: give "
                                "an integer in [1, 8] (half-planes per disc and knot)")
        object.__setattr__(self, "rows_per_disc", int(m))

    def corridor(self) -> CorridorSettings:
        """The corridor part as :class:`CorridorSettings` (validated)."""
        return CorridorSettings(**{name: getattr(self, name) for name in _CORRIDOR_FIELDS})


class NMPCCorridor(NonlinearMPC):
    """The nonlinear MPC with the site rows of the module docstring.

    Parameters
    ----------
    settings : NMPCCorridorSettings, optional
        The NMPC's and the site rows' settings (defaults by default).
    fail_at : iterable of int, optional
        As :class:`NonlinearMPC`.

    Notes
    -----
    :meth:`info` adds, per MPC sample: ``corridor_slack`` (the largest σ_k [m]; 0 without a
    site, NaN on a failed solve), ``corridor_rows`` (active half-planes) and
    ``corridor_clearance`` (the smallest clearance of a constrained disc in the initial guess
    [m], NaN when no edge was near).
    """

    def __init__(self, settings: NMPCCorridorSettings | None = None, fail_at=()) -> None:
        settings = settings if settings is not None else NMPCCorridorSettings()
        if not isinstance(settings, NMPCCorridorSettings):
            raise SettingsError(f"NMPCCorridor settings = {settings!r} is invalid: give "
                                "NMPCCorridorSettings")
        super().__init__(settings, fail_at)

    def _obstacle_rows(self, scenario, model):
        from trailersim.control.nmpc_ocp import ObstacleRows
        from trailersim.geometry import VehicleLayout

        site = scenario.site
        self._edges = None
        if site is None or not site.obstacles:
            return model, None
        if not model.steered_trailer or model.n_q != 4:
            raise SettingsError(
                f"controller 'nmpc_corridor' on vehicle {scenario.vehicle!r} is invalid: the site "
                "rows constrain the active vehicle (one steered trailer); use vehicle = "
                "\"active\" or another controller")
        import shapely

        s = self.settings
        discs = body_discs(VehicleLayout.for_scenario(scenario), s.circles)
        (tc, tr), (kc, kr) = discs["tractor"], discs["trailer"]
        self._lc = np.concatenate([tc, kc])
        self._is_trailer = np.repeat([False, True], [len(tc), len(kc)])
        self._radii = np.repeat([tr, kr], [len(tc), len(kc)])
        self._d = float(model.params.d)
        self._edges = site_edges(site)
        self._union = shapely.union_all(site.geometries())
        shapely.prepare(self._union)
        self._reference = None
        obstacles = ObstacleRows(self._lc, self._is_trailer, s.rows_per_disc, s.slack_weight,
                                 s.slack_linear)
        key = (model, s.circles, tuple(self._lc.ravel().round(9)))
        return key, obstacles

    def reset(self, scenario) -> None:
        super().reset(scenario)
        self._crec: dict[str, list] = {"corridor_slack": [], "corridor_rows": [],
                                       "corridor_clearance": []}

    def _site_rows(self, obs, e0, refs):
        if self._edges is None:
            self._last = (0, math.nan)
            return None
        s = self.settings
        N, D, M = s.N, len(self._lc), s.rows_per_disc
        times = obs.t + s.T * np.arange(1, N + 1)
        try:
            qr = np.asarray(obs.reference.at(times).q, dtype=float)[:, :4]
        except PathError:
            qr = np.asarray(obs.reference.at(np.minimum(times, obs.reference.duration)).q,
                            dtype=float)[:, :4]
        qe = self.problem.guess_errors(e0, self.ubar, refs)[1:]
        P, _ = disc_positions(qe, qr, self._lc, self._is_trailer, self._d)
        reach = np.tile(self._radii, N)
        mi, _ei, nx, ny, gap = nearby_halfplanes(P.reshape(-1, 2), reach, self._edges,
                                                 self._union, s.margin, s.activation)
        rows = np.tile([0.0, 0.0, -1.0], (N * D, M, 1))
        count = np.zeros(N * D, dtype=np.int64)
        p0 = P.reshape(-1, 2)
        for r in np.argsort(gap, kind="stable"):  # nearest first, at most M per disc and knot
            j = mi[r]
            if count[j] < M:
                # nᵀ p ≥ nᵀ p0 − gap + margin (nearby_halfplanes)
                b = nx[r] * p0[j, 0] + ny[r] * p0[j, 1] - gap[r] + s.margin
                rows[j, count[j]] = (nx[r], ny[r], b)
                count[j] += 1
        self._last = (int(count.sum()), float(gap.min()) if gap.size else math.nan)
        return qr, rows.reshape(N, D, M, 3)

    def step(self, obs):
        """The NMPC's step with this sample's site rows; records their slack and count."""
        uc = super().step(obs)
        res = self.last_result
        c = self._crec
        c["corridor_slack"].append(max(res.site_slack, 0.0) if res.ok else math.nan)
        c["corridor_rows"].append(self._last[0])
        c["corridor_clearance"].append(self._last[1])
        return uc

    def info(self) -> dict:
        out = super().info()
        c = self._crec
        out["corridor_slack"] = np.asarray(c["corridor_slack"], dtype=float)
        out["corridor_rows"] = np.asarray(c["corridor_rows"], dtype=np.int64)
        out["corridor_clearance"] = np.asarray(c["corridor_clearance"], dtype=float)
        return out

    def __repr__(self) -> str:
        s = self.settings
        return (f"NMPCCorridor(N={s.N}, T={s.T:g}, solver={s.solver!r}, margin={s.margin:g}, "
                f"rows_per_disc={s.rows_per_disc})")
