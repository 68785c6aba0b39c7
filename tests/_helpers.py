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
