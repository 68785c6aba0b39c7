"""The house rules, checked on the source: the arrows go one way, one role per room (no file over
700 lines), and no module outside the models branches on a vehicle's name."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "trailersim"

#: What each part may never import (at module level or inside a function).
FORBIDDEN = {
    "model": ("control", "sim", "files", "batch", "cli", "plotting", "report", "metrics"),
    "control": ("sim", "files", "batch", "cli", "plotting", "report"),
    "sim": ("files", "batch", "cli", "report"),
    "paths": ("control", "sim", "files", "batch", "cli", "model"),
    "reference": ("control", "sim", "files", "batch", "cli"),
    "files": ("batch", "cli"),
    "batch": ("cli",),
    "gym": ("batch", "cli", "report"),
}


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).with_suffix("")
        yield path, rel.parts


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names)


def _part(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "trailersim" or len(parts) < 2:
        return None
    return "cli" if parts[1].startswith("cli") else parts[1]  # cli, cli_study, cli_types


@pytest.mark.parametrize("part", sorted(FORBIDDEN))
def test_the_arrows_go_one_way(part):
    bad = []
    for path, parts in _modules():
        if parts[0] != part:
            continue
        for mod in _imports(path):
            target = _part(mod)
            if target in FORBIDDEN[part]:
                bad.append(f"{'/'.join(parts)}.py imports {mod}")
    assert not bad, bad


def test_no_source_file_is_over_700_lines():
    long = {str(p.relative_to(SRC)): n for p, _ in _modules()
            if (n := len(p.read_text().splitlines())) > 700}
    assert not long, long


_NAME_BRANCH = re.compile(
    r"""(==|!=)\s*["'](active|passive)["']|["'](active|passive)["']\s*(==|!=)""")


def test_no_module_outside_the_models_branches_on_a_vehicle_name():
    bad = []
    for path, parts in _modules():
        if parts[0] == "model":
            continue
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if _NAME_BRANCH.search(line.split("#")[0]):
                bad.append(f"{'/'.join(parts)}.py:{i}: {line.strip()}")
    assert not bad, bad


def test_the_code_cites_no_document_outside_the_repository():
    bad = [f"{p.relative_to(SRC)}" for p, _ in _modules() if re.search(r"\bSPEC\b", p.read_text())]
    assert not bad, bad


def test_matplotlib_is_imported_by_the_drawing_modules_only_and_inside_functions():
    """Importing trailersim never pulls in matplotlib; only the plotting package imports it, and
    lazily."""
    bad = []
    for path, parts in _modules():
        tree = ast.parse(path.read_text())
        top = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if not any(n.split(".")[0] == "matplotlib" for n in names):
                continue
            where = "/".join(parts)
            if parts[0] != "plotting" or id(node) in top:
                bad.append(f"{where}.py:{node.lineno}")
    assert not bad, bad


def test_importing_trailersim_loads_no_heavy_or_optional_package():
    """``import trailersim`` stays cheap: the compiler, the plotting library and the optional
    bridges load where they are used (the controller registry names modules with kernels)."""
    import subprocess
    import sys

    heavy = {"numba", "matplotlib", "casadi", "gymnasium", "optuna", "commonroad"}
    code = f"import sys, trailersim; bad = {heavy!r} & set(sys.modules); assert not bad, bad"
    subprocess.run([sys.executable, "-c", code], check=True)
