"""Helpers shared by several test modules (imported as ``_helpers``: pytest puts tests/ on the
path)."""

from __future__ import annotations


def leaf_paths(obj, prefix=()):
    """Every key path of a nested dict/list (the places a file's author can write a value)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield prefix + (k,)
            yield from leaf_paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield prefix + (i,)
            yield from leaf_paths(v, prefix + (i,))


def study_dict(axes: list[dict], base: dict, mode: str = "grid", report: dict | None = None,
               **sweep) -> dict:
    """The content of a study file: ``base`` swept over ``axes``."""
    data = {"name": "t", "base": dict(base), "sweep": {"mode": mode, "axis": axes, **sweep}}
    if report is not None:
        data["report"] = report
    return data


def check_compiled_qp_build(kind, seed: int, draws: int) -> None:
    """The compiled QP build of ``MPCController(fast=True)`` equals the NumPy ``build_qp`` (and
    both give the same move) at ``draws`` random errors, moves and reference speeds."""
    import numpy as np

    from trailersim.control.mpc import MPCController, MPCSettings

    rng = np.random.default_rng(seed)
    fast = MPCController(MPCSettings(), kind=kind, fast=True)
    ref = MPCController(MPCSettings(), kind=kind)
    for _ in range(draws):
        qe = rng.normal(size=fast.n) * 0.3
        up = rng.uniform(-0.5, 0.5, fast.m)
        vr, w1r = rng.uniform(0.02, 0.5), rng.uniform(-1, 1)
        a, b = fast.step(qe, up, vr, w1r), ref.step(qe, up, vr, w1r)
        Hz, fz, lb, ub, A, bl, bu = ref.build_qp(qe, up, vr, w1r)
        np.testing.assert_allclose(fast._H, Hz, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast._f, fz, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast._A, A)
        np.testing.assert_allclose(fast._bl_all, np.concatenate([lb, bl]))
        np.testing.assert_allclose(fast._bu_all, np.concatenate([ub, bu]))
        np.testing.assert_allclose(a.dubar, b.dubar, atol=1e-10)
