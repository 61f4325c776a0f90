"""Where a distilled working policy loses on its privileged teacher (docs/training.md, "Why the
student stops short").

    python scripts/student_gap.py teacher TEACHER_CKPT [ROLLOUTS] [SEED]
    python scripts/student_gap.py history STUDENT_FILE TEACHER_CKPT [ENVS] [SEED]
    python scripts/student_gap.py stance POLICY_FILE [ROLLOUTS] [SEED] [DISTURBANCES] [FILTER] [JOINTS]

``teacher``: a privileged teacher (``--task.actor-sees-physics``) on 12 s ``standup`` starts, its
noise off and the domain randomization on, the drawn physics it reads whole and then with each group
hidden (set to the average robot's): the share of the last 5 s in the standing mode, per group.

``history``: the student stepping under its run's noise and randomization. How much of each drawn
parameter an MLP fitted on the student's own observation history (a 20 % hold-out of the
environments) recovers (R²), against a linear read-out of the student's last hidden layer: what the
history tells, and what the student's actions can use of it.

``stance``: over the last 4 s of 12 s ``standup`` rollouts, the joint targets' change per control
step (per joint) and, when a hind foot reads off the ground at a step's last substep, of how many of
the step's 4 substeps it was unloaded; the share of rollouts in the standing mode at the last step,
overall and by quartile of each drawn parameter. DISTURBANCES: all (default), noise, randomization,
quiet, or a comma-separated list of ``RandomizationCfg`` fields drawn alone (the noise off, the other
fields at the average robot's). FILTER (default 0): the targets sent are FILTER x the previous ones
+ (1 - FILTER) x the policy's, on JOINTS ``all`` (default) or ``hind``.
"""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from gyf.cli.train import teacher_task_cfg
from gyf.controllers.handover import scenario_driver
from gyf.controllers.policy import load_actor
from gyf.sim.arrays import vec_norm
from gyf.sim.batch_sim import CONTROL_DT_S
from gyf.sim.randomization import DRAWN_PHYSICS, NOMINAL_FRICTION, drawn_physics
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import Mode
from gyf.tasks.observations import FOOT_CONTACT_THRESHOLD_N
from gyf.tasks.registry import task_for
from gyf.tasks.scenarios import get_scenario
from gyf.tasks.starts import STANDUP_HORIZON_S
from gyf.training.distill import DistillCfg, actions_and_features, student_task_cfg, teacher_actor

STANDUP_STEPS = int(round(STANDUP_HORIZON_S / CONTROL_DT_S))
HIDDEN = {
    "nothing": (),
    "everything": tuple(range(len(DRAWN_PHYSICS))),
    "friction": (0,),
    "restitution": (1,),
    "Kp and Kd": (2, 3),
    "trunk mass": (4,),
    "trunk CoM x": (5,),
    "trunk CoM y": (6,),
    "trunk CoM z": (7,),
}


def teacher_time_in_mode(ckpt: Path, rollouts: int, seed: int) -> None:
    net, _, physics = teacher_actor(ckpt)
    if not physics:
        raise SystemExit(f"{ckpt} does not read the drawn physics (--task.actor-sees-physics)")
    cfg = teacher_task_cfg(ckpt, "standing")
    env = replace(
        cfg.env,
        sim=replace(cfg.env.sim, num_envs=rollouts),
        noise=replace(cfg.env.noise, enabled=False),
        randomization=replace(cfg.env.randomization, enabled=True),
    )
    cfg = replace(cfg, env=env, scenario="standup", episode_s=STANDUP_HORIZON_S, actor_sees_physics=False)
    for name, hidden in HIDDEN.items():
        mask = np.ones(len(DRAWN_PHYSICS), dtype=np.float32)
        mask[list(hidden)] = 0.0
        task = task_for(cfg)(cfg, seed)
        obs = task.reset()[0]
        task.episode_step[:] = 0  # every rollout from its start, as in the evaluation
        standing = np.zeros((rollouts, STANDUP_STEPS - 1), dtype=bool)
        for t in range(STANDUP_STEPS - 1):
            x = np.concatenate([obs, task.actor_physics() * mask], axis=1).astype(np.float32)
            with torch.inference_mode():
                u = net(torch.from_numpy(x)).numpy()
            obs = task.step(u.astype(np.float64)).obs
            standing[:, t] = task.env.modes() == int(Mode.STANDING)
        print(f"physics hidden: {name:12s}  time in the standing mode, last 5 s: {standing[:, -250:].mean():.3f}")


def history_r2(student_file: Path, teacher: Path, envs: int, seed: int) -> None:
    cfg = student_task_cfg(DistillCfg(num_envs=envs, history_steps=20), teacher_task_cfg(teacher, "standing"))
    student, _ = load_actor(student_file)
    task = task_for(cfg)(cfg, seed)
    obs = task.reset()[0]
    xs, hs, ys = [], [], []
    for t in range(300):
        x = torch.from_numpy(np.asarray(obs, dtype=np.float32))
        with torch.inference_mode():
            u, last_hidden = actions_and_features(student, x, 3)
            if t >= 60 and t % 3 == 0:
                xs.append(student.normalize(x))
                hs.append(last_hidden)
                ys.append(torch.from_numpy(np.asarray(task.actor_physics(), dtype=np.float32)))
        obs = task.step(u.numpy().astype(np.float64)).obs
    x, h, y = torch.cat(xs), torch.cat(hs), torch.cat(ys)
    env = torch.arange(len(x)) % envs
    train, test = env < int(0.8 * envs), env >= int(0.8 * envs)
    gen = torch.Generator().manual_seed(seed)
    mlp = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], 256), torch.nn.ELU(), torch.nn.Linear(256, 128), torch.nn.ELU(),
        torch.nn.Linear(128, y.shape[1]),
    )  # fmt: skip
    opt = torch.optim.Adam(mlp.parameters(), lr=1e-3)
    rows = torch.nonzero(train)[:, 0]
    for _ in range(4000):
        b = rows[torch.randint(0, len(rows), (1024,), generator=gen)]
        loss = ((mlp(x[b]) - y[b]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    a = torch.cat([h, torch.ones(len(h), 1)], dim=1)
    w = torch.linalg.lstsq(a[train], y[train]).solution
    with torch.no_grad():
        fits = {"MLP on the history": mlp(x[test]), "linear on the last hidden layer": a[test] @ w}
    var = y[test].var(dim=0, correction=0)
    for name, guess in fits.items():
        r2 = 1 - ((guess - y[test]) ** 2).mean(dim=0) / var
        print(f"{name:32s} " + "  ".join(f"{p.split(' (')[0]} {v:.2f}" for p, v in zip(DRAWN_PHYSICS, r2.tolist())))


# The average robot's value of each ``RandomizationCfg`` field (randomization off).
AVERAGE = {"friction": (NOMINAL_FRICTION, NOMINAL_FRICTION), "restitution": (0.0, 0.0), "kp_scale": (1.0, 1.0), "kd_scale": (1.0, 1.0),
           "trunk_mass_delta_kg": (0.0, 0.0), "trunk_com_shift_m": 0.0}  # fmt: skip


def stance_env(rollouts: int, disturbances: str) -> EnvCfg:
    cfg = EnvCfg()
    cfg = replace(cfg, sim=replace(cfg.sim, num_envs=rollouts))
    if disturbances in ("all", "noise", "randomization", "quiet"):
        return replace(
            cfg,
            noise=replace(cfg.noise, enabled=disturbances in ("all", "noise")),
            randomization=replace(cfg.randomization, enabled=disturbances in ("all", "randomization")),
        )
    alone = disturbances.split(",")
    unknown = set(alone) - set(AVERAGE)
    if unknown:
        raise SystemExit(f"unknown randomization field(s) {sorted(unknown)} (choose from {', '.join(AVERAGE)})")
    fixed = {k: v for k, v in AVERAGE.items() if k not in alone}
    return replace(cfg, noise=replace(cfg.noise, enabled=False), randomization=replace(cfg.randomization, **fixed))


def stance(policy: Path, rollouts: int, seed: int, disturbances: str, keep: float, joints: str) -> None:
    env_cfg = stance_env(rollouts, disturbances)
    filtered = slice(0, 12) if joints == "all" else slice(6, 12)
    sc = get_scenario("standup")
    env = None
    driver = scenario_driver("standing", rollouts, sc.handover, lambda: env.active, "standing", policy, None)
    env = FallEnv(sc, env_cfg.reading(driver.history_steps), seed)
    obs = env.reset()
    driver.reset(np.arange(rollouts))
    last = 200  # 4 s
    steps, unloaded, prev = [], [], None
    in_mode = []
    for t in range(env.horizon_steps):
        cmd = driver.act(obs)
        if keep > 0 and prev is not None:
            q = cmd.q_target.copy()
            q[:, filtered] = keep * prev[:, filtered] + (1 - keep) * q[:, filtered]
            cmd = replace(cmd, q_target=q)
        out = env.step(cmd)
        obs = out.obs_history
        if t >= env.horizon_steps - last:
            steps.append(np.abs(cmd.q_target - prev))
            hind = vec_norm(out.record.contact_w[:, :, env.sim.foot_body_ids[2:]]) <= FOOT_CONTACT_THRESHOLD_N
            unloaded.append(hind.sum(axis=1)[hind[:, -1]])  # substeps unloaded, where the last one is
            in_mode.append(env.modes() == int(Mode.STANDING))
        prev = cmd.q_target.copy()
    step = np.mean(steps, axis=(0, 1))
    counts = np.bincount(np.concatenate(unloaded), minlength=5)[1:]
    print("joint target change per step (rad), FR FL RR RL x hip thigh calf:", np.round(step, 3).tolist())
    print(f"mean over the joints {step.mean():.3f} rad; hind foot off at the last substep in "
          f"{counts.sum() / (2 * rollouts * last):.3f} of foot-steps, of which unloaded for 1/2/3/4 "
          f"substeps: {np.round(counts / max(counts.sum(), 1), 3).tolist()}")  # fmt: skip
    end = in_mode[-1]
    print(f"in the standing mode: at the last step {end.mean():.3f}, over the last 4 s {np.mean(in_mode):.3f}")
    physics = np.asarray(drawn_physics(env.sim))
    for i, name in enumerate(DRAWN_PHYSICS):
        x = physics[:, i]
        if np.ptp(x) == 0:
            continue
        edges = np.quantile(x, [0, 0.25, 0.5, 0.75, 1])
        shares = [end[(x >= lo) & (x <= hi)].mean() for lo, hi in zip(edges[:-1], edges[1:])]
        print(f"  at the last step by quartile of {name}: " + " ".join(f"{v:.3f}" for v in shares))


def main(argv: list[str]) -> None:
    torch.set_num_threads(2)
    if len(argv) < 2 or argv[0] not in ("teacher", "history", "stance"):
        raise SystemExit(__doc__)
    what, args = argv[0], argv[1:]
    if what == "teacher":
        teacher_time_in_mode(
            Path(args[0]), int(args[1]) if len(args) > 1 else 500, int(args[2]) if len(args) > 2 else 7
        )
    elif what == "history":
        history_r2(
            Path(args[0]), Path(args[1]), int(args[2]) if len(args) > 2 else 1000, int(args[3]) if len(args) > 3 else 6
        )
    else:
        stance(Path(args[0]), int(args[1]) if len(args) > 1 else 500, int(args[2]) if len(args) > 2 else 7,
               args[3] if len(args) > 3 else "all", float(args[4]) if len(args) > 4 else 0.0,
               args[5] if len(args) > 5 else "all")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
