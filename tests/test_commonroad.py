"""The CommonRoad export: a run folder written by commonroad-io and read back by it."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

if os.environ.get("CI", "").strip().lower() not in ("true", "1", "yes"):  # in the test extra
    pytest.importorskip("commonroad")

from trailersim.bridges.commonroad import read_commonroad, sample_run  # noqa: E402
from trailersim.cli import main  # noqa: E402
from trailersim.output.read import read_folder  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("cr")
    run = CliRunner()
    out = {"paper": root / "paper", "site": root / "site"}
    for args in (["paper", "--out", str(out["paper"]), "--duration", "2", "--no-figures"],
                 ["run", str(EXAMPLES / "site_bay.toml"), "--out", str(out["site"]),
                  "--duration", "2", "--no-figures"]):
        res = run.invoke(main, args)
        assert res.exit_code == 0, res.output
    return out


@pytest.mark.parametrize("rate", [10.0, 100.0])
def test_the_export_is_read_back_by_commonroad_io_with_the_same_states(folders, tmp_path, rate):
    out = tmp_path / "paper.xml"
    res = CliRunner().invoke(main, ["export", str(folders["paper"]), "--format", "commonroad",
                                    "--rate", str(rate), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "2 vehicle(s)" in res.output
    written, back = sample_run(folders["paper"], rate), read_commonroad(out)
    assert set(written) == {"active", "passive"} and set(back) == {"active", "passive", "site"}
    for name, w in written.items():
        assert w["t"].size == int(2 * rate) + 1
        for key in ("t", "q", "trailer", "v", "w1"):
            np.testing.assert_allclose(back[name][key], w[key], rtol=0, atol=1e-9)
    # the samples are the folder's time series at those times (every 10th plant step)
    series = read_folder(folders["paper"]).series["active"]
    k = int(round(100 / rate))
    np.testing.assert_allclose(written["active"]["q"][:, 0], series["x1"][::k], atol=1e-12)
    # the trailer obstacle sits at K, one hitch length behind P along θ
    q, K = back["active"]["q"], back["active"]["trailer"]
    d = np.hypot(*(q[:, :2] - K).T)
    np.testing.assert_allclose(d, 0.4, atol=1e-6)


def test_the_site_becomes_static_obstacles_and_the_default_file_goes_into_the_folder(folders):
    res = CliRunner().invoke(main, ["export", str(folders["site"]), "--format", "commonroad"])
    assert res.exit_code == 0, res.output
    out = folders["site"] / "commonroad.xml"
    back = read_commonroad(out)
    site = next(iter(read_folder(folders["site"]).scenarios.values())).site
    assert len(back["site"]) == len(site.obstacles) > 0
    for k, ob in enumerate(site.obstacles, start=1):
        np.testing.assert_allclose(back["site"][k][: len(ob.polygon)], np.asarray(ob.polygon),
                                   atol=1e-12)


@pytest.mark.parametrize("args,message", [
    (["--format", "commonroad", "--rate", "0"], "--rate 0.0 is invalid"),
    (["--format", "commonroad", "--rate", "1000"], "at most the time series' 100 Hz"),
    (["--format", "csv"], "Invalid value for '--format'"),
])
def test_bad_export_options_are_one_line(folders, args, message):
    res = CliRunner().invoke(main, ["export", str(folders["paper"]), *args])
    assert res.exit_code == 2
    assert message in res.output and "Traceback" not in res.output


def test_a_folder_that_is_not_a_run_is_refused(tmp_path):
    res = CliRunner().invoke(main, ["export", str(tmp_path), "--format", "commonroad"])
    assert res.exit_code == 2 and "holds no metrics.json" in res.output


def test_a_collision_runs_csv_and_export_end_with_the_colliding_sample(tmp_path):
    # examples/aisle_90.toml with the passive vehicle under the paper's MPC: it strikes the rack
    text = (EXAMPLES / "aisle_90.toml").read_text().replace('vehicle = "active"',
                                                            'vehicle = "passive"')
    text = text.replace('kind = "corridor"', 'kind = "paper"')
    text = "\n".join(ln for ln in text.splitlines()
                     if not ln.startswith(("margin", "circles", "activation")))
    (tmp_path / "aisle.toml").write_text(text)
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["run", str(tmp_path / "aisle.toml"), "--out", str(out),
                                    "--no-figures"])
    assert res.exit_code == 1 and "collision at t = 8.874 s" in res.output, res.output
    series = read_folder(out).series["passive"]
    assert series["t"][-1] == pytest.approx(8.874, abs=1e-9)  # not 8.87, a 10th plant step
    res = CliRunner().invoke(main, ["export", str(out), "--format", "commonroad"])
    assert res.exit_code == 0, res.output
    back = read_commonroad(out / "commonroad.xml")["passive"]
    assert back["t"][-1] == pytest.approx(8.9)  # the first 10 Hz step not before 8.874 s
    final = [series[c][-1] for c in ("x1", "y1", "phi", "theta")]
    np.testing.assert_allclose(back["q"][-1], final, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back["trailer"][-1], [series["x2"][-1], series["y2"][-1]],
                               rtol=0, atol=1e-9)


def test_a_train_run_is_refused_in_one_line(tmp_path):
    out = tmp_path / "train"
    res = CliRunner().invoke(main, ["run", str(EXAMPLES / "tugger_train.toml"), "--out",
                                    str(out), "--duration", "0.5", "--no-figures"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["export", str(out), "--format", "commonroad"])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "is a run of a train" in lines[0] and "3 carts" in lines[0]
    assert not (out / "commonroad.xml").exists()
