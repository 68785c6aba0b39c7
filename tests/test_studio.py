"""The studio's server (``trailersim studio``, docs/studio.md), through Starlette's TestClient and
as a real process.

Checked: the page and its assets come from the server itself; an edit is run as a file is run
(the same clearance as the run's metrics, the conflicts inside the obstacle they name); a bad
edit, a bad or oversized upload are refused in one line per problem and the server keeps
serving; uploads and edits name no server file; two sessions do not see each other; a newer
edit supersedes an older one instead of queueing (the waiting one answered at once, the running
one asked to stop); sessions and memory stay bounded over 200 edits; save round-trips through
``ts.load_scenario`` and writes only into the save folder; "plan to here" gives the planner's
route; the process serves, stops on SIGINT without a traceback, and a port in use is one line
with exit status 2.
"""

from __future__ import annotations

import copy
import gc
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

if os.environ.get("CI") != "true":  # in the test extra: required in CI
    pytest.importorskip("starlette")
    pytest.importorskip("httpx")

from starlette.testclient import TestClient  # noqa: E402

import trailersim as ts  # noqa: E402
from trailersim.files import (  # noqa: E402
    MAX_INPUT_BYTES,
    load_scenario_dict,
    scenario_from_dict,
)
from trailersim.studio.app import create_app  # noqa: E402
from trailersim.studio.session import MAX_SESSIONS, Sessions  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
AISLE = ROOT / "examples" / "aisle_90.toml"
#: The aisle's corner waypoint moved 4–7 cm into the rack's corner.
INTO_THE_RACK = [1.75, 0.25]


def _client(**kwargs) -> TestClient:
    return TestClient(create_app(load_scenario_dict(AISLE), AISLE.name, **kwargs),
                      base_url="http://127.0.0.1")


def _session(client) -> str:
    r = client.post("/api/session", json={})
    assert r.status_code == 200, r.text
    return r.json()["session"]


@pytest.fixture(scope="module")
def client():
    with _client() as c:
        yield c


@pytest.fixture(scope="module")
def runs(client):
    """The aisle as it is, and with the corner waypoint in the rack, each run once."""
    token = _session(client)
    base = load_scenario_dict(AISLE)
    edited = copy.deepcopy(base)
    edited["path"]["points"][5] = INTO_THE_RACK
    out = {}
    for generation, (key, scenario) in enumerate((("ok", base), ("rack", edited)), start=1):
        r = client.post("/api/run", json={"session": token, "generation": generation,
                                          "name": AISLE.name, "scenario": scenario})
        assert r.status_code == 200, r.text
        out[key] = (scenario, r.json()["result"])
    return out


def test_the_page_and_its_assets_come_from_the_server(client):
    page = client.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert "default-src 'self'" in page.headers["content-security-policy"]
    scripts = [s.split('"')[0] for s in page.text.split('<script src="')[1:]]
    assert scripts == ["/static/plotly.min.js", "/static/studio.js"]
    assert "http" not in "".join(scripts)
    import plotly

    js = client.get("/static/plotly.min.js")
    own = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    assert js.status_code == 200 and js.content == own.read_bytes()
    assert client.get("/static/studio.js").status_code == 200
    for bad in ("/static/app.py", "/static/..%2Fapp.py", "/static/%2e%2e/app.py"):
        assert client.get(bad).status_code == 404


def test_an_edit_runs_as_the_file_runs(runs):
    """The clearance and status the page is sent are the run's own, computed here again from the
    file (and, for the edit, from the edited scenario)."""
    for key, (scenario, shown) in runs.items():
        res = ts.simulate(scenario_from_dict(scenario))
        m = res.metrics()
        assert shown["status"] == res.status == ("ok" if key == "ok" else "collision")
        assert shown["clearance"]["value_m"] == m["site"]["min_clearance_m"]
        assert shown["clearance"]["t_s"] == m["site"]["min_clearance_t_s"]
        assert shown["conflict_count"] == m["site"]["conflict_count"]
        indices = {row["key"]: row["value"] for row in shown["indices"]}
        assert indices["iae.ef"] == m["iae"]["ef"]
        assert indices["site.min_clearance_m"] == m["site"]["min_clearance_m"]
        frames = shown["frames"]
        assert len(frames["t"]) <= 400 and frames["t"][-1] == pytest.approx(res.t[-1], abs=1e-5)
        # the last frame's tractor is where the run ended
        from trailersim.geometry import VehicleLayout

        end = VehicleLayout.for_scenario(res.scenario).place(res.q[-1:, :4])["tractor"][0]
        np.testing.assert_allclose(frames["outlines"]["tractor"][-1], end, atol=1e-5)
    assert runs["ok"][1]["clearance"]["value_m"] > 0.02 > runs["rack"][1]["clearance"]["value_m"]


def test_a_conflict_is_drawn_where_the_envelope_enters_the_obstacle(runs):
    import shapely

    scenario, shown = runs["rack"]
    assert shown["conflicts"]
    site = scenario_from_dict(scenario).site
    for c in shown["conflicts"]:
        zone = next(o for o in site.obstacles if o.name == c["obstacle"]).geometry.buffer(
            site.margin + 1e-4)
        assert c["polygons"], c
        for rings in c["polygons"]:
            assert zone.contains(shapely.Polygon(rings[0], rings[1:]))
    # the run stops at the first overlap (a sliver): the drawn envelope, simplified, reaches the
    # obstacle hit to within its drawing tolerance (the corridor MPC, pushed towards the rack,
    # swings into the outer wall)
    body = shapely.union_all([shapely.Polygon(r[0], r[1:]) for polys in
                              shown["envelopes"].values() for r in polys])
    hit = next(o for o in site.obstacles if o.name == shown["conflicts"][-1]["obstacle"])
    assert body.distance(hit.geometry) <= shown["envelope_tolerance_m"] + 1e-5


def test_a_bad_edit_is_one_line_naming_the_key(client):
    token = _session(client)
    base = load_scenario_dict(AISLE)
    cases = [("path", "speed", -1.0, "path.speed"), ("path", "csv", "/etc/passwd", "path.csv"),
             ("site", "geojson", "../secret.geojson", "site.geojson"),
             (None, "vehicel", "active", "vehicel")]
    for generation, (table, key, value, named) in enumerate(cases, start=1):
        scenario = copy.deepcopy(base)
        (scenario[table] if table else scenario)[key] = value
        r = client.post("/api/run", json={"session": token, "generation": generation,
                                          "name": "aisle_90.toml", "scenario": scenario})
        assert r.status_code == 422, r.text
        lines = r.json()["error"]
        assert len(lines) == 1 and lines[0].startswith(f"aisle_90.toml: {named}"), lines
        assert "\n" not in lines[0]


def test_malformed_requests_are_refused_in_one_line(client):
    token = _session(client)
    url = "/api/run"
    cases = [
        (dict(content=b"{", headers={"content-type": "application/json"}), 400, "not JSON"),
        (dict(content=b"[" * 100 + b"]" * 100, headers={"content-type": "application/json"}),
         400, "nested too deeply"),
        (dict(content=b"{}", headers={"content-type": "text/plain"}), 415, "not JSON"),
        (dict(json={"session": "nope", "generation": 1}), 410, "session"),
        (dict(json={"session": token, "generation": "1"}), 400, "generation"),
        (dict(content=b" " * (MAX_INPUT_BYTES + 10), headers={"content-type":
                                                              "application/json"}),
         413, "larger than 64 MiB"),
    ]
    for kwargs, status, fragment in cases:
        r = client.post(url, **kwargs)
        assert r.status_code == status, (kwargs.get("json"), r.text)
        lines = r.json()["error"]
        assert len(lines) == 1 and fragment in lines[0], lines
    assert client.get("/", headers={"host": "studio.example.com"}).status_code == 400


def test_uploads_go_through_the_file_reader_and_the_server_keeps_serving(client, tmp_path):
    token = _session(client)

    def upload(data: bytes, name="up.toml"):
        return client.post(f"/api/load?session={token}&name={name}", content=data,
                           headers={"content-type": "application/octet-stream"})

    big = upload(b"#" * (MAX_INPUT_BYTES + 1))
    assert big.status_code == 413
    assert big.json()["error"] == [f"up.toml: larger than 64 MiB (got more than {MAX_INPUT_BYTES}"
                                   " bytes; expected a TOML file: is it the right file?)"]
    for data, fragment in ((b"vehicle = [\nspeed = 1\n", "up.toml: line 2: invalid TOML"),
                           (b"\xff\xfe", "up.toml: not UTF-8"),
                           (b'[path]\nkind = "waypoints"\ncsv = "warehouse_route.csv"\n'
                            b"speed = 0.2\n", "up.toml: path.csv: names a file"),
                           (b'vehicle = "activ"\n', "up.toml: vehicle")):
        r = upload(data)
        assert r.status_code == 422, r.text
        lines = r.json()["error"]
        assert len(lines) == 1 and lines[0].startswith(fragment), lines
    good = upload(AISLE.read_bytes(), "aisle_90.toml")
    assert good.status_code == 200 and good.json()["scenario"] == load_scenario_dict(AISLE)
    # a file of the examples whose CSV names a file beside it: refused, nothing read
    wrong = upload((ROOT / "examples" / "warehouse_route.toml").read_bytes())
    assert wrong.status_code == 422 and "names a file" in wrong.json()["error"][0]


def test_two_sessions_do_not_see_each_other():
    """Each tab's edits are numbered on their own, and one tab's answer is never another's."""
    def echo(doc, source, cancelled):
        return {"points": doc["scenario"]["path"]["points"][5]}

    with TestClient(create_app(load_scenario_dict(AISLE), runner=echo),
                    base_url="http://127.0.0.1") as c:
        a, b = _session(c), _session(c)
        assert a != b and len(a) >= 24
        base = load_scenario_dict(AISLE)

        def run(token, generation, point):
            scenario = copy.deepcopy(base)
            scenario["path"]["points"][5] = point
            return c.post("/api/run", json={"session": token, "generation": generation,
                                            "scenario": scenario}).json()

        assert run(a, 5, [1, 1])["result"] == {"points": [1, 1]}
        assert run(b, 1, [2, 2])["result"] == {"points": [2, 2]}  # a's 5 is not b's
        assert run(a, 5, [3, 3]) == {"generation": 5, "superseded": True}
        assert run(b, 2, [4, 4])["result"] == {"points": [4, 4]}
        page = c.post("/api/session", json={}).json()
        assert page["scenario"] == base  # a new tab starts from the file, not from a's edits


def test_a_newer_edit_supersedes_instead_of_queueing():
    """Edit 1 runs; edit 2 waits; edit 3 arrives: edit 2 is answered at once without running,
    edit 1 is told to stop and its answer is dropped, edit 3 runs."""
    started, release = threading.Event(), threading.Event()
    ran, asked_to_stop = [], []

    def runner(doc, source, cancelled):
        ran.append(doc["generation"])
        if doc["generation"] == 1:
            started.set()
            assert release.wait(10)
            asked_to_stop.append(cancelled())
        return {"generation_run": doc["generation"]}

    answers = {}
    with TestClient(create_app(load_scenario_dict(AISLE), runner=runner),
                    base_url="http://127.0.0.1") as c:
        token = _session(c)

        def post(generation):
            answers[generation] = (c.post("/api/run", json={"session": token,
                                                            "generation": generation}).json(),
                                   time.monotonic())

        first = threading.Thread(target=post, args=(1,))
        first.start()
        assert started.wait(10)
        second = threading.Thread(target=post, args=(2,))
        second.start()
        time.sleep(0.2)  # edit 2 is waiting for edit 1
        assert 2 not in answers
        third = threading.Thread(target=post, args=(3,))
        third.start()
        second.join(5)
        assert answers[2][0] == {"generation": 2, "superseded": True}  # at once: 1 still runs
        assert not release.is_set() and 3 not in answers
        release.set()
        first.join(10)
        third.join(10)
    assert answers[1][0] == {"generation": 1, "superseded": True}
    assert answers[3][0] == {"generation": 3, "result": {"generation_run": 3}}
    assert ran == [1, 3] and asked_to_stop == [True]


def test_a_superseded_run_stops_at_its_next_progress_report():
    """The real runner, asked to stop while the simulation runs, stops within it (at its next
    progress report) instead of finishing the run and its analysis."""
    from trailersim.studio.scene import Cancelled, run_scene

    calls = []

    def cancelled():
        calls.append(time.perf_counter())
        return len(calls) > 1  # the first question (before the run) says no, then yes

    with pytest.raises(Cancelled):
        run_scene(load_scenario_dict(AISLE), "aisle_90.toml", cancelled)
    assert len(calls) == 2


def test_sessions_and_memory_stay_bounded_over_200_edits():
    """200 edits, each a new route (so every cache of the run fills and evicts), over the API
    with the real runner: the server keeps no result, no run and no scenario (none is alive
    afterwards), its memory grows by less than 30 MB from the 20th edit to the 220th, and the
    sessions stay at their bound with the oldest tab told to reload."""
    from trailersim.analysis.swept import SweptPath
    from trailersim.sim import SimulationResult

    scenario = {"vehicle": "active", "planner": "paper", "duration": 0.05,
                "path": {"kind": "waypoints", "points": [[0.0, 0.0], [1.0, 0.0], [2.0, 0.5]],
                         "speed": 0.2},
                "site": {"margin": 0.02, "obstacles": [{"name": "rack", "kind": "rack",
                         "polygon": [[0.0, 0.5], [1.0, 0.5], [1.0, 1.0], [0.0, 1.0]]}]}}
    sessions = Sessions()
    with TestClient(create_app(scenario, sessions=sessions), base_url="http://127.0.0.1") as c:
        tokens = [_session(c) for _ in range(3)]

        def rss() -> int:
            with open("/proc/self/statm") as fh:
                return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

        for i in range(220):
            if i == 20:
                gc.collect()
                before = rss()
            scenario["path"]["points"][2] = [2.0, 0.5 + 1e-3 * i]
            r = c.post("/api/run", json={"session": tokens[i % 3], "generation": i + 1,
                                         "scenario": scenario})
            assert r.status_code == 200 and r.json()["result"]["status"] == "ok", r.text
        gc.collect()
        grown = rss() - before
        alive = [o for o in gc.get_objects() if isinstance(o, (SimulationResult, SweptPath))]
        assert not alive
        assert grown < 30e6, f"{grown / 1e6:.1f} MB"
        assert sum(sessions.get(t).runs for t in tokens) == 220
        more = [_session(c) for _ in range(MAX_SESSIONS + 5)]
        assert len(sessions) == MAX_SESSIONS
        old = c.post("/api/run", json={"session": tokens[0], "generation": 999,
                                       "scenario": scenario})
        assert old.status_code == 410 and old.json()["expired"] is True
        assert sessions.get(more[-1]) is not None


def test_save_round_trips_and_writes_only_into_the_save_folder(runs, tmp_path):
    edited = runs["rack"][0]
    with _client() as c:  # no save folder: the page downloads the text
        token = _session(c)
        r = c.post("/api/save", json={"session": token, "name": "edited.toml",
                                      "scenario": edited})
        assert r.status_code == 200 and r.json()["name"] == "edited.toml"
        (tmp_path / "down.toml").write_text(r.json()["toml"])
    assert ts.load_scenario(tmp_path / "down.toml") == scenario_from_dict(edited)
    folder = tmp_path / "saves"
    folder.mkdir()
    (tmp_path / "outside.toml").write_text("keep")
    os.symlink(tmp_path / "outside.toml", folder / "link.toml")
    with _client(save_dir=folder) as c:
        token = _session(c)

        def save(name, scenario=edited, **extra):
            return c.post("/api/save", json={"session": token, "name": name,
                                             "scenario": scenario, **extra})

        assert save("edited.toml").json()["saved"] == str(folder / "edited.toml")
        assert ts.load_scenario(folder / "edited.toml") == scenario_from_dict(edited)
        original = runs["ok"][0]
        again = save("edited.toml", original)
        assert again.status_code == 409 and again.json()["exists"] is True
        assert ts.load_scenario(folder / "edited.toml") == scenario_from_dict(edited)
        assert save("edited.toml", original, overwrite=True).status_code == 200
        assert ts.load_scenario(folder / "edited.toml") == scenario_from_dict(original)
        for bad in ("../escape.toml", "/tmp/abs.toml", "sub/x.toml", "x.txt", "link.toml",
                    ".hidden.toml"):
            r = save(bad)
            assert r.status_code in (409, 422) and len(r.json()["error"]) == 1, (bad, r.text)
        bad_scenario = copy.deepcopy(edited)
        bad_scenario["path"]["speed"] = 0
        assert save("bad.toml", bad_scenario).status_code == 422
    assert sorted(p.name for p in folder.iterdir()) == ["edited.toml", "link.toml"]
    assert (tmp_path / "outside.toml").read_text() == "keep"
    assert not (tmp_path / "escape.toml").exists()


def test_plan_to_here_is_the_planners_route(client):
    """The planned scenario the page is sent is Plan.scenario() of ts.plan called here with the
    same start (the run's) and goal."""
    import math

    from trailersim.files import scenario_to_dict

    token = _session(client)
    base = load_scenario_dict(AISLE)
    goal = [1.2, 0.0, 0.0]
    r = client.post("/api/plan", json={"session": token, "generation": 1, "scenario": base,
                                       "goal": goal, "time_limit": 5.0})
    assert r.status_code == 200, r.text
    shown = r.json()["result"]
    sc = scenario_from_dict(base)
    s0 = sc.make_reference().at(0.0)
    p = ts.plan(sc, [s0.x, s0.y, s0.phi], goal, start_hitch=s0.phi - s0.theta, time_limit=5.0)
    assert shown["status"] == p.status == "ok"
    assert shown["scenario"] == json.loads(json.dumps(scenario_to_dict(p.scenario())))
    end = shown["scenario"]["path"]["points"][-1]
    assert math.hypot(end[0] - goal[0], end[1] - goal[1]) < 1e-6
    bad = client.post("/api/plan", json={"session": token, "generation": 2, "scenario": base,
                                         "goal": [1.0, "x", 0.0]})
    assert bad.status_code == 422 and "goal" in bad.json()["error"][0]
    slow = client.post("/api/plan", json={"session": token, "generation": 3, "scenario": base,
                                          "goal": goal, "time_limit": 1e6})
    assert slow.status_code == 422 and "time_limit" in slow.json()["error"][0]


# ------------------------------------------------------------------------------------------------
# the real process


def _start(*args, env_extra=None):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "trailersim.cli", "studio", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def test_the_process_serves_and_stops_on_ctrl_c_without_a_traceback():
    import urllib.request

    proc = _start(AISLE, "--no-browser", "--port", "0")
    try:
        line = proc.stdout.readline()
        assert line.startswith("trailersim studio: http://127.0.0.1:"), line
        url = line.split()[2]
        with urllib.request.urlopen(url, timeout=30) as page:
            assert page.status == 200 and b"trailersim studio" in page.read()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "Traceback" not in err and err.strip().splitlines() == ["trailersim studio: stopped"]


def test_a_port_in_use_and_bad_arguments_are_one_line_exit_2(tmp_path):
    from click.testing import CliRunner

    from trailersim.cli import main

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        cases = [((AISLE, "--port", port), f"--port {port}: the port is in use"),
                 ((tmp_path / "none.toml",), "no such file"),
                 ((AISLE, "--port", 0, "--save-dir", tmp_path / "nowhere"), "--save-dir"),
                 ((AISLE, "--host", "no.such.host.invalid"), "--host"),
                 ((AISLE, "--port", 70000), "--port")]
        for args, fragment in cases:
            r = CliRunner().invoke(main, ["studio", "--no-browser", *map(str, args)])
            lines = r.stderr.strip().splitlines()
            assert r.exit_code == 2 and len(lines) == 1, (args, r.output)
            assert lines[0].startswith("trailersim: error: ") and fragment in lines[0], lines


def test_another_host_is_warned_about(monkeypatch):
    import uvicorn
    from click.testing import CliRunner

    from trailersim.cli import main

    served = []
    monkeypatch.setattr(uvicorn.Server, "run", lambda self, sockets: served.append(sockets))
    r = CliRunner().invoke(main, ["studio", str(AISLE), "--no-browser", "--port", "0",
                                  "--host", "0.0.0.0"])
    assert r.exit_code == 0 and len(served) == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert lines[0].startswith("trailersim: warning: --host 0.0.0.0: the studio is reachable "
                               "from other machines"), lines
    assert lines[-1] == "trailersim studio: stopped"
