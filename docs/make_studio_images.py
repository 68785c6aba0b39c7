"""Regenerate the pictures of docs/studio.md and measure the studio's edit-to-envelope time.

    python docs/make_studio_images.py [--edits 10]   # needs /usr/bin/chromium and chromedriver

Serves ``trailersim studio examples/aisle_90.toml`` (uvicorn, in this process, on a free port),
opens it in headless Chromium (Debian's ``chromium`` and ``chromium-driver``; Selenium is given
their paths, so nothing is downloaded), and writes docs/images/studio.png (the aisle as it is,
the bodies at t = 9 s) and docs/images/studio_collision.png (the corner waypoint dragged into the
rack with the mouse). Then it makes ``--edits`` single edits (a waypoint's x typed into the
route's table) and prints the time from each edit to its redrawn envelope as the page measures
it (``performance.now()``: the debounce, the request, the run and its analysis on the server, the
answer's transfer and plotly's redraw), the server's share, and the machine's load.
"""

from __future__ import annotations

import argparse
import os
import platform
import socket
import statistics
import threading
import time
from pathlib import Path

HERE = Path(__file__).parent
IMAGES = HERE / "images"
AISLE = HERE.parent / "examples" / "aisle_90.toml"


def _serve():
    import uvicorn

    from trailersim.files import load_scenario_dict
    from trailersim.studio.app import create_app

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(16)
    server = uvicorn.Server(uvicorn.Config(create_app(load_scenario_dict(AISLE), AISLE.name),
                                           log_level="warning", access_log=False,
                                           lifespan="off"))
    threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True).start()
    while not server.started:
        time.sleep(0.05)
    return server, f"http://127.0.0.1:{sock.getsockname()[1]}/"


def _browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                "--window-size=1400,860"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(executable_path="/usr/bin/chromedriver"),
                            options=options)


def _settle(driver) -> None:
    while not driver.execute_script("return !!(window.studio && window.studio.settled())"):
        time.sleep(0.02)


def _drag(driver, index: int, to) -> None:
    from selenium.webdriver.common.actions.action_builder import ActionBuilder

    x0, y0 = (round(v) for v in driver.execute_script(
        "return window.studio.handlePixel('point', arguments[0])", index))
    x1, y1 = (round(v) for v in driver.execute_script(
        "return window.studio.pixel(arguments[0], arguments[1])", *to))
    actions = ActionBuilder(driver, duration=50)
    actions.pointer_action.move_to_location(x0, y0).pointer_down()
    for k in range(1, 6):
        actions.pointer_action.move_to_location(round(x0 + (x1 - x0) * k / 5),
                                                round(y0 + (y1 - y0) * k / 5))
    actions.pointer_action.pointer_up()
    actions.perform()


def _mouse_away(driver) -> None:
    """The pointer over the header, so that no hover label stands in the picture."""
    from selenium.webdriver.common.actions.action_builder import ActionBuilder

    actions = ActionBuilder(driver)
    actions.pointer_action.move_to_location(700, 5)
    actions.perform()


def _at_time(driver, t: float) -> None:
    driver.execute_script("""
        const f = window.studio.state.result.frames, s = document.getElementById('time');
        let k = 0;
        while (k + 1 < f.t.length && f.t[k + 1] <= arguments[0]) k++;
        s.value = String(k); s.dispatchEvent(new Event('input'));""", t)
    _mouse_away(driver)
    time.sleep(0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edits", type=int, default=10, help="single edits timed")
    args = parser.parse_args()
    IMAGES.mkdir(exist_ok=True)
    server, url = _serve()
    driver = _browser()
    try:
        driver.get(url)
        _settle(driver)
        _at_time(driver, 9.0)
        driver.save_screenshot(str(IMAGES / "studio.png"))
        print(IMAGES / "studio.png")
        original = driver.execute_script("return window.studio.scenario()")["path"]["points"]
        load0 = os.getloadavg()[0]
        ms, server_s = [], []
        for i in range(args.edits):  # one edit at a time: a far waypoint's x, typed
            driver.execute_script("""
                const input = document.querySelectorAll('#points tbody tr')[9]
                    .querySelectorAll('input')[0];
                input.value = String(arguments[0]); input.dispatchEvent(new Event('change'));""",
                                  original[9][0] + 1e-4 * (i + 1))
            time.sleep(0.05)
            _settle(driver)
            gen, t = driver.execute_script("return window.studio.state.latencies.slice(-1)[0]")
            ms.append(t)
            server_s.append(driver.execute_script(
                "return window.studio.state.result.compute_s.total"))
        load1 = os.getloadavg()[0]
        _drag(driver, 5, (1.75, 0.25))
        _settle(driver)
        _at_time(driver, 8.9)
        driver.save_screenshot(str(IMAGES / "studio_collision.png"))
        print(IMAGES / "studio_collision.png")
    finally:
        driver.quit()
        server.should_exit = True
    print(f"edit → redrawn envelope over {len(ms)} single edits: median {statistics.median(ms):.0f}"
          f" ms (min {min(ms):.0f}, max {max(ms):.0f}); of which the server's run and analysis: "
          f"median {1000 * statistics.median(server_s):.0f} ms")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; load average {load0:.1f} before, {load1:.1f} after")


if __name__ == "__main__":
    main()
