"""The experiment of Section 6 of Liu et al. (2020): both vehicles on the lotus, Tables 4 and 5.

:func:`run_paper` simulates :meth:`Scenario.paper` for the active and the passive vehicle and
computes their metrics; :func:`format_tables` prints Tables 4 and 5 with the computed values beside
the paper's. :data:`PAPER_REPORTED` holds the paper's published numbers (Tables 4 and 5), so that
nothing reported is typed into the code that computes.
"""

from __future__ import annotations

from dataclasses import dataclass

from trailersim.control.smc import SMCSettings
from trailersim.sim import Scenario, SimulationResult, simulate

__all__ = ["PAPER_REPORTED", "PaperRun", "run_paper", "format_tables", "improvement"]

#: Tables 4 and 5 of the paper (absolute areas of the error curves and the indices of eqs. 48–49).
PAPER_REPORTED = {
    "active": {
        "x1": 0.1838, "y1": 0.4659, "phi": 0.2615, "ef": 67.585,
        "x2": 0.1020, "y2": 0.5126, "theta": 0.0101, "er": 61.561,
        "v": 0.4935, "w1": 0.7219, "w2": 0.1939, "em": 140.93,
    },
    "passive": {
        "x1": 0.5356, "y1": 0.7868, "phi": 0.4062, "ef": 136.302,
        "x2": 0.6234, "y2": 0.3310, "theta": 0.4028, "er": 99.468,
        "v": 0.8176, "w1": 0.5087, "w2": 0.1987, "em": 152.5,
    },
    "improvement_percent": {"ef": 50.4, "er": 38.1, "em": 7.6},
    "source": "Liu, Yue, Guo, Zhang, European Journal of Control (2020), Tables 4 and 5",
}


def improvement(active: float, passive: float) -> float:
    """Improvement of active over passive in percent, ``100 (passive − active) / passive``."""
    return 100.0 * (passive - active) / passive if passive else float("nan")


@dataclass
class PaperRun:
    """Both runs of the experiment and their metrics."""

    active: SimulationResult
    passive: SimulationResult
    metrics: dict

    @property
    def ok(self) -> bool:
        return self.active.ok and self.passive.ok


def run_paper(seed: int = 0, known_disturbance: bool = False, **changes) -> PaperRun:
    """Simulate Section 6 for both vehicles and compute the metrics.

    Parameters
    ----------
    seed : int
        Seed of the disturbance's random part (eq. 47).
    known_disturbance : bool
        Use the paper's torque law with the true disturbance (``τ̂d = τd``), see docs/model.md §11.1.
    **changes
        Further :class:`Scenario` fields to change in both runs (e.g. ``duration``).

    Returns
    -------
    PaperRun
        ``metrics`` has the shape ``{"paper": PAPER_REPORTED, "active": M, "passive": M,
        "improvement_percent": {...}, "settings": {...}}``.
    """
    smc = SMCSettings(known_disturbance=known_disturbance)
    results = {}
    for vehicle in ("active", "passive"):
        sc = Scenario.paper(vehicle=vehicle, seed=seed, smc=smc, **changes)
        results[vehicle] = simulate(sc)
        if results[vehicle].status == "interrupted":  # Ctrl-C: stop here, run nothing more
            raise KeyboardInterrupt
    ma, mp = results["active"].metrics(), results["passive"].metrics()
    imp = {}
    for reading in ("signed_area", "iae"):
        imp[reading] = {
            k: improvement(ma[reading][k], mp[reading][k]) for k in ("ef", "er", "em")
        }
    imp["swept_path_width_m"] = improvement(ma["swept_path_width_m"], mp["swept_path_width_m"])
    metrics = {
        "paper": PAPER_REPORTED,
        "active": ma,
        "passive": mp,
        "improvement_percent": imp,
        "settings": {"seed": seed, "known_disturbance": known_disturbance, **{
            k: repr(v) for k, v in changes.items()}},
    }
    return PaperRun(results["active"], results["passive"], metrics)


def format_tables(metrics: dict) -> str:
    """Tables 4 and 5 as text: the paper's value beside the computed ones (both readings)."""
    rep = metrics["paper"]
    lines = []

    def table(title: str, rows: list[tuple[str, str]]) -> None:
        lines.append(title)
        lines.append(
            f"  {'vehicle':8s} {'term':7s} {'paper':>9s} {'|∫e dt|':>10s} {'∫|e| dt':>10s}"
        )
        for vehicle in ("active", "passive"):
            m = metrics[vehicle]
            for key, label in rows:
                lines.append(
                    f"  {vehicle:8s} {label:7s} {rep[vehicle][key]:9.4f} "
                    f"{m['signed_area'][key]:10.4f} {m['iae'][key]:10.4f}"
                )
        lines.append("")

    table(
        "Table 4 — posture tracking error indices (eq. 48)",
        [("x1", "x1"), ("y1", "y1"), ("phi", "phi"), ("ef", "ef"),
         ("x2", "x2"), ("y2", "y2"), ("theta", "theta"), ("er", "er")],
    )
    table(
        "Table 5 — velocity tracking error indices (eq. 49, u_r − u)",
        [("v", "v"), ("w1", "w1"), ("w2", "w2"), ("em", "em")],
    )
    imp = metrics["improvement_percent"]
    lines.append("Improvement of active over passive [%]")
    lines.append(f"  {'index':7s} {'paper':>8s} {'|∫e dt|':>10s} {'∫|e| dt':>10s}")
    for k in ("ef", "er", "em"):
        lines.append(
            f"  {k:7s} {rep['improvement_percent'][k]:8.1f} {imp['signed_area'][k]:10.1f} "
            f"{imp['iae'][k]:10.1f}"
        )
    lines.append("")
    transient = metrics["active"]["transient_s"]
    if "after_transient_from_s" in metrics["active"]:  # the run ended before the transient
        lines.append(f"Beyond the paper (over the whole run: it is not longer than the "
                     f"transient of {transient:g} s)")
    else:
        lines.append(f"Beyond the paper (after the transient of {transient:.0f} s)")
    lines.append(f"  {'':28s} {'active':>10s} {'passive':>10s}")
    for key, label in (("swept_path_width_m", "swept-path width [m]"),
                       ("max_trailer_offset_m", "max trailer offset [m]"),
                       ("max_tractor_offset_m", "max tractor offset [m]"),
                       ("hitch_error_rms_rad", "hitch-angle error RMS [rad]")):
        lines.append(
            f"  {label:28s} {metrics['active'][key]:10.4f} {metrics['passive'][key]:10.4f}"
        )
    nat = metrics["passive"].get("natural")
    if nat:
        lines.append(
            f"  passive trailer vs its natural reference: er = {nat['signed_area']['er']:.3f} "
            f"(|∫e dt|), {nat['iae']['er']:.3f} (∫|e| dt)"
        )
    qa, qpp = metrics["active"]["qp"], metrics["passive"]["qp"]
    lines.append(
        f"  QP solves: active {qa['solves']} (failures {qa['failures']}, median "
        f"{qa['median_solve_us']:.0f} µs), passive {qpp['solves']} (failures {qpp['failures']}, "
        f"median {qpp['median_solve_us']:.0f} µs)"
    )
    return "\n".join(lines)
