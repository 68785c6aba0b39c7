"""Gain tuning with Optuna: the engine behind ``trailersim tune`` (docs/tuning.md).

A *search space* (:class:`SearchSpace`) names a controller kind's tunable gains (:class:`Gain`:
a name, bounds, log or linear), how a set of values goes into a scenario, and which values the
scenario already has (the *baseline*, the first trial of every new study). Built in:

- ``"paper"``: the MPC weights ``Q`` (one per error entry ``ex, ey, eφ, eθ`` of eq. 17) and ``R``
  (one per move ``Δv, Δw1, Δw2`` of eq. 27), and the sliding-mode gains φ (surface, eqs. 35–37),
  σ (switching) and k (reaching, eqs. 38–40), one of each shared by the three channels;
- ``"dob"``: the same, plus the observer bandwidth L (docs/model.md §14.1).

Another kind declares its own with :func:`register_search_space`.

The objective of a trial is an IAE index of eqs. 48–49 (``ef``, ``er``, ``em``, any error's IAE,
or a sum such as ``ef+er``) of the scenario, or its mean over the runs of a study (several seeds,
paths). The constraint is the peak torque (the largest |τ| of any actuator over every run, N m)
≤ a limit, by default the baseline's peak torque on the same runs; it is Optuna's
``constraints_func`` of the TPE sampler (infeasible trials are kept, ranked behind the feasible
ones). A run that ends early (jackknifed, diverged, a solver failure) or cannot run makes its
trial *pruned*, never an exception.

Trials are stored in any Optuna storage (an SQLite file by default, ``sqlite:///DIR/study.db``)
and a study resumes: :func:`run_tuning` runs trials until the study holds the requested number of
finished (complete or pruned) trials. The sampler is TPE, re-seeded for every trial from the
seed and the trial's place in the study (the trials finished, or running in another process,
before it), so a seed gives the same trials whether the study ran in one go or was interrupted
and resumed, and processes sharing a study draw distinct trials (TPE's *constant liar* counts
the trials running elsewhere as bad ones, so it does not draw beside them either).

References
----------
Akiba, Sano, Yanase, Ohta, Koyama, "Optuna: A next-generation hyperparameter optimization
framework", KDD 2019; Bergstra, Bardenet, Bengio, Kégl, "Algorithms for hyper-parameter
optimization" (TPE), NeurIPS 2011; Liu et al. 2020, eqs. 17–49.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
import socket
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from trailersim.errors import SettingsError, TrailersimError

__all__ = ["Gain", "SearchSpace", "SEARCH_SPACES", "register_search_space", "search_space",
           "parse_index", "TuningTarget", "Evaluation", "evaluate", "run_tuning",
           "TuningResult", "best_trial", "trials_rows", "TRIAL_COLUMNS", "MAX_TRIALS",
           "MAX_RUNS_PER_TRIAL", "INDEX_KEYS", "DEFAULT_INDEX"]

#: Largest ``--trials`` (TPE's cost per trial grows with the trials it has seen).
MAX_TRIALS = 10_000
#: Largest number of runs (scenarios of a study) averaged in one trial.
MAX_RUNS_PER_TRIAL = 1_000
#: The IAE entries an index may name (eqs. 48–49 and their terms).
INDEX_KEYS = ("ef", "er", "em", "x1", "y1", "phi", "x2", "y2", "theta", "v", "w1", "w2")
#: The default objective: the tractor's and the trailer's IAE indices of eq. 48, summed.
DEFAULT_INDEX = "ef+er"
#: Constraint value recorded for a trial without a peak torque (it could not run).
_NO_TORQUE = 1e9


# ------------------------------------------------------------------------------------------------
# search spaces


@dataclass(frozen=True)
class Gain:
    """One tunable number.

    Attributes
    ----------
    name : str
        The Optuna parameter name (a column of ``trials.csv``), e.g. ``"Q_ey"``.
    low, high : float
        Bounds, ``0 < low < high`` for a log scale.
    log : bool
        Sample uniformly in log(value) (default) or in value.
    doc : str
        What it is, with its unit (docs/tuning.md's table).
    """

    name: str
    low: float
    high: float
    log: bool = True
    doc: str = ""

    def __post_init__(self) -> None:
        lo, hi = self.low, self.high
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi and (lo > 0 or not self.log)):
            raise SettingsError(f"Gain {self.name!r}: low = {lo!r}, high = {hi!r} are invalid: "
                                "give finite low < high (low > 0 on a log scale)")

    def distribution(self):
        """The Optuna distribution of this gain."""
        from optuna.distributions import FloatDistribution

        return FloatDistribution(self.low, self.high, log=self.log)


@dataclass(frozen=True)
class SearchSpace:
    """The tunable gains of a controller kind.

    Attributes
    ----------
    kind : str
        The registered controller kind (:mod:`trailersim.control.registry`).
    gains : tuple of Gain
    apply : callable
        ``apply(scenario, values) -> scenario``: the scenario (running ``kind``) with the gains
        ``{name: value}``.
    current : callable
        ``current(scenario) -> {name: value}``: the gains the scenario has (the baseline).
    """

    kind: str
    gains: tuple[Gain, ...]
    apply: Callable[[Any, dict], Any]
    current: Callable[[Any], dict]

    @property
    def names(self) -> list[str]:
        return [g.name for g in self.gains]

    def within(self, values: dict) -> bool:
        """Whether every gain of ``values`` is within its bounds."""
        return all(g.low <= values[g.name] <= g.high for g in self.gains)


#: kind -> :class:`SearchSpace`.
SEARCH_SPACES: dict[str, SearchSpace] = {}


def register_search_space(kind: str, gains: Sequence[Gain], apply, current) -> SearchSpace:
    """Declare (or replace) the search space of a controller kind (see :class:`SearchSpace`)."""
    from trailersim.control.registry import CONTROLLERS

    if kind not in CONTROLLERS:
        raise SettingsError(f"search space kind = {kind!r} is invalid: register the controller "
                            f"first (registered: {', '.join(CONTROLLERS)})")
    gains = tuple(gains)
    names = [g.name for g in gains]
    if not gains or not all(isinstance(g, Gain) for g in gains) or len(set(names)) != len(names):
        raise SettingsError(f"search space {kind!r}: gains = {gains!r} are invalid: give at "
                            "least one Gain, with distinct names")
    if not (callable(apply) and callable(current)):
        raise SettingsError(f"search space {kind!r}: apply and current must be callables")
    space = SearchSpace(kind, gains, apply, current)
    SEARCH_SPACES[kind] = space
    return space


def search_space(kind: str) -> SearchSpace:
    """The search space of ``kind`` (one-line error when the kind has none)."""
    space = SEARCH_SPACES.get(kind)
    if space is None:
        raise SettingsError(f"--controller {kind!r} is invalid: it has no search space; choose "
                            f"one of {', '.join(SEARCH_SPACES)} or declare one with "
                            "trailersim.batch.tuning.register_search_space")
    return space


_Q_NAMES = ("Q_ex", "Q_ey", "Q_ephi", "Q_etheta")
_R_NAMES = ("R_dv", "R_dw1", "R_dw2")
_PAPER_GAINS = (
    *(Gain(n, 1.0, 1e4, doc=f"MPC weight on {e} (eq. 27; paper 100) [1/unit²]")
      for n, e in zip(_Q_NAMES, ("ex", "ey", "eφ", "eθ"))),
    *(Gain(n, 1e-2, 1e2, doc=f"MPC weight on the move {e} (eq. 27; paper 1) [1/unit²]")
      for n, e in zip(_R_NAMES, ("Δv", "Δw1", "Δw2"))),
    Gain("smc_surface", 1.0, 100.0, doc="φ of the PI surfaces, eqs. 35–37 (paper 15) [1/s]"),
    Gain("smc_switching", 0.1, 100.0,
         doc="σ of the reaching law's tanh term, eqs. 38–40 (paper 10) [unit/s²]"),
    Gain("smc_reaching", 0.1, 100.0,
         doc="k of the reaching law's proportional term, eqs. 38–40 (paper 1) [1/s]"),
)


def _apply_paper(scenario, values: dict):
    spec = scenario.controller
    Q = list(spec.mpc.Q)
    Q[:4] = [values[n] for n in _Q_NAMES]
    R = list(spec.mpc.R)
    R[:3] = [values[n] for n in _R_NAMES]
    return scenario.replace(
        mpc=spec.mpc.replace(Q=tuple(Q), R=tuple(R)),
        smc=spec.smc.replace(surface_gain=values["smc_surface"],
                                 switching_gain=values["smc_switching"],
                                 reaching_gain=values["smc_reaching"]))


def _current_paper(scenario) -> dict:
    spec = scenario.controller
    out = dict(zip(_Q_NAMES, spec.mpc.Q[:4]))
    out.update(zip(_R_NAMES, spec.mpc.R[:3]))
    smc = spec.smc  # one gain per kind: the first channel's (all equal by default)
    out.update(smc_surface=smc.surface_gain[0], smc_switching=smc.switching_gain[0],
               smc_reaching=smc.reaching_gain[0])
    return {k: float(v) for k, v in out.items()}


def _apply_dob(scenario, values: dict):
    sc = _apply_paper(scenario, values)
    spec = sc.controller
    return sc.replace(controller=spec.replace(
        settings=spec.settings.replace(bandwidth=values["dob_bandwidth"])))


def _current_dob(scenario) -> dict:
    return {**_current_paper(scenario),
            "dob_bandwidth": float(scenario.controller.settings.bandwidth)}


register_search_space("paper", _PAPER_GAINS, _apply_paper, _current_paper)
register_search_space(
    "dob", (*_PAPER_GAINS, Gain("dob_bandwidth", 1.0, 200.0,
                                doc="the observer's bandwidth L, docs/model.md §14.1 (default "
                                    "20) [1/s]")),
    _apply_dob, _current_dob)


# ------------------------------------------------------------------------------------------------
# the objective


def parse_index(text: str) -> tuple[str, ...]:
    """``"er"`` or ``"ef+er"`` → the IAE entries summed by the objective."""
    keys = tuple(k.strip() for k in str(text).split("+"))
    if not keys or any(k not in INDEX_KEYS for k in keys) or len(set(keys)) != len(keys):
        raise SettingsError(f"--index {text!r} is invalid: give one of {', '.join(INDEX_KEYS)} "
                            "or a sum of distinct ones such as ef+er")
    return keys


@dataclass(frozen=True)
class TuningTarget:
    """What a study tunes: the runs, the kind, the objective and the torque limit.

    Attributes
    ----------
    scenarios : tuple of Scenario
        The runs of every trial (one scenario, or a study's runs), each running ``kind``.
    base : Scenario
        The scenario the best gains are written into (``best.toml``).
    kind : str
        The controller kind tuned (:data:`SEARCH_SPACES`).
    index : str
        The objective (:func:`parse_index`), the mean over the runs.
    max_torque : float or None
        The peak-torque limit [N m]; None: the baseline's peak torque (set by
        :func:`run_tuning`).
    """

    scenarios: tuple
    base: Any
    kind: str
    index: str = DEFAULT_INDEX
    max_torque: float | None = None

    def __post_init__(self) -> None:
        from trailersim.sim import Scenario

        parse_index(self.index)
        search_space(self.kind)
        n = len(self.scenarios)
        if not 1 <= n <= MAX_RUNS_PER_TRIAL:
            raise SettingsError(f"the target has {n} runs: give 1 to {MAX_RUNS_PER_TRIAL} "
                                "(split a larger study)")
        for sc in (*self.scenarios, self.base):
            if not isinstance(sc, Scenario) or sc.controller.kind != self.kind:
                raise SettingsError(f"TuningTarget: every scenario must be a Scenario running "
                                    f"the controller {self.kind!r}")
        mt = self.max_torque
        if mt is not None and not (isinstance(mt, (int, float)) and math.isfinite(mt) and mt > 0):
            raise SettingsError(f"--max-torque {mt!r} is invalid: give a finite number of N m "
                                "> 0, e.g. 6.66")

    @property
    def space(self) -> SearchSpace:
        return search_space(self.kind)

    def fingerprint(self) -> str:
        """A hash of the runs, the kind and the objective (what a resumed study must match)."""
        from trailersim.files.scenario import canonical_json, scenario_to_dict

        doc = {"runs": [scenario_to_dict(s) for s in self.scenarios], "kind": self.kind,
               "index": self.index, "gains": [dataclasses.astuple(g)[:4]
                                              for g in self.space.gains]}
        return hashlib.sha256(canonical_json(doc).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Evaluation:
    """One set of gains on every run of a target.

    Attributes
    ----------
    value : float
        The objective (the index's mean over the runs; NaN when a run failed).
    indices : dict
        ``ef``, ``er``, ``em``: their means over the runs.
    peak_torque : float
        The largest |τ| of any actuator over every run [N m] (NaN when none ran).
    status : str
        "ok", or the first failed run's status ("jackknifed", "diverged", "invalid", ...).
    message : str
    """

    value: float
    indices: dict
    peak_torque: float
    status: str
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def evaluate(target: TuningTarget, values: dict | None = None) -> Evaluation:
    """Run every scenario of ``target`` with the gains ``values`` (None: the scenarios' own).

    Never raises for a run that fails: a gain the settings refuse is status "invalid", a run
    that ends early its status, anything else "error".
    """
    from trailersim.analysis.metrics import paper_indices
    from trailersim.sim import simulate

    keys = parse_index(target.index)
    space = target.space
    sums = {"ef": 0.0, "er": 0.0, "em": 0.0}
    total, peak = 0.0, 0.0
    for i, base in enumerate(target.scenarios):
        where = f"run {i}: " if len(target.scenarios) > 1 else ""
        try:
            sc = base if values is None else space.apply(base, values)
        except TrailersimError as exc:
            return Evaluation(math.nan, {}, math.nan, "invalid", f"{where}{exc}")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = simulate(sc)
        except Exception as exc:  # a trial that cannot run is a pruned trial, whatever failed
            return Evaluation(math.nan, {}, math.nan, "error",
                              f"{where}{type(exc).__name__}: {exc}")
        if res.status == "interrupted":  # Ctrl-C reached the simulation: the trial is not
            raise KeyboardInterrupt       # finished (Optuna marks it failed; a resume redraws it)
        if res.tau.size:
            peak = max(peak, float(np.nanmax(np.abs(res.tau))))
        if not res.ok:
            return Evaluation(math.nan, {}, peak, res.status, f"{where}{res.message}")
        iae = paper_indices(res)["iae"]
        total += sum(iae[k] for k in keys)
        for k in sums:
            sums[k] += iae[k]
    n = len(target.scenarios)
    return Evaluation(total / n, {k: v / n for k, v in sums.items()}, peak, "ok")


# ------------------------------------------------------------------------------------------------
# the study


@dataclass
class TuningResult:
    """What :func:`run_tuning` returns.

    Attributes
    ----------
    study : optuna.Study
    baseline : Evaluation
        The scenario's own gains.
    max_torque : float
        The limit in force [N m].
    ran : int
        Trials run by this call (0 when the study already had enough).
    """

    study: Any
    baseline: Evaluation
    max_torque: float
    ran: int


def _finished(study) -> list:
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED))


def _constraints(trial) -> list[float]:
    return [float(trial.user_attrs.get("constraint", _NO_TORQUE))]


def _sampler(seed: int, place: int):
    """TPE seeded from ``seed`` and the trial's place in the study, the number of trials before
    it (so a resumed study draws what an uninterrupted one draws, and two processes never draw
    one trial twice); the trials running in other processes count as bad ones (constant liar:
    in one process there are none, and the draws are those of TPE without it)."""
    import optuna

    digest = hashlib.sha256(f"trailersim-tune|{seed}|{place}".encode()).digest()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # multivariate TPE is "experimental" in some versions
        return optuna.samplers.TPESampler(seed=int.from_bytes(digest[:4], "little"),
                                          multivariate=True, constant_liar=True,
                                          constraints_func=_constraints)


@contextlib.contextmanager
def _storage_lock(storage: str):
    """Hold an exclusive lock on an SQLite storage's file while a process creates its tables
    and the study, or enqueues the first trial: two processes starting together on a new file
    would otherwise both create them ("UNIQUE constraint failed: alembic_version"). The lock is
    ``flock`` on the database file itself, which SQLite's own (POSIX record) locks do not
    touch. Other storages (a database server) and systems without ``fcntl``: no lock."""
    head, _, rest = storage.partition(":///")
    try:
        import fcntl
    except ImportError:
        fcntl = None
    if fcntl is None or head.split("+")[0] != "sqlite" or not rest or rest.startswith(":"):
        yield
        return
    path = rest.split("?")[0]
    with contextlib.ExitStack() as stack:
        try:
            fh = stack.enter_context(open(path, "ab"))  # empty: an empty SQLite database
        except OSError:
            fh = None  # Optuna names the problem
        if fh is not None:
            fcntl.flock(fh, fcntl.LOCK_EX)  # released when the file is closed
        yield


def _alive_elsewhere(trial) -> bool:
    """Whether a RUNNING trial may still finish: not one that this machine's process ``pid``
    left behind when it died (a kill, a Ctrl-C within Optuna's commit)."""
    a = trial.user_attrs
    if a.get("host") != socket.gethostname() or not isinstance(a.get("pid"), int):
        return True  # another machine's, or not started yet
    try:
        os.kill(a["pid"], 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by another user
        return True
    return True


class _Surplus(Exception):
    """The trial is one more than the study needs: the other processes' trials complete it."""


def open_study(storage: str, study_name: str, target: TuningTarget, seed: int = 0):
    """Create the study, or load it and check that it tunes the same target.

    Raises
    ------
    SettingsError
        The storage cannot be opened, or the study there tunes something else.
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.ERROR)  # the callers report trials
    try:
        with warnings.catch_warnings(), _storage_lock(storage):
            warnings.simplefilter("ignore")
            study = optuna.create_study(storage=storage, study_name=study_name,
                                        direction="minimize", load_if_exists=True,
                                        sampler=_sampler(seed, 0))
    except Exception as exc:  # SQLAlchemy's and Optuna's errors: one line, naming the URL
        if isinstance(exc, optuna.exceptions.StorageInternalError) and exc.__cause__:
            exc = exc.__cause__  # the database's reason, not Optuna's guess ("max length")
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise SettingsError(f"--storage {storage!r}: cannot be opened ({first}); give an Optuna "
                            "storage URL such as sqlite:///study.db") from None
    fp = target.fingerprint()
    attrs = study.user_attrs
    if "fingerprint" not in attrs:
        if study.trials:
            raise SettingsError(f"--study-name {study_name!r}: the study in {storage} was not "
                                "made by trailersim tune; choose another --study-name")
        study.set_user_attr("fingerprint", fp)
        study.set_user_attr("kind", target.kind)
        study.set_user_attr("index", target.index)
        study.set_user_attr("gains", target.space.names)
        study.set_user_attr("runs", len(target.scenarios))
    elif attrs["fingerprint"] != fp:
        raise SettingsError(
            f"--study-name {study_name!r}: the study in {storage} tunes {attrs.get('kind')!r} "
            f"on index {attrs.get('index')!r} over other scenarios (fingerprint "
            f"{attrs['fingerprint']}, this one {fp}); give another --study-name or --out to "
            "start a new study")
    return study


def run_tuning(target: TuningTarget, trials: int, storage: str, study_name: str = "tune",
               seed: int = 0, progress: Callable | None = None) -> TuningResult:
    """Run trials until the study holds ``trials`` finished ones.

    Parameters
    ----------
    target : TuningTarget
    trials : int
        The study's total of finished (complete or pruned) trials, in [1, MAX_TRIALS]; a resumed
        study runs only the difference.
    storage : str
        An Optuna storage URL (``sqlite:///path/study.db``, ``postgresql://...``).
    study_name : str
    seed : int
        Seed of the sampler (>= 0).
    progress : callable, optional
        ``progress(trial, n_finished, trials, best)`` after every trial (an Optuna
        ``FrozenTrial``; ``best`` the best feasible FrozenTrial or None).

    Raises
    ------
    KeyboardInterrupt
        Passed on (also when it reached a simulation, which then ends "interrupted"): the
        interrupted trial is recorded as failed, not finished, and a resume draws it again; the
        finished ones stay.
    """

    if not (isinstance(trials, int) and 1 <= trials <= MAX_TRIALS):
        raise SettingsError(f"--trials {trials!r} is invalid: give a whole number in 1 to "
                            f"{MAX_TRIALS:,}")
    if not (isinstance(seed, int) and seed >= 0):
        raise SettingsError(f"--seed {seed!r} is invalid: give a whole number >= 0")
    try:
        study = open_study(storage, study_name, target, seed)
        return _run_study(study, target, trials, storage, study_name, seed, progress)
    except Exception as exc:
        if _caused_by_ctrl_c(exc) or not _storage_error(exc):
            raise
        cause = exc.__cause__ or exc
        first = " ".join(str(cause).split()) or type(cause).__name__
        raise SettingsError(f"--storage {storage!r}: the study {study_name!r} cannot be read or "
                            f"written ({first[:300]}); the database is damaged or out of reach: "
                            "restore it, or give another --storage (or --out)") from None


def _storage_error(exc: BaseException) -> bool:
    """Whether ``exc`` comes from the storage (Optuna's, SQLAlchemy's or the database's)."""
    import optuna

    try:
        from sqlalchemy.exc import SQLAlchemyError
    except ImportError:  # pragma: no cover - another storage than an RDB
        SQLAlchemyError = ()  # noqa: N806
    return isinstance(exc, (optuna.exceptions.StorageInternalError, SQLAlchemyError))


def _run_study(study, target: TuningTarget, trials: int, storage: str, study_name: str,
               seed: int, progress):
    import optuna

    space = target.space
    baseline = evaluate(target)
    limit = target.max_torque
    if limit is None:
        if not baseline.ok or not math.isfinite(baseline.peak_torque) or (
                baseline.peak_torque <= 0):  # a failed run's peak torque is no limit
            why = " ".join(f"{baseline.status}: {baseline.message}".split())
            raise SettingsError(f"the scenario's own gains do not complete its run ({why}), so "
                                "their peak torque cannot be the limit; give --max-torque, "
                                "e.g. 6.66 [N m]")
        limit = baseline.peak_torque
    stored = study.user_attrs.get("max_torque_Nm")
    if stored is None:
        study.set_user_attr("max_torque_Nm", limit)
    elif not math.isclose(stored, limit, rel_tol=1e-12):
        raise SettingsError(f"--max-torque {limit:g}: the study {study_name!r} was started with "
                            f"a limit of {stored:g} N m; give --max-torque {stored:g} or another "
                            "--study-name")
    start = space.current(target.base)
    state = optuna.trial.TrialState
    with _storage_lock(storage):  # one process enqueues it
        begun = study.get_trials(deepcopy=False, states=(state.COMPLETE, state.PRUNED,
                                                         state.WAITING, state.RUNNING))
        if not begun and space.within(start):
            study.enqueue_trial(start)  # the first trial: the scenario's own gains (again,
            #                             when the first attempt was interrupted)

    def objective(trial):
        trial.set_user_attr("host", socket.gethostname())
        trial.set_user_attr("pid", os.getpid())
        # the study's budget, counted in the order trials were created: a trial with as many
        # finished or running ones before it is one too many (two processes each starting the
        # last one would otherwise both run it); a dead process's running trial is failed
        ahead = 0
        for t in study.get_trials(deepcopy=False, states=(state.COMPLETE, state.PRUNED,
                                                          state.RUNNING)):
            if t.number >= trial.number:
                continue
            if t.state == state.RUNNING and not _alive_elsewhere(t):
                with contextlib.suppress(Exception):  # another process may fail it first
                    study._storage.set_trial_state_values(t._trial_id, state.FAIL)
                continue
            ahead += 1
        if ahead >= trials:
            trial.set_user_attr("status", "surplus")
            trial.set_user_attr("message", f"the study had its {trials} trials (finished or "
                                "running in another process)")
            raise _Surplus
        # drawn by a sampler seeded from the trial's place: with another process's trial
        # running before it, this one's place is not the number of finished trials
        study.sampler = _sampler(seed, ahead)
        values = {g.name: trial.suggest_float(g.name, g.low, g.high, log=g.log)
                  for g in space.gains}
        ev = evaluate(target, values)
        trial.set_user_attr("status", ev.status)
        trial.set_user_attr("peak_torque_Nm", ev.peak_torque)
        trial.set_user_attr("constraint", (ev.peak_torque - limit)
                            if math.isfinite(ev.peak_torque) else _NO_TORQUE)
        for k, v in ev.indices.items():
            trial.set_user_attr(k, v)
        if not ev.ok:
            trial.set_user_attr("message", ev.message[:500])
            raise optuna.TrialPruned(ev.message)
        return ev.value

    mine = []  # this process's trial (another machine's may be the study's last)

    ran = 0
    while (done := len(_finished(study))) < trials:
        study.sampler = _sampler(seed, done)
        mine.clear()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                study.optimize(objective, n_trials=1, catch=(),
                               callbacks=[lambda _study, trial: mine.append(trial)])
            except _Surplus:
                break
            except Exception as exc:
                if _caused_by_ctrl_c(exc):  # Ctrl-C in Optuna's commit of the trial: Optuna
                    raise KeyboardInterrupt from None  # raises UnboundLocalError instead
                raise
        ran += 1
        if progress is not None and mine:
            progress(mine[-1], len(_finished(study)), trials, best_trial(study))
    return TuningResult(study, baseline, limit, ran)


def _caused_by_ctrl_c(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in the chain of exceptions that led to ``exc``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def best_trial(study):
    """The complete, feasible (peak torque within the limit) trial of lowest value, or None."""
    from optuna.trial import TrialState

    best = None
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        if t.user_attrs.get("constraint", _NO_TORQUE) <= 0 and (best is None
                                                                or t.value < best.value):
            best = t
    return best


#: The columns of ``trials.csv`` before the gains (units in the names).
TRIAL_COLUMNS = ("trial", "state", "value", "ef", "er", "em", "peak_torque_Nm", "feasible",
                 "status", "message", "duration_s")


def trials_rows(study) -> list[dict]:
    """One row per trial of ``study`` (:data:`TRIAL_COLUMNS`, then the gains)."""
    rows = []
    for t in study.trials:
        a = t.user_attrs
        if a.get("status") == "surplus":  # created, never run: the study had its trials
            continue
        dt = (t.datetime_complete - t.datetime_start).total_seconds() if (
            t.datetime_complete and t.datetime_start) else math.nan
        row = {"trial": t.number, "state": t.state.name.lower(),
               "value": t.value if t.value is not None else math.nan,
               **{k: a.get(k, math.nan) for k in ("ef", "er", "em", "peak_torque_Nm")},
               "feasible": bool(a.get("constraint", _NO_TORQUE) <= 0),
               "status": a.get("status", ""), "message": a.get("message", ""),
               "duration_s": dt}
        row.update(t.params)
        rows.append(row)
    return rows
