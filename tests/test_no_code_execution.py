"""Nothing read from a user's file is ever evaluated as code (no eval, exec or pickle of inputs).

The package source is scanned twice:

1. **As tokens** (comments and strings stripped, so documentation may say "no pickles"): the
   builtins ``eval``, ``exec``, ``compile`` and ``__import__`` (as names, not as attributes such
   as ``re.compile``), and the modules ``pickle``, ``cPickle``, ``dill``, ``cloudpickle``,
   ``shelve``, ``marshal`` and ``joblib`` must not appear at all.
2. **As syntax trees**, for calls that are safe or unsafe depending on their arguments:
   ``yaml.load`` / ``yaml.load_all`` without ``Loader=yaml.SafeLoader`` (or CSafeLoader),
   ``yaml.unsafe_load`` / ``full_load`` at all, ``numpy.load(..., allow_pickle=<anything but
   False>)``, ``pandas.read_pickle``, ``torch.load``, and ``importlib.import_module`` of anything
   but a string literal.

A call that is safe by construction but which rule 2 cannot prove safe is listed in
``_ALLOWED`` with the reason; a stale entry (the call gone) fails too, so the list stays honest.
The checker itself is tested on snippets (each rule must fire), so a pass is not vacuous.
"""

from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

import pytest

import trailersim

PACKAGE = Path(trailersim.__file__).resolve().parent

_FORBIDDEN_NAMES = ("eval", "exec", "compile", "__import__")
_FORBIDDEN_MODULES = (
    "pickle",
    "cPickle",
    "_pickle",
    "dill",
    "cloudpickle",
    "shelve",
    "marshal",
    "joblib",
)
_SAFE_YAML_LOADERS = ("SafeLoader", "CSafeLoader", "BaseLoader")

#: (file relative to the package, enclosing function) -> why the flagged call is safe.
_ALLOWED = {
    ("bench/peers.py", "_import_peer"): "importlib.import_module of the names in the constant "
    "table _PEER_MODULES ('cvxpy', 'casadi', 'do_mpc'), never of user input",
    ("__init__.py", "create_module"): "importlib.import_module of the new module names in the "
    "constant table ALIASES (the package's own modules), never of user input",
    ("__init__.py", "__getattr__"): "importlib.import_module of a former module path only when "
    "it is a key of the constant table ALIASES (``ts.disturbance``), never of user input",
}


def _code_tokens(source: str) -> list[tuple[int, str, bool]]:
    """(line, text, is an attribute) of every NAME token, i.e. the code without comments and
    strings; "is an attribute" when it follows a dot (``re.compile``)."""
    out = []
    previous = ""
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.NAME:
            out.append((tok.start[0], tok.string, previous == "."))
        if tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.COMMENT):
            previous = tok.string
    return out


def _dotted(node: ast.AST) -> str:
    """``a.b.c`` for an attribute chain of names, "" otherwise."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return ""


def _module_aliases(tree: ast.AST) -> dict[str, str]:
    """Local name -> module or ``module.attr`` it is bound to by an import statement."""
    aliases = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                aliases[a.asname or a.name.split(".")[0]] = (
                    a.name if a.asname else a.name.split(".")[0]
                )
        elif isinstance(node, ast.ImportFrom) and node.module:
            for a in node.names:
                aliases[a.asname or a.name] = f"{node.module}.{a.name}"
    return aliases


def _kw(call: ast.Call, name: str) -> ast.expr | None:
    for k in call.keywords:
        if k.arg == name:
            return k.value
    return None


def _call_problems(tree: ast.AST) -> list[tuple[int, str, str]]:
    """(line, enclosing function, what) for every unsafe call of rule 2."""
    aliases = _module_aliases(tree)
    problems = []

    def visit(node: ast.AST, func: str) -> None:
        for child in ast.iter_child_nodes(node):
            name = func
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = child.name
            if isinstance(child, ast.Call):
                raw = _dotted(child.func)
                head, _, rest = raw.partition(".")
                full = aliases.get(head, head) + (f".{rest}" if rest else "")
                what = _classify(full, child)
                if what:
                    problems.append((child.lineno, name, what))
            visit(child, name)

    visit(tree, "<module>")
    return problems


def _classify(full: str, call: ast.Call) -> str:
    """Why ``call`` (to the function named ``full``) is unsafe, or ""."""
    if full in ("yaml.unsafe_load", "yaml.unsafe_load_all", "yaml.full_load", "yaml.full_load_all"):
        return f"{full}() can construct arbitrary Python objects"
    if full in ("yaml.load", "yaml.load_all"):
        loader = _kw(call, "Loader") or (call.args[1] if len(call.args) > 1 else None)
        if loader is None or _dotted(loader).split(".")[-1] not in _SAFE_YAML_LOADERS:
            return f"{full}() without Loader=yaml.SafeLoader"
    if full in ("numpy.load", "np.load"):
        flag = _kw(call, "allow_pickle")
        if flag is not None and not (isinstance(flag, ast.Constant) and flag.value is False):
            return "numpy.load(allow_pickle=...) unpickles the file's objects"
    if full in ("pandas.read_pickle", "pd.read_pickle", "torch.load"):
        return f"{full}() unpickles"
    if full in ("importlib.import_module", "importlib.__import__") and not (
        call.args and isinstance(call.args[0], ast.Constant)
    ):
        return f"{full}() of a computed name"
    return ""


def scan_source(source: str) -> list[tuple[int, str, str]]:
    """All problems in one module's source: (line, enclosing function, what)."""
    problems = []
    for line, name, attribute in _code_tokens(source):
        if name in _FORBIDDEN_NAMES and not attribute:
            problems.append((line, "", f"use of {name}"))
        elif name in _FORBIDDEN_MODULES:
            problems.append((line, "", f"use of the {name} module"))
    problems += _call_problems(ast.parse(source))
    return problems


def _package_files() -> list[Path]:
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 10, files  # the package was found, not an empty folder
    return files


# --------------------------------------------------------------------------------------------
# the checker fires on each rule (so that a clean scan means something)


@pytest.mark.parametrize(
    "snippet",
    [
        "x = eval(text)",
        "exec(code)",
        "f = compile(src, 'f', 'exec')",
        "m = __import__(name)",
        "import pickle\nobj = pickle.loads(data)",
        "from pickle import load",
        "import dill",
        "import marshal",
        "import yaml\ncfg = yaml.load(fh)",
        "import yaml\ncfg = yaml.load(fh, Loader=yaml.Loader)",
        "import yaml\ncfg = yaml.unsafe_load(fh)",
        "import yaml as y\ncfg = y.full_load(fh)",
        "import numpy as np\na = np.load(path, allow_pickle=True)",
        "import numpy\na = numpy.load(path, allow_pickle=flag)",
        "import pandas as pd\ndf = pd.read_pickle(path)",
        "import importlib\ndef f(name):\n    return importlib.import_module(name)",
        "from importlib import import_module\nm = import_module(user['module'])",
    ],
)
def test_checker_flags_unsafe_code(snippet):
    assert scan_source(snippet), f"not flagged: {snippet!r}"


@pytest.mark.parametrize(
    "snippet",
    [
        '"""Golden data as CSV, no pickles; never eval() a file."""',
        "# exec and eval are never used",
        "r = path.evaluate(t)",
        "import re\nrx = re.compile(r'a+')",
        "import yaml\ncfg = yaml.load(fh, Loader=yaml.SafeLoader)",
        "import yaml\ncfg = yaml.safe_load(fh)",
        "import numpy as np\na = np.load(path)",
        "import numpy as np\na = np.load(path, allow_pickle=False)",
        "import importlib\nm = importlib.import_module('json')",
        "import json, tomllib\nd = json.loads(s); t = tomllib.loads(s)",
    ],
)
def test_checker_accepts_safe_code(snippet):
    assert scan_source(snippet) == []


# --------------------------------------------------------------------------------------------
# the package


def test_package_never_evaluates_or_unpickles():
    found = []
    used_allowances = set()
    for path in _package_files():
        rel = path.relative_to(PACKAGE).as_posix()
        for line, func, what in scan_source(path.read_text(encoding="utf-8")):
            if (rel, func) in _ALLOWED:
                used_allowances.add((rel, func))
                continue
            found.append(f"{rel}:{line} ({func or 'module level'}): {what}")
    assert not found, "code that could evaluate or unpickle input:\n" + "\n".join(found)
    stale = set(_ALLOWED) - used_allowances
    assert not stale, f"allow-list entries whose call is gone (remove them): {sorted(stale)}"
