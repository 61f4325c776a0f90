"""When the trunk's peak jerk and acceleration come on `ball` (physics protocol), counted in control
steps from the handover (the ball's first contact): a peak in that step or the next one comes before
the controller under test's first command has acted through the 20 ms action delay.

    python scripts/ball_peak_timing.py [ROLLOUTS] [SEED]     (default 250 rollouts, seed 5)
"""

import sys

import numpy as np

from gyf.controllers.handover import HandoverController, needs_stand_in
from gyf.controllers.registry import make_controller
from gyf.robot.go1_model import PHYSICS_DT_S
from gyf.sim.arrays import vec_norm
from gyf.sim.batch_sim import SimCfg
from gyf.sim.physics import jerk_magnitude, kinematic_acc
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.scenarios import get_scenario


def peak_steps(controller: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Steps from the handover to each rollout's peak jerk and peak acceleration, (n,) each."""
    sc = get_scenario("ball")
    env = FallEnv(sc, EnvCfg(SimCfg(num_envs=n)), seed=seed)
    ctrl = make_controller(controller, n)
    if needs_stand_in(controller, sc.handover):
        ctrl = HandoverController(ctrl, make_controller("standing", n), lambda: env.active)
    obs = env.reset()
    ctrl.reset(np.arange(n))
    prev = None
    peak_j, peak_a = np.zeros(n), np.zeros(n)
    at_j, at_a = np.full(n, -1), np.full(n, -1)
    for step in range(env.horizon_steps):
        out = env.step(ctrl.act(obs))
        obs = out.obs_history
        acc = kinematic_acc(out.record.base_acc_w)  # (n, S, 3)
        jerk = jerk_magnitude(acc, acc[:, 0] if prev is None else prev, PHYSICS_DT_S).max(axis=1)
        prev = acc[:, -1].copy()
        counted = out.active | env.active
        since = step + 1 - env.handover_step
        for value, peak, at in ((jerk, peak_j, at_j), (vec_norm(acc).max(axis=1), peak_a, at_a)):
            up = counted & (value > peak)
            peak[up], at[up] = value[up], since[up]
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
