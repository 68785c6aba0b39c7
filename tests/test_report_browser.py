"""The HTML reports in a real browser: headless Chromium (Debian's ``chromium`` and
``chromium-driver``, driven by Selenium with explicit paths, so nothing is downloaded) opens each
kind of report from ``file://``.

Checked: no console message of level SEVERE, no resource fetched from outside the page (the
Resource Timing entries), the numbers shown equal ``metrics.json`` / ``summary.csv``, the
animation plays, a screenshot is not blank. Skipped when the browser is missing, except in CI
(``CI=true``), where ``.ci/run`` installs it.
"""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path

import numpy as np
import pytest

from _helpers import headless_chromium, require_chromium

require_chromium()


@pytest.fixture(scope="module")
def browser():
    driver = headless_chromium("1200,1400", "--mute-audio",
                               "--autoplay-policy=no-user-gesture-required")
    yield driver
    driver.quit()


def _load(browser, path: Path) -> list[dict]:
    """Open the page; its console messages."""
    browser.get_log("browser")  # drop what an earlier page left
    browser.get(path.resolve().as_uri())
    time.sleep(0.3)  # plotly draws after load
    return browser.get_log("browser")


def _resources(browser) -> list[str]:
    return browser.execute_script(
        "return performance.getEntriesByType('resource').map(e => e.name)")


def _shown_numbers(browser) -> dict:
    return {k: json.loads(v) for k, v in browser.execute_script(
        "return Array.from(document.querySelectorAll('[data-key]'))"
        ".map(e => [e.dataset.key, e.dataset.value])")}


def _not_blank(browser) -> None:
    from imageio import v3 as iio

    img = iio.imread(io.BytesIO(browser.get_screenshot_as_png()), extension=".png")
    grey = img[..., :3].astype(float).mean(axis=2)
    assert grey.std() > 10.0  # text, tables and lines on a white page
    assert (grey < 128).mean() > 0.002  # some dark ink


def _get(tree, dotted):
    for part in dotted.split("."):
        tree = tree[part]
    return tree


def _clean_and_local(browser, path: Path) -> None:
    messages = _load(browser, path)
    severe = [m for m in messages if m.get("level") == "SEVERE"]
    assert not severe, severe
    external = [r for r in _resources(browser) if not r.startswith(("data:", "file:", "blob:"))]
    assert not external, external
    assert browser.execute_script("return document.querySelectorAll('.plotly-graph-div').length")


def _plays(browser) -> None:
    state = browser.execute_script("""
        const v = document.getElementById('animation');
        v.muted = true;
        return v.play().then(() => new Promise(done => setTimeout(
            () => done({t: v.currentTime, error: v.error && v.error.code, paused: v.paused,
                        duration: v.duration}), 800)))
          .catch(e => ({failed: String(e)}));
    """)
    assert "failed" not in state, state
    assert state["error"] is None and state["t"] > 0 and state["duration"] > 2.5, state


@pytest.mark.parametrize("kind", ["paper", "run"])
def test_a_run_report_in_the_browser(browser, view_folders, kind):
    out = view_folders[kind]
    _clean_and_local(browser, out / "report.html")
    metrics = json.loads((out / "metrics.json").read_text())
    shown = _shown_numbers(browser)
    assert len(shown) > (50 if kind == "paper" else 8)
    for key, value in shown.items():
        assert value == _get(metrics, key), key
    text = browser.execute_script("return document.getElementById('m-iae-er' ) ? "
                                  "document.getElementById('m-iae-er').textContent : "
                                  "document.getElementById('m-active-iae-er').textContent")
    er = metrics["iae"]["er"] if kind == "run" else metrics["active"]["iae"]["er"]
    assert float(text) == pytest.approx(er, rel=1e-3)  # what a reader sees, to 4 digits
    _plays(browser)
    _not_blank(browser)


def test_a_study_report_in_the_browser(browser, view_folders):
    out = view_folders["study"]
    _clean_and_local(browser, out / "report.html")
    shown = _shown_numbers(browser)
    summary = {r["metric"]: r for r in csv.DictReader((out / "summary.csv").open())}
    checked = 0
    for key, value in shown.items():
        if key.startswith("summary.") and not key.endswith(".worst_run"):
            metric, stat = key[len("summary."):].rsplit(".", 1)
            assert float(value) == float(summary[metric][stat]), key
            checked += 1
    assert checked >= 3 * 7
    rows = {r["run"]: r for r in csv.DictReader((out / "results.csv").open())}
    for key, value in shown.items():
        if key.startswith("runs."):
            _, run, metric = key.split(".", 2)
            assert value == float(rows[run][metric]), key
    # the worst run of the summary links to its row
    link = browser.find_element("css selector", "#m-summary-iae-er-worst_run a")
    target = link.get_attribute("href").rsplit("#", 1)[1]
    assert browser.find_elements("id", target)
    assert np.isfinite(float(shown["summary.iae.er.mean"]))
    _not_blank(browser)
