"""Teacher-student distillation (DAgger): a student policy on the noisy observations imitates a teacher
that reads the noise-free ones.

A policy trained under observation noise on the paper's 3-step history has to balance on what 60 ms
of noisy readings say; one trained without noise balances well but only on clean readings (the
working policy's S29q and S39n runs, docs/training.md). Here the student steps the task under the
noise (and, optionally, the domain randomization) on a longer history, and each visited state is
labelled with the teacher's action on the same state's noise-free 3-step history: the student's own
mistakes are labelled too (Ross et al. 2011), and regression, unlike PPO, gets an answer for every
input, so the older history steps learn their weights.

A privileged teacher (``--task.actor-sees-physics``) also reads the physics its robot was drawn
with; the student, which reads only the history, has to infer them from it (Lee et al. 2020).

The student starts as the teacher: the teacher's weights on the newest steps, zero on the older ones
(``widened_student``). Its file is a policy file, so ``gyf eval --checkpoint`` and ``gyf ship`` read it.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from gyf.controllers.policy import (
    ActorNet,
    actor_from_policy_file,
    load_actor,
    policy_file_from_checkpoint,
)
from gyf.errors import ConfigError, UserError
from gyf.progress import iteration_progress
from gyf.sim.arrays import to_numpy
from gyf.stop_signals import StopSignals
from gyf.tasks.observations import HISTORY, MAX_HISTORY, OBS_DIM, ObsHistory, observation
from gyf.tasks.registry import task_for
from gyf.tasks.rl_task import DRAWN_PHYSICS_DIM, TaskCfg
from gyf.training.checkpoints import (
    load_checkpoint,
    reads_physics,
    save_whole,
    widen_history,
    without_actor_physics,
)
from gyf.training.config import cfg_to_dict

STUDENT_LATEST = "student_latest.pt"
DISTILL_COLUMNS = (
    "iteration", "env_steps", "wall_s", "samples_per_s", "loss", "rollout_action_rmse", "success_fraction",
    "episodes_timed_out", "episodes_failed", "learning_rate", "rollout_action_step_rms", "smoothness_loss", "physics_r2",
)  # fmt: skip
# The student's hidden layer a ``physics_estimation`` head reads: the second, so that two layers
# can estimate the physics from the history and one more can act on the estimate.
ESTIMATE_FROM_LAYER = 2


@dataclass(frozen=True)
class DistillCfg:
    """``gyf train distill``: DAgger from a teacher checkpoint onto a student on a longer noisy history."""

    teacher: Path = Path("checkpoints/standing_s29q/model_latest.pt")
    """The teacher: a training checkpoint whose config says the task (its noise and randomization are
    replaced by this run's)."""
    task: str = "standing"
    """The teacher's task (``gyf train NAME``)."""
    history_steps: int = 10
    """Observation steps the student reads (at least the teacher's; S29q reads the paper's 3)."""
    noise: bool = True
    """Observation noise on the student's readings (the teacher's are always noise-free)."""
    randomization: bool = True
    """Domain randomization of the physics both step in."""
    num_envs: int = 2048
    num_steps_per_env: int = 24
    max_iterations: int = 150
    replay_iterations: int = 4
    """The regression draws from the samples of this many latest iterations (DAgger's aggregate, bounded)."""
    minibatches: int = 12
    """Adam steps per iteration."""
    minibatch_size: int = 8192
    learning_rate: float = 3.0e-4
    action_smoothness: float = 0.0
    """Weight of a temporal smoothness term (Mysore et al. 2021, CAPS): the mean squared change of the
    student's action between consecutive steps of an episode, both recomputed, added to the regression
    loss. Off by default: the working policy balances by jumps of tenths of a radian a step, and a
    weight that shrinks them makes its student fall (docs/training.md, sm runs)."""
    physics_estimation: float = 0.0
    """Weight of an auxiliary loss: a linear head on the student's second hidden layer regresses the
    physics its robot was drawn with (``drawn_physics``), so that the layers the actions read encode
    what the history tells of them (concurrent estimation, Ji et al. 2022). The head is not part of
    the policy file's actor; evaluation and export never see it."""
    seed: int = 0
    torch_threads: int = 2
    checkpoint_every_min: float = 5.0
    log_dir: Path = Path("runs/train/distill")
    resume: Path | None = None
    """A student file of this command to continue from (its optimizer and iteration too; the replay
    refills from the resumed run's own steps)."""

    def __post_init__(self):
        positive = ("num_envs", "num_steps_per_env", "max_iterations", "replay_iterations", "minibatches")
        if not HISTORY <= self.history_steps <= MAX_HISTORY:
            raise ConfigError(
                DistillCfg, "history_steps", f"must lie in [{HISTORY}, {MAX_HISTORY}], got {self.history_steps}"
            )
        for name in (*positive, "minibatch_size", "learning_rate"):
            if not getattr(self, name) > 0:
                raise ConfigError(DistillCfg, name, f"must be positive, got {getattr(self, name)}")
        if not self.physics_estimation >= 0:
            raise ConfigError(DistillCfg, "physics_estimation", f"must be non-negative, got {self.physics_estimation}")
        if self.physics_estimation > 0 and not self.randomization:
            raise ConfigError(DistillCfg, "physics_estimation", "needs the randomization: without it every draw is 0")
        if not self.action_smoothness >= 0:
            raise ConfigError(DistillCfg, "action_smoothness", f"must be non-negative, got {self.action_smoothness}")


def widened_student(teacher: Path, steps: int) -> ActorNet:
    """The teacher checkpoint's actor on ``steps`` history steps (``widen_history``), without the drawn
    physics a privileged teacher reads (``without_actor_physics``): it acts as the teacher (on the
    average robot, for a privileged one) until the regression moves it."""
    loaded = load_checkpoint(teacher)
    if reads_physics(loaded):
        loaded = without_actor_physics(loaded)
    return actor_from_policy_file(policy_file_from_checkpoint(widen_history(loaded, steps * OBS_DIM), ""), teacher)


def teacher_actor(teacher: Path) -> tuple[ActorNet, int, bool]:
    """The teacher's actor, the history steps it reads and whether it also reads the drawn physics."""
    loaded = load_checkpoint(teacher)
    physics = reads_physics(loaded)
    data = policy_file_from_checkpoint(loaded, "")
    net = ActorNet(data["obs_dim"], data["hidden_dims"])
    net.load_state_dict(data["actor"])
    net.eval()
    return net, (data["obs_dim"] - (DRAWN_PHYSICS_DIM if physics else 0)) // OBS_DIM, physics


def student_task_cfg(cfg: DistillCfg, teacher_task: TaskCfg) -> TaskCfg:
    """The teacher's task config with this run's environment: its size, history, noise, randomization."""
    env = teacher_task.env
    env = replace(
        env,
        sim=replace(env.sim, num_envs=cfg.num_envs),
        noise=replace(env.noise, enabled=cfg.noise),
        randomization=replace(env.randomization, enabled=cfg.randomization),
        obs_history_steps=cfg.history_steps,
    )
    return replace(teacher_task, env=env, actor_sees_physics=False)


def hidden_widths(student: ActorNet) -> list[int]:
    """The widths of the student's hidden layers."""
    return [m.out_features for m in student.mlp if isinstance(m, torch.nn.Linear)][:-1]


def student_file(
    student: ActorNet, record: dict, iteration: int, env_steps: int, wall_s: float, optimizer, head=None
) -> dict:
    """A policy file (``controllers/policy.py``) with what a resumed run needs besides (the physics head)."""
    hidden = hidden_widths(student)
    extra = {"physics_head": {k: v.detach().clone() for k, v in head.state_dict().items()}} if head else {}
    return {
        **extra,
        "actor": {k: v.detach().clone() for k, v in student.state_dict().items()},
        "obs_dim": int(student.obs_mean.shape[1]),
        "num_actions": student.mlp[-1].out_features,
        "hidden_dims": hidden,
        "train_cfg": record,
        "iterations": iteration,
        "env_steps": env_steps,
        "wall_s": wall_s,
        "command": record["command"],
        "optimizer_state_dict": optimizer.state_dict(),
    }


@dataclass
class DistillReport:
    iterations: int
    env_steps: int
    wall_s: float
    student: Path


@dataclass
class _Sample:
    obs: torch.Tensor  # (B, D) the student's readings
    act: torch.Tensor  # (B, 12) the teacher's labels
    prev: torch.Tensor | None = None  # (B, D) the readings one step earlier in the same episode
    has_prev: torch.Tensor | None = None  # (B,) bool: there was such a step
    physics: torch.Tensor | None = None  # (B, DRAWN_PHYSICS_DIM) the drawn physics


class _Replay:
    """The latest ``capacity`` samples (``_Sample``), overwritten oldest first; ``pairs`` and
    ``physics`` say whether the optional fields are kept."""

    def __init__(self, capacity: int, obs_dim: int, num_actions: int, pairs: bool, physics: bool):
        self.data = _Sample(torch.zeros(capacity, obs_dim), torch.zeros(capacity, num_actions))
        if pairs:
            self.data.prev = torch.zeros(capacity, obs_dim)
            self.data.has_prev = torch.zeros(capacity, dtype=torch.bool)
        if physics:
            self.data.physics = torch.zeros(capacity, DRAWN_PHYSICS_DIM)
        self.capacity, self.size, self.head = capacity, 0, 0

    def _kept(self, sample: _Sample):
        for name in ("obs", "act", "prev", "has_prev", "physics"):
            if getattr(self.data, name) is not None:
                yield name, getattr(self.data, name), getattr(sample, name)

    def add(self, sample: _Sample) -> None:
        k = sample.obs.shape[0]
        idx = (self.head + torch.arange(k)) % self.capacity
        for _, store, value in self._kept(sample):
            store[idx] = value
        self.head = int((self.head + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def sample(self, k: int, gen: torch.Generator) -> _Sample:
        idx = torch.randint(0, self.size, (k,), generator=gen)
        return _Sample(**{name: store[idx] for name, store, _ in self._kept(self.data)})


def actions_and_features(student: ActorNet, obs: torch.Tensor, layer: int) -> tuple[torch.Tensor, torch.Tensor]:
    """One forward pass: the student's actions (B, 12) and its activations after its ``layer``-th hidden
    layer (ELU included), (B, width)."""
    features = student.mlp[: 2 * layer](student.normalize(obs))
    return student.mlp[2 * layer :](features), features


def physics_head(student: ActorNet) -> torch.nn.Linear:
    """A fresh linear head from the ``ESTIMATE_FROM_LAYER``-th hidden layer to the drawn physics."""
    return torch.nn.Linear(hidden_widths(student)[ESTIMATE_FROM_LAYER - 1], DRAWN_PHYSICS_DIM)


def physics_r2(predicted: torch.Tensor, drawn: torch.Tensor) -> float:
    """1 - mean squared error / variance of ``drawn`` (B, P), averaged over the P parameters that vary."""
    var = drawn.var(dim=0, correction=0)
    varies = var > 1e-12
    mse = ((predicted - drawn) ** 2).mean(dim=0)
    return float((1.0 - mse[varies] / var[varies]).mean()) if varies.any() else float("nan")


def smoothness_loss(
    student: ActorNet, actions: torch.Tensor, prev: torch.Tensor, has_prev: torch.Tensor
) -> torch.Tensor:
    """Mean squared action change (rad², per joint) from the student's actions on ``prev`` (B, D) to
    ``actions`` (B, 12), its actions one step later, over the rows with ``has_prev`` (B,); zero when
    none has one."""
    step = (actions[has_prev] - student(prev[has_prev])) ** 2
    return step.mean() if step.numel() else actions.new_zeros(())


def distill(cfg: DistillCfg, teacher_task: TaskCfg, command: str, show_progress: bool = True) -> DistillReport:
    """teacher_task: the task config the teacher was trained with (the CLI reads it from its checkpoint)."""
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    teacher, teacher_steps, teacher_physics = teacher_actor(cfg.teacher)
    task_cfg = student_task_cfg(cfg, teacher_task)
    start_it, env_steps, wall_before = 0, 0, 0.0
    if cfg.resume is not None:
        student, saved = load_actor(cfg.resume)
        if saved["obs_dim"] != cfg.history_steps * OBS_DIM:
            raise UserError(
                f"student {str(cfg.resume)!r} reads {saved['obs_dim'] // OBS_DIM} steps, not {cfg.history_steps}"
            )
        start_it, env_steps, wall_before = saved["iterations"], saved["env_steps"], saved["wall_s"]
    else:
        student = widened_student(cfg.teacher, cfg.history_steps)
    # The student's normalizer stays the teacher's: the regression moves the weights alone.
    params = [p for n, p in student.named_parameters() if n.startswith("mlp.")]
    optimizer = torch.optim.Adam(params, lr=cfg.learning_rate)
    head = physics_head(student) if cfg.physics_estimation > 0 else None
    if cfg.resume is not None:
        state = saved["optimizer_state_dict"]
        if len(state["param_groups"]) > 1:  # a resumed run had a physics head: its group comes second
            state = {"state": {i: state["state"][i] for i in state["param_groups"][0]["params"] if i in state["state"]},
                     "param_groups": state["param_groups"][:1]}  # fmt: skip
        optimizer.load_state_dict(state)
        if head is not None and "physics_head" in saved:
            head.load_state_dict(saved["physics_head"])
    if head is not None:
        optimizer.add_param_group({"params": list(head.parameters())})
    for group in optimizer.param_groups:  # a resumed state carries its run's rate; this run's wins
        group["lr"] = cfg.learning_rate
    record = {
        "task": cfg_to_dict(task_cfg),
        "distill": cfg_to_dict(cfg),
        "command": command,
    }
    log_dir = Path(cfg.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    (log_dir / "config.json").write_text(json.dumps(record, indent=2) + "\n")

    task = task_for(task_cfg)(task_cfg, cfg.seed + start_it)
    env = task.env
    clean = ObsHistory(task.n, steps=teacher_steps)  # the teacher's noise-free readings of the same states
    obs = task.reset()[0]
    clean.reset(np.arange(task.n), _clean_obs(env))
    batch = cfg.num_envs * cfg.num_steps_per_env
    pairs = cfg.action_smoothness > 0
    replay = _Replay(batch * cfg.replay_iterations, task.num_obs, task.num_actions, pairs, head is not None)
    prev_x = torch.zeros(task.n, task.num_obs)
    prev_u = torch.zeros(task.n, task.num_actions)
    has_prev = torch.zeros(task.n, dtype=torch.bool)  # False at an episode's first step
    gen = torch.Generator().manual_seed(cfg.seed + start_it)
    curve = open(log_dir / "progress.csv", "a", newline="")
    writer = csv.writer(curve)
    if curve.tell() == 0:
        writer.writerow(DISTILL_COLUMNS)
    seg_start = last_ckpt = time.perf_counter()
    it = start_it
    path = log_dir / STUDENT_LATEST
    # SIGTERM/SIGINT finish the current iteration, write the student and return.
    with StopSignals() as stop, iteration_progress(show_progress) as progress:
        bar = progress.add_task("distill it", total=cfg.max_iterations, completed=start_it, status="")
        while it < cfg.max_iterations and not stop.requested:
            t0 = time.perf_counter()
            succeeded = timed_out = failed = 0.0
            gap = 0.0  # the student's actions against the labels as it stepped, before this iteration's update
            jump, jumps = 0.0, 0  # the student's action change per step as it stepped (rad², per joint)
            for _ in range(cfg.num_steps_per_env):
                x = torch.from_numpy(np.asarray(obs, dtype=np.float32))
                drawn = np.asarray(task.actor_physics(), dtype=np.float32) if teacher_physics or head else None
                with torch.inference_mode():
                    seen = clean.flat()
                    if teacher_physics:
                        seen = np.concatenate([seen, drawn], axis=1)
                    target = teacher(torch.from_numpy(seen.astype(np.float32)))
                    u = student(x)
                replay.add(_Sample(x, target, prev_x, has_prev, torch.from_numpy(drawn) if head else None))
                gap += float(((u - target) ** 2).mean()) / cfg.num_steps_per_env
                jump += float(((u - prev_u)[has_prev] ** 2).sum())
                jumps += int(has_prev.sum()) * task.num_actions
                out = task.step(u.numpy().astype(np.float64))
                obs = out.obs
                done = to_numpy(out.done)
                prev_x, prev_u = x, u
                has_prev = ~torch.from_numpy(np.asarray(done, dtype=bool))
                now_clean = _clean_obs(env)
                clean.push(now_clean)
                if done.any():
                    ids = np.nonzero(done)[0]
                    clean.reset(ids, now_clean[ids])
                failed += out.log["Episode/terminated"]
                if "Episode/success_fraction" in out.log:  # over the episodes that timed out at this step
                    ended = float(to_numpy(out.time_out).sum())
                    succeeded += out.log["Episode/success_fraction"] * ended
                    timed_out += ended
            losses, smooth, r2 = [], [], []
            for _ in range(cfg.minibatches):
                b = replay.sample(cfg.minibatch_size, gen)
                actions, features = actions_and_features(student, b.obs, ESTIMATE_FROM_LAYER)
                loss = torch.nn.functional.mse_loss(actions, b.act)
                if pairs:
                    s_loss = smoothness_loss(student, actions, b.prev, b.has_prev)
                    smooth.append(s_loss.item())
                    loss = loss + cfg.action_smoothness * s_loss
                if head is not None:
                    guess = head(features)
                    loss = loss + cfg.physics_estimation * torch.nn.functional.mse_loss(guess, b.physics)
                    r2.append(physics_r2(guess.detach(), b.physics))
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                losses.append(loss.item())
            it += 1
            env_steps += batch
            t1 = time.perf_counter()
            wall = wall_before + (t1 - seg_start)
            loss = float(np.mean(losses))
            step_rms = (jump / jumps) ** 0.5 if jumps else float("nan")
            s_mean = float(np.mean(smooth)) if smooth else float("nan")
            r2_mean = float(np.mean(r2)) if r2 else float("nan")
            success = succeeded / timed_out if timed_out else float("nan")
            writer.writerow(
                [it, env_steps, f"{wall:.1f}", f"{batch / (t1 - t0):.0f}", f"{loss:.6f}", f"{gap**0.5:.6f}",
                 f"{success:.4f}", int(timed_out), int(failed), f"{cfg.learning_rate:.2e}", f"{step_rms:.6f}",
                 f"{s_mean:.6f}", f"{r2_mean:.4f}"]
            )  # fmt: skip
            curve.flush()
            progress.update(
                bar,
                completed=it,
                status=f"{batch / (t1 - t0):,.0f} samples/s  action rmse {gap**0.5:.4f}  step {step_rms:.3f}  "
                f"success {success:.2f}" + (f"  physics R² {r2_mean:.2f}" if r2 else ""),
            )
            if time.perf_counter() - last_ckpt >= 60.0 * cfg.checkpoint_every_min:  # the last one follows the loop
                save_whole(path, student_file(student, record, it, env_steps, wall, optimizer, head))
                last_ckpt = time.perf_counter()
    curve.close()
    wall = wall_before + (time.perf_counter() - seg_start)
    save_whole(path, student_file(student, record, it, env_steps, wall, optimizer, head))
    return DistillReport(it, env_steps, wall, path)


def _clean_obs(env) -> np.ndarray:
    """o_k (n, 46) as the environment's last observation without its noise."""
    s = env.sim
    return observation(s.qpos[:, :19], s.qvel[:, :18], env.foot_contact, s.last_action)
