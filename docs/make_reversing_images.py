"""Draw the pictures of docs/reversing.md: the manoeuvres in reverse gear, simulated.

    python docs/make_reversing_images.py    # about 75 s (HitchCascade: the generic loop)

Writes, into docs/images/ (dpi 100):

- reversing_docking.png: examples/route_docking.toml driven by the active vehicle under the
  paper's controller, by the passive one under ts.HitchCascade, and by the passive one under the
  paper's controller (which jackknifes);
- reversing_three_point_turn.png: examples/three_point_turn.toml, the same three, with the
  envelope the bodies sweep;
- reversing_lotus.png: the lotus of eq. 46 in reverse gear, the active vehicle under the paper's
  controller and the passive one under ts.HitchCascade.

Each panel is trailersim.plotting.plot_trajectory with the bodies' outlines drawn at a few
instants (trailersim.geometry.vehicle_outlines); the title gives the run's status and the final
pose error of the trailer point K.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import trailersim as ts
from trailersim.files import load_scenario
from trailersim.geometry import VehicleGeometry, vehicle_outlines
from trailersim.plotting import plot_trajectory

HERE = Path(__file__).parent
EXAMPLES = HERE.parent / "examples"
DPI = 100


def _outlines(ax, res, times) -> None:
    """The tractor's and the trailer's bodies at ``times`` [s] (those within the run)."""
    geometry = VehicleGeometry.for_params(res.scenario.params)
    for t in times:
        if t > res.t[-1]:
            continue
        q = res.q[int(np.searchsorted(res.t, t)), :4]
        boxes = vehicle_outlines(q, res.scenario.params.d, geometry)
        for name, color in (("tractor", "tab:red"), ("trailer", "0.2")):
            c = np.vstack([boxes[name], boxes[name][:1]])
            ax.plot(c[:, 0], c[:, 1], color=color, lw=0.7, alpha=0.8)


def _title(res, label: str) -> str:
    k_err = 100 * np.hypot(*(res.trailer[-1] - res.trailer_ref[-1]))
    heading = float(np.degrees(ts.model.wrap_angle(res.q[-1, 3] - res.q_ref[-1, 3])))
    heading = round(heading, 2) + 0.0  # not -0.00
    return (f"{label}: {res.status} at {res.t[-1]:.1f} s\n"
            f"K {k_err:.2f} cm, θ {heading:+.2f}° from K_r, θr")


def _run(sc, vehicle: str, controller: str):
    ctl = ts.HitchCascade() if controller == "HitchCascade" else None
    return ts.simulate(sc.replace(vehicle=vehicle), controller=ctl)


def manoeuvre_figure(out: Path, file: str, swept: bool) -> None:
    sc = load_scenario(EXAMPLES / file)
    stops = np.asarray(sc.path.stop_times)
    times = np.concatenate([stops, 0.5 * (stops[1:] + stops[:-1])])
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2), layout="constrained")
    for ax, (vehicle, controller) in zip(axes, [("active", "paper"), ("passive", "HitchCascade"),
                                                ("passive", "paper")], strict=True):
        res = _run(sc, vehicle, controller)
        plot_trajectory(res, ax=ax, title=_title(res, f"{vehicle}, {controller}"),
                        swept=res.swept_path() if swept else None)
        _outlines(ax, res, times)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def lotus_figure(out: Path) -> None:
    sc = ts.Scenario.paper(path=ts.paths.Lotus().backwards())
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.4), layout="constrained")
    for ax, (vehicle, controller) in zip(axes, [("active", "paper"), ("passive", "HitchCascade")],
                                         strict=True):
        res = _run(sc, vehicle, controller)
        m = res.metrics()
        offset, width = 100 * m["max_trailer_offset_m"], 100 * m["swept_path_width_m"]
        plot_trajectory(res, ax=ax, title=(
            f"lotus reversed, {vehicle}, {controller}: {res.status}\nafter 20 s: trailer offset "
            f"{offset:.2f} cm, swept {width:.2f} cm"))
        _outlines(ax, res, np.arange(0.0, 80.0, 10.0))
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def main() -> None:
    (HERE / "images").mkdir(exist_ok=True)
    jobs = {
        "reversing_docking": lambda out: manoeuvre_figure(out, "route_docking.toml", swept=False),
        "reversing_three_point_turn": lambda out: manoeuvre_figure(
            out, "three_point_turn.toml", swept=True),
        "reversing_lotus": lotus_figure,
    }
    for name, draw in jobs.items():
        out = HERE / "images" / f"{name}.png"
        draw(out)
        print(out)


if __name__ == "__main__":
    main()
