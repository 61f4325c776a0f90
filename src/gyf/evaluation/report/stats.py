"""The report's statistics, pure functions of arrays and summaries (tests/test_reproduce.py checks them by hand)."""

from __future__ import annotations

import numpy as np

from gyf.evaluation.plots import Region
from gyf.sim.batch_sim import SUBSTEPS
from gyf.tasks.modes import REGULAR, REVERSED, STANDING, ModeThresholds
from gyf.tasks.observations import projected_gravity

THIGH_JOINTS = np.array([1, 4, 7, 10])  # thigh of FR, FL, RR, RL in the 12 joints

# Phase-plane attraction regions: the classifier's g_z bands (``ModeThresholds``) times the mode's
# nominal mean thigh angle +- this; drawn to read the plot, not computed basins of attraction.
REGION_THIGH_HALF_WIDTH_RAD = 0.5


def phase_regions(th: ModeThresholds = ModeThresholds()) -> list[Region]:
    """The three attraction regions, the paper's A (regular), B (standing), C (reversed), in that order."""
    w = REGION_THIGH_HALF_WIDTH_RAD

    def thigh(nominal) -> tuple[float, float]:
        m = float(nominal.q[THIGH_JOINTS].mean())
        return (m - w, m + w)

    return [
        ("A regular", (-1.0, -th.gz_flat), thigh(REGULAR)),
        ("B standing", (-th.gz_upright, th.gz_upright), thigh(STANDING)),
        ("C reversed", (th.gz_flat, 1.0), thigh(REVERSED)),
    ]


def region_visits(gravity_z: np.ndarray, thigh_rad: np.ndarray, regions: list[Region]) -> np.ndarray:
    """(N, T) g_z and mean thigh angle -> (N, R): whether each rollout's trajectory has a sample inside each region."""
    inside = [
        (gravity_z >= g[0]) & (gravity_z <= g[1]) & (thigh_rad >= q[0]) & (thigh_rad <= q[1]) for _, g, q in regions
    ]
    return np.stack([m.any(axis=1) for m in inside], axis=1)


def reduction_pct(ours: float, baseline: float) -> float | None:
    """How much lower ``ours`` is than ``baseline``, in percent of the baseline (negative = lower);
    None for a zero baseline (nothing counted, e.g. a guardian that chose recovery at once)."""
    return None if baseline == 0 else 100.0 * (ours - baseline) / baseline


def clearly_lower(a: dict, b: dict) -> bool:
    """Whether mean a is below mean b by more than 1.96 standard errors of the difference.

    a, b: {"mean", "std", "n"}. Unpaired, so conservative: every method sees the same seeded
    starts, and a paired test would find smaller differences significant.
    """
    se = np.sqrt(a["std"] ** 2 / a["n"] + b["std"] ** 2 / b["n"])
    return bool(b["mean"] - a["mean"] > 1.96 * se)


def phase_coordinates(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """qpos (..., 19) -> projected gravity z in the body frame (...,) and mean thigh angle (...,) rad."""
    quat = qpos[..., 3:7].reshape(-1, 4).astype(np.float64)
    gz = projected_gravity(quat)[:, 2].reshape(qpos.shape[:-1])
    return gz, qpos[..., 7 + THIGH_JOINTS].mean(axis=-1)


def mean_trajectory(gravity_z: np.ndarray, thigh_rad: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Average over the ``ok`` (N,) rollouts of (N, T) g_z and thigh angle -> (T, 2) = (thigh, g_z); NaN if none."""
    if not ok.any():
        return np.full((gravity_z.shape[1], 2), np.nan)
    return np.stack([thigh_rad[ok].mean(axis=0), gravity_z[ok].mean(axis=0)], axis=1)


def mean_std(series: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over the ``ok`` (N,) rows of (N, T), ignoring NaN padding; NaN where no value."""
    x = series[ok].astype(np.float64)
    finite = np.isfinite(x)
    n = finite.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(finite, x, 0.0).sum(axis=0) / n
        var = np.where(finite, (x - mean) ** 2, 0.0).sum(axis=0) / n
    return mean, np.sqrt(var)


def ball_gone_substep(ball_present: np.ndarray) -> np.ndarray:
    """(N, K + 1) control-rate presence -> (N,) first physics substep after the ball left the scene, -1 if never."""
    left = ball_present[:, :-1] & ~ball_present[:, 1:]  # (N, K): the ball left during step k + 1
    k = np.argmax(left, axis=1) + 1
    return np.where(left.any(axis=1), k * SUBSTEPS, -1)


def align_from(series: np.ndarray, start: np.ndarray, length: int) -> np.ndarray:
    """Rows of (N, T) from start (N,) on, (N, length), NaN past each row's end or where start < 0."""
    out = np.full((len(series), length), np.nan)
    for i, s in enumerate(start):
        if s >= 0:
            seg = series[i, s : s + length]
            out[i, : len(seg)] = seg
    return out


def gap_closed(physics: float | None, paper_protocol: float | None, paper: float) -> float | None:
    """Share (%) of the gap between our physics-protocol reduction and the paper's that the paper's
    protocol closes: 0 = no change, 100 = the paper's reduction reached, negative = the gap widens.
    None when either of ours is missing or there is no gap."""
    if physics is None or paper_protocol is None or paper == physics:
        return None
    return 100.0 * (paper_protocol - physics) / (paper - physics)
