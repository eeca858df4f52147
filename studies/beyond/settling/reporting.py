"""The settling-time study's figures and its table of the supremum estimates
(parts 1-2), from the summary of studies.beyond.settling.sweep."""

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from studies.beyond.settling.sweep import OBSERVER_CASES
from studies.beyond.settling.theory import NOMINAL_LAWS
from studies.engine.tables import WriteTable
from studies.paper.figures import SaveFigure

__all__ = [
    "OBSERVER_LABELS",
    "LAW_LABELS",
    "LAW_COLORS",
    "OBSERVER_COLORS",
    "PlotNominal",
    "PlotWorstDirection",
    "PlotObserver",
    "WriteSupremumTable",
]

OBSERVER_LABELS = {
    "b0": "b = 0",
    "b_constant": "b = 0.9 mu2/2 (constant)",
    "b_sinusoid": "b = mu2/2 sin(15 t)",
}
LAW_LABELS = {
    "fixed_time": "fixed-time (18), paper's gains",
    "finite_time": "finite-time (h1 = h2 = 0)",
    "linear": "linear PD (same small-error settling)",
}
LAW_COLORS = {"fixed_time": "C0", "finite_time": "C1", "linear": "C2"}
OBSERVER_COLORS = {"b0": "C0", "b_constant": "C3", "b_sinusoid": "C4"}


def _Finite(values) -> np.ndarray:
    """The values as floats, None (inf or nan in the JSON) as inf."""
    return np.array([math.inf if v is None else float(v) for v in values], float)


def PlotNominal(summary: dict, out: Path) -> list[Path]:
    figure, axes = plt.subplots(figsize=(8, 5.2))
    laws = summary["laws"]
    for name in NOMINAL_LAWS:
        entry = laws.get(f"nominal.{name}")
        if not entry:
            continue
        radii = entry["radii"]
        color = LAW_COLORS[name]
        axes.plot(
            radii,
            _Finite(entry["settling"]["worst"]),
            "-o",
            ms=3,
            color=color,
            label=f"{LAW_LABELS[name]}: settling to 1e-4",
        )
        arrival = _Finite(entry["arrival"]["worst"])
        if np.isfinite(arrival).any():
            axes.plot(
                radii,
                arrival,
                "--",
                color=color,
                label=f"{LAW_LABELS[name]}: exact arrival",
            )
        else:
            axes.plot([], [], " ", label=f"{LAW_LABELS[name]}: never arrives (inf)")
    t1 = summary["theorem3"]["T1_nominal_supremum"]
    if t1:
        axes.axhline(
            t1,
            color="k",
            lw=0.8,
            ls=":",
            label=f"fixed-time supremum estimate {t1:.2f} s",
        )
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_xlabel("initial error |(q_e, v_e)(0)| (rad, rad/s)")
    axes.set_ylabel("worst-case settling time over directions (s)")
    axes.set_title("Nominal error dynamics (18): settling time against initial error")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=7.5, loc="upper left")
    figure.tight_layout()
    return SaveFigure(figure, out, "settling_nominal")


def PlotWorstDirection(summary: dict, out: Path) -> list[Path]:
    figure, axes = plt.subplots(figsize=(8, 4.5))
    for group, entry in summary["laws"].items():
        kind, name = group.split(".", 1)
        label = LAW_LABELS.get(name) or f"observer, {OBSERVER_LABELS[name]}"
        color = LAW_COLORS.get(name) or OBSERVER_COLORS[name]
        marker = "o" if kind == "nominal" else "s"
        axes.plot(
            entry["radii"],
            np.degrees(entry["settling"]["worst_angle"]),
            marker=marker,
            ms=3,
            lw=0.8,
            color=color,
            ls="-" if kind == "nominal" else "-.",
            label=f"{label} (settling)",
        )
    axes.set_xscale("log")
    axes.set_xlabel("initial error |x(0)| (rad, rad/s)")
    axes.set_ylabel("worst direction atan2(x2(0), x1(0)) (deg)")
    axes.set_title("Direction of the worst initial error (settling to 1e-4)")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=7, ncol=2)
    figure.tight_layout()
    return SaveFigure(figure, out, "worst_direction")


def PlotObserver(summary: dict, out: Path) -> list[Path]:
    figure, axes = plt.subplots(figsize=(8, 5))
    for case in OBSERVER_CASES:
        entry = summary["laws"].get(f"observer.{case}")
        if not entry:
            continue
        axes.plot(
            entry["radii"],
            _Finite(entry["arrival"]["worst"]),
            "-o",
            ms=3,
            color=OBSERVER_COLORS[case],
            label=f"simulated, {OBSERVER_LABELS[case]}: exact arrival",
        )
    b0 = summary["laws"].get("observer.b0")
    if b0:
        axes.plot(
            b0["radii"],
            b0["computed_worst_on_grid"],
            "kx",
            ms=5,
            label="computed T(x0) (b = 0), worst of the grid's directions",
        )
    bound = summary["observer_bound"]
    axes.axhline(
        bound["supremum"],
        color="k",
        lw=1.0,
        ls="--",
        label=f"computed bound (b = 0): {bound['supremum']:.4f} s",
    )
    axes.set_xscale("log")
    axes.set_xlabel("initial error |(x1, x2)(0)| (rad/s, rad/s^2)")
    axes.set_ylabel("worst-case arrival time over directions (s)")
    axes.set_title("Observer error dynamics (16): arrival time against initial error")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    return SaveFigure(figure, out, "observer")


def WriteSupremumTable(summary: dict, out: Path) -> list[Path]:
    header = [
        "law",
        "sup settling (s)",
        "at |x0|",
        "sup arrival (s)",
        "at |x0|",
        "angle (deg)",
        "growth d log T / d log R, last decade",
        "how found",
    ]
    rows = []
    sweep = summary["sweep"]
    for group, entry in summary["laws"].items():
        kind, name = group.split(".", 1)
        label = LAW_LABELS.get(name) or f"observer (16), {OBSERVER_LABELS[name]}"
        arrival = entry["arrival"]
        rows.append(
            [
                label,
                entry["settling"]["supremum"],
                entry["settling"]["at_radius"],
                "inf"
                if arrival["supremum_finite"] is None
                else arrival["supremum_finite"],
                arrival["at_radius"],
                round(math.degrees(entry["settling"]["at_angle"]), 2),
                entry["settling"]["growth_last_decade"],
                f"{len(entry['radii'])} radii, {entry['grid_angles']} angles + "
                f"{sweep['golden_refinements_per_notion']} golden steps, "
                f"{sweep['scheme']} accuracy {sweep['accuracy']:g}",
            ]
        )
    bound = summary["observer_bound"]
    rows.append(
        [
            "observer (16), b = 0: computed bound",
            None,
            None,
            bound["supremum"],
            "inf (extrapolated)",
            None,
            None,
            bound["method"],
        ]
    )
    paths = WriteTable(out, "settling_time", header, rows)
    return paths
