"""The studio in a real browser: headless Chromium (Debian's ``chromium`` and
``chromium-driver``, driven by Selenium with explicit paths, so nothing is downloaded) opens
``trailersim studio examples/aisle_90.toml`` served by uvicorn in this process.

Checked: no console message of level SEVERE and no resource from elsewhere; a real mouse drag of
the corner waypoint into the rack turns the status to ``collision`` and the clearance to 0 with
the conflict drawn in red, and dragging it back gives ``ok``; the time slider places the bodies
at the frame's instant; Save downloads a file that ``ts.load_scenario`` reads as the edited
scenario, and Load reads it back; a malformed and an oversized upload are one line in the page
and the studio keeps answering; two tabs edit two scenarios without seeing each other's. The time
from an edit to the redrawn envelope is measured in the page (``performance.now``), printed, and
held to a generous bound only (docs/studio.md has the measured figures and the machine's load).
Skipped when the browser is missing, except in CI (``CI=true``), where ``.ci/run`` installs it.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from pathlib import Path

import pytest

from _helpers import headless_chromium, require_chromium  # noqa: E402

require_chromium()
if os.environ.get("CI") == "true":
    import uvicorn  # in the test extra: required in CI
else:
    uvicorn = pytest.importorskip("uvicorn")

import trailersim as ts  # noqa: E402
from trailersim.files import MAX_INPUT_BYTES, load_scenario_dict, scenario_from_dict  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
AISLE = ROOT / "examples" / "aisle_90.toml"
CORNER = 5  # the waypoint at the aisle's corner
INTO_THE_RACK = (1.75, 0.25)
#: A generous bound on the time from an edit to the redrawn envelope [ms] (the issue asks for
#: 1 s on the 90° aisle; the figure measured is printed and written in docs/studio.md).
LATENCY_BOUND_MS = 10_000


@pytest.fixture(scope="module")
def url():
    from trailersim.studio.app import create_app

    app = create_app(load_scenario_dict(AISLE), AISLE.name)
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(16)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False,
                                           lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    for _ in range(200):
        if server.started:
            break
        time.sleep(0.05)
    yield f"http://127.0.0.1:{sock.getsockname()[1]}/"
    server.should_exit = True
    thread.join(10)
    sock.close()


@pytest.fixture(scope="module")
def downloads(tmp_path_factory):
    return tmp_path_factory.mktemp("downloads")


@pytest.fixture(scope="module")
def browser(downloads):
    driver = headless_chromium("1400,900", prefs={"download.default_directory": str(downloads),
                                                   "download.prompt_for_download": False})
    yield driver
    driver.quit()


def _settle(browser, timeout: float = 120.0) -> None:
    """Wait until the page's newest edit is answered and nothing is pending."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if browser.execute_script("return !!(window.studio && window.studio.settled())"):
            return
        time.sleep(0.05)
    raise AssertionError("the studio did not answer its newest edit in time")


def _open(browser, url) -> list[dict]:
    browser.get_log("browser")  # drop what an earlier page left
    browser.get(url)
    _settle(browser)
    return browser.get_log("browser")


def _shown(browser) -> dict:
    return browser.execute_script("""
        const s = document.getElementById('status'), c = document.getElementById('clearance');
        return {status: s.textContent, clearance: c.dataset.value === '' ? null :
                Number(c.dataset.value), error: document.getElementById('error').hidden ? null :
                document.getElementById('error').textContent,
                conflicts: document.querySelectorAll('#conflicts li').length,
                red: document.getElementById('plot').layout.shapes.filter(
                    x => x.name === 'conflict').length,
                latency: window.studio.state.latencies.slice(-1)[0],
                session: window.studio.state.session};""")


def _pixel(browser, xy) -> tuple[int, int]:
    """The viewport pixel of a point of the plot [m]."""
    x, y = browser.execute_script("return window.studio.pixel(arguments[0], arguments[1])", *xy)
    return round(x), round(y)


def _drag(browser, index: int, to) -> None:
    """A real mouse drag (pointer events through the browser's input pipeline) of waypoint
    ``index`` to the point ``to`` [m], in five moves."""
    from selenium.webdriver.common.actions.action_builder import ActionBuilder

    x0, y0 = (round(v) for v in browser.execute_script(
        "return window.studio.handlePixel('point', arguments[0])", index))
    x1, y1 = _pixel(browser, to)
    actions = ActionBuilder(browser, duration=50)
    actions.pointer_action.move_to_location(x0, y0).pointer_down()
    for k in range(1, 6):
        actions.pointer_action.move_to_location(round(x0 + (x1 - x0) * k / 5),
                                                round(y0 + (y1 - y0) * k / 5))
    actions.pointer_action.pointer_up()
    actions.perform()


def _type_point(browser, index: int, xy) -> None:
    """Type a waypoint's coordinates into the route's table (one edit: the debounce joins the
    two changes)."""
    browser.execute_script("""
        const row = document.querySelectorAll('#points tbody tr')[arguments[0]];
        const inputs = row.querySelectorAll('input');
        for (const k of [0, 1]) {
          inputs[k].value = String(arguments[1][k]);
          inputs[k].dispatchEvent(new Event('change'));
        }""", index, list(xy))


def _metres_per_pixel(browser) -> float:
    return browser.execute_script("""
        const r = document.querySelector('#plot .nsewdrag').getBoundingClientRect();
        const xr = document.getElementById('plot')._fullLayout.xaxis.range;
        return (xr[1] - xr[0]) / r.width;""")


def test_dragging_the_corner_into_the_rack_and_back(browser, url):
    messages = _open(browser, url)
    assert not [m for m in messages if m.get("level") == "SEVERE"], messages
    external = [r for r in browser.execute_script(
        "return performance.getEntriesByType('resource').map(e => e.name)")
        if not r.startswith((url, "data:", "blob:"))]
    assert not external, external
    first = _shown(browser)
    assert first["status"] == "ok" and first["clearance"] > 0.02 and first["conflicts"] == 0
    original = browser.execute_script("return window.studio.scenario()")["path"]["points"]
    _drag(browser, CORNER, INTO_THE_RACK)
    _settle(browser)
    moved = browser.execute_script("return window.studio.scenario()")["path"]["points"]
    px = _metres_per_pixel(browser)
    assert abs(moved[CORNER][0] - INTO_THE_RACK[0]) <= 2 * px
    assert abs(moved[CORNER][1] - INTO_THE_RACK[1]) <= 2 * px
    assert moved[:CORNER] + moved[CORNER + 1:] == original[:CORNER] + original[CORNER + 1:]
    hit = _shown(browser)
    assert hit["status"] == "collision" and hit["clearance"] == 0.0, hit
    assert hit["conflicts"] >= 1 and hit["red"] >= 1 and hit["error"] is None
    _drag(browser, CORNER, original[CORNER])
    _settle(browser)
    back = _shown(browser)
    assert back["status"] == "ok" and back["clearance"] > 0.02, back
    again = browser.execute_script("return window.studio.scenario()")["path"]["points"]
    assert abs(again[CORNER][0] - original[CORNER][0]) <= 2 * px
    # the slider's last frame places the tractor where the run's last frame has it
    tractor = browser.execute_script("""
        const t = document.getElementById('time');
        t.value = t.max; t.dispatchEvent(new Event('input'));
        const gd = document.getElementById('plot');
        const body = gd.data.find(d => d.uid === 'bodies');
        const f = window.studio.state.result.frames;
        return [body.x.slice(0, 4), f.outlines.tractor[f.t.length - 1].map(p => p[0])];""")
    assert tractor[0] == tractor[1]
    # one edit, alone: from the edit to the redrawn envelope
    _type_point(browser, 9, (2.0001, original[9][1]))
    _settle(browser)
    generation, ms = _shown(browser)["latency"]
    print(f"\nstudio: edit → redrawn envelope {ms:.0f} ms (edit {generation})")
    assert ms <= LATENCY_BOUND_MS


def test_save_then_load_and_bad_uploads(browser, url, downloads, tmp_path):
    _open(browser, url)
    _type_point(browser, CORNER, INTO_THE_RACK)
    _settle(browser)
    edited = browser.execute_script("return window.studio.scenario()")
    browser.find_element("id", "save-name").clear()
    browser.find_element("id", "save-name").send_keys("edited.toml")
    browser.find_element("id", "save").click()
    saved = downloads / "edited.toml"
    for _ in range(200):
        if saved.is_file():
            break
        time.sleep(0.05)
    assert ts.load_scenario(saved) == scenario_from_dict(edited)
    browser.find_element("id", "revert").click()
    _settle(browser)
    assert _shown(browser)["status"] == "ok"
    load = browser.find_element("id", "load")
    load.send_keys(str(saved))
    _settle(browser)
    assert browser.execute_script("return window.studio.scenario()") == edited
    assert _shown(browser)["status"] == "collision"
    bad = tmp_path / "bad.toml"
    bad.write_text("vehicle = [\nspeed = 1\n")
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(MAX_INPUT_BYTES + 100)  # a sparse file of NUL bytes
    for path, fragment in ((bad, "bad.toml: line 2: invalid TOML"),
                           (big, "big.toml: larger than 64 MiB")):
        browser.execute_script("document.getElementById('error').hidden = true;")
        load.send_keys(str(path))
        _settle(browser)
        error = _shown(browser)["error"]
        assert error is not None and "\n" not in error and error.startswith(fragment), error
        assert browser.execute_script("return window.studio.scenario()") == edited
    browser.execute_script("document.getElementById('speed').value = '0.21';"
                           "document.getElementById('speed').dispatchEvent(new Event('change'));")
    _settle(browser)
    assert _shown(browser)["error"] is None and _shown(browser)["status"] == "collision"


def test_two_tabs_edit_two_scenarios(browser, url):
    _open(browser, url)
    first = browser.current_window_handle
    one = _shown(browser)
    browser.switch_to.new_window("tab")
    _open(browser, url)
    second = browser.current_window_handle
    _type_point(browser, CORNER, INTO_THE_RACK)
    _settle(browser)
    two = _shown(browser)
    assert two["status"] == "collision" and two["session"] != one["session"]
    tab_two = browser.execute_script("return window.studio.scenario()")
    browser.switch_to.window(first)
    assert _shown(browser)["status"] == "ok"
    tab_one = browser.execute_script("return window.studio.scenario()")
    assert tab_one == load_scenario_dict(AISLE) and tab_one != tab_two
    browser.execute_script("const v = document.getElementById('vehicle'); v.value = 'passive';"
                           "v.dispatchEvent(new Event('change'));")
    _settle(browser)
    assert browser.execute_script("return window.studio.scenario()")["vehicle"] == "passive"
    browser.switch_to.window(second)
    assert browser.execute_script("return window.studio.scenario()") == tab_two
    assert _shown(browser)["status"] == "collision"
    browser.close()
    browser.switch_to.window(first)
