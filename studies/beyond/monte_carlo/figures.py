"""The Monte Carlo study's figures (OUT/monte_carlo/figures/): the ECDF of the
settling time, histograms over the settled runs, settling time against the
sampled parameters, and the worst runs' trajectories re-simulated from their
rows (WorstRows picks them)."""

from pathlib import Path

import numpy as np

__all__ = [
    "WORST_RUNS",
    "SCATTER",
    "WorstRows",
    "WriteFigures",
]

#: Worst runs re-simulated for the trajectory figure.
WORST_RUNS = 4
#: The sampled parameters of the scatter figure.
SCATTER = ("plant_mt", "plant_It", "plant_I0", "plant_a3", "disturbance_amplitude_0",
           "disturbance_frequency_0", "q0_0", "torque_limit_0")  # fmt: skip


def WorstRows(rows: list[dict], count: int) -> list[dict]:
    """The `count` worst runs: failed/diverged first, then unsettled (largest
    final error), then the slowest to settle."""

    def Badness(row):
        if row["status"] != "ok":
            return (2, 0.0)
        if not row["settled"]:
            return (1, row.get("final_error") or 0.0)
        return (0, row["settling_time_1e-3"])

    return sorted(rows, key=Badness, reverse=True)[:count]


def _SettlingTimeEcdf(plt, rows: list[dict], duration: float):
    # Unsettled runs never reach the settling time, so the curve ends at the
    # settled fraction.
    figure, axis = plt.subplots(figsize=(6, 4))
    for label in ("1e-3", "1e-4"):
        times = np.sort([r[f"settling_time_{label}"] for r in rows if r.get("settled")
                         and r.get(f"settling_time_{label}") is not None])  # fmt: skip
        if len(times):
            fraction = np.arange(1, len(times) + 1) / len(rows)
            axis.step(times, fraction, where="post", label=f"|q_e| < {label} rad")
    axis.set_xlim(0, duration)
    axis.set_ylim(0, 1.02)
    axis.set_xlabel("settling time (s)")
    axis.set_ylabel("fraction of all runs settled")
    axis.set_title(f"ECDF of the settling time ({len(rows)} runs)")
    axis.grid(alpha=0.3)
    if axis.get_legend_handles_labels()[0]:
        axis.legend()
    return figure


def _Histograms(plt, rows: list[dict]):
    figure, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    for axis, key, label in zip(
        axes,
        ("settling_time_1e-3", "max_abs_tau", "observer_convergence_time"),
        ("settling time 1e-3 (s)", "max |tau| commanded (N m)",
         "observer convergence (s)"),
        strict=True,
    ):  # fmt: skip
        values = [
            r.get(key) for r in rows if r.get("settled") and r.get(key) is not None
        ]
        axis.hist(values, bins=30, color="C0")
        axis.set_xlabel(label)
        axis.set_ylabel("runs")
    figure.suptitle("Settled runs")
    figure.tight_layout()
    return figure


def _SettlingTimeScatter(plt, rows: list[dict], duration: float):
    figure, axes = plt.subplots(2, 4, figsize=(14, 6), sharey=True)
    for axis, key in zip(axes.flat, SCATTER, strict=True):
        ok = [r for r in rows if r.get(key) is not None]
        x = [r[key] for r in ok]
        y = [r["settling_time_1e-3"] if r.get("settled") else duration for r in ok]
        colors = ["C0" if r.get("settled") else "C3" for r in ok]
        axis.scatter(x, y, s=8, c=colors)
        axis.set_xlabel(key)
    for axis in axes[:, 0]:
        axis.set_ylabel("settling time 1e-3 (s)\n(red: not settled)")
    figure.tight_layout()
    return figure


def _WorstRuns(plt, worst: dict[int, dict]):
    figure, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, (index, row) in enumerate(worst.items()):
        arrays = row.get("arrays")
        if not arrays:
            continue
        t = arrays["t"]
        label = f"run {index}: {row['status']}"
        if not row["settled"]:
            label += ", not settled"
        error = np.max(np.abs(arrays["q"] - arrays["q_d"]), axis=1)
        axes[0].semilogy(t, error, color=f"C{k}", label=label)
        axes[1].plot(t, np.max(np.abs(arrays["tau"]), axis=1), color=f"C{k}")
    axes[0].axhline(1e-3, color="k", linestyle=":", linewidth=0.8)
    axes[0].set_ylabel("max_i |q_e,i| (rad)")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    axes[1].set_ylabel("max_i |tau_i| commanded (N m)")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title("The worst runs, re-simulated from their rows")
    figure.tight_layout()
    return figure


def WriteFigures(folder: Path, rows: list[dict], worst: dict[int, dict]) -> list[str]:
    """folder/figures/: settling_time_ecdf, histograms, settling_time_scatter
    and (when `worst`, run index -> row with its arrays, is not empty)
    worst_runs. A figure that cannot be drawn (e.g. an input at overflow scale
    on its axis) is left out; returns a note for each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from studies.paper.figures import SaveFigure

    figures = folder / "figures"
    ran = [row for row in rows if row["status"] != "not_run"] or rows
    duration = max(row["duration"] for row in rows)
    drawings = {
        "settling_time_ecdf": lambda: _SettlingTimeEcdf(plt, ran, duration),
        "histograms": lambda: _Histograms(plt, ran),
        "settling_time_scatter": lambda: _SettlingTimeScatter(plt, ran, duration),
    }
    if worst:
        drawings["worst_runs"] = lambda: _WorstRuns(plt, worst)
    notes = []
    for name, Draw in drawings.items():
        try:
            SaveFigure(Draw(), figures, name)
        except Exception as error:
            plt.close("all")
            problem = f"{type(error).__name__}: {error}".splitlines()[0]
            notes.append(f"figure {name} left out: {problem}")
    return notes
