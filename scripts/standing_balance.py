"""How a working policy's balance on the hind feet fails: from the straight stance
(`train_standing_balance`, 3 s), which rollouts fall, when and which way, and where the robot's
CoM sits against its hind feet while it stays up (docs/training.md, runs S18-S19).

    python scripts/standing_balance.py CHECKPOINT [ROLLOUTS] [SEED]     (default 200 rollouts, seed 3)

A rollout has fallen once the trunk's forward axis tips below f_z = 0.5 (the standing task's
termination) or the trunk drops below 0.16 m. The CoM offset is measured along the trunk's back
(its body z axis, projected on the ground): positive behind the hind feet, negative ahead of them.
"""

import sys
from pathlib import Path

import numpy as np

from gyf.controllers.handover import scenario_driver
from gyf.sim.batch_sim import CONTROL_DT_S, SimCfg
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import Mode
from gyf.tasks.observations import projected_gravity
from gyf.tasks.scenarios import get_scenario
from gyf.tasks.standing import FALLEN_HEIGHT_M, TIPPED_FORWARD_Z


def balance_log(checkpoint: Path, n: int, seed: int) -> dict[str, np.ndarray]:
    """Per control step (T, n): forward_z, g_z, trunk height, the CoM offset (m), hind feet down, speed, mode, distance from the start."""
    sc = get_scenario("train_standing_balance")
    env = FallEnv(sc, EnvCfg(SimCfg(num_envs=n)), seed=seed)
    ctrl = scenario_driver("standing", n, sc.handover, lambda: env.active, checkpoint=checkpoint)
    obs = env.reset()
    ctrl.reset(np.arange(n))
    s = env.sim
    start_xy = s.qpos[:, :2].copy()
    xmat = s.batch.bind("xmat")  # (n, nbody, 9)
    hind = s.foot_body_ids[2:]
    names = ("forward_z", "g_z", "height_m", "com_offset_m", "hind_down", "speed_m_s", "mode", "travel_m")
    log = {k: np.zeros((env.horizon_steps, n)) for k in names}
    for t in range(env.horizon_steps):
        obs = env.step(ctrl.act(obs)).obs_history
        g = projected_gravity(s.qpos[:, 3:7])
        back = xmat[:, s.trunk_id].reshape(n, 3, 3)[:, :2, 2]  # the trunk's z axis, on the ground
        back = back / np.linalg.norm(back, axis=1, keepdims=True)
        com = s.subtree_com[:, s.trunk_id, :2] - s.xpos[:, hind, :2].mean(axis=1)
        log["forward_z"][t], log["g_z"][t], log["height_m"][t] = -g[:, 0], g[:, 2], s.qpos[:, 2]
        log["com_offset_m"][t] = (com * back).sum(axis=1)
        log["hind_down"][t] = env.foot_contact[:, 2:].sum(axis=1)
        log["speed_m_s"][t] = np.linalg.norm(s.qvel[:, :2], axis=1)
        log["mode"][t] = env.modes()
        log["travel_m"][t] = np.linalg.norm(s.qpos[:, :2] - start_xy, axis=1)
    return log


def main(checkpoint: Path, n: int, seed: int) -> None:
    log = balance_log(checkpoint, n, seed)
    T = len(log["mode"])
    fell_at = (log["forward_z"] < TIPPED_FORWARD_Z) | (log["height_m"] < FALLEN_HEIGHT_M)
    fell = fell_at.any(axis=0)
    t_fall = np.where(fell, fell_at.argmax(axis=0), T)
    up, down = ~fell, np.nonzero(fell)[0]
    end = log["mode"][-1]
    print(f"{n} rollouts of {T * CONTROL_DT_S:.0f} s from the straight stance, seed {seed}")
    print(f"  end standing: {(end == Mode.STANDING).mean():.1%}; fallen: {fell.mean():.1%}", end="")
    if down.size:
        backwards = (log["g_z"][t_fall[down], down] > 0).mean()
        print(f", at a median {np.median(t_fall[down]) * CONTROL_DT_S:.2f} s, {backwards:.0%} of them backwards")
        for k in (50, 25, 10):
            off = log["com_offset_m"][np.maximum(t_fall[down] - k, 0), down].mean()
            print(f"  fallers' CoM {k * CONTROL_DT_S:.1f} s before the fall: {100 * off:+.1f} cm")
    else:
        print()
    if up.any():
        off = 100 * log["com_offset_m"][:, up]
        print(f"  standing rollouts' CoM offset: mean {off.mean():+.1f} cm, median {np.median(off):+.1f} cm")
        print(f"  ... both hind feet down {(log['hind_down'][:, up] == 2).mean():.0%} of the time, ", end="")
        print(f"moving faster than 0.5 m/s {(log['speed_m_s'][:, up] > 0.5).mean():.0%}", end="")
        print(f", {log['travel_m'][-1, up].mean():.2f} m from the start at the end")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python scripts/standing_balance.py CHECKPOINT [ROLLOUTS] [SEED]")
    main(
        Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 200, int(sys.argv[3]) if len(sys.argv) > 3 else 3
    )
