"""Figures of the studies: one panel per reduced coordinate, labelled axes with
units, and a log-scale error column that shows the convergence to zero."""

import io
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from studies.run_store import WriteAtomically

COORDINATES = ("$q_0$ (base attitude)", "$q_1$ (joint 1)", "$q_2$ (joint 2)")
CONTROLLER_LABELS = {
    "robust": "robust fixed-time (30)",
    "pd_like": "fixed-time PD-like (17)",
    "sliding_mode": "sliding mode (39)",
}
CONTROLLER_STYLES = {
    "robust": dict(color="C0", linestyle="-"),
    "pd_like": dict(color="C1", linestyle="--"),
    "sliding_mode": dict(color="C2", linestyle="-."),
}
CASE_STYLES = {
    f"case{k}": dict(color=f"C{k - 1}", linestyle=style)
    for k, style in zip((1, 2, 3, 4), ("-", "--", "-.", ":"), strict=True)
}
# |errors| below this are plotted at it: round-off, shown as "zero".
LOG_FLOOR = 1e-18


def _Window(t: np.ndarray, limit: float | None) -> slice:
    """The samples up to `limit`, and the first one after it (so that the plotted
    line reaches the edge of the axes)."""
    return slice(None) if limit is None else slice(0, np.searchsorted(t, limit) + 1)


def SaveFigure(figure, out: Path, stem: str) -> list[Path]:
    """Writes out/<stem>.png and .pdf, each atomically (a kill leaves the old
    file or the new one, never half of one)."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for suffix, options in (("png", {"dpi": 130}), ("pdf", {})):
        buffer = io.BytesIO()
        figure.savefig(buffer, format=suffix, **options)
        paths.append(WriteAtomically(out / f"{stem}.{suffix}", buffer.getvalue()))
    plt.close(figure)
    return paths


def PlotTracking(
    runs: dict[str, dict],
    styles: dict[str, dict],
    labels: dict[str, str],
    *,
    signal: str,
    desired: str | None,
    quantity: str,
    unit: str,
    title: str,
):
    """Left column: `signal` of every run per coordinate (with the desired
    trajectory dashed black); right column: |signal - desired| on a log scale."""
    figure, axes = plt.subplots(3, 2, figsize=(11, 8.5), sharex=True)
    for i in range(3):
        left, right = axes[i, 0], axes[i, 1]
        for name, run in runs.items():
            t, y = run["t"], run[signal][:, i]
            reference = run[desired][:, i] if desired else np.zeros_like(y)
            left.plot(t, y, label=labels[name], **styles[name])
            right.semilogy(
                t, np.maximum(np.abs(y - reference), LOG_FLOOR), **styles[name]
            )
        if desired:
            first = next(iter(runs.values()))
            left.plot(first["t"], first[desired][:, i], "k:", label="desired")
        left.set_ylabel(f"{COORDINATES[i]}\n{quantity} ({unit})")
        right.set_ylabel(f"|error| ({unit})")
        right.set_ylim(LOG_FLOOR / 10, None)
        for axis in (left, right):
            axis.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[0, 1].set_title(
        f"tracking error (log scale; below {LOG_FLOOR:g} plotted at {LOG_FLOOR:g})"
    )
    for axis in axes[-1]:
        axis.set_xlabel("time (s)")
    figure.suptitle(title)
    figure.tight_layout()
    return figure


def PlotTorques(
    runs: dict[str, dict],
    styles: dict[str, dict],
    labels: dict[str, str],
    *,
    title: str,
    zoom: float = 1.0,
):
    """Control torques per coordinate; right column: the first `zoom` seconds."""
    figure, axes = plt.subplots(3, 2, figsize=(11, 8.5), sharex="col")
    for i in range(3):
        for column, limit in ((0, None), (1, zoom)):
            axis = axes[i, column]
            for name, run in runs.items():
                t, tau = run["t"], run["tau"][:, i]
                keep = _Window(t, limit)
                axis.plot(t[keep], tau[keep], label=labels[name], **styles[name])
            axis.grid(True, alpha=0.3)
        axes[i, 0].set_ylabel(f"{COORDINATES[i]}\ntorque (N m)")
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[0, 1].set_title(f"first {zoom:g} s")
    axes[0, 1].set_xlim(0.0, zoom)
    for axis in axes[-1]:
        axis.set_xlabel("time (s)")
    figure.suptitle(title)
    figure.tight_layout()
    return figure


def PlotDisturbanceEstimate(run: dict, *, title: str, zoom: float = 0.25):
    """The plant's lumped disturbance delta and the observer's estimate: per
    coordinate over the run and its first `zoom` seconds, and the estimation
    error on a log scale."""
    figure = plt.figure(figsize=(11, 10))
    grid = figure.add_gridspec(4, 2)
    t = run["t"]
    for i in range(3):
        for column, limit in ((0, None), (1, zoom)):
            axis = figure.add_subplot(grid[i, column])
            keep = _Window(t, limit)
            axis.plot(t[keep], run["delta"][keep, i], "C3-", label="actual $\\delta$")
            axis.plot(
                t[keep],
                run["delta_hat"][keep, i],
                "C0--",
                label="estimate $\\hat\\delta$",
            )
            axis.grid(True, alpha=0.3)
            if column == 0:
                axis.set_ylabel(f"{COORDINATES[i]}\n(rad/s$^2$)")
            if i == 0:
                axis.set_title("0-30 s" if limit is None else f"first {zoom:g} s")
                if column == 0:
                    axis.legend(loc="best", fontsize=8)
    axis = figure.add_subplot(grid[3, :])
    for i in range(3):
        error = np.abs(run["delta_hat"][:, i] - run["delta"][:, i])
        axis.semilogy(
            t, np.maximum(error, LOG_FLOOR), label=COORDINATES[i], linewidth=0.8
        )
    axis.set_ylim(LOG_FLOOR / 10, None)
    axis.set_ylabel("$|\\hat\\delta - \\delta|$ (rad/s$^2$)")
    axis.set_xlabel("time (s)")
    axis.grid(True, alpha=0.3)
    axis.legend(loc="best", fontsize=8)
    figure.suptitle(title)
    figure.tight_layout()
    return figure
