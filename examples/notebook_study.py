"""A study from Python, as in a notebook: scenario files, a sweep, the table, a summary, a plot.

    python examples/notebook_study.py                      # 100 seeds x 40 s, all cores
    python examples/notebook_study.py --seeds 8 --duration 5 --scheduler local

Each step is one call of the API behind ``trailersim run`` and ``trailersim sweep``; paste them
into notebook cells as they are. (In a script, a study runs worker processes, so it must be
started under ``if __name__ == "__main__":`` — a notebook needs no such guard.)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import trailersim
from trailersim.batch import Axis, format_summary, load_study, run_study, summarize
from trailersim.files import load_scenario, scenario_to_dict
from trailersim.plotting import plot_study

HERE = Path(__file__).resolve().parent


def main(seeds: int | None = None, duration: float | None = None, scheduler: str | None = None,
         out: Path | None = None, progress: bool = True):
    # 1. One scenario from a file: a Scenario like any other.
    scenario = load_scenario(HERE / "warehouse_route.toml")
    result = trailersim.simulate(scenario.replace(duration=duration or scenario.duration))
    print(f"warehouse route: {result.status}, trailer index er = "
          f"{result.metrics()['iae']['er']:.2f}")
    print("its vehicle parameters in the file:", scenario_to_dict(scenario)["params"])

    # 2. A study: the seeds Monte Carlo of examples/study_seeds.toml, optionally made smaller.
    study = load_study(HERE / "study_seeds.toml")
    if duration is not None:
        study = study.with_base({"duration": duration})
    if seeds is not None:
        study = study.replace(axes=(Axis(fields=("seed",), values=tuple(range(seeds))),))

    # 3. Run it: local processes by default, a Dask cluster with scheduler="tcp://host:8786"
    #    (or "local" for a LocalCluster). The same rows whatever the engine.
    df = run_study(study, scheduler=scheduler, out=out, progress=progress)
    print(df[["run", "seed", "status", "iae.ef", "iae.er", "swept_path_width_m"]].head())
    print(f"{df.attrs['timing']['runs_per_s']:.1f} runs/s on {df.attrs['timing']['engine']}")

    # 4. The spread of every metric, and the terminal summary of `trailersim sweep`.
    stats = summarize(df, ["iae.ef", "iae.er", "iae.em"])
    print(stats[["mean", "std", "max", "worst_run"]])
    print(format_summary(df, study))

    # 5. Figures: the distribution over the seeds (returns matplotlib figures).
    figures = plot_study(df, study)
    return df, figures


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 100)")
    parser.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    parser.add_argument("--scheduler", default=None, help="Dask scheduler address or 'local'")
    parser.add_argument("--out", type=Path, default=None, help="folder for the tables")
    args = parser.parse_args()
    main(args.seeds, args.duration, args.scheduler, args.out)
