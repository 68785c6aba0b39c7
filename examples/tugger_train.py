"""Trains side by side: a tractor with three carts, every cart steered (active) against the
traditional towed train (passive), on the paper's lotus and on a warehouse route.

    python examples/tugger_train.py                    # the table of docs/trains.md
    python examples/tugger_train.py --csv trains.csv   # and the rows as CSV
    python examples/tugger_train.py --trailers 5       # another train length

Per cart: its off-tracking (the largest distance of its axle midpoint K_i from the tractor's
path after the transient, ``metrics()["carts"][i]["off_tracking_m"]``) and its largest hitch
angle; for the train: the swept band of P and every K_i (``metrics()["train"]``).
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path

import trailersim as ts
from trailersim.files import load_scenario
from trailersim.model import MAX_TRAILERS, with_trailers

HERE = Path(__file__).resolve().parent


def scenarios(trailers: int) -> list[tuple[str, ts.Scenario]]:
    tugger = load_scenario(HERE / "tugger_train.toml")
    return [
        ("lotus (paper, Section 6)", ts.Scenario.paper(trailers=trailers)),
        ("warehouse route", tugger),
    ]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trailers", type=int, default=3, help="carts per train (default 3)")
    ap.add_argument("--csv", type=Path, help="also write the rows to this CSV file")
    args = ap.parse_args(argv)
    if not 1 <= args.trailers <= MAX_TRAILERS:
        ap.error(f"--trailers = {args.trailers} is invalid: give 1 to {MAX_TRAILERS}")
    n = args.trailers
    rows = []
    for where, base in scenarios(n):
        for kind in ("active", "passive"):
            sc = base.replace(vehicle=with_trailers(kind, n, base.params))
            start = time.perf_counter()
            res = ts.simulate(sc)
            m = res.metrics(swept=False)
            carts = m.get("carts") or [{
                "off_tracking_m": m["max_trailer_offset_m"],
                "hitch_max_rad": float(abs(res.hitch_angles()[-1, 0]))}]
            rows.append({
                "path": where, "vehicle": kind, "status": res.status,
                **{f"cart{i + 1}_off_tracking_cm": round(100 * c["off_tracking_m"], 2)
                   for i, c in enumerate(carts)},
                **{f"cart{i + 1}_max_hitch_deg": round(math.degrees(c["hitch_max_rad"]), 1)
                   for i, c in enumerate(carts)},
                "train_swept_cm": round(100 * m.get("train", {}).get(
                    "swept_path_width_m", m["swept_path_width_m"]), 1),
                "tractor_offset_cm": round(100 * m["max_tractor_offset_m"], 2),
                "compute_s": round(time.perf_counter() - start, 2),
            })
    keys = list(rows[0])
    widths = [max(len(k), *(len(str(r[k])) for r in rows)) for k in keys]
    print("  ".join(k.rjust(w) for k, w in zip(keys, widths)))
    for r in rows:
        print("  ".join(str(r[k]).rjust(w) for k, w in zip(keys, widths)))
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.csv}")


if __name__ == "__main__":
    main()
