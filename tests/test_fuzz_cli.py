"""Fuzz the command line: generated bad scenario files, study files and argument
lists, controller settings of every registered kind, site files (GeoJSON, CSV) and ``[site]``
tables, ``trailersim tune`` files and arguments, run in-process through ``trailersim.cli:main``;
every one must exit with status 2 and print one line, ``trailersim: error: …``, without a
traceback — before any work (the entry points of the work raise if they are reached, so an input
that is accepted fails the test). And the Python door of the gym: ``gymnasium.make`` with one bad
keyword argument raises a one-line error naming it and its value, before the run is prepared.

Every input is bad by construction: one key of a valid file replaced by a value of the wrong
type, an out-of-set name, NaN, an unknown key, or a TOML syntax error; an argument list of valid
options with one bad one (a malformed or out-of-range value, an impossible output path, an
unknown option or command). Deterministic (``derandomize=True``); the numbers of examples and
the time are in docs/robustness.md.
"""

from __future__ import annotations

import atexit
import copy
import csv
import io
import json
import shutil
import tempfile
import tomllib
from pathlib import Path

import pytest
import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import trailersim
import trailersim.batch as study_mod
import trailersim.batch.tuning as tuning_mod
import trailersim.bench.suite as bench_suite
import trailersim.experiments.paper as paper_mod
import trailersim.experiments.robustness as robustness_mod
import trailersim.sim as simulation_mod
from _helpers import leaf_paths
from trailersim.cli import main
from trailersim.files import scenario_to_dict

#: Examples per test (the suite's total is their sum: 3,000 of the older surface, 1,600 of the
#: newer: the gym's keyword arguments through ``gymnasium.make``, the rest through the CLI).
N_SCENARIO_FILES = 1200
N_STUDY_FILES = 600
N_ARGUMENT_LISTS = 1200
N_CONTROLLER_FILES = 400
N_SITE_INPUTS = 450
N_TUNE_ARGUMENTS = 300
N_TUNE_FILES = 150
N_GYM_KWARGS = 300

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
                             (study_mod, "run_study"), (tuning_mod, "run_tuning")):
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

BAD_SECONDS = st.sampled_from(["0", "-1", "x", "", "nan", "inf", "-inf", "1e400", "0.0005",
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


# --------------------------------------------------------------------------------------------
# the newer surface: controller specs by kind, site files, tune, the gym's keyword arguments


def _with_controller(kind: str) -> dict:
    """The paper's scenario running ``kind`` (the passive vehicle for the passive trailer's
    kinds), its ``[controller]`` table holding every setting at its default."""
    from trailersim.control.registry import CONTROLLERS, ControllerSpec

    vehicle = "active" if CONTROLLERS[kind].applies_to(
        trailersim.Scenario.paper().model) else "passive"
    sc = trailersim.Scenario.paper(vehicle=vehicle)
    return scenario_to_dict(sc.replace(controller=ControllerSpec(kind)))


def _kinds_with_settings() -> list[str]:
    from trailersim.control.registry import CONTROLLERS

    return [k for k, e in CONTROLLERS.items() if e.settings is not None]


KIND_SCENARIOS = {k: _with_controller(k) for k in _kinds_with_settings()}


def mutated_controller() -> st.SearchStrategy:
    """A scenario whose ``[controller]`` table has one thing wrong: a setting of its kind
    replaced by a value of the wrong type, NaN or a name outside its set, an unknown key, or an
    unknown kind (with the settings of another)."""
    def one_setting(kind):
        valid = KIND_SCENARIOS[kind]
        keys = sorted((k for k in leaf_paths(valid["controller"]) if k != ("kind",)), key=repr)
        return st.sampled_from(keys).flatmap(lambda key: bad_for(
            _get(valid["controller"], key)).map(
            lambda v: _set(valid, ("controller", *key), v)))

    def unknown(kind):
        return NAME.map(lambda n: _set(KIND_SCENARIOS[kind], ("controller", "zz_" + n), 1))

    def other_kind(kind):
        return bad_for("paper").map(lambda v: _set(KIND_SCENARIOS[kind], ("controller", "kind"),
                                                   v))

    kinds = st.sampled_from(sorted(KIND_SCENARIOS))
    return st.one_of(kinds.flatmap(one_setting), kinds.flatmap(one_setting),
                     kinds.flatmap(unknown), kinds.flatmap(other_kind)).map(tomli_w.dumps)


@pytest.mark.parametrize("kind", sorted(KIND_SCENARIOS))
def test_the_controller_scenarios_of_the_fuzz_are_valid(work_dir, kind):
    path = work_dir / f"valid-{kind}.toml"
    path.write_text(tomli_w.dumps(KIND_SCENARIOS[kind]))
    result = CliRunner().invoke(main, ["run", str(path), "--out", str(work_dir / "cv")])
    assert isinstance(result.exception, WorkStarted), result.output


@fuzz(N_CONTROLLER_FILES)
@given(mutated_controller())
def test_bad_controller_settings_are_refused_in_one_line(work_dir, text):
    path = work_dir / "controller.toml"
    path.write_text(text, encoding="utf-8")
    refused_in_one_line(["run", str(path), "--out", str(work_dir / "out-run")])
    _count("controller settings")


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SITE_DOC = json.loads((EXAMPLES / "site_bay.geojson").read_text(encoding="utf-8"))
SITE_SCENARIO = {**tomllib.loads((EXAMPLES / "site_bay.toml").read_text(encoding="utf-8")),
                 "site": {"geojson": "site.geojson", "margin": 0.02, "on_collision": "continue"}}


def _site_rows(doc: dict) -> list[list[str]]:
    """The site of ``doc`` as the rows of a site CSV (the closing corners left out)."""
    rows = [["name", "kind", "x", "y"]]
    for f in doc["features"]:
        p = f["properties"]
        for x, y in f["geometry"]["coordinates"][0][:-1]:
            rows.append([p["name"], p["kind"], repr(x), repr(y)])
    return rows


SITE_ROWS = _site_rows(SITE_DOC)


def _csv_text(rows) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    return buf.getvalue()


def _geojson_leaves() -> list[tuple]:
    """The places of the GeoJSON whose every value of the wrong type is wrong: the types, the
    kinds, the geometries and each of their coordinates (a feature's name is free text, the
    collection's own ``name`` a foreign member, both ignored here)."""
    return sorted((k for k in leaf_paths(SITE_DOC) if k[:1] == ("features",) and len(k) > 2
                   and k[2] != "properties" or k in (("type",), ("features",))
                   or k[-1] == "kind"), key=repr)


#: Coordinates beyond the site's bound, or not finite (JSON's NaN and Infinity, as Python reads
#: them).
FAR = st.sampled_from([1e7, -1e7, 2e6, 1e300, -1e300, float("inf"), float("-inf"), float("nan")])


def _corner_keys() -> list[tuple]:
    return sorted((k for k in leaf_paths(SITE_DOC)
                   if len(k) == 7 and isinstance(_get(SITE_DOC, k), float)), key=repr)


def _ring_of(i: int) -> tuple:
    return ("features", i, "geometry", "coordinates", 0)


def _bow_tie(doc, i):  # two corners swapped: the edges cross
    ring = _get(doc, _ring_of(i))
    ring = [ring[0], ring[2], ring[1], *ring[3:]]
    return _set(doc, _ring_of(i), ring)


def _two_corners(doc, i):
    ring = _get(doc, _ring_of(i))
    return _set(doc, _ring_of(i), [ring[0], ring[1], ring[0]])


def _same_name(doc, ij):
    i, j = ij
    return _set(doc, ("features", j, "properties", "name"),
                doc["features"][i]["properties"]["name"])


def mutated_geojson() -> st.SearchStrategy:
    """Bytes of a GeoJSON site with exactly one thing wrong."""
    n = len(SITE_DOC["features"])
    feature = st.integers(0, n - 1)
    changed = st.sampled_from(_geojson_leaves()).flatmap(
        lambda key: bad_for(_get(SITE_DOC, key)).map(lambda v: _set(SITE_DOC, key, v)))
    far = st.tuples(st.sampled_from(_corner_keys()), FAR).map(
        lambda t: _set(SITE_DOC, t[0], t[1]))
    shapes = st.one_of(feature.map(lambda i: _bow_tie(SITE_DOC, i)),
                       feature.map(lambda i: _two_corners(SITE_DOC, i)),
                       st.tuples(feature, feature).filter(lambda t: t[0] != t[1]).map(
                           lambda t: _same_name(SITE_DOC, t)),
                       st.tuples(feature, st.sampled_from([1, "", "x" * 201, None, [1]])).map(
                           lambda t: _set(SITE_DOC, ("features", t[0], "properties", "name"),
                                          t[1])))
    text = json.dumps(SITE_DOC)
    damaged = st.one_of(
        st.integers(0, len(text) - 2).map(lambda k: text[:k].encode()),  # cut short
        st.sampled_from(["}", "]", ",", "x", "{}"]).map(lambda s: (text + s).encode()),
        st.integers(0, len(text)).map(lambda k: text[:k].encode() + b"\xff" + text[k:].encode()),
        st.sampled_from([b"", b"null", b"[]", b"3", b'"FeatureCollection"']))
    docs = st.one_of(changed, changed, far, shapes).map(
        lambda d: json.dumps(d, allow_nan=True).encode())
    return st.one_of(docs, docs, damaged)


def _csv_cell(rows, ij, value):
    rows = copy.deepcopy(rows)
    i, j = ij
    rows[i][j] = value
    return rows


def mutated_site_csv() -> st.SearchStrategy:
    """Bytes of a site CSV with exactly one thing wrong."""
    body = st.integers(1, len(SITE_ROWS) - 1)
    number = st.tuples(body, st.sampled_from([2, 3]))
    not_a_number = st.sampled_from(["", "x", "1,5", "nan", "inf", "-inf", "1e7", "-2e6",
                                    "1e400", "0x10", "true"])
    cells = st.one_of(
        st.tuples(number, not_a_number).map(lambda t: _csv_cell(SITE_ROWS, t[0], t[1])),
        st.tuples(body, WORD.map(lambda w: "zz" + w)).map(
            lambda t: _csv_cell(SITE_ROWS, (t[0], 1), t[1])),  # a kind outside the set
        st.tuples(body, st.sampled_from(["wall", "rack", "keep_out"])).filter(
            lambda t: SITE_ROWS[t[0]][1] != t[1]
            and sum(r[0] == SITE_ROWS[t[0]][0] for r in SITE_ROWS) > 1).map(
            lambda t: _csv_cell(SITE_ROWS, (t[0], 1), t[1])),  # two kinds for one obstacle
        st.tuples(st.integers(0, 3), WORD.map(lambda w: "zz" + w)).map(
            lambda t: _csv_cell(SITE_ROWS, (0, t[0]), t[1])),  # a header without a column
        st.tuples(body, st.integers(0, 3)).map(  # a row short of a cell
            lambda t: [r if i != t[0] else r[:t[1]] + r[t[1] + 1:]
                       for i, r in enumerate(SITE_ROWS)]),
        body.filter(lambda i: SITE_ROWS[i][0] != SITE_ROWS[-1][0]).map(  # not consecutive
            lambda i: SITE_ROWS[:1] + [r for k, r in enumerate(SITE_ROWS[1:], 1) if k != i]
            + [SITE_ROWS[i]]),
    )
    names = sorted({r[0] for r in SITE_ROWS[1:]})
    shapes = st.one_of(
        st.sampled_from(names).map(  # two corners left
            lambda n: [r for r in SITE_ROWS if r[0] != n]
            + [r for r in SITE_ROWS if r[0] == n][:2]),
        st.sampled_from(names).map(  # two corners swapped: the edges cross
            lambda n: [r for r in SITE_ROWS if r[0] != n] + [
                [r for r in SITE_ROWS if r[0] == n][k] for k in (0, 2, 1, 3)]))
    text = _csv_text(SITE_ROWS)
    damaged = st.one_of(
        st.integers(0, len(text)).map(lambda k: text[:k].encode() + b"\xff" + text[k:].encode()),
        st.sampled_from([b"", b"\n\n", b"# a comment only\n", b"x,y\n1,2\n"]))
    return st.one_of(st.one_of(cells, shapes).map(lambda rows: _csv_text(rows).encode()),
                     damaged)


def mutated_site_table() -> st.SearchStrategy:
    """The scenario's ``[site]`` table with one thing wrong (its GeoJSON file valid)."""
    site = SITE_SCENARIO["site"]
    changed = st.sampled_from(["margin", "on_collision", "geojson"]).flatmap(
        lambda key: bad_for(site[key]).map(lambda v: _set(SITE_SCENARIO, ("site", key), v)))
    files = st.sampled_from(["no-such.geojson", "a-folder", "a-file", "site.txt", "site",
                             "", "site.geojson/x", "nul\x00.geojson"]).map(
        lambda v: _set(SITE_SCENARIO, ("site", "geojson"), v))
    csv_file = st.sampled_from(["no-such.csv", "site.geojson", "a-folder"]).map(
        lambda v: {**SITE_SCENARIO, "site": {**site, "csv": v}})
    margins = st.sampled_from([-0.01, 100.5, 1e300]).map(
        lambda v: _set(SITE_SCENARIO, ("site", "margin"), v))
    unknown = NAME.map(lambda n: _set(SITE_SCENARIO, ("site", "zz_" + n), 1))
    obstacle = {"name": "column", "kind": "wall", "polygon": [[9.0, 9.0], [9.2, 9.0], [9.2, 9.2]]}
    inline = st.one_of(
        st.sampled_from(["kind", "polygon"]).flatmap(lambda key: st.tuples(
            st.just(key), bad_for(obstacle[key]))),
        st.tuples(st.just("name"), st.sampled_from([1, "", "x" * 201, True, [1]]))).map(
        lambda t: {**SITE_SCENARIO, "site": {**site, "obstacles": [{**obstacle, t[0]: t[1]}]}})
    return st.one_of(changed, files, csv_file, margins, unknown, inline).map(tomli_w.dumps)


def _run_site(work_dir, scenario: dict | str, name: str, data: bytes) -> None:
    (work_dir / name).write_bytes(data)
    path = work_dir / "site-scenario.toml"
    path.write_text(scenario if isinstance(scenario, str) else tomli_w.dumps(scenario),
                    encoding="utf-8")
    refused_in_one_line(["run", str(path), "--out", str(work_dir / "out-run")])


def test_the_site_files_of_the_fuzz_are_valid(work_dir):
    """The unmutated GeoJSON and CSV sites (and the scenario naming them) are accepted."""
    for name, data in (("site.geojson", json.dumps(SITE_DOC).encode()),
                       ("site.csv", _csv_text(SITE_ROWS).encode())):
        (work_dir / name).write_bytes(data)
        scenario = {**SITE_SCENARIO, "site": {"margin": 0.02, name.split(".")[1]: name}}
        path = work_dir / "valid-site.toml"
        path.write_text(tomli_w.dumps(scenario))
        result = CliRunner().invoke(main, ["run", str(path), "--out", str(work_dir / "sv")])
        assert isinstance(result.exception, WorkStarted), result.output


@fuzz(N_SITE_INPUTS)
@given(st.one_of(mutated_geojson().map(lambda b: ("geojson", b)),
                 mutated_geojson().map(lambda b: ("geojson", b)),
                 mutated_site_csv().map(lambda b: ("csv", b)),
                 mutated_site_table().map(lambda t: ("table", t))))
def test_bad_site_inputs_are_refused_in_one_line(work_dir, case):
    what, data = case
    if what == "table":
        _run_site(work_dir, data, "site.geojson", json.dumps(SITE_DOC).encode())
    else:
        scenario = {**SITE_SCENARIO, "site": {"margin": 0.02, what: f"site.{what}"}}
        _run_site(work_dir, scenario, f"site.{what}", data)
    _count("site inputs")


def _tune_files(root: Path) -> dict[str, Path]:
    """Files ``trailersim tune`` must refuse whatever its options: a kind without a search space,
    a study of more runs than a trial may hold."""
    no_space = {**PAPER, "controller": {"kind": "nmpc"}}
    (root / "tune-nmpc.toml").write_text(tomli_w.dumps(no_space))
    big = {**STUDY, "sweep": {"mode": "grid", "axis": [
        {"field": "seed", "low": 0, "high": 1000, "integer": True}]}}
    (root / "tune-big-study.toml").write_text(tomli_w.dumps(big))
    (root / "other-run").mkdir(exist_ok=True)
    (root / "other-run" / "metrics.json").write_text("{}")
    (root / "other-tune").mkdir(exist_ok=True)
    (root / "other-tune" / ".trailersim-tune.json").write_text('{"study_name": "another"}')
    return {"nmpc": root / "tune-nmpc.toml", "big": root / "tune-big-study.toml",
            "other-run": root / "other-run", "other-tune": root / "other-tune"}


def tune_argument_lists(root: Path) -> st.SearchStrategy:
    """``trailersim tune`` with its valid options in any order and one bad one, or a file it
    must refuse."""
    files = _tune_files(root)
    scenario = str(EXAMPLES / "dob.toml")
    options = [["--trials", "3"], ["--out", str(root / "good-tune")], ["--index", "ef+er"],
               ["--seed", "1"], ["--duration", "2"], ["--max-torque", "6.5"],
               ["--storage", f"sqlite:///{root / 'good-tune.db'}"], ["--study-name", "fz"],
               ["--controller", "dob"]]
    bad = st.one_of(
        st.sampled_from(["0", "-3", "x", "1.5", "", "10001", "1e3"]).map(lambda v: ["--trials", v]),
        st.sampled_from(["study.db", "sqlite://", "sqlite:///:memory:", "sqlite+pysqlite://",
                         "sqlite:///x.db?mode=memory", "", "sqlite:/"]).map(
            lambda v: ["--storage", v]),
        st.sampled_from(["", "   ", "x" * 201]).map(lambda v: ["--study-name", v]),
        st.one_of(NAME.map(lambda v: "zz" + v),
                  st.sampled_from(["", "nmpc", "corridor", "nmpc_corridor", "hitch_cascade",
                                   "Paper", "dob "])).map(lambda v: ["--controller", v]),
        st.one_of(NAME.map(lambda v: "zz" + v),
                  st.sampled_from(["", "ef+ef", "ef+", "+", "EF", "ef er", "iae.ef",
                                   "ef+er+zz"])).map(lambda v: ["--index", v]),
        st.sampled_from(["0", "-1", "nan", "inf", "-inf", "x", "", "1e400", "0x10"]).map(
            lambda v: ["--max-torque", v]),
        st.sampled_from(["-1", "x", "1.5", "", str(2**31), "nan"]).map(lambda v: ["--seed", v]),
        st.sampled_from(["0", "-1", "x", "", "-inf", "nan", "inf", "1e300", "0.0005"]).map(
            lambda v: ["--duration", v]),
        st.one_of(bad_out(root), st.sampled_from([str(files["other-run"]),
                                                  str(files["other-tune"])])).map(
            lambda v: ["--out", v]),
        UNKNOWN.map(lambda v: [v]), st.just(["second.toml"]))
    kept = lambda b: [p for p in options if p[0] != b[0]]  # noqa: E731
    with_option = bad.flatmap(lambda b: st.permutations(kept(b) + [b]).map(
        lambda parts: ["tune", scenario] + [a for p in parts for a in p]))
    bad_file = st.sampled_from([str(files["nmpc"]), str(files["big"]), str(root / "a-file"),
                                str(root / "a-folder"), str(root / "no-such-file.toml"),
                                "nul\x00.toml"]).flatmap(
        lambda f: st.permutations(options[:2]).map(
            lambda parts: ["tune", f] + [a for p in parts for a in p]))
    missing = st.sampled_from([["tune"], ["tune", scenario], ["tune", scenario, "--trials"],
                               ["tune", scenario, "--trials", "3", "--index"],
                               ["tune", "--trials", "3"]])
    return st.one_of(with_option, with_option, with_option, bad_file, missing)


def test_the_tune_command_of_the_fuzz_is_valid(work_dir):
    """The unmutated tune command, every option given, is accepted (and reaches the tuning)."""
    args = ["tune", str(EXAMPLES / "dob.toml"), "--trials", "3", "--out",
            str(work_dir / "valid-tune"), "--index", "ef+er", "--seed", "1", "--duration", "2",
            "--max-torque", "6.5", "--storage", f"sqlite:///{work_dir / 'valid-tune.db'}",
            "--study-name", "fz", "--controller", "dob"]
    result = CliRunner().invoke(main, args)
    assert isinstance(result.exception, WorkStarted), result.output


@fuzz(N_TUNE_ARGUMENTS)
@given(tune_argument_lists(_ROOT))
def test_bad_tune_arguments_are_refused_in_one_line(work_dir, args):
    refused_in_one_line(args)
    _count("tune arguments")


@fuzz(N_TUNE_FILES)
@given(st.one_of(mutated(KIND_SCENARIOS["dob"]), mutated_study()))
def test_bad_tune_files_are_refused_in_one_line(work_dir, text):
    """The scenario (running the observer's kind, whose gains have a search space) or study file
    of ``tune`` with one thing wrong."""
    path = work_dir / "tune.toml"
    path.write_text(text, encoding="utf-8")
    refused_in_one_line(["tune", str(path), "--trials", "2", "--out", str(work_dir / "out-tune")])
    _count("tune files")


# --------------------------------------------------------------------------------------------
# the gym's keyword arguments (the Python door: a one-line exception, before the run is prepared)

_NUMBER_BAD = [float("nan"), float("inf"), float("-inf"), "x", "1", True, None, [1.0], {"a": 1}]
_VECTOR_BAD = ["x", True, 1.0, [1.0, 1.0], [0.0, 1.0, 1.0], [-1.0, 1.0, 1.0],
               [1.0, 1.0, float("nan")], [1.0, float("inf"), 1.0], ["1", "1", "1"],
               [[1.0, 1.0, 1.0]], {"a": 1}, [True, True, True]]
GYM_BAD = {
    "action": ["zz", "", "Velocity", 1, None, ["velocity"]],
    "action_period": [0, -0.1, 0.1005, 0.0999, "0.1", True, float("nan"), float("inf"), None,
                      [0.1]],
    "duration": [0, -1.0, "x", float("nan"), float("inf"), 1e300, True, [1.0]],
    "initial_noise": [-1.0, "0.1", True, float("nan"), float("inf"), [0.1, 0.1], "x", {"a": 1},
                      [[0.1] * 4] * 2, [0.1, 0.1, 0.1, -0.1], [False] * 4],
    "randomize_seed": ["no", "True", 1, 0, None, 0.5, [True]],
    "engine": ["zz", "", "Fast", 1, None, ["auto"]],
    "velocity_bounds": _VECTOR_BAD,
    "torque_bounds": _VECTOR_BAD,
    "failure_penalty": _NUMBER_BAD,
    "render_mode": ["zz", "", "rgb", "RGB_ARRAY"],
    "scenario": [1, 1.5, True, ["x"], "no-such.toml"],
}
GYM_TASK_BAD = {
    "trailersim/Tracking-v0": {"effort_weight": [-1.0, *_NUMBER_BAD]},
    "trailersim/Docking-v0": {
        "reward_weights": ["x", True, [1.0, 1.0], [1.0, 1.0, 1.0, float("nan")],
                           [-1.0, 1.0, 1.0, 1.0], ["1", "1", "1", "1"], {"a": 1}],
        "reward_power": [0, -1.0, 3.0, *_NUMBER_BAD],
        "goal_tolerance": ["x", True, [0.05], [0.0, 0.1], [float("nan"), 0.1], [-0.05, 0.1],
                           ["0.05", "0.1"]],
        "divergence_bound": [0, -1.0, *_NUMBER_BAD]},
}


class Prepared(AssertionError):
    """The environment prepared its run: the keyword arguments were accepted, or checked late."""


def gym_kwargs() -> st.SearchStrategy:
    """An environment id and keyword arguments of ``gymnasium.make`` with one bad one: a value
    of the wrong type, size or range, or an unknown keyword; the others valid, in any number."""
    good = {"action": "torque", "action_period": 0.2, "duration": 2.0, "initial_noise": 0.0,
            "randomize_seed": False, "engine": "reference", "failure_penalty": 5.0}

    def for_env(env_id):
        table = {**GYM_BAD, **GYM_TASK_BAD[env_id]}
        bad = st.one_of(st.sampled_from(sorted(table)).flatmap(
            lambda k: st.sampled_from(table[k]).map(lambda v: (k, v))),
            NAME.map(lambda n: ("zz_" + n, 1)))
        others = st.sets(st.sampled_from(sorted(good)), max_size=3)
        return st.tuples(bad, others).map(lambda t: (env_id, t[0], {
            **{k: good[k] for k in sorted(t[1]) if k != t[0][0]}, t[0][0]: t[0][1]}))

    return st.sampled_from(sorted(GYM_TASK_BAD)).flatmap(for_env)


@pytest.fixture(scope="module")
def unprepared():
    """``trailersim.gym`` with the run's preparation (the reference, the plant) forbidden."""
    gymnasium = pytest.importorskip("gymnasium")
    import trailersim.gym.core as core

    def forbidden(*a, **k):
        raise Prepared("the run was prepared: the keyword arguments were not refused up front")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(core, "prepare", forbidden)
        yield gymnasium


def test_the_gym_kwargs_of_the_fuzz_are_valid(unprepared):
    for env_id in sorted(GYM_TASK_BAD):
        with pytest.raises(Prepared):
            unprepared.make(env_id, action="torque", action_period=0.2, duration=2.0,
                            initial_noise=0.0, randomize_seed=False, engine="reference",
                            failure_penalty=5.0, velocity_bounds=[1.0, 1.0, 1.0],
                            torque_bounds=[1.0, 1.0, 1.0], render_mode="rgb_array")


@fuzz(N_GYM_KWARGS)
@given(gym_kwargs())
@pytest.mark.filterwarnings("ignore:.*render_mode")  # gymnasium's word on a bad render_mode
def test_bad_gym_kwargs_are_refused_in_one_line_naming_the_field(unprepared, case):
    from trailersim.errors import TrailersimError

    env_id, (key, value), kwargs = case
    try:
        unprepared.make(env_id, **kwargs)
    except Prepared:
        raise AssertionError(f"{env_id} {key} = {value!r}: prepared before it was refused"
                             ) from None
    except (TrailersimError, TypeError) as exc:
        message = str(exc)
        assert isinstance(exc, TrailersimError) or key.startswith("zz_"), (key, value, exc)
        assert "\n" not in message, (key, value, message)
        assert key in message or (key == "scenario" and str(value) in message), (key, value,
                                                                                  message)
        assert repr(value) in message or (key == "scenario" and str(value) in message), (
            key, value, message)
    else:
        raise AssertionError(f"{env_id} {key} = {value!r}: accepted")
    _count("gym keyword arguments")


def test_the_fuzz_ran_at_least_a_thousand_inputs():
    """Runs last in this module (pytest keeps the file's order): the fuzz tests above together
    generated at least 1,000 inputs of the older surface and 1,000 of the newer through the
    command line (besides the gym's keyword arguments), every one refused in one line."""
    older = {"scenario files", "study files", "argument lists"}
    newer = {"controller settings", "site inputs", "tune arguments", "tune files"}
    if set(COUNTS) != older | newer | {"gym keyword arguments"}:
        pytest.skip("the fuzz tests did not all run in this session")
    print(f"\nfuzzed the CLI and the gym: {COUNTS} = {sum(COUNTS.values())} inputs")
    assert sum(COUNTS[k] for k in older) >= 1000
    assert sum(COUNTS[k] for k in newer) >= 1000
