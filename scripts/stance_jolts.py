"""What jolts a working policy's trunk past the planner's fall rule while it stands (docs/training.md,
"A working policy on its feet inside the Guardian").

    python scripts/stance_jolts.py CHECKPOINT [ROLLOUTS] [SEED]   (default 200 rollouts, seed 3)

Drives `standup` (12 s, every disturbance on) with the working policy and, over every control step
after the first 2 s (the rise), compares the steps whose trunk acceleration passes
``planner_rules.FALL_ACC_M_S2`` (the jolts) with the others: how often a front foot is down, a non-foot
body touches the ground (over 1 N), a hind foot touches down (up at the step before, down now) and
both hind feet are down. ``gyf eval --scenario standup`` reports the share of rollouts with a jolt as
``fall_rule_spike_fraction``.
"""

import sys
from pathlib import Path

import numpy as np

from gyf.controllers.handover import scenario_driver
from gyf.controllers.planner_rules import FALL_ACC_M_S2
from gyf.evaluation.runner import STANDUP_WITHIN_S
from gyf.sim.batch_sim import CONTROL_DT_S, SimCfg
from gyf.sim.physics import ground_contact_force, kinematic_acc, peak_acc_magnitude
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.scenarios import get_scenario

GROUND_TOUCH_N = 1.0


def jolt_log(checkpoint: Path, n: int, seed: int) -> dict[str, np.ndarray]:
    """Per control step after the rise, (T, n): peak trunk |a| (m/s²), a front foot down, non-foot
    ground contact over GROUND_TOUCH_N at some substep, a hind foot touching down, both hind feet down."""
    sc = get_scenario("standup")
    ctrl = scenario_driver("standing", n, sc.handover, lambda: env.active, checkpoint=checkpoint)
    env = FallEnv(sc, EnvCfg(SimCfg(num_envs=n)).reading(ctrl.history_steps), seed=seed)
    obs = env.reset()
    ctrl.reset(np.arange(n))
    rise = int(round(STANDUP_WITHIN_S / CONTROL_DT_S))
    keys = ("acc", "front_down", "non_foot_touch", "hind_touchdown", "both_hind_down")
    log = {k: [] for k in keys}
    hind_before = env.foot_contact[:, 2:].copy()
    for step in range(env.horizon_steps):
        out = env.step(ctrl.act(obs))
        obs = out.obs_history
        feet = env.foot_contact  # (n, 4) FR FL RR RL
        if step >= rise:
            log["acc"].append(peak_acc_magnitude(kinematic_acc(out.record.base_acc_w)))
            log["front_down"].append(feet[:, :2].any(axis=1))
            log["non_foot_touch"].append(ground_contact_force(out.record.ground_contact_w).max(axis=1) > GROUND_TOUCH_N)
            log["hind_touchdown"].append((feet[:, 2:] & ~hind_before).any(axis=1))
            log["both_hind_down"].append(feet[:, 2:].all(axis=1))
        hind_before = feet[:, 2:].copy()
    return {k: np.stack(v) for k, v in log.items()}


def main() -> None:
    checkpoint = Path(sys.argv[1])
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    log = jolt_log(checkpoint, n, seed)
    jolt = log["acc"] > FALL_ACC_M_S2  # (T, n)
    print(f"{checkpoint}: {n} standup rollouts, seed {seed}, steps after the first {STANDUP_WITHIN_S:g} s")
    print(
        f"  jolts past {FALL_ACC_M_S2:g} m/s²: {100 * jolt.mean():.2f} % of steps, "
        f"in {100 * jolt.any(axis=0).mean():.1f} % of rollouts"
    )
    if not jolt.any():
        return
    q = np.percentile(log["acc"][jolt], [50, 90, 100])
    print(f"  their peak |a| (median / 90 % / max): {q[0]:.0f} / {q[1]:.0f} / {q[2]:.0f} m/s²")
    print(f"  {'':28s} {'at a jolt':>10s} {'otherwise':>10s}")
    for key, label in (
        ("front_down", "a front foot down"),
        ("non_foot_touch", f"non-foot ground > {GROUND_TOUCH_N:g} N"),
        ("hind_touchdown", "a hind foot touching down"),
        ("both_hind_down", "both hind feet down"),
    ):
        v = log[key]
        print(f"  {label:28s} {100 * v[jolt].mean():9.1f} % {100 * v[~jolt].mean():9.1f} %")


if __name__ == "__main__":
    main()
