"""DAQP's C entry (``daqp_quadprog``) called from compiled code (numba), with no Python between
the QP's build and its solution.

DAQP's own Python extension exports its C functions in its dynamic symbol table; the library is
loaded into the process's symbol space once (:func:`native`) and the compiled code calls the
symbol by name, so numba's on-disk cache stays valid across processes. The call takes the
problem, settings and result structs of DAQP's ``types.h``/``api.h``; their layout is written
here for the versions in :data:`LAYOUT_VERSIONS` and checked when first used: the version, then
probe problems solved both through this entry and through ``daqp.solve`` (the same solution, cost,
exit flag and iterations, the iteration limit honoured). When either check fails the callers fall
back to ``daqp.solve`` and a warning says why.

The settings are ``daqp.solve``'s own defaults (read from its signature), with the caller's
iteration limit: the same solver, the same data, the same settings — the same bits.
"""

from __future__ import annotations

import ctypes
import inspect
import warnings
from importlib import metadata

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["LAYOUT_VERSIONS", "native", "NativeQP", "quadprog", "quadprog_rows", "RES_FLAG",
           "RES_ITER", "RES_FVAL", "RES_SETUP_TIME", "RES_SOLVE_TIME", "PROB_M"]

#: DAQP releases whose struct layout this module writes (DAQPProblem, DAQPSettings, DAQPResult).
LAYOUT_VERSIONS = ("0.11.0",)

# DAQPProblem (x86_64/aarch64, LP64): int n, m, ms; pad; double *H, *f, *A, *bupper, *blower;
# int *sense, *break_points; int nh, problem_type  -> 80 bytes
_PROBLEM_BYTES = 80
# DAQPSettings (0.11): doubles primal_tol … progress_tol (0-32); int cycle_tol (40), iter_limit
# (44); doubles fval_bound … w_soft (48-120); int eq_reduction (128), presolve (132) -> 136
_SETTINGS_BYTES = 136
_SETTINGS_DOUBLES = ("primal_tol", "dual_tol", "zero_tol", "pivot_tol", "progress_tol")
_SETTINGS_DOUBLES2 = ("fval_bound", "eps_prox", "eta_prox", "rho_soft", "rel_subopt",
                      "abs_subopt", "sing_tol", "refactor_tol", "time_limit", "w_soft")
# DAQPResult: double *x, *lam; double fval, soft_slack; int exitflag, iter, nodes; pad;
# double solve_time, setup_time -> 64 bytes
_RESULT_BYTES = 64
#: Indices into the result buffer's int32 view (flag, iterations) and float64 view.
RES_FLAG, RES_ITER = 8, 9
RES_FVAL, RES_SOLVE_TIME, RES_SETUP_TIME = 2, 6, 7
#: Index of the constraint count ``m`` (bounds and rows) in the problem struct's int32 view.
PROB_M = 1

_quadprog_c = types.ExternalFunction(
    "daqp_quadprog", types.void(types.voidptr, types.voidptr, types.voidptr))


@intrinsic
def _voidptr(typingctx, addr):
    """An integer address as a ``void*``."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)
    return types.voidptr(types.intp), codegen


@njit(cache=True)
def quadprog(ptrs, sense):
    """``daqp_quadprog(result, problem, settings)`` on the structs at ``ptrs`` (a
    :class:`NativeQP`'s ``ptrs``), the constraints' states ``sense`` zeroed first (as
    ``daqp.solve`` does: every constraint an inactive inequality)."""
    for i in range(sense.size):
        sense[i] = 0
    _quadprog_c(_voidptr(ptrs[0]), _voidptr(ptrs[1]), _voidptr(ptrs[2]))


@njit(cache=True)
def quadprog_rows(ptrs, problem, sense, m):
    """:func:`quadprog` on the first ``m`` constraints of a :class:`NativeQP` built for more
    (its ``problem``): the simple bounds and the first ``m − n`` rows of ``A``, which is
    row-major, so those rows are its first ones; the count is set in the problem struct."""
    problem.view(np.int32)[PROB_M] = m
    quadprog(ptrs, sense[:m])


class NativeQP:
    """The structs of one QP of fixed size for :func:`quadprog`, pointing at the caller's arrays
    (which this object keeps alive): ``min ½ zᵀHz + fᵀz`` s.t. ``bl ≤ [z; A z] ≤ bu``.

    Attributes
    ----------
    ptrs : ndarray of int64, (3,)
        The addresses of the result, problem and settings structs.
    result : ndarray of int64
        The result struct; ``result.view(np.int32)[RES_FLAG]`` is DAQP's exit flag,
        ``[RES_ITER]`` its iterations, ``result.view(np.float64)[RES_FVAL]`` the cost.
    x, lam, sense : ndarray
        The solution, the multipliers, the constraints' states (DAQP's working set).
    problem : ndarray of int64
        The problem struct; :func:`quadprog_rows` sets its constraint count ``m`` (index
        :data:`PROB_M` of its int32 view) for a solve on the first rows only.
    """

    def __init__(self, H, f, A, bu, bl, iter_limit: int) -> None:
        for name, a in (("H", H), ("f", f), ("A", A), ("bu", bu), ("bl", bl)):
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError(f"NativeQP: {name} must be a C-contiguous float64 array")
        n = f.size
        m = bu.size
        if H.shape != (n, n) or bl.size != m or A.shape != (m - n, n):
            raise ValueError(f"NativeQP: sizes H {H.shape}, f {f.size}, A {A.shape}, bounds "
                             f"{bu.size}/{bl.size} do not agree")
        self.x = np.zeros(n)
        self.lam = np.zeros(m)
        self.sense = np.zeros(m, dtype=np.int32)
        self._keep = (H, f, A, bu, bl)
        prob = np.zeros(_PROBLEM_BYTES // 8, dtype=np.int64)
        pi = prob.view(np.int32)
        pi[0], pi[1], pi[2] = n, m, n
        prob[2:8] = (H.ctypes.data, f.ctypes.data, A.ctypes.data if A.size else 0,
                     bu.ctypes.data, bl.ctypes.data, self.sense.ctypes.data)
        prob[8] = 0  # no break points (nh = 0), an ordinary QP (problem_type = 0)
        self.problem = prob
        self.settings = _settings(int(iter_limit))
        res = np.zeros(_RESULT_BYTES // 8, dtype=np.int64)
        res[0], res[1] = self.x.ctypes.data, self.lam.ctypes.data
        self.result = res
        self.ptrs = np.array([res.ctypes.data, prob.ctypes.data, self.settings.ctypes.data],
                             dtype=np.int64)


def _settings(iter_limit: int) -> np.ndarray:
    """The settings struct with ``daqp.solve``'s defaults and ``iter_limit``."""
    d = _defaults()
    buf = np.zeros(_SETTINGS_BYTES // 8, dtype=np.int64)
    fd = buf.view(np.float64)
    fi = buf.view(np.int32)
    for i, name in enumerate(_SETTINGS_DOUBLES):
        fd[i] = float(d[name])
    fi[10] = int(d["cycle_tol"])
    fi[11] = iter_limit
    for i, name in enumerate(_SETTINGS_DOUBLES2):
        fd[6 + i] = float(d[name])
    fi[32] = int(d["eq_reduction"])
    fi[33] = int(d["presolve"])
    return buf


_DEFAULTS: dict | None = None


def _defaults() -> dict:
    global _DEFAULTS
    if _DEFAULTS is None:
        import daqp

        _DEFAULTS = {p.name: p.default for p in inspect.signature(daqp.solve).parameters.values()}
    return _DEFAULTS


_STATE: list = []  # [available: bool] once checked


def native() -> bool:
    """Whether DAQP's C entry is usable here (checked once per process; a warning when not)."""
    if _STATE:
        return _STATE[0]
    ok, why = _check()
    if not ok:
        warnings.warn(f"DAQP's C entry is not used ({why}): the MPC solves through daqp.solve, "
                      "same results, slower", RuntimeWarning, stacklevel=2)
    _STATE.append(ok)
    return ok


def _check() -> tuple[bool, str]:
    try:
        import daqp
        version = metadata.version("daqp")
    except Exception as exc:  # pragma: no cover - daqp is a dependency
        return False, f"daqp not importable: {exc}"
    if version not in LAYOUT_VERSIONS:
        return False, (f"daqp {version}: its struct layout is written for "
                       f"{', '.join(LAYOUT_VERSIONS)}")
    if ctypes.sizeof(ctypes.c_void_p) != 8 or ctypes.sizeof(ctypes.c_int) != 4:
        return False, "not an LP64 platform"
    try:
        import llvmlite.binding as llvm

        llvm.load_library_permanently(daqp.__file__)
        names = set(_defaults())
        missing = {"cycle_tol", "iter_limit", "eq_reduction", "presolve",
                   *_SETTINGS_DOUBLES, *_SETTINGS_DOUBLES2} - names
        if missing:
            return False, f"daqp.solve has no setting {sorted(missing)[0]!r}"
        return _probe(daqp)
    except Exception as exc:
        return False, f"{type(exc).__name__}: {exc}"


@njit(cache=True)
def _solve(ptrs, sense):
    quadprog(ptrs, sense)


def _probe(daqp) -> tuple[bool, str]:
    """Probe problems through both entries: the same bits, and the iteration limit honoured."""
    rng = np.random.default_rng(20260815)
    for n, mA, limit in ((4, 3, 10000), (9, 6, 10000), (9, 6, 1)):
        L = rng.normal(size=(n, n))
        H = np.ascontiguousarray(L @ L.T + n * np.eye(n))
        f = rng.normal(size=n) * 5.0
        A = np.ascontiguousarray(rng.normal(size=(mA, n)))
        bu = np.concatenate([np.full(n, 0.2), np.full(mA, 0.3)])
        bl = -bu
        qp = NativeQP(H, f, A, bu, bl, limit)
        _solve(qp.ptrs, qp.sense)
        x, fval, flag, info = daqp.solve(H, f, A, bu, bl, iter_limit=limit)
        ri, rf = qp.result.view(np.int32), qp.result.view(np.float64)
        same = (int(ri[RES_FLAG]) == int(flag) and int(ri[RES_ITER]) == int(info["iterations"])
                and (flag != 1 or (np.array_equal(qp.x, x) and rf[RES_FVAL] == fval)))
        if not same:
            return False, (f"a probe QP ({n} variables, iteration limit {limit}) differs between "
                           f"the C entry (flag {ri[RES_FLAG]}, {ri[RES_ITER]} iterations) and "
                           f"daqp.solve (flag {flag}, {info['iterations']} iterations)")
        if limit == 1 and flag == 1:
            return False, "the probe of the iteration limit solved in one iteration"
    return True, ""
