"""Learning-curve figure from a training run's progress.csv."""

from __future__ import annotations

import csv
from collections.abc import Sequence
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

X_AXES = {"steps": ("environment steps [M]", "env_steps", 1e6), "wall": ("wall-clock [h]", "wall_s", 3600.0)}
X_KEYS = tuple(key for _, key, _ in X_AXES.values())


def read_progress(path: Path) -> dict[str, np.ndarray]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} has no rows")
    missing = [k for k in ("iteration", *X_KEYS, *(key for key, _ in PANELS)) if k not in rows[0]]
    if missing:
        raise ValueError(f"{path} lacks the column(s) {', '.join(missing)}")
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


def plot_curves(
    progress: Sequence[Path],
    out: Path,
    title: str,
    labels: Sequence[str] = (),
    x: str = "steps",
    max_steps: float | None = None,
) -> Path:
    """One run (raw and smoothed), or several runs' smoothed curves on shared axes (with ``labels``).

    max_steps: drop each run's iterations past this many environment steps.
    """
    if labels and len(labels) != len(progress):
        raise ValueError(f"{len(labels)} labels for {len(progress)} progress files")
    x_label, x_key, x_unit = X_AXES[x]
    runs = [read_progress(p) for p in progress]
    if max_steps is not None:
        runs = [{k: v[d["env_steps"] <= max_steps] for k, v in d.items()} for d in runs]
        if any(len(d["env_steps"]) == 0 for d in runs):
            raise ValueError(f"a run has no iteration within {max_steps:g} environment steps")
    single = len(runs) == 1
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4 * len(PANELS), 3.2))
    for ax, (key, label) in zip(axes, PANELS):
        for i, d in enumerate(runs):
            xs = d[x_key] / x_unit
            ax.plot(xs, d[key], color="0.8" if single else f"C{i}", lw=0.8, alpha=1.0 if single else 0.25)
            ax.plot(xs, _smooth(d[key]), color=f"C{i}", lw=1.6, label=labels[i] if labels else None)
        ax.set_xlabel(x_label)
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    if labels:
        axes[0].legend(fontsize=8)
    if single:
        d = runs[0]
        title = f"{title}: {d['env_steps'][-1] / 1e6:.1f} M steps, {d['wall_s'][-1] / 3600:.2f} h wall-clock"
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
