"""The PPO training loop: rsl-rl's PPO on a gyf task, with checkpoints, resume and timings.

The loop is rsl-rl's ``OnPolicyRunner.learn`` written out (collect ``num_steps_per_env``
steps, compute returns, update), plus what the runner lacks here: a progress bar,
time-based checkpoints, per-term TensorBoard scalars, a CSV of the learning curve,
and the split of wall-clock between collection and update.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import time
from collections import defaultdict
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from rsl_rl.algorithms import PPO
from torch.utils.tensorboard import SummaryWriter

from gyf.controllers.policy import policy_action_space
from gyf.errors import UserError
from gyf.progress import iteration_progress
from gyf.stop_signals import StopSignals
from gyf.tasks.actions import NUM_ACTIONS, action_space_affine
from gyf.tasks.registry import task_for
from gyf.tasks.rl_task import DRAWN_PHYSICS_DIM, RLTask
from gyf.training.checkpoints import (
    actor_state_from_policy_file,
    critic_inputs,
    is_policy_file,
    load_checkpoint,
    reads_physics,
    save_whole,
    widen_actor_physics,
    widen_critic,
    widen_history,
)
from gyf.training.config import TrainCfg, cfg_to_dict, device_resident, effective_ppo, rsl_rl_cfg, run_record
from gyf.training.vec_env import GyfVecEnv

CHECKPOINT_LATEST = "model_latest.pt"
CURVE_COLUMNS = (
    "iteration", "env_steps", "wall_s", "samples_per_s", "collect_s", "update_s", "mean_step_reward",
    "success_fraction", "regular_fraction", "reversed_fraction", "standing_fraction", "peak_contact_force_n",
    "peak_base_jerk_m_s3", "peak_base_net_force_n", "learning_rate", "action_std",
)  # fmt: skip
EPISODE_COLUMNS = CURVE_COLUMNS[7:14]


def make_task(cfg: TrainCfg, seed: int) -> RLTask:
    """The task a config's ``task`` field describes (``tasks/registry.py``)."""
    return task_for(cfg.task)(cfg.task, seed)


@dataclass
class TrainReport:
    iterations: int
    env_steps: int  # across all resumed segments
    wall_s: float  # across all resumed segments
    segment_samples_per_s: float
    collect_fraction: float
    checkpoint: Path


def build(cfg: TrainCfg, seed_offset: int = 0) -> tuple[GyfVecEnv, PPO]:
    """The environment and PPO of ``cfg`` as given (``train`` makes an MJX run device-resident first)."""
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed + seed_offset)
    task = make_task(cfg, seed=cfg.seed + seed_offset)
    env = GyfVecEnv(task, cfg_to_dict(cfg))
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints both networks
        alg = PPO.construct_algorithm(env.get_observations(), env, rsl_rl_cfg(cfg), env.device)
    return env, alg


def save_checkpoint(path: Path, alg: PPO, record: dict, iteration: int, env_steps: int, wall_s: float) -> None:
    """``record``: the run's ``run_record``."""
    state = alg.save()
    state.update(
        iter=iteration,
        env_steps=env_steps,
        wall_s=wall_s,
        train_cfg=record,
        obs_dim=alg.actor.obs_dim,
        num_actions=NUM_ACTIONS,
    )
    save_whole(path, state)


def convert_actor_action_space(actor: dict, src: str, dst: str) -> dict:
    """An rsl-rl actor state dict whose outputs are in action space ``src``, re-expressed in ``dst``:
    the last layer and the action std map affinely (``action_space_affine``), so the mean joint
    targets are the same before clipping. Observations carry joint targets, not actions: no input changes."""
    if src == dst:
        return actor
    scale, shift = (torch.as_tensor(a, dtype=torch.float32) for a in action_space_affine(src, dst))
    last = max((k for k in actor if k.startswith("mlp.") and k.endswith(".weight")), key=lambda k: int(k.split(".")[1]))
    out = dict(actor)
    out[last] = actor[last] * scale[:, None]
    bias = last.replace(".weight", ".bias")
    out[bias] = actor[bias] * scale + shift
    out["distribution.std_param"] = actor["distribution.std_param"] * scale.abs()
    return out


def fit_inputs(loaded: dict, alg: PPO, actor_physics: bool = False) -> dict:
    """A checkpoint re-expressed on this run's inputs, where it reads fewer: an actor that reads the drawn
    physics (``widen_actor_physics``), a longer observation history (``widen_history``), a critic that
    also sees the physics (``widen_critic``). Unchanged where they match."""
    if actor_physics and not reads_physics(loaded):
        if critic_inputs(loaded) + DRAWN_PHYSICS_DIM != alg.critic.obs_dim:
            raise UserError(
                "--task.actor-sees-physics from a checkpoint whose critic must also widen: "
                "give --task.critic-sees-physics to a run of its own first"
            )
        loaded = widen_actor_physics(loaded)
    if loaded["obs_dim"] != alg.actor.obs_dim:
        loaded = widen_history(loaded, alg.actor.obs_dim)
    if critic_inputs(loaded) != alg.critic.obs_dim:
        loaded = widen_critic(loaded, alg.critic.obs_dim)
    return loaded


def init_weights(alg: PPO, path: Path, init_std: float | None, action_space: str, actor_physics: bool = False) -> None:
    """Actor and critic weights (with normalizers) of another run's checkpoint, its actions carried over
    into this run's action space; optimizer and iteration fresh. From a policy file (a distilled
    student), the actor alone: the critic starts fresh, for the run's critic warm-up to fit."""
    data = load_checkpoint(path)
    if is_policy_file(data):
        if data["obs_dim"] != alg.actor.obs_dim or actor_physics:
            raise UserError(
                f"policy {str(path)!r} reads {data['obs_dim']} inputs, this run's actor {alg.actor.obs_dim}: "
                "a policy file is fine-tuned on its own inputs (set --task.env.obs-history-steps to its history)"
            )
        actor = actor_state_from_policy_file(data, alg.get_policy().state_dict())
        src = policy_action_space(data)
        loaded, parts = {"actor_state_dict": actor}, {"actor": True}
    else:
        loaded = fit_inputs(dict(data), alg, actor_physics)  # its actor is replaced below
        src, parts = policy_action_space(loaded), {"actor": True, "critic": True}
    loaded["actor_state_dict"] = convert_actor_action_space(loaded["actor_state_dict"], src, action_space)
    alg.load(loaded, parts, strict=True)
    if init_std is not None:
        reset_std(alg, init_std)


def reset_std(alg: PPO, std: float) -> None:
    """Every action's exploration std set to ``std`` (in the action space's units)."""
    with torch.no_grad():
        alg.get_policy().distribution.std_param.fill_(std)


def set_learning_rate(alg: PPO, lr: float) -> None:
    """The optimizer's rate and the one the adaptive schedule starts from."""
    for group in alg.optimizer.param_groups:
        group["lr"] = lr
    alg.learning_rate = lr


def update_holding(alg: PPO, held: torch.nn.Module | None) -> dict[str, float]:
    """One PPO update, ``held`` (a part of the actor, or none) left as it was before it."""
    if held is None:
        return alg.update()
    state = {k: v.clone() for k, v in held.state_dict().items()}
    losses = alg.update()
    held.load_state_dict(state)
    return losses


def native_bf16(device: str) -> bool:
    """Whether ``device`` computes bf16 in hardware (a CPU with AVX-512 BF16 or AMX, a recent GPU)."""
    if device.startswith("cuda"):
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    return torch.ops.mkldnn._is_mkldnn_bf16_supported()


def train(cfg: TrainCfg, show_progress: bool = True) -> TrainReport:
    cfg = device_resident(cfg)
    sim = cfg.task.env.sim
    cfg = replace(cfg, ppo=effective_ppo(cfg.ppo, native_bf16(sim.device if sim.resident else "cpu")))
    log_dir = Path(cfg.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    start_it, env_steps, wall_before = 0, 0, 0.0
    loaded = None
    if cfg.resume is not None:
        loaded = load_checkpoint(Path(cfg.resume))
        start_it, env_steps, wall_before = loaded["iter"], loaded["env_steps"], loaded["wall_s"]
    # A resumed segment draws a new stream of starts, still fixed by (seed, iteration).
    env, alg = build(cfg, seed_offset=start_it)
    if loaded is not None:
        fitted = fit_inputs(loaded, alg, cfg.task.actor_sees_physics)
        if fitted is loaded:
            alg.load(loaded, None, strict=True)
        else:  # resumed on wider inputs: the optimizer starts afresh at the checkpoint's rate
            alg.load(fitted, {"actor": True, "critic": True}, strict=True)
            set_learning_rate(alg, loaded["optimizer_state_dict"]["param_groups"][0]["lr"])
        if cfg.init_std is not None:
            reset_std(alg, cfg.init_std)
        if cfg.ppo.schedule == "fixed":  # the configured rate, not the one the checkpoint's optimizer ended at
            set_learning_rate(alg, cfg.ppo.learning_rate)
    elif cfg.init_from is not None:
        init_weights(alg, Path(cfg.init_from), cfg.init_std, cfg.task.action_space, cfg.task.actor_sees_physics)
    warmup_end = start_it + cfg.critic_warmup_iterations
    schedule, learning_rate = alg.schedule, alg.learning_rate  # what the run goes on with after the warm-up
    if cfg.critic_warmup_iterations:
        alg.schedule = "fixed"
        set_learning_rate(alg, cfg.critic_warmup_lr)
    record = run_record(cfg)  # once: the model file's sha256 as the run began
    (log_dir / "config.json").write_text(json.dumps(record, indent=2) + "\n")
    writer = SummaryWriter(log_dir=str(log_dir), flush_secs=30)
    curve = open(log_dir / "progress.csv", "a", newline="")
    curve_writer = csv.writer(curve)
    if curve.tell() == 0:
        curve_writer.writerow(CURVE_COLUMNS)
    batch = cfg.num_steps_per_env * env.num_envs
    device_type = torch.device(env.device).type
    collect_total = update_total = 0.0
    seg_start = time.perf_counter()
    last_ckpt = seg_start
    obs = env.get_observations()
    alg.train_mode()
    it = start_it
    # SIGTERM/SIGINT finish the current iteration, write the checkpoint and return.
    with StopSignals() as stop, iteration_progress(show_progress) as progress:
        bar = progress.add_task("train it", total=cfg.max_iterations, completed=start_it, status="")
        while it < cfg.max_iterations:
            t0 = time.perf_counter()
            logs: dict[str, list[float]] = defaultdict(list)
            rewards = []
            with torch.inference_mode():
                for _ in range(cfg.num_steps_per_env):
                    # bf16 inference as in the update, where the CPU has bf16 units (2.4x faster on AMX)
                    with torch.autocast(device_type, dtype=torch.bfloat16, enabled=cfg.ppo.use_mixed_precision):
                        actions = alg.act(obs)
                    obs, reward, done, extras = env.step(actions)
                    alg.process_env_step(obs, reward, done, extras)
                    rewards.append(float(reward.mean()))
                    for k, v in extras["log"].items():
                        logs[k].append(v)
                t1 = time.perf_counter()
                alg.compute_returns(obs)
            # In the warm-up the critic alone learns: the actor (and its normalizer) as before the update.
            held = alg.actor if it < warmup_end else alg.actor.obs_normalizer if cfg.hold_actor_normalizer else None
            losses = update_holding(alg, held)
            if it + 1 == warmup_end:
                alg.schedule = schedule
                set_learning_rate(alg, learning_rate)
            t2 = time.perf_counter()
            it += 1
            env_steps += batch
            collect_total += t1 - t0
            update_total += t2 - t1
            wall = wall_before + (t2 - seg_start)
            means = {k: float(np.mean(v)) for k, v in logs.items()}
            step_reward = float(np.mean(rewards))
            # From the parameter: the distribution's own std is that of the update's last forward pass.
            dist = alg.get_policy().distribution
            std = float(dist.std_param.detach().clamp(*dist.std_range).mean())
            for k, v in means.items():
                writer.add_scalar(k, v, it)
            for k, v in losses.items():
                writer.add_scalar(f"Loss/{k}", v, it)
            writer.add_scalar("Loss/learning_rate", alg.learning_rate, it)
            writer.add_scalar("Policy/action_std", std, it)
            writer.add_scalar("Train/mean_step_reward", step_reward, it)
            writer.add_scalar("Perf/samples_per_s", batch / (t2 - t0), it)
            writer.add_scalar("Perf/collect_s", t1 - t0, it)
            writer.add_scalar("Perf/update_s", t2 - t1, it)
            curve_writer.writerow(
                [
                    it,
                    env_steps,
                    f"{wall:.1f}",
                    f"{batch / (t2 - t0):.0f}",
                    f"{t1 - t0:.3f}",
                    f"{t2 - t1:.3f}",
                    f"{step_reward:.5f}",
                ]
                + [f"{means.get('Episode/' + k, float('nan')):.4f}" for k in EPISODE_COLUMNS]
                + [f"{alg.learning_rate:.2e}", f"{std:.3f}"]
            )
            curve.flush()
            success = means.get("Episode/success_fraction", float("nan"))
            progress.update(
                bar,
                completed=it,
                status=f"{batch / (t2 - t0):,.0f} samples/s  reward {step_reward:+.3f}  success {success:.2f}  "
                f"lr {alg.learning_rate:.1e}",
            )
            now = time.perf_counter()
            due = now - last_ckpt >= 60.0 * cfg.checkpoint_every_min
            if due or it == cfg.max_iterations or stop.requested:
                warming = it < warmup_end
                if warming:  # the checkpoint carries the rate the run goes on with, not the warm-up's
                    set_learning_rate(alg, learning_rate)
                save_checkpoint(log_dir / CHECKPOINT_LATEST, alg, record, it, env_steps, wall)
                if warming:
                    set_learning_rate(alg, cfg.critic_warmup_lr)
                last_ckpt = now
            if stop.requested:
                break
    writer.close()
    curve.close()
    seg = time.perf_counter() - seg_start
    done_its = it - start_it
    report = TrainReport(
        iterations=it,
        env_steps=env_steps,
        wall_s=wall_before + seg,
        segment_samples_per_s=done_its * batch / seg if seg > 0 else 0.0,
        collect_fraction=collect_total / max(collect_total + update_total, 1e-9),
        checkpoint=log_dir / CHECKPOINT_LATEST,
    )
    if done_its == 0:
        save_checkpoint(log_dir / CHECKPOINT_LATEST, alg, record, it, env_steps, wall_before)
    return report
