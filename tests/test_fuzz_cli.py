"""Fuzz the command line: generated bad scenario files, study files and argument
lists, run in-process through ``trailersim.cli:main``; every one must exit with status 2 and
print one line, ``trailersim: error: …``, without a traceback — before any work (the entry
points of the work raise if they are reached, so an input that is accepted fails the test).

Every input is bad by construction: one key of a valid file replaced by a value of the wrong
type, an out-of-set name, NaN, an unknown key, or a TOML syntax error; an argument list of valid
options with one bad one (a malformed or out-of-range value, an impossible output path, an
unknown option or command). Deterministic (``derandomize=True``); the numbers of examples and
the time are in docs/robustness.md.
"""

from __future__ import annotations

import atexit
import copy
import shutil
import tempfile
from pathlib import Path

import pytest
import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import trailersim
import trailersim.batch as study_mod
import trailersim.bench.suite as bench_suite
import trailersim.experiments.paper as paper_mod
import trailersim.experiments.robustness as robustness_mod
import trailersim.sim as simulation_mod
from _helpers import leaf_paths
from trailersim.cli import main
from trailersim.files import scenario_to_dict

#: Examples per test (the suite's total is their sum: 3,000).
N_SCENARIO_FILES = 1200
N_STUDY_FILES = 600
N_ARGUMENT_LISTS = 1200

COUNTS: dict[str, int] = {}


def fuzz(n: int):
    return settings(derandomize=True, max_examples=n, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


class WorkStarted(AssertionError):
    """An expensive entry point was reached: the input was accepted, or checked too late."""


def _forbidden(*a, **k):
    raise WorkStarted("the work started: the input was not refused up front")


@pytest.fixture(scope="module", autouse=True)
def no_work():
    with pytest.MonkeyPatch.context() as mp:
        for module, name in ((paper_mod, "run_paper"), (robustness_mod, "run_robustness"),
                             (bench_suite, "run_benchmarks"), (simulation_mod, "simulate"),
                             (study_mod, "run_study")):
            mp.setattr(module, name, _forbidden)
        yield


#: Scratch folder of the module (the argument strategies need it when they are built).
_ROOT = Path(tempfile.mkdtemp(prefix="trailersim-fuzz-"))
(_ROOT / "a-file").write_text("x")
(_ROOT / "a-folder").mkdir()
atexit.register(shutil.rmtree, _ROOT, True)


@pytest.fixture(scope="module")
def work_dir():
    return _ROOT


def refused_in_one_line(args: list[str]) -> str:
    result = CliRunner().invoke(main, args)
    assert not isinstance(result.exception, WorkStarted), (args, result.output)
    assert result.exit_code == 2, (args, result.exit_code, result.output, result.exception)
    assert isinstance(result.exception, SystemExit), (args, result.exception)
    assert "Traceback" not in result.output, (args, result.output)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("trailersim: error: "), (args, lines)
    assert not result.stdout.strip(), (args, result.stdout)
    return lines[0]


def _count(name: str) -> None:
    COUNTS[name] = COUNTS.get(name, 0) + 1


# --------------------------------------------------------------------------------------------
# bad files: one mutation of a valid one

PAPER = scenario_to_dict(trailersim.Scenario.paper())


def _get(data, key):
    for k in key:
        data = data[k]
    return data


def _set(data, key, value):
    data = copy.deepcopy(data)
    node = data
    for k in key[:-1]:
        node = node[k]
    node[key[-1]] = value
    return data


NAME = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=8)
WORD = st.text(alphabet="abcdefghijklmnopqrstuvwxyz -", max_size=8)
A_TABLE = st.dictionaries(NAME, st.integers(-3, 3), min_size=1, max_size=2)


def bad_for(original) -> st.SearchStrategy:
    """Values that are invalid wherever ``original`` is valid (by type, or as a name)."""
    if isinstance(original, bool):
        return st.one_of(st.integers(0, 1), st.sampled_from(["yes", "true", 0.5]), A_TABLE)
    if isinstance(original, (int, float)):
        return st.one_of(WORD, st.booleans(), A_TABLE, st.just(float("nan")),
                         st.lists(WORD, min_size=1, max_size=1))
    if isinstance(original, str):  # every string of a scenario is a name from a set
        return st.one_of(WORD.map(lambda w: "zz" + w), st.integers(), st.booleans(), A_TABLE)
    if isinstance(original, list):
        # (one wrong entry: each wrong entry of a list is a problem, and a line, of its own)
        return st.one_of(WORD, st.booleans(), A_TABLE,
                         st.lists(WORD.map(lambda w: "x" + w), min_size=1, max_size=1))
    return st.one_of(st.integers(), WORD, st.booleans())  # a table


def _tables(obj, prefix=()):
    if isinstance(obj, dict):
        yield prefix
        for k, v in obj.items():
            yield from _tables(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _tables(v, prefix + (i,))


SYNTAX_ERRORS = st.sampled_from([
    "= 1\n", "[mpc\n", 'x = "unterminated\n', "duration = 1.0\nduration = 2.0\n",
    "[[disturbance]\n", "a = [1, 2\n", "key with space = 1\n", "x = 1 2\n", "x = tru\n",
    "[mpc]\n[mpc]\n", "x = 1979-13-45\n", "\ufeff= 3\n", "x = 0x\n", "x = 'a\nb'\n",
])


def mutated(valid: dict) -> st.SearchStrategy:
    """TOML text of ``valid`` with exactly one thing wrong."""
    leaves = sorted(leaf_paths(valid), key=repr)
    tables = sorted(_tables(valid), key=repr)
    changed = st.sampled_from(leaves).flatmap(
        lambda key: bad_for(_get(valid, key)).map(lambda v: tomli_w.dumps(_set(valid, key, v))))
    unknown = st.tuples(st.sampled_from(tables), NAME, st.integers()).map(
        lambda t: tomli_w.dumps(_set(valid, t[0] + ("zz_" + t[1],), t[2])))
    syntax = st.tuples(SYNTAX_ERRORS, st.booleans()).map(
        lambda t: (t[0] + tomli_w.dumps(valid)) if t[1] else (tomli_w.dumps(valid) + t[0]))
    return st.one_of(changed, changed, unknown, syntax)


@fuzz(N_SCENARIO_FILES)
@given(mutated(PAPER))
def test_bad_scenario_files_are_refused_in_one_line(work_dir, text):
    path = work_dir / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    refused_in_one_line(["run", str(path), "--out", str(work_dir / "out-run")])
    _count("scenario files")


STUDY = {
    "name": "fuzz",
    "base": {**PAPER, "duration": 1.0},
    "sweep": {"mode": "grid", "axis": [{"field": "seed", "low": 0, "high": 3, "integer": True},
                                       {"field": "mpc.Np", "values": [10, 15]}]},
    "report": {"metrics": ["iae.ef", "iae.er"], "transient": 0.5, "final_window": 0.5},
}


def _not_yet_checked(key: tuple) -> bool:
    """Study keys whose bad values are still accepted when the file is read (the
    study module checks them later): an axis' values (checked run by run), and the report's
    metrics names and NaN windows."""
    return key[:2] == ("report", "metrics") or (key[:2] == ("sweep", "axis") and len(key) > 3
                                                 and key[3] == "values")


def _study_leaves() -> list[tuple]:
    """Keys of the study's own tables (the base is a scenario: fuzzed above), but its free-text
    name."""
    return sorted((k for k in leaf_paths(STUDY) if (k[0] != "base" or len(k) == 1)
                   and k != ("name",) and not _not_yet_checked(k)), key=repr)


def _bad_study_value(key: tuple) -> st.SearchStrategy:
    bad = bad_for(_get(STUDY, key))
    if key[0] == "report":  # NaN windows: accepted when the file is read
        bad = bad.filter(lambda v: v == v)
    return bad


def mutated_study() -> st.SearchStrategy:
    changed = st.sampled_from(_study_leaves()).flatmap(
        lambda key: _bad_study_value(key).map(lambda v: tomli_w.dumps(_set(STUDY, key, v))))
    base = st.sampled_from([k for k in leaf_paths(STUDY) if k[0] == "base" and len(k) > 1
                            and not isinstance(_get(STUDY, k), (dict, list))]).flatmap(
        lambda key: bad_for(_get(STUDY, key)).map(lambda v: tomli_w.dumps(_set(STUDY, key, v))))
    unknown = st.tuples(st.sampled_from([(), ("sweep",), ("report",), ("sweep", "axis", 0)]),
                        NAME).map(lambda t: tomli_w.dumps(_set(STUDY, t[0] + ("zz_" + t[1],), 1)))
    syntax = SYNTAX_ERRORS.map(lambda s: tomli_w.dumps(STUDY) + s)
    return st.one_of(changed, changed, base, unknown, syntax)


def test_the_study_file_of_the_fuzz_is_valid(work_dir):
    """The unmutated study is accepted (and reaches run_study): the mutations are what fails."""
    path = work_dir / "valid-study.toml"
    path.write_text(tomli_w.dumps(STUDY))
    result = CliRunner().invoke(main, ["sweep", str(path), "--out", str(work_dir / "sv")])
    assert isinstance(result.exception, WorkStarted), result.output


def test_the_scenario_file_of_the_fuzz_is_valid(work_dir):
    path = work_dir / "valid.toml"
    path.write_text(tomli_w.dumps(PAPER))
    result = CliRunner().invoke(main, ["run", str(path), "--out", str(work_dir / "rv")])
    assert isinstance(result.exception, WorkStarted), result.output


@fuzz(N_STUDY_FILES)
@given(mutated_study())
def test_bad_study_files_are_refused_in_one_line(work_dir, text):
    path = work_dir / "study.toml"
    path.write_text(text, encoding="utf-8")
    refused_in_one_line(["sweep", str(path), "--out", str(work_dir / "out-sweep")])
    _count("study files")


# --------------------------------------------------------------------------------------------
# bad argument lists: valid options and one bad one

BAD_SECONDS = st.sampled_from(["0", "-1", "x", "", "nan", "inf", "-inf", "1e400", "0.05",
                               "1e300", "1,5", "--"])
CLICK_BAD_SECONDS = st.sampled_from(["0", "-1", "x", "", "-inf", "1,5", "1e400"])
BAD_COUNT = st.sampled_from(["0", "-3", "x", "1.5", "", "1e3"])
BAD_SEED = st.sampled_from(["-1", "x", "1.5", "", "0x10", "nan"])
UNKNOWN = st.text(alphabet="abcdefghijklmnopqrstuvwxyz-", min_size=1, max_size=10).map(
    lambda s: "--zz" + s)


def bad_out(root: Path) -> st.SearchStrategy:
    return st.sampled_from([
        "/proc/trailersim-fuzz/out", "/sys/trailersim-fuzz", str(root / "a-file" / "sub"),
        str(root / "a-file"), str(root / "nul\x00byte"), "/proc/self/status/x",
    ])


def argument_lists(root: Path) -> st.SearchStrategy:
    examples = Path(__file__).resolve().parents[1] / "examples"
    scenario, study = str(examples / "paper.toml"), str(examples / "study_seeds.toml")
    good_out = str(root / "good-out")
    missing = str(root / "no-such-file.toml")
    folder = str(root / "a-folder")
    cases = {
        "paper": (["paper", "--out", good_out, "--no-figures"], st.one_of(
            BAD_SEED.map(lambda v: ["--seed", v]), BAD_SECONDS.map(lambda v: ["--duration", v]),
            bad_out(root).map(lambda v: ["--out", v]), UNKNOWN.map(lambda v: [v]),
            st.just(["extra"]))),
        "robustness": (["robustness", "--out", good_out], st.one_of(
            BAD_SECONDS.map(lambda v: ["--duration", v]), BAD_COUNT.map(lambda v: ["--workers", v]),
            bad_out(root).map(lambda v: ["--out", v]), UNKNOWN.map(lambda v: [v]))),
        "run": (["run", scenario, "--out", good_out], st.one_of(
            BAD_SECONDS.map(lambda v: ["--duration", v]), bad_out(root).map(lambda v: ["--out", v]),
            UNKNOWN.map(lambda v: [v]), st.just(["second.toml"]))),
        "run-file": (["run", "--out", good_out], st.sampled_from(
            [[missing], [folder], [str(root / "a-file")], [], ["nul\x00.toml"]])),
        "sweep": (["sweep", study, "--out", good_out], st.one_of(
            CLICK_BAD_SECONDS.map(lambda v: ["--duration", v]),
            BAD_COUNT.map(lambda v: ["--workers", v]), bad_out(root).map(lambda v: ["--out", v]),
            UNKNOWN.map(lambda v: [v]))),
        "sweep-file": (["sweep", "--out", good_out], st.sampled_from(
            [[missing], [folder], [str(root / "a-file")], []])),
        "bench": (["bench", "--quick"], st.one_of(
            bad_out(root).map(lambda v: ["--json", v + "/b.json"]), st.just(["--json", folder]),
            UNKNOWN.map(lambda v: [v]))),
        "group": ([], st.one_of(NAME.map(lambda v: ["zz" + v]), UNKNOWN.map(lambda v: [v]))),
    }

    def build(name):
        base, bad = cases[name]
        command, options = (base[:1], _pairs(base[1:])) if base else ([], [])

        def arrange(b):  # the bad option replaces a valid one of the same name (last one wins)
            kept = [p for p in options if p[:1] != b[:1] or not b]
            return st.permutations(kept + [b]).map(
                lambda parts: command + [a for p in parts for a in p])

        return bad.flatmap(arrange)

    missing_value = st.sampled_from([["paper", "--seed"], ["paper", "--no-figures", "--out"],
                                     ["robustness", "--workers"], ["run", scenario, "--out"],
                                     ["sweep", study, "--duration"], ["bench", "--json"]])
    return st.one_of(st.sampled_from(sorted(cases)).flatmap(build), missing_value)


def _pairs(args: list[str]) -> list[list[str]]:
    """Options with their values kept together (so that a permutation keeps them valid)."""
    out, i = [], 0
    while i < len(args):
        if args[i].startswith("--") and i + 1 < len(args) and not args[i + 1].startswith("--"):
            out.append(args[i:i + 2])
            i += 2
        else:
            out.append([args[i]])
            i += 1
    return out


@fuzz(N_ARGUMENT_LISTS)
@given(argument_lists(_ROOT))
def test_bad_argument_lists_are_refused_in_one_line(work_dir, args):
    refused_in_one_line(args)
    _count("argument lists")


def test_the_fuzz_ran_at_least_a_thousand_inputs():
    """Runs last in this module (pytest keeps the file's order): the three fuzz tests above
    together generated at least 1,000 inputs, every one refused in one line."""
    total = sum(COUNTS.values())
    if set(COUNTS) != {"scenario files", "study files", "argument lists"}:
        pytest.skip("the fuzz tests did not all run in this session")
    print(f"\nfuzzed the CLI: {COUNTS} = {total} inputs")
    assert total >= 1000
