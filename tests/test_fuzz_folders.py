"""Fuzz the commands that read an output folder back (``animate``, ``report``, ``export``) with
damaged folders, and those commands and ``compare`` with bad arguments, through the CLI entry.

Damaged folders: a copy of a run, the paper's experiment, a train's run or a study, one of whose
files is cut short, has a byte changed or one inserted, is deleted or replaced by a folder. A
file the command reads (the metrics, the scenario, the time series; for the report also the
figures, the animation and a study's tables) so damaged is refused in one line naming it, exit
status 2, and nothing in the folder changes. Any other damage (the manifest, the lock, a file
the command does not read, a deleted figure) gives the result of the undamaged folder: the same
animation frames' data, the same CommonRoad file, the same report page.

Bad arguments: valid options and one bad one, refused in one line before any work (the entry
points of the work raise if they are reached). Deterministic (``derandomize=True``); the numbers
of examples are in docs/robustness.md.
"""

from __future__ import annotations

import functools
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trailersim.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
MANIFEST = ".trailersim-files.json"

#: Examples per test (their sum, through the CLI entry, is checked last).
N_DAMAGED_FOLDERS = 150
N_VIEW_ARGUMENTS = 200
N_COMPARE_ARGUMENTS = 150

COUNTS: dict[str, int] = {}


def fuzz(n: int):
    return settings(derandomize=True, max_examples=n, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture])


class WorkStarted(AssertionError):
    """An expensive entry point was reached: the input was accepted, or checked too late."""


def _one_line(result, args) -> str:
    assert not isinstance(result.exception, WorkStarted), (args, result.output)
    assert result.exit_code == 2, (args, result.exit_code, result.output, result.exception)
    assert isinstance(result.exception, SystemExit), (args, result.exception)
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("trailersim: error: "), (args, lines)
    assert "Traceback" not in result.output
    return lines[0]


# --------------------------------------------------------------------------------------------
# the folders


@pytest.fixture(scope="module")
def folders(view_folders, tmp_path_factory):
    """The session's run, paper and study folders (with figures, animation and report), and a
    train's run."""
    train = tmp_path_factory.mktemp("fuzz-train") / "train"
    res = CliRunner().invoke(main, ["run", str(EXAMPLES / "tugger_train.toml"), "--out",
                                    str(train), "--duration", "0.5", "--no-figures"])
    assert res.exit_code == 0, res.output
    return {**view_folders, "train": train}


#: The commands of each kind of folder (export writes a tractor and one trailer: not a train).
COMMANDS = {"run": ("animate", "report", "export"), "paper": ("animate", "report", "export"),
            "train": ("animate", "report"), "study": ("report",)}
PAIRS = [(kind, c) for kind in sorted(COMMANDS) for c in COMMANDS[kind]]


def _args(command: str, folder: Path, out: Path) -> list[str]:
    return {"animate": ["animate", str(folder), "--fps", "2", "--out", str(out / "a.mp4")],
            "report": ["report", str(folder), "--no-animation"],
            "export": ["export", str(folder), "--format", "commonroad", "--rate", "1", "--out",
                       str(out / "c.xml")]}[command]


def _capture(mp) -> dict:
    """The animation's frames are not drawn (the tracks handed to the renderer are kept), and
    the report's plotly figures are left out: what is compared is what was read."""
    import plotly.subplots

    import trailersim.output.html_report as html_report
    import trailersim.plotting.animation as animation

    kept = {}

    def render(tracks, mp4, gif=None, fps=10.0):
        kept["tracks"] = [(tr.name, tr.t, tr.q, tr.ref, tr.d) for tr in tracks]
        return [Path(mp4)]

    class Figure:
        def add_trace(self, *a, **k):
            pass

        def update_layout(self, *a, **k):
            pass

        def to_html(self, *a, **k):
            return ""

    mp.setattr(animation, "render", render)
    mp.setattr(html_report, "_series_figure", lambda f: "")
    mp.setattr(html_report, "_trajectory_figure", lambda f: "")
    mp.setattr(plotly.subplots, "make_subplots", lambda *a, **k: Figure())
    return kept


@pytest.fixture
def captured(monkeypatch):
    return _capture(monkeypatch)


def _outcome(command: str, folder: Path, out: Path, kept: dict):
    """What the command made of the folder: the tracks, the XML (its date left out), or the
    page (its time of writing left out)."""
    if command == "animate":
        return kept.pop("tracks")
    if command == "export":
        return re.sub(rb'date="[^"]*"', b"", (out / "c.xml").read_bytes())
    return re.sub(r"report written [^.]*\.", "", (folder / "report.html").read_text())


def _same(a, b) -> bool:
    if isinstance(a, list):
        return len(a) == len(b) and all(
            x[0] == y[0] and all(np.array_equal(u, v) for u, v in zip(x[1:], y[1:]))
            for x, y in zip(a, b))
    return a == b


def _stamps(folder: Path) -> dict:
    """What changes when a file is written (atomically: a new inode; in place: its time, its
    size), by name; None for a folder."""
    out = {}
    for p in folder.iterdir():
        st_ = p.lstat()
        out[p.name] = None if p.is_dir() else (st_.st_ino, st_.st_mtime_ns, st_.st_size)
    return out


def _restore(folder: Path, files: dict, stamps: dict) -> None:
    """Put back the files of ``files`` (name: content) whose stamp is not the one in
    ``stamps`` (updated), and remove any other."""
    now = _stamps(folder)
    for name in now.keys() - files.keys():
        p = folder / name
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    for name, data in files.items():
        if now.get(name) != stamps.get(name) or name not in now:
            p = folder / name
            if p.is_dir():
                p.rmdir()
            p.write_bytes(data)
            stamps[name] = _stamps(folder)[name]


@pytest.fixture(scope="module")
def copies(folders, tmp_path_factory):
    """``{kind: (folder, out, its files, {command: outcome})}``: a copy of every folder (its
    report rewritten without the plotly figures: a smaller page), and what each command makes
    of it undamaged."""
    root = tmp_path_factory.mktemp("fuzz-folders")
    made = {}
    with pytest.MonkeyPatch.context() as mp:
        kept = _capture(mp)
        for kind, commands in COMMANDS.items():
            folder, out = root / kind, root / f"{kind}-out"
            shutil.copytree(folders[kind], folder)
            out.mkdir()
            outcomes = {}
            for command in sorted(commands, key=lambda c: c != "report"):  # the page first
                res = CliRunner().invoke(main, _args(command, folder, out))
                assert res.exit_code == 0, res.output
                outcomes[command] = _outcome(command, folder, out, kept)
            files = {p.name: p.read_bytes() for p in folder.iterdir()}
            made[kind] = (folder, out, files, outcomes, _stamps(folder))
    return made


@functools.cache
def damage(size: int) -> st.SearchStrategy:
    """How a file of ``size`` bytes is damaged (every one changes it)."""
    ways = [st.just(("delete", None)), st.just(("folder", None)),
            st.sampled_from([b"\x00", b"\xff", b",", b"\n", b"-", b"9", b".", b"e", b'"', b"}",
                             b"]", b"#", b" "]).flatmap(
                lambda b: st.integers(0, size).map(lambda k: ("insert", (k, b))))]
    if size:
        ways += [st.integers(0, size - 1).map(lambda k: ("cut", k))] * 2
        ways += [st.tuples(st.integers(0, size - 1), st.integers(1, 255)).map(
            lambda t: ("flip", t))] * 3
    return st.one_of(ways)


@functools.cache
def _names(names: tuple) -> st.SearchStrategy:
    return st.sampled_from(names)


def _apply(path: Path, how: str, arg) -> None:
    data = path.read_bytes()
    if how in ("delete", "folder"):
        path.unlink()
        if how == "folder":
            path.mkdir()
    elif how == "cut":
        path.write_bytes(data[:arg])
    elif how == "flip":
        k, x = arg
        path.write_bytes(data[:k] + bytes([data[k] ^ x]) + data[k + 1:])
    else:
        k, b = arg
        path.write_bytes(data[:k] + b + data[k:])


def _expected(kind: str, command: str, name: str, how: str) -> str:
    """"refused" (naming the file), "same" (the undamaged folder's outcome), "done" (exit 0: a
    deleted figure, table or animation the report does without) or "either" (the manifest: the
    same outcome, or a refusal naming it)."""
    if name == MANIFEST:
        return "either"
    if name in ("metrics.json", "scenario.toml") or name.startswith("timeseries_") or (
            kind == "study" and name == "summary.csv"):
        return "refused"
    if command != "report":
        return "same"
    if name == "report.html":  # written, not read: a folder in its place is refused
        return "refused" if how == "folder" else "same"
    read = name.endswith(".png") or name == "animation.mp4" or (
        kind == "study" and name in ("results.csv", "study.toml"))
    if not read:
        return "same"
    # (a folder in place of a file the report looks for by name is a file it does not find)
    gone = how == "delete" or (how == "folder" and not name.endswith(".png"))
    return "done" if gone else "refused"


@fuzz(N_DAMAGED_FOLDERS)
@given(data=st.data())
def test_a_damaged_folder_is_refused_in_one_line_or_read_as_written(copies, captured, data):
    kind, command = data.draw(_names(tuple(PAIRS)), label="folder, command")
    folder, out, files, outcomes, stamps = copies[kind]
    _restore(folder, files, stamps)
    _restore(out, {}, {})
    name = data.draw(_names(tuple(sorted(files))), label="file")
    how, arg = data.draw(damage(len(files[name])), label="damage")
    reference = outcomes[command]
    _apply(folder / name, how, arg)
    before = _stamps(folder)
    args = _args(command, folder, out)
    result = CliRunner().invoke(main, args)
    expected = _expected(kind, command, name, how)
    case = (kind, command, name, how, arg)
    if result.exit_code == 2 and expected == "either":
        assert MANIFEST in _one_line(result, args), case
    elif expected == "refused":
        line = _one_line(result, args)
        assert name in line, (case, line)
    else:
        assert result.exit_code == 0, (case, result.output, result.exception)
        assert "Traceback" not in result.output
        if expected in ("same", "either"):
            assert _same(_outcome(command, folder, out, captured), reference), case
    if result.exit_code != 0 or command != "report":  # (the report adds its page)
        assert _stamps(folder) == before, case
        if result.exit_code != 0:
            assert not list(out.iterdir()), case
    COUNTS["damaged folders"] = COUNTS.get("damaged folders", 0) + 1


# --------------------------------------------------------------------------------------------
# bad arguments of animate, report, export and compare: refused before any work


@pytest.fixture
def no_work(monkeypatch):
    """The work of the four commands raises if it is reached (the reading of a folder is no
    work: it comes first)."""
    import trailersim.bridges.commonroad as commonroad
    import trailersim.experiments.comparison as comparison
    import trailersim.output.html_report as html_report
    import trailersim.plotting.animation as animation

    def forbidden(*a, **k):
        raise WorkStarted("the work started: the input was not refused up front")

    for module, name in ((animation, "render"), (html_report, "build_report"),
                         (commonroad, "export_commonroad"),
                         (comparison, "compare_controllers")):
        monkeypatch.setattr(module, name, forbidden)


@pytest.fixture(scope="module")
def places(folders, tmp_path_factory):
    """Paths the arguments name: the folders, a file, an empty folder, a folder of other
    files, a run folder whose report.html is a folder."""
    root = tmp_path_factory.mktemp("fuzz-arguments")
    (root / "a-file").write_text("x")
    (root / "empty").mkdir()
    (root / "other").mkdir()
    (root / "other" / "notes.txt").write_text("mine")
    (root / "metrics-only").mkdir()
    (root / "metrics-only" / "metrics.json").write_text("{}")
    blocked = root / "blocked"
    shutil.copytree(folders["run"], blocked)
    (blocked / "report.html").unlink()
    (blocked / "report.html").mkdir()
    places = {"root": root, **folders, "blocked": blocked}
    # (built once: a strategy built anew for every example costs more than the example)
    return {**places, "view": view_arguments(places), "compare": compare_arguments(places)}


_BAD_OUT = ["/proc/trailersim-fuzz/x.{ext}", "/sys/trailersim-fuzz.{ext}", "{root}/a-file/x.{ext}",
            "{root}/nul\x00.{ext}", "{root}/empty"]
UNKNOWN = st.text(alphabet="abcdefghijklmnopqrstuvwxyz-", min_size=1, max_size=10).map(
    lambda s: "--zz" + s)


def _bad_folder(p: dict) -> st.SearchStrategy:
    root = p["root"]
    return st.sampled_from([str(root / "no-such"), str(root / "a-file"), str(root / "empty"),
                            str(root / "other"), str(root / "metrics-only"), "nul\x00", ""])


def _with_one_bad(command: list[str], options: list[list[str]], bad: st.SearchStrategy):
    """``command`` with ``options`` in any order, the one of the bad option's name replaced."""
    def arrange(b):
        kept = [o for o in options if o[:1] != b[:1] or not b[0].startswith("--")]
        return st.permutations(kept + [b]).map(lambda parts: command + [a for p in parts
                                                                         for a in p])
    return bad.flatmap(arrange)


def view_arguments(p: dict) -> st.SearchStrategy:
    root, run = p["root"], str(p["run"])
    out = lambda ext: [s.format(root=root, ext=ext) for s in _BAD_OUT]  # noqa: E731
    animate = _with_one_bad(["animate", run], [["--fps", "2"], ["--out", f"{root}/a.mp4"]],
                            st.one_of(
        st.sampled_from(["0", "-1", "x", "", "nan", "inf", "-inf", "1e-300", "0.05", "61",
                         "1e400", "0x10"]).map(lambda v: ["--fps", v]),
        st.sampled_from(out("mp4") + [f"{root}/a.txt", f"{root}/a", f"{root}/a.mp4/"]).map(
            lambda v: ["--out", v]),
        UNKNOWN.map(lambda v: [v]), st.just(["second-folder"])))
    animate_dir = _bad_folder(p).map(lambda d: ["animate", d, "--fps", "2"])
    export = _with_one_bad(["export", run], [["--format", "commonroad"], ["--rate", "1"],
                                             ["--out", f"{root}/c.xml"]], st.one_of(
        st.sampled_from(["", "CommonRoad", "xml", "zz", "commonroad,xml"]).map(
            lambda v: ["--format", v]),
        st.sampled_from(["0", "-1", "x", "", "nan", "inf", "1e-300", "0.05", "101", "1e400"]
                        ).map(lambda v: ["--rate", v]),
        st.sampled_from(out("xml") + [f"{root}/empty"]).map(lambda v: ["--out", v]),
        UNKNOWN.map(lambda v: [v]), st.just(["second-folder"])))
    export_dir = st.one_of(_bad_folder(p), st.sampled_from([str(p["study"]), str(p["train"])])
                           ).map(lambda d: ["export", d, "--format", "commonroad"])
    no_format = st.just(["export", run, "--rate", "1"])
    report = st.one_of(
        _bad_folder(p).map(lambda d: ["report", d]),
        st.just(["report", str(p["blocked"]), "--no-animation"]),
        st.tuples(UNKNOWN, st.booleans()).map(
            lambda t: ["report", run, t[0]] if t[1] else ["report", t[0], run]),
        st.just(["report", run, "second-folder"]), st.just(["report"]))
    return st.one_of(animate, animate, animate_dir, export, export, export_dir, no_format,
                     report)


def test_the_view_arguments_of_the_fuzz_are_valid(places, no_work):
    """The unmutated commands reach their work: the bad option is what is refused."""
    root, run = places["root"], str(places["run"])
    for args in (["animate", run, "--fps", "2", "--out", f"{root}/a.mp4"],
                 ["export", run, "--format", "commonroad", "--rate", "1", "--out",
                  f"{root}/c.xml"], ["report", run]):
        result = CliRunner().invoke(main, args)
        assert isinstance(result.exception, WorkStarted), (args, result.output)


@fuzz(N_VIEW_ARGUMENTS)
@given(data=st.data())
def test_bad_animate_export_report_arguments_are_refused_in_one_line(places, no_work, data):
    args = data.draw(places["view"], label="arguments")
    _one_line(CliRunner().invoke(main, args), args)
    COUNTS["view arguments"] = COUNTS.get("view arguments", 0) + 1


def compare_arguments(p: dict) -> st.SearchStrategy:
    root = p["root"]
    scenario = str(EXAMPLES / "paper.toml")
    options = [["--out", f"{root}/cmp"], ["--controllers", "paper,dob"], ["--duration", "1"],
               ["--no-figures"]]
    kinds = st.one_of(
        st.sampled_from(["zz", "", ",", "paper,paper", "hitch_cascade", "Paper", "paper;dob",
                         "paper,zz", "dob,,dob", "paper dob"]),
        st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=8).map(
            lambda s: "paper,zz" + s))
    bad = st.one_of(
        kinds.map(lambda v: ["--controllers", v]),
        st.sampled_from(["0", "-1", "x", "", "nan", "inf", "-inf", "1e300", "0.0005", "1e-300",
                         "1e400"]).map(lambda v: ["--duration", v]),
        st.sampled_from([s.format(root=root, ext="d") for s in _BAD_OUT[:4]]
                        + [f"{root}/other"]).map(lambda v: ["--out", v]),
        UNKNOWN.map(lambda v: [v]), st.just(["second.toml"]))
    with_option = _with_one_bad(["compare", scenario], options, bad)
    files = _compare_files(root)
    bad_file = st.sampled_from([*files, str(root / "a-file"), str(root / "empty"),
                                str(root / "no-such.toml"), "nul\x00.toml"]).map(
        lambda f: ["compare", f, "--out", f"{root}/cmp", "--duration", "1"])
    return st.one_of(with_option, with_option, with_option, bad_file)


def _compare_files(root: Path) -> list[str]:
    """Scenario files compare refuses: a kind outside the registry, a kind with a bad setting
    or one not made for the vehicle, with the kinds to run given; a train with only kinds for
    one trailer."""
    import tomllib

    import tomli_w

    paper = tomllib.loads((EXAMPLES / "paper.toml").read_text())
    train = str(EXAMPLES / "tugger_train.toml")
    cases = {"cmp-zz.toml": {**paper, "controller": {"kind": "zz"}},
             "cmp-setting.toml": {**paper, "controller": {"kind": "dob", "bandwidth": "x"}},
             "cmp-unknown.toml": {**paper, "controller": {"kind": "paper", "zz": 1}}}
    paths = []
    for name, data in cases.items():
        (root / name).write_text(tomli_w.dumps(data))
        paths.append(str(root / name))
    return paths + [f"{train}\x00"]


def test_the_compare_arguments_of_the_fuzz_are_valid(places, no_work):
    root = places["root"]
    args = ["compare", str(EXAMPLES / "paper.toml"), "--out", f"{root}/cmp-valid",
            "--controllers", "paper,dob", "--duration", "1", "--no-figures", "--force"]
    result = CliRunner().invoke(main, args)
    assert isinstance(result.exception, WorkStarted), result.output


@fuzz(N_COMPARE_ARGUMENTS)
@given(data=st.data())
def test_bad_compare_arguments_are_refused_in_one_line(places, no_work, data):
    args = data.draw(places["compare"], label="arguments")
    line = _one_line(CliRunner().invoke(main, args), args)
    duration = args[args.index("--duration") + 1] if "--duration" in args else "1"
    if duration != "1":  # (click's own messages name it too)
        assert "--duration" in line, line
    assert not (places["root"] / "cmp").exists() or not list((places["root"] / "cmp").iterdir())
    COUNTS["compare arguments"] = COUNTS.get("compare arguments", 0) + 1


def test_the_fuzz_ran_its_inputs():
    """Runs last in this module: the fuzz tests above sent their inputs through the CLI
    entry, every one refused in one line or read as written."""
    if set(COUNTS) != {"damaged folders", "view arguments", "compare arguments"}:
        pytest.skip("the fuzz tests did not all run in this session")
    print(f"\nfuzzed the folder-reading commands and compare: {COUNTS} = "
          f"{sum(COUNTS.values())} inputs")
    assert sum(COUNTS.values()) >= 500
