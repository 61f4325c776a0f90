"""How a working policy's balance on the hind feet fails: from the straight stance
(`train_standing_balance`, 3 s) or over `standup` (12 s), which rollouts fall, when and which way,
where the robot's CoM sits against its hind feet while it stays up (docs/training.md, runs
S18-S19), and how its stance breaks up over the rollout's second half: unbroken spells in the
standing mode, the steps out of it and which of the classifier's conditions they miss (runs S24),
and how the hind feet step while the robot is up on them (runs S26); the time in the mode second by
second (runs S28); how the share of successful rollouts reads under other verdicts than the
last step's standing mode (runs S29); and, with the domain randomization on, how much of the time
in the mode each drawn physical parameter predicts (runs S42).

    python scripts/standing_balance.py CHECKPOINT [ROLLOUTS] [SEED] [SCENARIO] [DISTURBANCES]
    (default 200 rollouts, seed 3, train_standing_balance, all; DISTURBANCES: all, quiet (no
    observation noise and no domain randomization), noise (the noise alone) or randomization (the
    domain randomization alone))

A rollout has fallen once, after being upright (f_z > 0.9), the trunk's forward axis tips below
f_z = 0.5 or the trunk drops below 0.16 m (the standing task's terminations). The CoM offset is
measured along the trunk's back (its body z axis, projected on the ground): positive behind the
hind feet, negative ahead of them.
"""

import sys
from pathlib import Path

import numpy as np

from gyf.controllers.handover import scenario_driver
from gyf.evaluation.runner import STANDUP_WITHIN_S
from gyf.robot.go1_constants import FOOT_RADIUS
from gyf.sim.batch_sim import CONTROL_DT_S, SimCfg
from gyf.sim.randomization import DRAWN_PHYSICS, RandomizationCfg, drawn_physics
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import STANDING_CONDITIONS, UP_CONDITIONS, Mode, ModeThresholds, upright_on_hind_feet
from gyf.tasks.observations import NoiseCfg, foot_down, projected_gravity
from gyf.tasks.scenarios import get_scenario
from gyf.tasks.standing import FALLEN_HEIGHT_M, TIPPED_FORWARD_Z, UPRIGHT_FORWARD_Z

STEPS_PER_S = int(round(1.0 / CONTROL_DT_S))


# Which disturbances each setting keeps on: (observation noise, domain randomization).
DISTURBANCES = {"all": (True, True), "quiet": (False, False), "noise": (True, False), "randomization": (False, True)}


def balance_log(
    checkpoint: Path, n: int, seed: int, scenario: str, disturbances: str = "all"
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The physics each rollout was drawn with (n, 8: ``DRAWN_PHYSICS``), and per control step (T, n):
    forward_z, g_z, trunk height, the CoM offset (m), horizontal speed, mode, distance from the start,
    each of the standing mode's conditions (``standing_conditions``), up (all of ``UP_CONDITIONS``) and
    ``upright_on_hind_feet``; and per control step and hind foot (T, n, 2), RR then RL: down (the last
    substep's contact, as the classifier), down at any substep, clearance (m), and the feet's offset
    from their midpoint along the back and across it (m)."""
    sc = get_scenario(scenario)
    noise, randomization = DISTURBANCES[disturbances]
    env_cfg = EnvCfg(SimCfg(num_envs=n), NoiseCfg(enabled=noise), RandomizationCfg(enabled=randomization))
    ctrl = scenario_driver("standing", n, sc.handover, lambda: env.active, checkpoint=checkpoint)
    env = FallEnv(sc, env_cfg.reading(ctrl.history_steps), seed=seed)
    obs = env.reset()
    ctrl.reset(np.arange(n))
    s = env.sim
    physics = drawn_physics(s)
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
        "up",
        "upright",
    )
    log = {k: np.zeros((env.horizon_steps, n)) for k in names}
    for k in ("hind_down", "hind_down_any_substep", "hind_clearance_m", "hind_along_m", "hind_across_m"):
        log[k] = np.zeros((env.horizon_steps, n, 2))
    for t in range(env.horizon_steps):
        step = env.step(ctrl.act(obs))
        obs = step.obs_history
        g = projected_gravity(s.qpos[:, 3:7])
        back = xmat[:, s.trunk_id].reshape(n, 3, 3)[:, :2, 2]  # the trunk's z axis, on the ground
        back = back / np.linalg.norm(back, axis=1, keepdims=True)
        com = s.subtree_com[:, s.trunk_id, :2] - s.xpos[:, hind, :2].mean(axis=1)
        log["forward_z"][t], log["g_z"][t], log["height_m"][t] = -g[:, 0], g[:, 2], s.qpos[:, 2]
        log["com_offset_m"][t] = (com * back).sum(axis=1)
        log["speed_m_s"][t] = np.linalg.norm(s.qvel[:, :2], axis=1)
        log["mode"][t] = env.modes()
        conditions = env.standing_conditions()
        for name, met in conditions.items():
            log[name][t] = met
        log["up"][t] = np.logical_and.reduce([conditions[k] for k in UP_CONDITIONS])
        log["upright"][t] = upright_on_hind_feet(conditions, env.foot_contact)
        log["hind_down"][t] = env.foot_contact[:, 2:]
        log["hind_down_any_substep"][t] = foot_down(step.record.contact_w[:, :, hind]).any(axis=1)  # (n, 2)
        log["hind_clearance_m"][t] = s.xpos[:, hind, 2] - FOOT_RADIUS
        feet = s.xpos[:, hind, :2] - s.xpos[:, hind, :2].mean(axis=1, keepdims=True)  # (n, 2, 2)
        log["hind_along_m"][t] = (feet * back[:, None]).sum(axis=-1)
        log["hind_across_m"][t] = feet[..., 0] * back[:, None, 1] - feet[..., 1] * back[:, None, 0]
        log["travel_m"][t] = np.linalg.norm(s.qpos[:, :2] - start_xy, axis=1)
    return log, physics


def spells(flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lengths (steps) of the unbroken runs of True in each column of flags (T, n), and the column of each."""
    padded = np.pad(flags.astype(np.int8), ((1, 1), (0, 0)))
    col, step = np.nonzero(np.diff(padded, axis=0).T)  # column-major: each column's edges in time order
    return step[1::2] - step[::2], col[::2]


def stance_report(log: dict[str, np.ndarray]) -> None:
    """How the stance breaks up over the second half of the rollouts."""
    T = len(log["mode"])
    whole = T // STEPS_PER_S  # whole seconds
    in_mode = log["mode"][: whole * STEPS_PER_S] == Mode.STANDING
    by_second = in_mode.reshape(whole, STEPS_PER_S, -1).mean(axis=(1, 2))
    print(f"in the standing mode, second by second: {' '.join(f'{v:.0%}' for v in by_second)}")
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
        feet, settled = half["both_hind_feet_down"][out] > 0, half["settled"][out] > 0
        rest = half["up"][out] > 0
        print(
            f"  ... missed: only both_hind_feet_down {(rest & settled & ~feet).mean():.0%}, only settled"
            f" {(rest & feet & ~settled).mean():.0%}, both {(rest & ~feet & ~settled).mean():.0%},"
            f" front_feet_up, nose_up or high_enough {(~rest).mean():.0%}"
        )
        unsettled = rest & ~settled
        if unsettled.any():
            limit = ModeThresholds().max_lin_speed_m_s
            fast = half["speed_m_s"][out][unsettled] > limit
            print(
                f"  ... of the up steps out of it unsettled, {fast.mean():.0%} move faster than {limit} m/s across the ground"
            )
    upright = half["upright"] > 0
    print(f"  upright on the hind feet (upright_on_hind_feet) {upright.mean():.1%} of the time;", end="")
    print(f" {upright.all(axis=0).mean():.1%} of the rollouts all the time")


def feet_report(log: dict[str, np.ndarray]) -> None:
    """How the hind feet step over the second half of the rollouts, while the robot is up (nose up
    and high, front feet up; the hind feet free)."""
    T = len(log["mode"])
    half = {k: v[T // 2 :] for k, v in log.items()}
    up = half["up"] > 0  # (T/2, n)
    down = half["hind_down"] > 0  # (T/2, n, 2)
    if not up.any():
        return
    lifted = ~down & up[..., None]
    print(f"  while up: a hind foot is in the air {lifted.sum() / (2 * up.sum()):.1%} of foot-steps", end="")
    print(f", both at once {(~down.any(axis=-1))[up].mean():.1%} of the time")
    clear = 1000 * half["hind_clearance_m"][lifted]
    touched = half["hind_down_any_substep"][lifted] > 0
    if clear.size:
        q = ", ".join(f"{v:.1f}" for v in np.quantile(clear, [0.25, 0.5, 0.75]))
        print(f"  ... a foot in the air clears the ground by {q} mm (quartiles); {touched.mean():.0%}", end="")
        print(" of those steps it touched down at an earlier substep")
        air = lifted.transpose(0, 2, 1).reshape(lifted.shape[0], -1)  # (T/2, 2n), each foot a column
        length, _ = spells(air)
        seconds = up.sum() * CONTROL_DT_S
        print(
            f"  ... spells in the air: median {np.median(length)} control steps, {length.size / (2 * seconds):.1f}",
            end="",
        )
        print(" per foot per second up")
    along = 100 * np.abs(half["hind_along_m"][..., 0][up])
    across = 100 * np.abs(half["hind_across_m"][..., 0][up])
    off = 100 * half["com_offset_m"][up]
    print(
        f"  ... hind feet {2 * np.median(across):.1f} cm apart across the back, staggered {2 * np.median(along):.1f} cm",
        end="",
    )
    print(f" along it (medians); CoM offset {np.quantile(off, 0.1):+.1f} / {np.quantile(off, 0.9):+.1f} cm (10-90 %)")


def verdicts_report(log: dict[str, np.ndarray]) -> None:
    """The share of rollouts standing by 2 s (as ``gyf eval``'s standing success) that also pass
    each of several verdicts on the rollout's end: the standing mode at the last step (the
    definition), both hind feet down at any substep of it instead of its last, the mode at some step
    of a final window, up on the hind feet at the last step or through the last second."""
    standing = log["mode"] == Mode.STANDING  # (T, n)
    stood = standing[: int(round(STANDUP_WITHIN_S * STEPS_PER_S))].any(axis=0)
    others = np.logical_and.reduce([log[k][-1] > 0 for k in STANDING_CONDITIONS if k != "both_hind_feet_down"])
    verdicts = {
        "standing mode at the last step (as defined)": standing[-1],
        "... both hind feet down at any substep of the last step": others
        & (log["hind_down_any_substep"][-1] > 0).all(axis=-1),
    }
    for window_s in (0.06, 0.1, 0.2, 0.5):
        verdicts[f"... the mode at some step of the last {window_s} s"] = standing[
            -int(round(window_s * STEPS_PER_S)) :
        ].any(axis=0)
    verdicts["up on the hind feet at the last step (upright_on_hind_feet)"] = log["upright"][-1] > 0
    verdicts["... at every step of the last 1 s"] = (log["upright"][-STEPS_PER_S:] > 0).all(axis=0)
    print(f"  standing by {STANDUP_WITHIN_S:.0f} s and then, at the end:")
    for name, passed in verdicts.items():
        print(f"    {name}: {(stood & passed).mean():.1%}")


def physics_report(log: dict[str, np.ndarray], physics: np.ndarray) -> None:
    """How the time in the standing mode over the second half of the rollouts varies with each drawn
    parameter (by fifths of its draws), and the share of its variance across rollouts that a fit on
    all of them explains: linear, and with their squares (extremes on both sides). A policy whose
    failures come from the robot it was dealt has a large share; one whose gait leaves the mode
    whatever the draw, a small one (about 8 / n and 16 / n for noise alone)."""
    T, n = log["mode"].shape
    frac = (log["mode"][T // 2 :] == Mode.STANDING).mean(axis=0)  # (n,)
    print("  time in the standing mode over the second half, by fifths of each drawn parameter (low to high):")
    for j, name in enumerate(DRAWN_PHYSICS):
        edges = np.quantile(physics[:, j], [0.2, 0.4, 0.6, 0.8])
        fifth = np.searchsorted(edges, physics[:, j], side="right")
        cells = [f"{frac[fifth == k].mean():.0%}" if (fifth == k).any() else "-" for k in range(5)]  # "-": a fixed draw
        print(f"    {name}: {' '.join(cells)}")

    def explained(x: np.ndarray) -> float:
        fit = x @ np.linalg.lstsq(x, frac, rcond=None)[0]
        return 1.0 - ((frac - fit) ** 2).sum() / max(((frac - frac.mean()) ** 2).sum(), 1e-12)

    ones = np.ones((n, 1))
    linear, squares = explained(np.hstack([physics, ones])), explained(np.hstack([physics, physics**2, ones]))
    print(f"  ... share of its variance explained by the draws: {linear:.1%} linear, {squares:.1%} with squares")


def main(checkpoint: Path, n: int, seed: int, scenario: str, disturbances: str) -> None:
    log, physics = balance_log(checkpoint, n, seed, scenario, disturbances)
    T = len(log["mode"])
    # As the standing task ends its episodes: falls count once the robot has been upright.
    was_upright = np.maximum.accumulate(log["forward_z"] > UPRIGHT_FORWARD_Z, axis=0)
    fell_at = was_upright & ((log["forward_z"] < TIPPED_FORWARD_Z) | (log["height_m"] < FALLEN_HEIGHT_M))
    fell = fell_at.any(axis=0)
    t_fall = np.where(fell, fell_at.argmax(axis=0), T)
    up, down = ~fell, np.nonzero(fell)[0]
    end = log["mode"][-1]
    label = "" if disturbances == "all" else f", {disturbances}"
    print(f"{n} rollouts of {T * CONTROL_DT_S:.0f} s of {scenario}, seed {seed}{label}")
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
    feet_report(log)
    verdicts_report(log)
    if DISTURBANCES[disturbances][1]:
        physics_report(log, physics)


if __name__ == "__main__":
    usage = "usage: python scripts/standing_balance.py CHECKPOINT [ROLLOUTS] [SEED] [SCENARIO] [DISTURBANCES]"
    if len(sys.argv) < 2 or len(sys.argv) > 6 or (len(sys.argv) == 6 and sys.argv[5] not in DISTURBANCES):
        sys.exit(f"{usage}; DISTURBANCES is one of {', '.join(DISTURBANCES)}")
    args = sys.argv[1:] + [None] * 4
    main(Path(args[0]), int(args[1] or 200), int(args[2] or 3), args[3] or "train_standing_balance", args[4] or "all")
