"""How a working policy's balance on the hind feet fails: from the straight stance
(`train_standing_balance`, 3 s) or over `standup` (12 s), which rollouts fall, when and which way,
where the robot's CoM sits against its hind feet while it stays up (docs/training.md, runs
S18-S19), and how its stance breaks up over the rollout's second half: unbroken spells in the
standing mode, the steps out of it and which of the classifier's conditions they miss (runs S24).

    python scripts/standing_balance.py CHECKPOINT [ROLLOUTS] [SEED] [SCENARIO]
    (default 200 rollouts, seed 3, train_standing_balance)

A rollout has fallen once, after being upright (f_z > 0.9), the trunk's forward axis tips below
f_z = 0.5 or the trunk drops below 0.16 m (the standing task's terminations). The CoM offset is
measured along the trunk's back (its body z axis, projected on the ground): positive behind the
hind feet, negative ahead of them.
"""

import sys
from pathlib import Path

import numpy as np

from gyf.controllers.handover import scenario_driver
from gyf.sim.batch_sim import CONTROL_DT_S, SimCfg
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import STANDING_CONDITIONS, Mode
from gyf.tasks.observations import projected_gravity
from gyf.tasks.scenarios import get_scenario
from gyf.tasks.standing import FALLEN_HEIGHT_M, TIPPED_FORWARD_Z, UPRIGHT_FORWARD_Z


def balance_log(checkpoint: Path, n: int, seed: int, scenario: str) -> dict[str, np.ndarray]:
    """Per control step (T, n): forward_z, g_z, trunk height, the CoM offset (m), horizontal speed,
    mode, distance from the start, and each of the standing mode's conditions (``standing_conditions``)."""
    sc = get_scenario(scenario)
    env = FallEnv(sc, EnvCfg(SimCfg(num_envs=n)), seed=seed)
    ctrl = scenario_driver("standing", n, sc.handover, lambda: env.active, checkpoint=checkpoint)
    obs = env.reset()
    ctrl.reset(np.arange(n))
    s = env.sim
    start_xy = s.qpos[:, :2].copy()
    xmat = s.batch.bind("xmat")  # (n, nbody, 9)
    hind = s.foot_body_ids[2:]
    names = (
        "forward_z",
        "g_z",
        "height_m",
        "com_offset_m",
        "speed_m_s",
        "mode",
        "travel_m",
        *STANDING_CONDITIONS,
    )
    log = {k: np.zeros((env.horizon_steps, n)) for k in names}
    for t in range(env.horizon_steps):
        obs = env.step(ctrl.act(obs)).obs_history
        g = projected_gravity(s.qpos[:, 3:7])
        back = xmat[:, s.trunk_id].reshape(n, 3, 3)[:, :2, 2]  # the trunk's z axis, on the ground
        back = back / np.linalg.norm(back, axis=1, keepdims=True)
        com = s.subtree_com[:, s.trunk_id, :2] - s.xpos[:, hind, :2].mean(axis=1)
        log["forward_z"][t], log["g_z"][t], log["height_m"][t] = -g[:, 0], g[:, 2], s.qpos[:, 2]
        log["com_offset_m"][t] = (com * back).sum(axis=1)
        log["speed_m_s"][t] = np.linalg.norm(s.qvel[:, :2], axis=1)
        log["mode"][t] = env.modes()
        for name, met in env.standing_conditions().items():
            log[name][t] = met
        log["travel_m"][t] = np.linalg.norm(s.qpos[:, :2] - start_xy, axis=1)
    return log


def spells(flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lengths (steps) of the unbroken runs of True in each column of flags (T, n), and the column of each."""
    padded = np.pad(flags.astype(np.int8), ((1, 1), (0, 0)))
    col, step = np.nonzero(np.diff(padded, axis=0).T)  # column-major: each column's edges in time order
    return step[1::2] - step[::2], col[::2]


def stance_report(log: dict[str, np.ndarray]) -> None:
    """How the stance breaks up over the second half of the rollouts."""
    T = len(log["mode"])
    half = {k: v[T // 2 :] for k, v in log.items()}
    up = half["mode"] == Mode.STANDING  # (T/2, n)
    length, col = spells(up)
    longest = np.zeros(up.shape[1])
    np.maximum.at(longest, col, length)
    dt, seconds = CONTROL_DT_S, up.shape[0] * CONTROL_DT_S
    print(f"over the last {seconds:.1f} s: in the standing mode {up.mean():.1%} of the time", end="")
    print(f" (per rollout, quartiles {', '.join(f'{q:.0%}' for q in np.quantile(up.mean(axis=0), [0.25, 0.5, 0.75]))})")
    if length.size:
        print(
            f"  unbroken spells: median {np.median(length) * dt:.2f} s; {length.size / up.shape[1] / seconds:.1f} steps out per s;",
            end="",
        )
        print(f" each rollout's longest: median {np.median(longest) * dt:.2f} s, max {longest.max() * dt:.2f} s")
    out = ~up
    if out.any():
        held = ", ".join(f"{name} {half[name][out].mean():.0%}" for name in STANDING_CONDITIONS)
        print(f"  while out of it, the conditions met: {held}")


def main(checkpoint: Path, n: int, seed: int, scenario: str) -> None:
    log = balance_log(checkpoint, n, seed, scenario)
    T = len(log["mode"])
    # As the standing task ends its episodes: falls count once the robot has been upright.
    was_upright = np.maximum.accumulate(log["forward_z"] > UPRIGHT_FORWARD_Z, axis=0)
    fell_at = was_upright & ((log["forward_z"] < TIPPED_FORWARD_Z) | (log["height_m"] < FALLEN_HEIGHT_M))
    fell = fell_at.any(axis=0)
    t_fall = np.where(fell, fell_at.argmax(axis=0), T)
    up, down = ~fell, np.nonzero(fell)[0]
    end = log["mode"][-1]
    print(f"{n} rollouts of {T * CONTROL_DT_S:.0f} s of {scenario}, seed {seed}")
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
        print(f"  ... both hind feet down {log['both_hind_feet_down'][:, up].mean():.0%} of the time, ", end="")
        print(f"moving faster than 0.5 m/s {(log['speed_m_s'][:, up] > 0.5).mean():.0%}", end="")
        print(f", {log['travel_m'][-1, up].mean():.2f} m from the start at the end")
    stance_report(log)


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python scripts/standing_balance.py CHECKPOINT [ROLLOUTS] [SEED] [SCENARIO]")
    args = sys.argv[1:] + [None] * 3
    main(Path(args[0]), int(args[1] or 200), int(args[2] or 3), args[3] or "train_standing_balance")
