"""The house rules, checked on the source (docs/architecture.md).

- **No import circles.** The graph has an edge for every ``import`` in ``src/`` — inside functions
  too, ``if TYPE_CHECKING:`` blocks excluded, relative imports resolved, and ``from pkg import
  name`` counted as importing the submodule ``pkg.name`` when there is one (and ``pkg`` itself
  only for names that are not submodules).
- **A room imports only the rooms below it** (or modules of its own room), in the order of
  :data:`ROOMS`. One allowance: a simulation result's ``.plot()`` imports :mod:`trailersim.plotting`
  inside the method (the convenience ``result.plot()``; plotting never imports the simulator).
- At most six loose modules at the top of the package; no file over 700 lines; no module outside
  ``model/`` branches on a vehicle's name or on its kernel id.
- The old public module names are aliases of the new modules (one table, no shim files).
"""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
import tokenize
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "trailersim"

#: The rooms, lowest first: a module imports only modules of its own room or of rooms below it.
#: "leaves" are the loose top-level modules; the package itself (``trailersim/__init__.py``, the
#: public names) stands above every room.
ROOMS = ("leaves", "model", "paths", "geometry", "reference", "control", "analysis", "sim",
         "planning", "plotting", "files", "batch", "experiments", "output", "gym", "bridges",
         "bench", "studio", "cli")
#: The one upward import allowed: (module, the function it is in, the module it imports).
ALLOWANCE = ("trailersim.sim.result", "plot", "trailersim.plotting")
#: Loose modules at the top of the package (besides its ``__init__``).
MAX_LOOSE = 6


def _name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_name(p): p for p in sorted(SRC.rglob("*.py"))}


def _room(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "package"
    return "leaves" if (SRC / f"{parts[1]}.py").is_file() else parts[1]


def _type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _import_nodes(node, function=None):
    """(import node, name of the innermost enclosing function) under ``node``, skipping the
    ``if TYPE_CHECKING:`` bodies."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _type_checking(child):
            for sub in child.orelse:
                yield from _import_nodes(ast.Module(body=[sub], type_ignores=[]), function)
            continue
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child, function
        is_function = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
        inner = child.name if is_function else function
        yield from _import_nodes(child, inner)


def _known(dotted: str) -> str | None:
    """The module ``dotted`` names, or the longest prefix of it that is one."""
    parts = dotted.split(".")
    while parts:
        if ".".join(parts) in MODULES:
            return ".".join(parts)
        parts.pop()
    return None


def _imports(module: str):
    """(imported module of trailersim, enclosing function, the import as written, line)."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node, function in _import_nodes(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "trailersim":
                    yield alias.name, function, node.lineno
            continue
        if node.level:
            base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
            full = ".".join(base + ([node.module] if node.module else []))
        else:
            full = node.module or ""
        if full.split(".")[0] != "trailersim":
            continue
        subs = [f"{full}.{a.name}" for a in node.names]
        yield from ((s, function, node.lineno) for s in subs if s in MODULES)
        if not all(s in MODULES for s in subs):
            yield full, function, node.lineno


def _edges():
    """(module, imported module, line, is it the allowance) for every import of the package."""
    for module in MODULES:
        for name, function, line in _imports(module):
            target = _known(name)
            if target is not None and target != module:
                yield module, target, line, (module, function, target) == ALLOWANCE


def _graph() -> dict[str, set[str]]:
    graph = {m: set() for m in MODULES}
    for module, target, _, allowed in _edges():
        if not allowed:
            graph[module].add(target)
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (its modules, the first repeated at the end), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(v):
        state[v] = 1
        stack.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1:
                return stack[stack.index(w):] + [w]
            if w not in state and (found := visit(w)):
                return found
        stack.pop()
        state[v] = 2
        return None

    for v in sorted(graph):
        if v not in state and (found := visit(v)):
            return found
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_graph_sees_function_level_relative_and_submodule_imports():
    """The graph builder on the real source: a lazy import inside a function is an edge, a
    ``from pkg import submodule`` is an edge to the submodule."""
    graph = _graph()
    assert "trailersim.analysis.clearance" in graph["trailersim.analysis.swept"]  # in a function
    assert "trailersim.sim.disturbance" in graph["trailersim.files.scenario"]  # from sim import
    assert "trailersim.plotting" not in graph["trailersim.sim.result"]  # the one allowance


def test_no_import_circles():
    cycle = _cycle(_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_a_room_imports_only_rooms_below_it():
    order = {room: i for i, room in enumerate(ROOMS)}
    order["package"] = len(ROOMS)
    rooms = {_room(m) for m in MODULES}
    assert rooms <= set(order), f"rooms missing from ROOMS: {sorted(rooms - set(order))}"
    bad = []
    allowance_used = False
    for module, target, line, allowed in _edges():
        allowance_used |= allowed
        if not allowed and order[_room(target)] > order[_room(module)]:
            bad.append(f"{MODULES[module].relative_to(SRC)}:{line}: {_room(module)} imports "
                       f"{target} ({_room(target)} is above it)")
    assert not bad, "\n".join(bad)
    assert allowance_used, f"the allowance {ALLOWANCE} is stale: remove it"


def test_the_source_imports_the_modules_by_their_own_names():
    """Inside the package every import names a real module (no alias, no misspelling)."""
    from trailersim import ALIASES

    bad = []
    for module in MODULES:
        for name, _, line in _imports(module):
            if name in ALIASES or _known(name) is None:
                bad.append(f"{MODULES[module].relative_to(SRC)}:{line}: {name}")
            elif name not in MODULES:  # trailersim.x.y where y is a name in module x
                bad.append(f"{MODULES[module].relative_to(SRC)}:{line}: {name} is not a module")
    assert not bad, bad


def test_at_most_six_loose_modules_at_the_top():
    loose = sorted(p.name for p in SRC.glob("*.py") if p.name != "__init__.py")
    assert len(loose) <= MAX_LOOSE, loose


def test_no_source_file_is_over_700_lines():
    long = {str(p.relative_to(SRC)): n for p in MODULES.values()
            if (n := len(p.read_text().splitlines())) > 700}
    assert not long, long


def _lines(path: Path):
    for i, line in enumerate(path.read_text().splitlines(), 1):
        yield i, line.split("#")[0]


def _code_lines(path: Path):
    """The code of each line, strings and comments left out (tokens joined by spaces)."""
    lines: dict[int, list[str]] = {}
    with path.open() as fh:
        for tok in tokenize.generate_tokens(fh.readline):
            if tok.type not in (tokenize.STRING, tokenize.COMMENT, tokenize.NL,
                                tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT):
                lines.setdefault(tok.start[0], []).append(tok.string)
    return [(i, " ".join(toks)) for i, toks in sorted(lines.items())]


_NAME_BRANCH = re.compile(
    r"""(==|!=)\s*["'](active|passive)["']|["'](active|passive)["']\s*(==|!=)""")
_KERNEL_BRANCH = re.compile(
    r"""\bkernel\s*(==|!=|in\b|not\s+in\b|is\b)|(==|!=|\bin\b)\s*(\w+\s*\.\s*)+kernel\b""")


def _outside_model(pattern: re.Pattern, lines) -> list[str]:
    bad = []
    for module, path in MODULES.items():
        if _room(module) == "model":
            continue
        for i, line in lines(path):
            if pattern.search(line):
                bad.append(f"{path.relative_to(SRC)}:{i}: {line.strip()}")
    return bad


def test_no_module_outside_the_models_branches_on_a_vehicle_name():
    bad = _outside_model(_NAME_BRANCH, _lines)
    assert not bad, bad


def test_no_module_outside_the_models_branches_on_a_kernel_id():
    """The models say what they can do; the others never test which compiled kernel a model
    has (``model.kernel == 0``, ``kernel in (2, 3)``, ``kernel is not None``)."""
    assert _KERNEL_BRANCH.search("active = plant.kernel == 0")
    assert _KERNEL_BRANCH.search("if model.kernel in (0, 1):")
    assert _KERNEL_BRANCH.search("return scenario.model.kernel is not None")
    assert _KERNEL_BRANCH.search("if 0 == plant . kernel :")
    assert not _KERNEL_BRANCH.search("from trailersim import _kernels")
    assert not _KERNEL_BRANCH.search("self . _rows_kernel = corridor_rows_kernel")
    bad = _outside_model(_KERNEL_BRANCH, _code_lines)
    assert not bad, bad


def test_the_code_cites_no_document_outside_the_repository():
    bad = [f"{p.relative_to(SRC)}" for p in MODULES.values()
           if re.search(r"\bSPEC\b", p.read_text())]
    assert not bad, bad


def test_matplotlib_is_imported_by_the_drawing_modules_only_and_inside_functions():
    """Importing trailersim never pulls in matplotlib; only the plotting package imports it, and
    lazily."""
    bad = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text())
        top = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if not any(n.split(".")[0] == "matplotlib" for n in names):
                continue
            if _room(module) != "plotting" or id(node) in top:
                bad.append(f"{path.relative_to(SRC)}:{node.lineno}")
    assert not bad, bad


def test_importing_trailersim_loads_no_heavy_or_optional_package():
    """``import trailersim`` stays cheap: the compiler, the plotting library and the optional
    bridges load where they are used (the controller registry names modules with kernels)."""
    heavy = {"numba", "matplotlib", "casadi", "gymnasium", "optuna", "commonroad"}
    code = f"import sys, trailersim; bad = {heavy!r} & set(sys.modules); assert not bad, bad"
    subprocess.run([sys.executable, "-c", code], check=True)


# ------------------------------------------------------------------------------------------------
# the old public names


def _aliases():
    from trailersim import ALIASES

    return sorted(ALIASES.items())


@pytest.mark.parametrize(("old", "new"), _aliases())
def test_an_old_module_name_is_the_new_module(old, new):
    assert old not in MODULES and new in MODULES  # an alias, not a file
    module = importlib.import_module(old)
    assert module is importlib.import_module(new) and module is sys.modules[old]
    assert module.__name__ == new and module.__spec__.name == new
    parent, _, child = old.rpartition(".")
    assert getattr(importlib.import_module(parent), child) is module


def test_the_old_names_work_in_import_statements_and_load_nothing_first():
    """``from trailersim.metrics import ...`` works in a fresh process, and ``import trailersim``
    loads none of the aliased modules before they are asked for."""
    code = """if True:
        import sys, trailersim
        from trailersim import ALIASES
        lazy = {"trailersim.analysis.swept", "trailersim.analysis.clearance",
                "trailersim.batch.tuning", "trailersim.output.html_report",
                "trailersim.bridges.commonroad", "trailersim.experiments.paper"}
        assert not lazy & set(sys.modules), lazy & set(sys.modules)
        from trailersim.metrics import compute_metrics
        import trailersim.swept
        from trailersim import clearance
        import trailersim.analysis.metrics as m
        assert compute_metrics is m.compute_metrics and trailersim.metrics is m
        assert trailersim.swept is sys.modules["trailersim.analysis.swept"]
        assert clearance is sys.modules["trailersim.analysis.clearance"]
        from trailersim.paths.reversed import Reversed
        from trailersim.paths import Reversed as R
        assert Reversed is R
    """
    subprocess.run([sys.executable, "-c", code], check=True)


def test_an_unknown_name_is_still_an_import_error():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("trailersim.no_such_module")
