"""Figures of the studies: one panel per reduced coordinate, labelled axes with
units, and a log-scale error column that shows the convergence to zero."""

import io
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from studies.engine.run_store import WriteAtomically

__all__ = [
    "COORDINATES",
    "CoordinateLabels",
    "CONTROLLER_LABELS",
    "CONTROLLER_STYLES",
    "CASE_STYLES",
    "LOG_FLOOR",
    "SaveFigure",
    "PlotTracking",
    "PlotTorques",
    "PlotDisturbanceEstimate",
    "PlotErrorNorms",
    "PlotTorqueNorms",
    "PlotBaseAttitude",
]

COORDINATES = ("$q_0$ (base attitude)", "$q_1$ (joint 1)", "$q_2$ (joint 2)")


def CoordinateLabels(n: int) -> tuple[str, ...]:
    """Axis labels of n reduced coordinates (the planar benchmark's for n = 3)."""
    return (
        COORDINATES
        if n == len(COORDINATES)
        else tuple(f"$q_{{{i}}}$" for i in range(n))
    )


def _Size(runs: dict[str, dict]) -> int:
    return next(iter(runs.values()))["q"].shape[1]


CONTROLLER_LABELS = {
    "robust": "robust fixed-time (30)",
    "robust_continuous": "robust fixed-time (30), continuous",
    "sampled_robust": "robust fixed-time (30), sampled-data",
    "pd_like": "fixed-time PD-like (17)",
    "sliding_mode": "sliding mode (39)",
}
CONTROLLER_STYLES = {
    "robust": dict(color="C0", linestyle="-"),
    "robust_continuous": dict(color="C3", linestyle=":"),
    "sampled_robust": dict(color="C4", linestyle=(0, (5, 1))),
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
    n = _Size(runs)
    labels_q = CoordinateLabels(n)
    figure, axes = plt.subplots(n, 2, figsize=(11, 2.8 * n + 0.1), sharex=True)
    for i in range(n):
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
        left.set_ylabel(f"{labels_q[i]}\n{quantity} ({unit})")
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
    n = _Size(runs)
    labels_q = CoordinateLabels(n)
    figure, axes = plt.subplots(n, 2, figsize=(11, 2.8 * n + 0.1), sharex="col")
    for i in range(n):
        for column, limit in ((0, None), (1, zoom)):
            axis = axes[i, column]
            for name, run in runs.items():
                t, tau = run["t"], run["tau"][:, i]
                keep = _Window(t, limit)
                axis.plot(t[keep], tau[keep], label=labels[name], **styles[name])
            axis.grid(True, alpha=0.3)
        axes[i, 0].set_ylabel(f"{labels_q[i]}\ntorque (N m)")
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
    n = run["q"].shape[1]
    labels_q = CoordinateLabels(n)
    figure = plt.figure(figsize=(11, 2.5 * (n + 1)))
    grid = figure.add_gridspec(n + 1, 2)
    t = run["t"]
    for i in range(n):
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
                axis.set_ylabel(f"{labels_q[i]}\n(rad/s$^2$)")
            if i == 0:
                axis.set_title("0-30 s" if limit is None else f"first {zoom:g} s")
                if column == 0:
                    axis.legend(loc="best", fontsize=8)
    axis = figure.add_subplot(grid[n, :])
    for i in range(n):
        error = np.abs(run["delta_hat"][:, i] - run["delta"][:, i])
        axis.semilogy(t, np.maximum(error, LOG_FLOOR), label=labels_q[i], linewidth=0.8)
    axis.set_ylim(LOG_FLOOR / 10, None)
    axis.set_ylabel("$|\\hat\\delta - \\delta|$ (rad/s$^2$)")
    axis.set_xlabel("time (s)")
    axis.grid(True, alpha=0.3)
    axis.legend(loc="best", fontsize=8)
    figure.suptitle(title)
    figure.tight_layout()
    return figure


def PlotErrorNorms(runs: dict[str, dict], styles, labels, *, title: str):
    """For models with many coordinates: max_i |q_e,i| and max_i |v_e,i| of
    every run on a log scale, and the desired trajectory of each coordinate."""
    figure, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    first = next(iter(runs.values()))
    for i in range(first["q_d"].shape[1]):
        axes[0].plot(first["t"], first["q_d"][:, i], linewidth=0.8)
    axes[0].set_ylabel("desired $q_{d,i}$ (rad)")
    for name, run in runs.items():
        for axis, signal, desired in ((axes[1], "q", "q_d"), (axes[2], "v", "v_d")):
            error = np.abs(run[signal] - run[desired]).max(axis=1)
            axis.semilogy(run["t"], np.maximum(error, LOG_FLOOR), label=labels[name],
                          **styles[name])  # fmt: skip
    axes[1].set_ylabel("$\\max_i |q_{e,i}|$ (rad)")
    axes[2].set_ylabel("$\\max_i |v_{e,i}|$ (rad/s)")
    for axis in axes[1:]:
        axis.set_ylim(LOG_FLOOR / 10, None)
    for axis in axes:
        axis.grid(True, alpha=0.3)
    axes[1].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    figure.suptitle(title)
    figure.tight_layout()
    return figure


def PlotTorqueNorms(runs: dict[str, dict], styles, labels, *, title: str):
    """One panel per run: every coordinate's torque over time."""
    figure, axes = plt.subplots(len(runs), 1, figsize=(10, 3 * len(runs) + 0.5),
                                sharex=True, squeeze=False)  # fmt: skip
    for axis, (name, run) in zip(axes[:, 0], runs.items(), strict=True):
        for i in range(run["tau"].shape[1]):
            axis.plot(
                run["t"], run["tau"][:, i], linewidth=0.8, label=f"$\\tau_{{{i}}}$"
            )
        axis.set_title(labels[name], fontsize=10)
        axis.set_ylabel("torque (N m)")
        axis.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=5)
    axes[-1, 0].set_xlabel("time (s)")
    figure.suptitle(title)
    figure.tight_layout()
    return figure


def PlotBaseAttitude(runs: dict[str, dict], styles, labels, *, title: str):
    """The base's roll, pitch and yaw (the first three base_pose entries of an
    rpy base) of every run."""
    figure, axes = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True)
    for i, angle in enumerate(("roll", "pitch", "yaw")):
        for name, run in runs.items():
            axes[i].plot(run["t"], np.degrees(run["base_pose"][:, i]),
                         label=labels[name], **styles[name])  # fmt: skip
        axes[i].set_ylabel(f"base {angle} (deg)")
        axes[i].grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    figure.suptitle(title)
    figure.tight_layout()
    return figure
