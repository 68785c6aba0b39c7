"""Regenerate the pictures of docs/report.md, its animation frame included.

    python docs/make_report_images.py            # needs /usr/bin/chromium and chromedriver

Runs ``trailersim paper --animate`` (80 s, into a temporary folder), ``trailersim report`` on
it, and photographs the report in headless Chromium (Debian's ``chromium`` and
``chromium-driver``; Selenium is given their paths, so nothing is downloaded). Writes
docs/images/animation_frame.png (the animation at t = 50 s) and docs/images/report_*.png.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent
IMAGES = HERE / "images"


def _cli(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "trailersim.cli", *args], check=True)


def _browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                "--window-size=1100,1300", "--mute-audio"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(executable_path="/usr/bin/chromedriver"),
                            options=options)


def main() -> None:
    from trailersim.output.read import tracks_from_folder
    from trailersim.plotting.animation import render_frame

    IMAGES.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "paper"
        _cli("paper", "--out", str(out), "--animate")
        _cli("report", str(out))
        render_frame(tracks_from_folder(out), 50.0, IMAGES / "animation_frame.png")
        driver = _browser()
        try:
            driver.get((out / "report.html").as_uri())
            time.sleep(1.0)
            shots = {"report_indices": "indices", "report_animation": "animation-section",
                     "report_timeseries": "series"}
            for name, anchor in shots.items():
                driver.execute_script(
                    "document.getElementById(arguments[0]).scrollIntoView();"
                    "const v = document.getElementById('animation');"
                    "if (v) { v.pause(); v.currentTime = 50; }", anchor)
                time.sleep(1.0)
                driver.save_screenshot(str(IMAGES / f"{name}.png"))
                print(IMAGES / f"{name}.png")
        finally:
            driver.quit()
    print(IMAGES / "animation_frame.png")


if __name__ == "__main__":
    main()
