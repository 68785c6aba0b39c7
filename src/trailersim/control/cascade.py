"""The paper's two-level controller (Fig. 4) as controllers of the protocol.

- :class:`MPCPosture`: the LTV-MPC posture controller (eqs. 17-28) as a velocity-output
  controller: every ``T`` it solves the QP and holds ``ū``; the desired velocities ``uc`` follow
  from eq. 29 with the current reference (:meth:`MPCPosture.desired`, every plant step).
- :class:`SlidingModeTorque`: the torque layer, the sliding-mode law of eq. 33 tracking ``uc``
  (with anti-windup when the torque limits are known).
- :class:`Cascade`: a posture controller over a torque layer, a torque-output controller run at
  the plant rate. ``Cascade(MPCPosture(), SlidingModeTorque())`` is the paper's controller and the
  default of :func:`trailersim.simulate`; any velocity-output controller can take the MPC's place.

The equations as implemented: docs/model.md §5-7.
"""

from __future__ import annotations

import numpy as np

from trailersim.control.base import ControllerFailure, Observation, calls_in_run
from trailersim.control.compiled import (
    EQ29,
    HELD,
    SMC,
    CompiledPlan,
    DesiredLaw,
    FusedRun,
    TorqueLayer,
    runs_own,
)
from trailersim.control.mpc import LTVMPC, MPCSettings, desired_velocities
from trailersim.control.smc import SlidingModeLaw, SMCSettings
from trailersim.errors import SettingsError
from trailersim.model import wrap_angle

__all__ = ["COS_MIN", "MPCPosture", "SlidingModeTorque", "Cascade"]

#: Guard of eq. 29 (docs/model.md §10.7): |cos eφ| is kept at least this.
COS_MIN = 0.1


def mpc_failure_steps(scenario, n_mpc: int, extra=()) -> set[int]:
    """MPC step indices at which the QP is treated as failed: ``faults.qp_failures``, ``extra``,
    and the seeded random draws of ``faults.qp_failure_rate`` (stream ``[seed, 2]``)."""
    fl = scenario.faults
    fails = set(fl.qp_failures) | set(extra or ())
    if fl.qp_failure_rate > 0:
        draws = np.random.default_rng([scenario.seed, 2]).random(n_mpc)
        fails |= {int(k) for k in np.flatnonzero(draws < fl.qp_failure_rate)}
    return fails


class MPCPosture:
    """The LTV-MPC posture controller (eqs. 17-29) behind the controller protocol.

    Parameters
    ----------
    settings : MPCSettings, optional
        Horizons, weights, bounds, solver (the paper's by default).
    fail_at : iterable of int, optional
        MPC step indices at which the QP is treated as failed (to exercise the fallback), in
        addition to the scenario's ``faults``.

    Notes
    -----
    ``output = "velocity"``, ``rate = settings.T``. :meth:`info` holds the per-step records:
    ``ubar`` (every plant step at which :meth:`desired` was called), ``t_mpc``, ``dubar``,
    ``qp_ok``, ``qp_status``, ``qp_iterations``, ``qp_solve_time``, ``qp_slack``, ``qp_fallback``.
    ``qp_solve_time`` is the step's wall time: the QP's build and solve and the fallback, and on
    the compiled engine's whole run (:meth:`fused_run`) the measurement too, timed inside the
    compiled code. More than ``Nc + 5`` failed solves in a row end the run (status
    ``"solver_failed"``).
    """

    output = "velocity"

    def __init__(self, settings: MPCSettings | None = None, fail_at=()) -> None:
        self.settings = settings if settings is not None else MPCSettings()
        if not isinstance(self.settings, MPCSettings):
            raise SettingsError(f"MPCPosture settings = {settings!r} is invalid: give MPCSettings")
        self.rate = self.settings.T
        self._fail_at = set(fail_at or ())

    def reset(self, scenario) -> None:
        s = self.settings
        model = scenario.make_vehicle(scenario.controller_params())
        self.mpc = LTVMPC(s, model=model)
        self.m = model.n_u
        self.n_mpc = calls_in_run(scenario, s.T)
        self.fails = mpc_failure_steps(scenario, self.n_mpc, self._fail_at)
        self.ubar = np.zeros(self.m)  # ū(−1) = 0
        self.k = 0
        self.consecutive = 0
        n = self.n_mpc
        self._rec = {
            "dubar": np.full((n, self.m), np.nan), "qp_ok": np.zeros(n, dtype=bool),
            "qp_status": np.zeros(n, dtype=np.int64), "qp_iterations": np.zeros(n, np.int64),
            "qp_solve_time": np.full(n, np.nan), "qp_slack": np.full(n, np.nan),
            "qp_fallback": np.full(n, "", dtype=object),
        }
        self._ubar_rec: list[np.ndarray] = []

    def _hitch_future(self, obs: Observation):
        s = self.settings
        if s.hitch_angle_limit is None:
            return None
        rf = obs.reference.at((self.k + np.arange(1, s.Np + 1)) * s.T)
        return rf.hitches  # (Np, n_trailers): every hitch of a train

    def step(self, obs: Observation) -> np.ndarray:
        """Solve the QP (eq. 27) for the measured error, hold ``ū`` (eq. 28), return ``uc``."""
        self._check_k()
        m = self.m
        qe = np.array(obs.model.posture_error(obs.q, obs.ref.q)[: m + 1])
        st = self.mpc.step(qe, self.ubar, float(obs.ref.u[0]), float(obs.ref.u[1]),
                           self._hitch_future(obs), force_failure=self.k in self.fails)
        self._record(st, obs.t)
        ephi = wrap_angle(float(obs.q[2] - obs.ref.q[2]))
        return desired_velocities(self.ubar, obs.ref.u, ephi, COS_MIN)

    def step_prepared(self, t: float, t0: float) -> None:
        """The step of :meth:`step` on the QP already built in ``self.mpc``'s workspace (the
        compiled engine measures and builds it in one compiled call); ``t0`` is the
        ``time.perf_counter()`` at which the build began."""
        self._check_k()
        self._record(self.mpc.step_prepared(self.ubar, t0, force_failure=self.k in self.fails),
                     t)

    def _check_k(self) -> None:
        if self.k >= self.n_mpc:
            raise self.past_end()

    def past_end(self) -> ControllerFailure:
        """The failure of a call past the run's last MPC step."""
        return ControllerFailure("controller_failed", "MPCPosture: called past the run's "
                                 f"{self.n_mpc} MPC steps (reset it for a new run)")

    @property
    def max_failures(self) -> int:
        """Failed solves in a row that end the run when exceeded: the shifted plan lasts
        Nc − 1 samples, then ū is held."""
        return self.settings.Nc + 5

    def solver_failure(self, t: float, flag: int) -> ControllerFailure:
        """The failure that ends the run after too many failed solves in a row."""
        return ControllerFailure(
            "solver_failed",
            f"the QP solver failed {self.consecutive} times in a row (last flag {flag}) "
            f"at t = {t:.2f} s; the fallback (shifted plan, then hold) cannot bridge longer")

    def _record(self, st, t: float) -> None:
        """Hold the step's ū, record it; too many failed solves in a row end the run."""
        r, k = self._rec, self.k
        self.ubar = st.ubar
        r["dubar"][k] = st.dubar
        r["qp_ok"][k], r["qp_status"][k] = st.ok, st.status
        r["qp_iterations"][k], r["qp_solve_time"][k] = st.iterations, st.solve_time
        r["qp_slack"][k], r["qp_fallback"][k] = st.slack, st.fallback
        self.k += 1
        self.consecutive = 0 if st.ok else self.consecutive + 1
        if self.consecutive > self.max_failures:
            raise self.solver_failure(t, st.status)

    def fused_run(self) -> FusedRun | None:
        """The state and records of this controller as arrays a compiled run updates in place
        (after :meth:`compiled_step`), or None when the QP has no C entry here."""
        native = self.mpc.native_qp()
        if native is None:
            return None
        self.ubar = np.array(self.ubar, dtype=float)
        fails = np.zeros(self.n_mpc, dtype=np.bool_)
        fails[[k for k in self.fails if 0 <= k < self.n_mpc]] = True
        r = self._rec
        return FusedRun(self, native, self.ubar, np.array([self.k, self.consecutive]), fails,
                        r["dubar"], r["qp_ok"], r["qp_status"], r["qp_iterations"],
                        r["qp_solve_time"], r["qp_slack"], np.zeros(self.n_mpc, np.int8))

    def fused_done(self, run: FusedRun) -> None:
        """Take back the state a compiled run has advanced (from this controller's step on)."""
        from trailersim.control._mpc_kernels import FALLBACKS

        k0 = self.k
        self.k, self.consecutive = int(run.counters[0]), int(run.counters[1])
        fb = self._rec["qp_fallback"]
        for k in range(k0, self.k):
            fb[k] = FALLBACKS[run.fallback[k]]
        self.mpc.sync_plan()

    # ------------------------------------------------------------------ compiled forms
    def compiled_desired(self) -> DesiredLaw | None:
        """The compiled form of :meth:`desired` (eq. 29 with the held ū), while it is this
        class's own."""
        if not runs_own(self, MPCPosture, "desired"):
            return None
        return DesiredLaw(EQ29, held=lambda: self.ubar)

    def compiled_step(self, model):
        """This posture controller, its step fused into one compiled call per sample, or None:
        the step must be this class's own and the QP the paper's formulation on DAQP
        (:meth:`LTVMPC.workspace`). Switches ``self.mpc`` to the compiled build."""
        s = self.settings
        if not runs_own(self, MPCPosture, "step", "_hitch_future") or s.solver != "daqp" or (
                s.soft_ubar_bounds or s.hitch_angle_limit is not None):
            return None
        if not self.mpc.fast:
            self.mpc = LTVMPC(s, model=model, fast=True)
        return self if self.mpc.compiled else None

    def desired(self, obs: Observation, ucdot_mode: str = "exact"):
        """``uc`` (eq. 29, guarded) and ``u̇c`` (by ``ucdot_mode``, docs/model.md §10.2) from the
        held ``ū`` and the reference at ``obs.t``: what the torque layer tracks between samples."""
        ephi = wrap_angle(float(obs.q[2] - obs.ref.q[2]))
        ref = obs.ref
        uc = desired_velocities(self.ubar, ref.u, ephi, COS_MIN)  # eq. 29, guarded
        ucdot = SlidingModeLaw.uc_derivative(ucdot_mode, self.ubar[0], ref.u[0], ref.u_dot, ephi,
                                            obs.u[1] - ref.u[1], COS_MIN)
        self._ubar_rec.append(self.ubar.copy())
        return uc, ucdot

    def info(self) -> dict:
        k = self.k
        out = {name: a[:k] for name, a in self._rec.items()}
        out["t_mpc"] = np.arange(k) * self.settings.T
        out["ubar"] = (np.array(self._ubar_rec) if self._ubar_rec
                       else np.empty((0, self.m)))
        return out


class SlidingModeTorque:
    """The sliding-mode torque layer (eq. 33): tracks desired velocities with the controller's
    model of the vehicle (``scenario.controller_params()``).

    When the scenario's torque limits are known to the controller (``faults.limits_known``), it
    applies them itself and freezes the integral of its PI surfaces while saturated
    (anti-windup). :meth:`info` holds the sliding surfaces ``surface`` of every call.
    """

    def __init__(self, settings: SMCSettings | None = None) -> None:
        self.settings = settings if settings is not None else SMCSettings()
        if not isinstance(self.settings, SMCSettings):
            raise SettingsError(
                f"SlidingModeTorque settings = {settings!r} is invalid: give SMCSettings")

    @property
    def ucdot_mode(self) -> str:
        return self.settings.ucdot

    def reset(self, scenario) -> None:
        model = scenario.make_vehicle(scenario.controller_params())
        self.smc = SlidingModeLaw(model, self.settings)
        m = model.n_u
        fl = scenario.faults
        self.h = scenario.plant_step
        self.limits_known = bool(fl.limits_known)
        self.tau_lim, self.rate_lim = fl.torque_limits(m)
        self.tau_prev = np.zeros(m)
        self._surface: list[np.ndarray] = []
        self.m = m

    def track(self, obs: Observation, uc, ucdot) -> np.ndarray:
        """The torque of eq. 33 for ``uc``, ``u̇c``; advances the PI integral by one plant step."""
        tau, s, eps = self.smc.compute(obs.q, obs.u, uc, ucdot, obs.disturbance)
        saturated = False
        if self.limits_known:  # the actuator's limits, rate then magnitude, applied here too
            lo, hi = self.tau_prev - self.rate_lim * self.h, self.tau_prev + self.rate_lim * self.h
            clipped = np.clip(np.clip(tau, lo, hi), -self.tau_lim, self.tau_lim)
            saturated = bool(np.any(clipped != tau))
            tau = clipped
            self.tau_prev = tau
        if not saturated:
            self.smc.integrate(eps, self.h)
        self._surface.append(s)
        return tau

    def compiled_layer(self) -> TorqueLayer | None:
        """This layer's compiled form (after ``reset``), while it runs this class's own law."""
        if not runs_own(self, SlidingModeTorque, "track") or type(self.smc) is not SlidingModeLaw:
            return None
        g = self.smc.gains
        return TorqueLayer(SMC, g, self.settings.ucdot, known=self.settings.known_disturbance,
                           antiwindup=self.limits_known)

    @staticmethod
    def compiled_records(records: dict) -> dict:
        """What :meth:`info` holds, from the compiled engine's records."""
        return {"surface": records["surface"]}

    def info(self) -> dict:
        return {"surface": np.array(self._surface) if self._surface else np.empty((0, 0))}


class Cascade:
    """A posture controller over a torque layer (Fig. 4), run at the plant rate, torque output.

    Parameters
    ----------
    posture : velocity-output controller
        Called every ``posture.rate``; if it has ``desired(obs, ucdot_mode)`` (as
        :class:`MPCPosture` has, eq. 29), that gives ``uc`` and ``u̇c`` at every plant step;
        otherwise its command is held and ``u̇c = 0``.
    torque : SlidingModeTorque, optional
        The torque layer (the paper's sliding-mode law by default).

    Examples
    --------
    >>> import trailersim as ts
    >>> paper = ts.Cascade(ts.MPCPosture(ts.MPCSettings()), ts.SlidingModeTorque())
    >>> ts.simulate(ts.Scenario.paper(duration=1.0), controller=paper).status
    'ok'
    """

    output = "torque"

    def __init__(self, posture=None, torque: SlidingModeTorque | None = None) -> None:
        self.posture = posture if posture is not None else MPCPosture()
        self.torque = torque if torque is not None else SlidingModeTorque()
        if getattr(self.posture, "output", None) != "velocity":
            raise SettingsError(
                f"Cascade posture {type(self.posture).__name__} is invalid: its output must be "
                "'velocity' (the torque layer tracks it)")
        self.rate = 1e-3

    @classmethod
    def paper(cls, mpc: MPCSettings | None = None, smc: SMCSettings | None = None,
              fail_at=()) -> Cascade:
        """The paper's controller: :class:`MPCPosture` over :class:`SlidingModeTorque`."""
        return cls(MPCPosture(mpc, fail_at=fail_at), SlidingModeTorque(smc))

    def reset(self, scenario) -> None:
        from trailersim.control.base import check_controller

        self.rate = scenario.plant_step
        self.posture.reset(scenario)
        self.torque.reset(scenario)
        self._steps_per_call = check_controller(self.posture, scenario.plant_step)
        self._last = scenario.n_steps  # no plan at the run's last sample
        self._j = 0
        self._held = None
        self._desired = getattr(self.posture, "desired", None)
        self._uc: list[np.ndarray] = []

    def step(self, obs: Observation) -> np.ndarray:
        j = self._j
        if j % self._steps_per_call == 0 and (j < self._last or self._held is None):
            cmd = np.asarray(self.posture.step(obs), dtype=float)
            if cmd.shape != (self.torque.m,) or not np.all(np.isfinite(cmd)):
                raise ControllerFailure(
                    "controller_failed",
                    f"{type(self.posture).__name__}.step returned {cmd!r} at t = {obs.t:.3f} s: "
                    f"expected {self.torque.m} finite desired velocities")
            self._held = cmd
        if self._desired is not None:
            uc, ucdot = self._desired(obs, self.torque.ucdot_mode)
        else:
            uc, ucdot = self._held, np.zeros(self.torque.m)
        self._uc.append(np.asarray(uc, dtype=float))
        self._j = j + 1
        return self.torque.track(obs, uc, ucdot)

    def compiled_for(self, model) -> CompiledPlan | None:
        """How the compiled engine runs this cascade (after ``reset``): the posture controller
        in Python at its rate (or its fused compiled step), the torque layer compiled; None when
        the torque layer has no compiled form, or the posture's ``desired`` has none."""
        layer_of = getattr(self.torque, "compiled_layer", None)
        layer = layer_of() if callable(layer_of) else None
        if layer is None:
            return None
        if self._desired is None:
            law = DesiredLaw(HELD, records_ubar=False)
        else:
            law_of = getattr(self.posture, "compiled_desired", None)
            law = law_of() if callable(law_of) else None
            if law is None:
                return None
        fused_of = getattr(self.posture, "compiled_step", None)
        fused = fused_of(model) if callable(fused_of) else None
        posture, torque = self.posture, self.torque

        def info(records: dict) -> dict:
            out = {}
            if callable(getattr(posture, "info", None)):
                out.update(posture.info())
            if law.records_ubar:
                out["ubar"] = records["ubar"]
            out.update(torque.compiled_records(records))
            out["uc"] = records["uc"]
            return out

        return CompiledPlan(outer=posture, rate_steps=self._steps_per_call, law=law, layer=layer,
                            fused=fused, skip_final=True, name=repr(self), info=info)

    def info(self) -> dict:
        out = {}
        for part in (self.posture, self.torque):
            if callable(getattr(part, "info", None)):
                out.update(part.info())
        out["uc"] = np.array(self._uc) if self._uc else np.empty((0, self.torque.m))
        return out

    def __repr__(self) -> str:
        return f"Cascade({type(self.posture).__name__}, {type(self.torque).__name__})"
