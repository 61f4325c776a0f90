"""``gyf deploy plot LOG``: one figure of a run: g_z, the chosen skill, joint targets against positions, loop timing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gyf.runtime.runlog import read_log

SKILL_NAMES = {-1: "damping (safety)", 0: "working", 1: "transition", 2: "recovery"}
GZ = 29  # o_k[27:30] is projected gravity: z is index 29
PLOTTED_JOINTS = (0, 1, 2)  # FR hip, thigh, calf: one leg keeps the panel readable


def plot_run(log_path: Path, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = read_log(log_path).steps
    t = s["t_s"]
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    ax[0].plot(t, s["obs"][:, GZ])
    ax[0].set_ylabel("g_z")
    ax[1].step(t, s["choice"], where="post")
    ax[1].set_yticks(list(SKILL_NAMES), list(SKILL_NAMES.values()))
    ax[1].set_ylabel("skill")
    for j, color in zip(PLOTTED_JOINTS, ("C0", "C1", "C2")):
        ax[2].plot(t, s["q_target_rad"][:, j], color=color, ls="--", label=f"target {j}")
        ax[2].plot(t, s["q_rad"][:, j], color=color, label=f"q {j}")
    ax[2].set_ylabel("FR joints (rad)")
    ax[2].legend(ncol=3, fontsize=7)
    ax[3].plot(t, 1e3 * s["loop_period_s"], label="loop period")
    ax[3].plot(t, 1e3 * s["inference_s"], label="inference")
    faults = np.flatnonzero(s["fault"] != 0)
    if faults.size:
        for a in ax:
            a.axvline(t[faults[0]], color="r", lw=0.8)
    ax[3].set_ylabel("ms")
    ax[3].set_xlabel("time (s)")
    ax[3].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
