"""Forwards and backwards, active and passive: the comparison table of docs/reversing.md.

The paper's experiment (the lotus of eq. 46, 80 s, the initial error of Section 6, eq. 47
unknown to the controller) driven forwards and in reverse gear (``Lotus().backwards()``), by the
active vehicle under the paper's cascade, and by the passive vehicle under the paper's cascade and
under the reversing cascade of Evestedt, Ljungqvist and Axehill (2016), ``ts.HitchCascade``; then
the manoeuvres with stops and cusps, ``examples/route_docking.toml`` and
``examples/three_point_turn.toml``, by the same three pairs.

    python examples/reversing.py                  # about 70 s (HitchCascade: the generic loop)
    python examples/reversing.py --csv table.csv  # the same, and the table as CSV

Lotus: measured after the transient (20 s, ``result.metrics()``), the largest trailer offset from
the path of P and the swept-path width (both in cm); the hitch angle over the whole run.
Manoeuvres: the final pose error of the trailer point K against its reference K_r at the last
sample (the goal, or where a jackknifed run stopped): position [cm] and heading θ − θr [deg].
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

import trailersim as ts
from trailersim.files import load_scenario

HERE = Path(__file__).resolve().parent

#: The initial error of Section 6 placed on the same side of the path, relative to the motion, in
#: reverse gear: the reference frame's x axis points against the motion there, so ex and ey
#: change sign (the heading error keeps its sign: it still turns the vehicle towards the path).
MIRRORED = (0.4, 0.2, math.pi / 5, math.pi / 20)

LOTUS = [
    ("active", "forward", "paper"),
    ("active", "reverse", "paper"),
    ("active", "reverse, mirrored qe(0)", "paper"),
    ("passive", "forward", "paper"),
    ("passive", "reverse", "paper"),
    ("passive", "forward", "HitchCascade"),
    ("passive", "reverse", "HitchCascade"),
]
MANOEUVRES = {"docking": "route_docking.toml", "three-point turn": "three_point_turn.toml"}
PAIRS = [("active", "paper"), ("passive", "paper"), ("passive", "HitchCascade")]

COLUMNS = ["manoeuvre", "vehicle", "gear", "controller", "status", "end_s", "er_iae",
           "trailer_offset_cm", "swept_cm", "max_hitch_deg", "final_K_error_cm",
           "final_heading_error_deg"]


def _run(sc, controller: str):
    return ts.simulate(sc, controller=ts.HitchCascade() if controller == "HitchCascade" else None)


def _common(res) -> dict:
    hitch = np.degrees(np.abs(res.model.hitch_angle(res.q))).max()
    k_err = np.hypot(*(res.trailer[-1] - res.trailer_ref[-1]))
    heading = ts.model.wrap_angle(res.q[-1, 3] - res.q_ref[-1, 3])
    return {"status": str(res.status), "end_s": round(float(res.t[-1]), 2),
            "er_iae": round(float(res.metrics()["iae"]["er"]), 2),
            "max_hitch_deg": round(float(hitch), 1), "final_K_error_cm": round(100 * k_err, 3),
            "final_heading_error_deg": round(float(np.degrees(heading)), 3) + 0.0}  # no -0.0


def lotus_rows() -> list[dict]:
    rows = []
    for vehicle, gear, controller in LOTUS:
        path = ts.paths.Lotus() if gear == "forward" else ts.paths.Lotus().backwards()
        sc = ts.Scenario.paper(vehicle=vehicle, path=path)
        if "mirrored" in gear:
            sc = sc.replace(initial_error=MIRRORED)
        res = _run(sc, controller)
        m = res.metrics()
        rows.append({"manoeuvre": "lotus", "vehicle": vehicle, "gear": gear,
                     "controller": controller, **_common(res),
                     "trailer_offset_cm": round(100 * m["max_trailer_offset_m"], 2),
                     "swept_cm": round(100 * m["swept_path_width_m"], 2)})
    return rows


def manoeuvre_rows() -> list[dict]:
    rows = []
    for name, file in MANOEUVRES.items():
        base = load_scenario(HERE / file)
        for vehicle, controller in PAIRS:
            res = _run(base.replace(vehicle=vehicle), controller)
            rows.append({"manoeuvre": name, "vehicle": vehicle, "gear": "route",
                         "controller": controller, **_common(res)})
    return rows


def print_tables(rows: list[dict]) -> None:
    print(f"{'vehicle':8} {'gear':23} {'controller':13} {'status':>10} {'end [s]':>8} "
          f"{'er (IAE)':>9} {'trailer off. [cm]':>18} {'swept [cm]':>11} {'max |hitch| [deg]':>18}")
    for r in rows:
        if r["manoeuvre"] == "lotus":
            print(f"{r['vehicle']:8} {r['gear']:23} {r['controller']:13} {r['status']:>10} "
                  f"{r['end_s']:8.2f} {r['er_iae']:9.2f} {r['trailer_offset_cm']:18.2f} "
                  f"{r['swept_cm']:11.2f} {r['max_hitch_deg']:18.1f}")
    print()
    print(f"{'manoeuvre':17} {'vehicle':8} {'controller':13} {'status':>10} {'end [s]':>8} "
          f"{'K error [cm]':>13} {'heading error [deg]':>20} {'max |hitch| [deg]':>18}")
    for r in rows:
        if r["manoeuvre"] != "lotus":
            print(f"{r['manoeuvre']:17} {r['vehicle']:8} {r['controller']:13} {r['status']:>10} "
                  f"{r['end_s']:8.2f} {r['final_K_error_cm']:13.3f} "
                  f"{r['final_heading_error_deg']:20.3f} {r['max_hitch_deg']:18.1f}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--csv", type=Path, metavar="PATH",
                        help="also write the table (every run, every column) as CSV")
    args = parser.parse_args(argv)
    rows = lotus_rows() + manoeuvre_rows()
    print_tables(rows)
    if args.csv is not None:
        with open(args.csv, "w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
        print(f"\nwrote {args.csv}")


if __name__ == "__main__":
    main()
