"""Figures of ``gyf reproduce``: the phase plane and mean ± std curves over time (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - the backend is chosen before pyplot loads
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

# A region: (label, (g_z low, g_z high), (mean thigh low, mean thigh high) rad).
Region = tuple[str, tuple[float, float], tuple[float, float]]


def phase_plane_figure(panels: dict[str, dict[str, np.ndarray]], regions: list[Region], out: Path, title: str) -> Path:
    """One panel per controller, stacked: each start's mean trajectory (T, 2) = (mean thigh rad, g_z).

    panels: controller label -> start label -> (T, 2) curve; red dots mark starts, triangles ends,
    shaded rectangles the attraction regions.
    """
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 4.2 * len(panels)), sharex=True, squeeze=False)
    colors = plt.get_cmap("tab10").colors
    for ax, (panel, curves) in zip(axes[:, 0], panels.items()):
        for i, (label, gz_range, thigh_range) in enumerate(regions):
            ax.add_patch(
                Rectangle(
                    (thigh_range[0], gz_range[0]),
                    thigh_range[1] - thigh_range[0],
                    gz_range[1] - gz_range[0],
                    color="0.5",
                    alpha=0.15 + 0.05 * i,
                    lw=0,
                )
            )
            ax.text(np.mean(thigh_range), gz_range[1] + 0.03, label, ha="center", va="bottom", fontsize=8, color="0.3")
        for j, (start, xy) in enumerate(curves.items()):
            c = colors[j % len(colors)]
            ax.plot(xy[:, 0], xy[:, 1], color=c, lw=1.5, label=start)
            ax.plot(xy[0, 0], xy[0, 1], "o", color="red", ms=6, zorder=3)
            ax.plot(xy[-1, 0], xy[-1, 1], "^", color=c, mec="black", ms=8, zorder=3)
        ax.set_title(panel)
        ax.set_ylabel("projected gravity $g_z$")
        ax.set_ylim(-1.15, 1.25)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="center right")
    axes[-1, 0].set_xlabel("mean hip-thigh angle [rad]")
    return _save(fig, out, title)


def _save(fig, out: Path, title: str) -> Path:
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def band_figure(
    t_s: np.ndarray, panels: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]], out: Path, title: str, xlabel: str
) -> Path:
    """Side-by-side panels (y label -> curve label -> (mean (T,), std (T,))) over t_s (T,), ±std shaded."""
    fig, axes = plt.subplots(1, len(panels), figsize=(6.0 * len(panels), 3.8), squeeze=False)
    colors = plt.get_cmap("tab10").colors
    for ax, (ylabel, curves) in zip(axes[0], panels.items()):
        for j, (label, (mean, std)) in enumerate(curves.items()):
            c = colors[j % len(colors)]
            ax.plot(t_s, mean, color=c, lw=1.2, label=label)
            ax.fill_between(t_s, mean - std, mean + std, color=c, alpha=0.2, lw=0)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, out, title)


def sweep_figure(
    grid: dict[str, dict[str, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]]],
    xlabel: str,
    out: Path,
    nominal: float | None = None,
    trained: tuple[float, float] | None = None,
) -> Path:
    """Rows: metrics (grid's keys, the y labels); columns: scenarios. Each method's mean against the condition
    with its 95 % band: x (K,), mean (K,), half-width (K,). ``trained`` (low, high) is shaded light grey,
    a single value as a wide grey line."""
    metrics = list(grid)
    scenarios = list(grid[metrics[0]])
    fig, axes = plt.subplots(
        len(metrics), len(scenarios), figsize=(4.2 * len(scenarios), 3.0 * len(metrics)), squeeze=False
    )
    for r, metric in enumerate(metrics):
        for col, sc in enumerate(scenarios):
            ax = axes[r][col]
            for label, (x, mean, half) in grid[metric][sc].items():
                (line,) = ax.plot(x, mean, marker="o", label=label)
                ax.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.2)
            if trained is not None:
                label = "trained range" if (r, col) == (0, 0) else None  # once, in the legend
                if trained[1] > trained[0]:
                    ax.axvspan(*trained, color="0.9", zorder=0, label=label)
                else:
                    ax.axvline(trained[0], color="0.9", linewidth=8, zorder=0, label=label)
            if nominal is not None:
                ax.axvline(nominal, color="0.6", linestyle=":", linewidth=1)
            if r == 0:
                ax.set_title(sc)
            if r == len(metrics) - 1:
                ax.set_xlabel(xlabel)
            ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
