"""When the trunk's peak jerk and acceleration come on `ball` (physics protocol), counted in control
steps from the handover (the ball's first contact): a peak in that step or the next one comes before
the controller under test's first command has acted through the 20 ms action delay.

    python scripts/ball_peak_timing.py [ROLLOUTS] [SEED]     (default 250 rollouts, seed 5)
"""

import sys

import numpy as np

from gyf.controllers.handover import scenario_driver
from gyf.sim.batch_sim import SimCfg
from gyf.sim.physics import ground_contact_force, kinematic_acc
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.safety import SafetyPeaks
from gyf.tasks.scenarios import get_scenario


def peak_steps(controller: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Steps from the handover to each rollout's peak jerk and peak acceleration, (n,) each, as the
    evaluation's ``SafetyPeaks`` finds them."""
    sc = get_scenario("ball")
    ctrl = scenario_driver(controller, n, sc.handover, lambda: env.active)
    env = FallEnv(sc, EnvCfg(SimCfg(num_envs=n)).reading(ctrl.history_steps), seed=seed)
    obs = env.reset()
    ctrl.reset(np.arange(n))
    safety = SafetyPeaks(n)
    at_j, at_a = np.full(n, -1), np.full(n, -1)
    for step in range(env.horizon_steps):
        out = env.step(ctrl.act(obs))
        obs = out.obs_history
        jerk, acc = safety.peak_jerk.copy(), safety.peak_acc.copy()
        ground = ground_contact_force(out.record.ground_contact_w)  # (n, S)
        safety.update(kinematic_acc(out.record.base_acc_w), ground, out.active | env.active)
        since = step + 1 - env.handover_step
        at_j = np.where(safety.peak_jerk > jerk, since, at_j)
        at_a = np.where(safety.peak_acc > acc, since, at_a)
    return at_j, at_a


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 250
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    for name in ("gyf", "gyf-damping"):
        at_j, at_a = peak_steps(name, n, seed)
        print(
            f"{name:12s} peak jerk in the contact step or the next: {np.mean(at_j <= 1):.0%} "
            f"| peak acceleration: {np.mean(at_a <= 1):.0%}  ({n} rollouts, seed {seed})"
        )
