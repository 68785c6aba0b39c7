"""The animation and the HTML report, without a browser: what the files hold, the manifest,
the refusals (the page in a real browser: tests/test_report_browser.py)."""

from __future__ import annotations

import json
import re

import imageio_ffmpeg
import numpy as np
import pytest
from click.testing import CliRunner
from imageio import v3 as iio

from trailersim.cli import main


def _frames(mp4):
    reader = imageio_ffmpeg.read_frames(str(mp4))
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    return meta, frames


def test_the_paper_animation_has_a_frame_every_tenth_of_a_second_and_moves(view_folders):
    out = view_folders["paper"]
    meta, frames = _frames(out / "animation.mp4")
    assert meta["fps"] == pytest.approx(10.0)
    assert len(frames) == 31  # 0, 0.1, ..., 3.0 s
    w, h = meta["size"]
    assert (w, h) == (896, 496)  # two panels side by side
    first, last = frames[0].astype(int), frames[-1].astype(int)
    # the vehicles moved and their envelope grew: the frames differ in each panel
    assert np.abs(first[:, : w // 2] - last[:, : w // 2]).mean() > 1.0
    assert np.abs(first[:, w // 2:] - last[:, w // 2:]).mean() > 1.0
    gif = iio.imread(out / "animation.gif", index=None)
    assert gif.ndim == 4 and gif.shape[0] == 16  # 5 frames per second over 3 s, and t = 0
    manifest = json.loads((out / ".trailersim-files.json").read_text())
    assert {"animation.mp4", "animation.gif", "report.html"} <= set(manifest["files"])


def test_animate_from_results_in_python(tmp_path):
    import trailersim as ts
    from trailersim.plotting.animation import animate

    res = ts.simulate(ts.Scenario.paper(duration=1.0))
    paths = animate(res, tmp_path / "one.mp4", fps=5, gif=False)
    assert [p.name for p in paths] == ["one.mp4"]
    meta, frames = _frames(paths[0])
    assert len(frames) == 6 and meta["size"] == (448, 496)
    with pytest.raises(ValueError, match="out is required"):
        animate(res)


def test_render_frame_draws_the_bodies_where_the_run_puts_them(tmp_path):
    """The red tractor body is drawn around P: the red pixels' centre moves with P."""
    import trailersim as ts
    from trailersim.plotting.animation import render_frame, tracks_from_results

    res = ts.simulate(ts.Scenario.paper(duration=2.0))
    tracks = tracks_from_results(res)

    def red_centre(t):
        img = iio.imread(render_frame(tracks, t), extension=".png")[..., :3].astype(int)
        red = (img[..., 0] > 180) & (img[..., 1] < 110) & (img[..., 2] < 110)
        assert red.sum() > 50
        ys, xs = np.nonzero(red[: int(0.8 * img.shape[0])])  # the map, not the hitch plot
        return xs.mean(), ys.mean()

    (x0, y0), (x1, y1) = red_centre(0.0), red_centre(2.0)
    p0, p1 = res.q[0, :2], res.q[-1, :2]
    # image y grows downwards; the direction of motion on screen is the one of P
    moved = np.array([x1 - x0, -(y1 - y0)])
    assert np.dot(moved, p1 - p0) > 0.8 * np.linalg.norm(moved) * np.linalg.norm(p1 - p0)


def _numbers(html):
    return {m.group(1): json.loads(m.group(2).replace("&quot;", '"'))
            for m in re.finditer(r'data-key="([^"]+)" data-value="([^"]*)"', html)}


def _get(tree, dotted):
    for part in dotted.split("."):
        tree = tree[part]
    return tree


@pytest.mark.parametrize("kind", ["paper", "run"])
def test_every_number_in_the_report_is_the_one_of_metrics_json(view_folders, kind):
    out = view_folders[kind]
    html = (out / "report.html").read_text()
    metrics = json.loads((out / "metrics.json").read_text())
    numbers = _numbers(html)
    must = ({"active.iae.er", "passive.iae.er", "paper.active.er", "active.signed_area.ef"}
            if kind == "paper" else {"iae.ef", "iae.er", "iae.em"})
    assert must <= set(numbers)
    for key, value in numbers.items():
        assert value == _get(metrics, key), key


@pytest.mark.parametrize("kind", ["paper", "run", "study"])
def test_the_report_is_one_self_contained_file(view_folders, kind):
    html = (view_folders[kind] / "report.html").read_text()
    # nothing is fetched: every src/href of the page (outside its scripts' code) is a data URI
    # or an anchor in the page
    markup = re.sub(r"<script[^>]*>.*?</script>", "<script></script>", html, flags=re.S)
    assert not re.search(r"<script[^>]*\ssrc=", html)
    refs = re.findall(r'(?:src|href)\s*=\s*"([^"]*)"', markup)
    assert refs and all(r.startswith(("data:", "#")) for r in refs), [
        r[:60] for r in refs if not r.startswith(("data:", "#"))]
    assert html.count("* plotly.js v") == 1  # plotly.js inline, once
    if kind != "study":
        assert 'id="animation"' in html and "data:video/mp4;base64," in html
        assert 'id="scenario-toml"' in html and "[mpc]" in html


def test_the_study_report_lists_the_summary_and_the_worst_runs(view_folders):
    out = view_folders["study"]
    html = (out / "report.html").read_text()
    numbers = _numbers(html)
    import csv

    rows = {r["metric"]: r for r in csv.DictReader((out / "summary.csv").open())}
    assert float(numbers["summary.iae.er.mean"]) == float(rows["iae.er"]["mean"])
    assert float(numbers["summary.iae.er.max"]) == float(rows["iae.er"]["max"])
    results = list(csv.DictReader((out / "results.csv").open()))
    worst = max(results, key=lambda r: float(r["iae.ef"]))
    assert numbers[f"runs.{worst['run']}.iae.ef"] == float(worst["iae.ef"])
    assert f'id="run-{worst["run"]}"' in html and 'id="distributions"' in html


@pytest.mark.parametrize("args, words", [
    (["animate", "{tmp}/missing"], "is not a folder"),
    (["animate", "{study}"], "study folder"),
    (["animate", "{run}", "--out", "{tmp}/a.txt"], ".mp4"),
    (["animate", "{run}", "--fps", "0"], "--fps"),
    (["animate", "{run}", "--out", "/proc/x/a.mp4"], "--out"),
    (["report", "{tmp}"], "metrics.json"),
])
def test_bad_input_is_one_line_before_any_work(view_folders, tmp_path, args, words):
    args = [a.format(tmp=tmp_path, study=view_folders["study"], run=view_folders["run"])
            for a in args]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("trailersim: error: ") and words in lines[0]
    assert not list(tmp_path.glob("*.mp4")) and not (tmp_path / "report.html").exists()


def test_a_forced_different_run_removes_the_old_animation_and_report(view_folders, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(view_folders["run"], out)
    from trailersim.cli import main as cli

    forced = CliRunner().invoke(cli, ["paper", "--out", str(out), "--duration", "0.5",
                                      "--no-figures", "--force"])
    assert forced.exit_code == 0, forced.output
    names = {p.name for p in out.iterdir()}
    assert not {"animation.mp4", "animation.gif", "report.html", "scenario.toml"} & names


def test_the_paper_panels_read_passive_then_active(view_folders):
    from trailersim.output.read import tracks_from_folder

    tracks = tracks_from_folder(view_folders["paper"])
    assert [(t.name, t.steered_trailer) for t in tracks] == [("passive", False), ("active", True)]
    assert tracks[0].t[-1] == pytest.approx(3.0) and tracks[0].q.shape[1] == 4


def test_swept_path_and_site_results_get_their_section_when_present(view_folders, tmp_path):
    """The swept-path analysis and the site check write ``swept.*`` / ``site.*`` keys into
    metrics.json; the report shows every one of them, per vehicle for the paper."""
    import shutil

    from trailersim.output.html_report import build_report
    from trailersim.output.write import record_files

    for kind in ("run", "paper"):
        out = tmp_path / kind
        shutil.copytree(view_folders[kind], out)
        m = json.loads((out / "metrics.json").read_text())
        # every single run now has its swept-path analysis: the section is there already
        assert ("swept" in (m["active"] if kind == "paper" else m)) == (
            'id="spatial"' in (out / "report.html").read_text())
        extra = {"swept": {"body_envelope_width_m": 0.25, "wheels": {"left_offtrack_m": 0.01}},
                 "site": {"min_clearance_m": 0.05, "conflicts": 0}}
        for scope in (("active", "passive") if kind == "paper" else (None,)):
            (m[scope] if scope else m).update(extra)
        (out / "metrics.json").write_text(json.dumps(m))
        record_files(out, [out / "metrics.json"])  # (as if its run had written them)
        html = build_report(out)
        assert 'id="spatial"' in html
        numbers = _numbers(html)
        prefix = "active." if kind == "paper" else ""
        assert numbers[f"{prefix}swept.wheels.left_offtrack_m"] == 0.01
        assert numbers[f"{prefix}site.min_clearance_m"] == 0.05
        for key, value in numbers.items():
            assert value == _get(m, key), key


def test_a_folder_with_only_a_gif_shows_the_gif(view_folders, tmp_path):
    import shutil

    from trailersim.output.html_report import build_report

    out = tmp_path / "run"
    shutil.copytree(view_folders["run"], out)
    (out / "animation.mp4").unlink()
    html = build_report(out)
    assert '<img id="animation"' in html and "data:image/gif;base64," in html
    (out / "animation.gif").unlink()
    assert "trailersim animate" in build_report(out) and 'id="animation"' not in build_report(out)


def test_the_animation_draws_the_site():
    """The site's walls and racks are in every frame, under the vehicle."""
    import dataclasses

    import imageio.v3 as iio

    import trailersim as ts
    from trailersim.plotting.animation import render_frame, tracks_from_results

    site = ts.Site(obstacles=[{"name": "rack", "kind": "rack",
                               "polygon": [[0.3, 0.6], [1.3, 0.6], [1.3, 1.0], [0.3, 1.0]]}])
    sc = ts.Scenario.paper(duration=2.0, site=site)
    (track,) = tracks_from_results(ts.simulate(sc))
    assert track.site == site
    with_site = iio.imread(render_frame([track], 1.0))
    without = iio.imread(render_frame([dataclasses.replace(track, site=None)], 1.0))
    assert with_site.shape == without.shape
    assert (with_site != without).any(axis=-1).mean() > 0.01  # the rack covers part of the frame
