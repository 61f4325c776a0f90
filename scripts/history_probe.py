"""How much a longer observation history tells about the true state under the observation noise
(docs/training.md, run S33): a working policy drives `standup` with noise and domain randomization
on, and a linear least-squares fit from the newest H noisy observation steps to the true state
(projected gravity, body angular velocity, joint velocities) is scored on held-out steps, for
H = 1, 3, 5 and 10. The 3-step row is what the paper's policies see.

    python scripts/history_probe.py CHECKPOINT [ROLLOUTS] [SEED]
    (default 100 rollouts, seed 5; the steps from 2 s on, every other one, half of them to fit)
"""

import sys
from pathlib import Path

import numpy as np

from gyf.controllers.handover import scenario_driver
from gyf.sim.batch_sim import SimCfg
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.observations import ANG_VEL, GRAVITY, JOINT_VEL, OBS_DIM, projected_gravity
from gyf.tasks.scenarios import get_scenario

STEPS = (1, 3, 5, 10)
FROM_STEP = 100  # 2 s: the robot is up
# (name, index into the true state [g (3), omega (3), q_dot (12)]); q_dot 2 and 8 are the FR and RR calves.
TARGETS = (("g_x", 0), ("g_y", 1), ("g_z", 2), ("omega_x", 3), ("omega_y", 4), ("omega_z", 5))
TARGETS += (("q_dot FR calf", 8), ("q_dot RR calf", 14))
SENSED = np.r_[np.arange(OBS_DIM)[GRAVITY], np.arange(OBS_DIM)[ANG_VEL], np.arange(OBS_DIM)[JOINT_VEL]]


def collect(checkpoint: Path, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Noisy histories (N, 46 max(STEPS)) and the true states (N, 18) they were read at."""
    sc = get_scenario("standup")
    ctrl = scenario_driver("standing", n, sc.handover, lambda: env.active, checkpoint=checkpoint)
    env = FallEnv(sc, EnvCfg(SimCfg(num_envs=n)).reading(max(STEPS)), seed)
    obs = env.reset()
    ctrl.reset(np.arange(n))
    xs, ys = [], []
    for t in range(env.horizon_steps):
        obs = env.step(ctrl.act(obs)).obs_history
        if t >= FROM_STEP and t % 2 == 0:
            s = env.sim
            xs.append(obs.copy())
            ys.append(np.concatenate([projected_gravity(s.qpos[:, 3:7]), s.qvel[:, 3:6], s.qvel[:, 6:18]], axis=1))
    return np.concatenate(xs), np.concatenate(ys)


def fit_rmse(x: np.ndarray, y: np.ndarray, fit: np.ndarray, test: np.ndarray) -> np.ndarray:
    """Held-out RMSE per target of the (lightly ridge-regularised) affine least-squares fit x -> y."""
    a = np.c_[x, np.ones(len(x))]
    w = np.linalg.solve(a[fit].T @ a[fit] + 1e-3 * np.eye(a.shape[1]), a[fit].T @ y[fit])
    return np.sqrt(((a[test] @ w - y[test]) ** 2).mean(axis=0))


def main(checkpoint: Path, n: int, seed: int) -> None:
    x, y = collect(checkpoint, n, seed)
    order = np.random.default_rng(seed).permutation(len(x))
    fit, test = order[: len(x) // 2], order[len(x) // 2 :]
    width = x.shape[1]
    rmse = {h: fit_rmse(x[:, width - OBS_DIM * h :], y, fit, test) for h in STEPS}
    raw = np.sqrt(((x[test][:, width - OBS_DIM :][:, SENSED] - y[test]) ** 2).mean(axis=0))
    print(f"{len(test)} held-out steps of {n} rollouts (seed {seed}); RMSE of the true state")
    print(f"{'state':<16}{'reading':>9}" + "".join(f"{f'{h} steps':>10}" for h in STEPS))
    for name, i in TARGETS:
        print(f"{name:<16}{raw[i]:>9.4f}" + "".join(f"{rmse[h][i]:>10.4f}" for h in STEPS))


if __name__ == "__main__":
    if not 2 <= len(sys.argv) <= 4:
        sys.exit("usage: python scripts/history_probe.py CHECKPOINT [ROLLOUTS] [SEED]")
    args = sys.argv[1:] + [None] * 2
    main(Path(args[0]), int(args[1] or 100), int(args[2] or 5))
