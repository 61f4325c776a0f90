"""Learning-curve figure from a training run's progress.csv."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PANELS = (
    ("mean_step_reward", "mean step reward"),
    ("success_fraction", "episodes ending in a goal mode"),
    ("peak_contact_force_n", "peak non-foot contact force [N]"),
    ("peak_base_net_force_n", "peak base net force [N]"),
)


def read_progress(path: Path) -> dict[str, np.ndarray]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} has no rows")
    # A resumed run appends: keep the last row written for each iteration.
    by_it = {int(r["iteration"]): r for r in rows}
    its = sorted(by_it)
    return {k: np.array([float(by_it[i][k]) for i in its]) for k in rows[0]}


def _smooth(y: np.ndarray, k: int = 10) -> np.ndarray:
    """Running mean over the last k finite values (episode stats arrive every few iterations)."""
    out = np.full_like(y, np.nan)
    for i in range(len(y)):
        w = y[max(0, i - k + 1) : i + 1]
        w = w[np.isfinite(w)]
        if w.size:
            out[i] = w.mean()
    return out


def plot_curves(progress: Path, out: Path, title: str) -> Path:
    d = read_progress(progress)
    steps_m = d["env_steps"] / 1e6
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4 * len(PANELS), 3.2))
    for ax, (key, label) in zip(axes, PANELS):
        ax.plot(steps_m, d[key], color="0.8", lw=0.8)
        ax.plot(steps_m, _smooth(d[key]), color="C0", lw=1.6)
        ax.set_xlabel("environment steps [M]")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    hours = d["wall_s"][-1] / 3600
    fig.suptitle(f"{title}: {steps_m[-1]:.1f} M steps, {hours:.2f} h wall-clock", fontsize=11)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
