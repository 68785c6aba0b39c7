"""The QP solver layer of the MPC: one problem form, solvers chosen by name or given as a callable.

Every QP of the posture controller (eq. 27) is handed over in the two-sided form

    min  ½ xᵀ H x + fᵀ x   s.t.   lb <= x <= ub,   bl <= A x <= bu,

with ``±1e30`` (:data:`INF`) meaning "no bound". :func:`solve_qp` dispatches it, in the manner of
``scipy.integrate.solve_ivp(method=...)``:

* ``"daqp"`` (the default) and ``"quadprog"`` are called directly, as they always were: DAQP takes
  the two-sided form as it is (the fast simulation engine calls it directly too, see
  :meth:`~trailersim.control.mpc.LTVMPC.step_prepared`); quadprog gets ``C x >= b``.
* any other name that `qpsolvers <https://qpsolvers.github.io/qpsolvers/>`_ knows and finds
  installed (``qpsolvers.available_solvers``: clarabel, osqp, highs, scs, ...) goes through
  ``qpsolvers.solve_qp``, the problem converted to its form ``G x <= h``, ``lb <= x <= ub``
  (infinite bounds dropped), with the tight tolerances of :data:`QPSOLVERS_OPTIONS`;
* a callable with the argument list of ``qpsolvers.solve_qp``, ``solver(P, q, G, h, A, b, lb, ub)``,
  called positionally with the same conversion (``A`` and ``b`` are always None: the MPC has no
  equality constraints), returning the solution ``x`` or None. A callable is for Python use only:
  a scenario file (TOML) names its solver.

A failed solve — a flag other than optimal, None, a NaN or a wrongly shaped ``x``, an exception
raised by the solver — is returned as ``ok=False`` with one of the flags below, and the MPC
falls back on its previous plan (see :meth:`~trailersim.control.mpc.LTVMPC.fallback_move`).
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from trailersim.errors import SettingsError

__all__ = [
    "QPResult",
    "QPSolverFn",
    "solve_qp",
    "check_solver",
    "solver_choices",
    "qpsolvers_backends",
    "DIRECT_SOLVERS",
    "QPSOLVERS_OPTIONS",
    "INF",
    "FLAG_NO_SOLUTION",
    "FLAG_NOT_FINITE",
    "FLAG_RAISED",
]

#: Solvers called directly (no qpsolvers in between), fastest first.
DIRECT_SOLVERS = ("daqp", "quadprog")
#: The "no bound" value of the two-sided form (DAQP's convention).
INF = 1e30
#: Flags of a failed solve through qpsolvers or a callable (DAQP's own flags are > -100).
FLAG_NO_SOLUTION = -201  # the solver returned None
FLAG_NOT_FINITE = -202  # the solution has NaN/inf entries or the wrong shape
FLAG_RAISED = -203  # the solver raised an exception

#: Options passed to ``qpsolvers.solve_qp`` for a backend named in ``solver``. The MPC needs its
#: moves to ~1e-7: at their default tolerances the interior-point and ADMM backends are off by
#: 5e-5 (Clarabel) to 1e-2 (OSQP) on the paper's QPs; with these, the closed-loop moves of the
#: paper's run agree with DAQP's to 1e-7 (tests/test_qp_solvers.py). Other options: pass a callable,
#: e.g. ``functools.partial(qpsolvers.solve_qp, solver="scs", eps_abs=1e-9)`` wrapped to take
#: ``(P, q, G, h, A, b, lb, ub)``.
QPSOLVERS_OPTIONS = MappingProxyType({
    "clarabel": {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11},
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
})

#: A user solver: ``(P, q, G, h, A, b, lb, ub) -> x or None`` (the ``qpsolvers.solve_qp`` subset).
QPSolverFn = Callable[..., "np.ndarray | None"]


class QPResult(NamedTuple):
    """Solution of one QP: ``x``, ``ok`` (True = optimal), the raw ``flag``, ``iterations``
    (0 when the solver does not say), and ``message``: why it failed ("" when ok)."""

    x: np.ndarray
    ok: bool
    flag: int
    iterations: int
    message: str = ""


def qpsolvers_backends() -> tuple[str, ...]:
    """The QP solvers that qpsolvers finds installed (empty if qpsolvers itself is missing)."""
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - a core dependency
        return ()
    return tuple(qpsolvers.available_solvers)


def solver_choices() -> tuple[str, ...]:
    """Every solver name :func:`solve_qp` accepts here: the direct ones, then qpsolvers' others."""
    return DIRECT_SOLVERS + tuple(s for s in qpsolvers_backends() if s not in DIRECT_SOLVERS)


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_solver(value, where: str = "MPCSettings.solver") -> None:
    """Refuse, in one line naming ``where``, a solver :func:`solve_qp` cannot use.

    Accepted: a name of :func:`solver_choices`, or a callable that takes the eight positional
    arguments ``(P, q, G, h, A, b, lb, ub)``.

    Raises
    ------
    SettingsError
    """
    how = ("give a solver name, or a callable solver(P, q, G, h, A, b, lb, ub) -> x or None "
           "(Python only)")
    if isinstance(value, str):
        if value in DIRECT_SOLVERS or value in qpsolvers_backends():
            return
        raise SettingsError(
            f"{where} = {value!r} is invalid: choose one of {solver_choices()} (daqp and quadprog "
            "direct, the others through qpsolvers: the backends it finds installed), or pass a "
            "callable solver(P, q, G, h, A, b, lb, ub) -> x in Python")
    if callable(value) and not isinstance(value, type):
        try:
            sig = inspect.signature(value)
        except (TypeError, ValueError):  # a builtin without a signature: trust it
            return
        try:
            sig.bind(*range(8))
        except TypeError as exc:
            raise SettingsError(
                f"{where} = {_show(value)} is invalid: the callable must accept the 8 positional "
                f"arguments (P, q, G, h, A, b, lb, ub) ({exc})") from None
        return
    raise SettingsError(f"{where} = {_show(value)} is invalid: {how}")


def _to_qpsolvers(H, f, lb, ub, A, bl, bu):
    """The two-sided form as qpsolvers' ``(P, q, G, h, A, b, lb, ub)``: ``bl <= A x <= bu``
    becomes rows ``A x <= bu`` and ``−A x <= −bl`` for the finite bounds; a box bound is passed
    as ``lb``/``ub`` when all its entries are finite, else its finite entries become rows of
    ``G`` (so no backend ever sees an infinite bound)."""
    n = H.shape[0]
    rows, rhs = [], []
    fin = bu < INF / 2
    rows.append(A[fin])
    rhs.append(bu[fin])
    fin = bl > -INF / 2
    rows.append(-A[fin])
    rhs.append(-bl[fin])
    box = []
    for bound, sign in ((lb, -1.0), (ub, 1.0)):
        fin = np.abs(bound) < INF / 2
        if fin.all():
            box.append(np.array(bound, dtype=float))
            continue
        box.append(None)
        if fin.any():  # x_i <= ub_i, or −x_i <= −lb_i
            rows.append(sign * np.eye(n)[fin])
            rhs.append(sign * bound[fin])
    G = np.vstack(rows)
    h = np.concatenate(rhs)
    if G.shape[0] == 0:
        G = h = None
    return np.array(H, dtype=float), np.array(f, dtype=float), G, h, None, None, box[0], box[1]


def _solve_external(solver, H, f, lb, ub, A, bl, bu) -> QPResult:
    n = H.shape[0]
    args = _to_qpsolvers(H, f, lb, ub, A, bl, bu)
    nan = np.full(n, np.nan)
    try:
        if callable(solver):
            x = solver(*args)
        else:
            import qpsolvers

            with warnings.catch_warnings():  # a dense P converted for a sparse backend, per call
                warnings.filterwarnings("ignore", "Converted matrix", UserWarning)
                warnings.filterwarnings("ignore", ".*raise_error", PendingDeprecationWarning)
                x = qpsolvers.solve_qp(*args, solver=solver, **QPSOLVERS_OPTIONS.get(solver, {}))
    except Exception as exc:  # noqa: BLE001 - any solver failure goes to the MPC's fallback
        return QPResult(nan, False, FLAG_RAISED, 0,
                        f"the solver raised {type(exc).__name__}: {exc}")
    if x is None:
        return QPResult(nan, False, FLAG_NO_SOLUTION, 0, "the solver found no solution (None)")
    try:
        x = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        return QPResult(nan, False, FLAG_NOT_FINITE, 0, f"the solution is not an array ({exc})")
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        return QPResult(nan, False, FLAG_NOT_FINITE, 0,
                        f"the solution has shape {x.shape} (expected ({n},)) or non-finite entries")
    return QPResult(x, True, 1, 0)


def _solve_quadprog(H, f, lb, ub, A, bl, bu) -> QPResult:
    import quadprog

    n = H.shape[0]
    eye = np.eye(n)
    rows, rhs = [], []
    fin = ub < INF / 2
    rows.append(-eye[fin])
    rhs.append(-ub[fin])
    fin = lb > -INF / 2
    rows.append(eye[fin])
    rhs.append(lb[fin])
    fin = bu < INF / 2
    rows.append(-A[fin])
    rhs.append(-bu[fin])
    fin = bl > -INF / 2
    rows.append(A[fin])
    rhs.append(bl[fin])
    C = np.vstack(rows)
    b = np.concatenate(rhs)
    try:
        x, _f, _xu, iters, _lag, _act = quadprog.solve_qp(
            np.ascontiguousarray(H), -np.asarray(f), C.T.copy(), b, 0
        )
    except ValueError as exc:  # quadprog signals infeasibility / non-convexity by raising
        return QPResult(np.full(n, np.nan), False, -1, 0, f"quadprog: {exc}")
    return QPResult(np.asarray(x, dtype=float), True, 1, int(iters[0]))


def solve_qp(
    H: np.ndarray,
    f: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    A: np.ndarray,
    bl: np.ndarray,
    bu: np.ndarray,
    solver: str | QPSolverFn = "daqp",
    max_iterations: int = 1000,
) -> QPResult:
    """Solve ``min ½ xᵀ H x + fᵀ x`` s.t. ``lb <= x <= ub`` and ``bl <= A x <= bu``.

    Parameters
    ----------
    H : ndarray, shape (n, n)
        Symmetric positive definite Hessian.
    f : ndarray, shape (n,)
        Linear term.
    lb, ub : ndarray, shape (n,)
        Simple bounds (±1e30, :data:`INF`, for none).
    A : ndarray, shape (m, n)
        General constraint matrix.
    bl, bu : ndarray, shape (m,)
        General constraint bounds (±1e30 for none).
    solver : str or callable
        "daqp" (default) or "quadprog", called directly; any other name of
        :func:`solver_choices`, through qpsolvers; or a callable
        ``solver(P, q, G, h, A, b, lb, ub) -> x or None`` (see the module docstring).
    max_iterations : int
        Iteration limit (DAQP only; the others keep their own defaults).

    Returns
    -------
    QPResult
        ``ok`` False (and ``x`` all NaN) when the solve failed; ``flag`` is the solver's (DAQP:
        1 optimal, negative: failure; quadprog: −1) or one of :data:`FLAG_NO_SOLUTION`,
        :data:`FLAG_NOT_FINITE`, :data:`FLAG_RAISED` for qpsolvers and callables.

    Raises
    ------
    SettingsError
        For a solver that is neither a known name nor a callable.

    Examples
    --------
    >>> H, f = np.eye(2), np.array([-2.0, 0.0])
    >>> lb, ub = np.full(2, -1.0), np.full(2, 1.0)
    >>> A, bl, bu = np.ones((1, 2)), np.array([-INF]), np.array([0.5])
    >>> [round(float(v), 6) for v in solve_qp(H, f, lb, ub, A, bl, bu).x]
    [1.0, -0.5]
    """
    direct = solver if isinstance(solver, str) else None  # (an array would compare elementwise)
    if direct == "daqp":
        import daqp

        x, _fval, flag, info = daqp.solve(
            H,
            f,
            A,
            np.concatenate([ub, bu]),
            np.concatenate([lb, bl]),
            iter_limit=max_iterations,
        )
        return QPResult(np.asarray(x, dtype=float), flag == 1, int(flag), int(info["iterations"]),
                        "" if flag == 1 else f"DAQP exit flag {flag}")
    if direct == "quadprog":
        return _solve_quadprog(H, f, lb, ub, A, bl, bu)
    check_solver(solver, "solver")
    return _solve_external(solver, H, f, lb, ub, A, bl, bu)
