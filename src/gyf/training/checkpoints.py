"""Training checkpoints: reading one to resume or fine-tune from, and shipping its actor as a policy file."""

from __future__ import annotations

import functools
from pathlib import Path

import torch

from gyf.controllers.policy import load_actor, policy_file_from_checkpoint
from gyf.errors import UserError
from gyf.files import sha256_file
from gyf.policy_store import read_torch_file, shipped_policy_path
from gyf.robot.go1_model import IMPRATIO
from gyf.tasks.observations import ANG_VEL, GRAVITY, JOINT_VEL, OBS_DIM
from gyf.tasks.rl_task import DRAWN_PHYSICS_DIM, PHYSICS_PRIVILEGED_DIM


def load_checkpoint(path: Path) -> dict:
    """The saved checkpoint, read once per process while the file is unchanged: a resumed run's command
    line, its model check and the trainer all ask for it. Shared: copy before changing it."""
    st = path.stat() if path.is_file() else None
    return _read(path.resolve(), st and (st.st_mtime_ns, st.st_size))


@functools.lru_cache(maxsize=1)
def _read(path: Path, stamp: tuple[int, int] | None) -> dict:
    return read_torch_file(path, "checkpoint")


# A run's own start: not carried over to the runs that resume it.
SEGMENT_FLAGS = ("resume", "init_from", "init_std", "critic_warmup_iterations")


def saved_train_cfg(path: Path) -> dict:
    """The config a checkpoint was trained with, migrated to today's fields, without the run's own
    resume/init flags: the defaults of a resumed run."""
    data = load_checkpoint(path)
    if not isinstance(data, dict) or "train_cfg" not in data:
        raise UserError(f"{str(path)!r} is not a training checkpoint")
    cfg = {k: v for k, v in data["train_cfg"].items() if k not in SEGMENT_FLAGS}
    task = migrate_task_cfg(cfg.get("task", {}))
    cfg["task"] = {k: v for k, v in task.items() if k != "model_sha256"}  # a record of the run, not a setting
    return cfg


def check_resume_model(path: Path, model_file: Path | None) -> None:
    """A resumed run steps the model it was trained on: another model file, gyf's model instead of a file
    (or the other way round), or the same file since edited, is one ``UserError`` line."""
    task = load_checkpoint(path)["train_cfg"].get("task", {})
    was, now = task.get("model_sha256"), None if model_file is None else sha256_file(model_file)
    if was != now:
        trained = "gyf's model" if was is None else f"model file {task['model_file']!r} (sha256 {was[:12]})"
        given = "gyf's model" if now is None else f"model file {str(model_file)!r} (sha256 {now[:12]})"
        raise UserError(
            f"checkpoint {str(path)!r} was trained on {trained}, not {given}: a resumed run keeps its model "
            "(--init-from starts a new run from its weights)"
        )


# The environment fields a task config held flat before it embedded ``EnvCfg``.
_FLAT_SIM_FIELDS = ("num_envs", "action_delay_s", "nthread", "jacobian", "impratio")


def migrate_task_cfg(task: dict) -> dict:
    """A saved task config in today's shape: flat simulation fields and on/off noise and randomization
    move into ``env``. A run from before ``impratio`` existed stepped the model's contact model, and
    continues so."""
    if "env" in task:
        return task
    out = {k: v for k, v in task.items() if k not in (*_FLAT_SIM_FIELDS, "noise", "randomize")}
    sim = {k: task[k] for k in _FLAT_SIM_FIELDS if k in task}
    sim.setdefault("impratio", IMPRATIO)
    out["env"] = {
        "sim": sim,
        "noise": {"enabled": task.get("noise", True)},
        "randomization": {"enabled": task.get("randomize", True)},
    }
    return out


def widen_history(loaded: dict, obs_dim: int) -> dict:
    """A checkpoint's actor and critic re-expressed on a longer observation history of ``obs_dim`` inputs.

    The history is oldest first, so the checkpoint's inputs become the newest columns (the critic's
    privileged state stays after them). The older steps' first-layer weights start at zero, so the
    policy and the value are the checkpoint's until training moves them, and their normalizer statistics
    are copied from the checkpoint's oldest step: every step of the history has the same distribution.
    The optimizer state is not carried over (its first-layer moments have the old shape)."""
    old = int(loaded["obs_dim"])
    extra = obs_dim - old
    if extra < 0 or extra % OBS_DIM:
        raise UserError(
            f"the checkpoint reads {old // OBS_DIM} observation steps ({old} inputs), this run "
            f"{obs_dim // OBS_DIM}: a history can only be lengthened"
        )
    out = {k: v for k, v in loaded.items() if k != "optimizer_state_dict"}
    for key in ("actor_state_dict", "critic_state_dict"):
        sd = dict(loaded[key])
        w = sd["mlp.0.weight"]  # (hidden, inputs)
        sd["mlp.0.weight"] = torch.cat([w.new_zeros(w.shape[0], extra), w], dim=1)
        for stat in ("_mean", "_var", "_std"):
            name = f"obs_normalizer.{stat}"
            if name in sd:
                t = sd[name]  # (1, inputs)
                sd[name] = torch.cat([t[:, :OBS_DIM].repeat(1, extra // OBS_DIM), t], dim=1)
        out[key] = sd
    out["obs_dim"] = obs_dim
    return out


def critic_inputs(loaded: dict) -> int:
    """How many inputs a checkpoint's critic reads (observation history, then the privileged state)."""
    return int(loaded["critic_state_dict"]["mlp.0.weight"].shape[1])


def widen_critic(loaded: dict, inputs: int) -> dict:
    """A checkpoint's critic re-expressed on ``critic_sees_physics``'s longer privileged state of
    ``inputs`` inputs: the physics columns come last, with zero first-layer weights, so the value is the
    checkpoint's until training moves it. Their normalizer statistics are those of the same quantities'
    noisy readings in the newest observation step (gyro, joint velocities, gravity) and zero mean, unit
    std for the drawn physics, already scaled to about unit range. The optimizer state is not carried over."""
    old = critic_inputs(loaded)
    if inputs - old != PHYSICS_PRIVILEGED_DIM:
        raise UserError(
            f"the checkpoint's critic reads {old} inputs, this run's {inputs}: a critic can only be widened "
            f"by the {PHYSICS_PRIVILEGED_DIM} inputs of --task.critic-sees-physics"
        )
    out = {k: v for k, v in loaded.items() if k != "optimizer_state_dict"}
    sd = dict(loaded["critic_state_dict"])
    w = sd["mlp.0.weight"]  # (hidden, inputs)
    sd["mlp.0.weight"] = torch.cat([w, w.new_zeros(w.shape[0], PHYSICS_PRIVILEGED_DIM)], dim=1)
    newest = int(loaded["obs_dim"]) - OBS_DIM  # first column of the newest observation step
    sensed = torch.cat([torch.arange(s.start, s.stop) for s in (ANG_VEL, JOINT_VEL, GRAVITY)]) + newest
    drawn = PHYSICS_PRIVILEGED_DIM - len(sensed)
    for stat, fill in (("_mean", 0.0), ("_var", 1.0), ("_std", 1.0)):
        name = f"obs_normalizer.{stat}"
        if name in sd:
            t = sd[name]  # (1, inputs)
            sd[name] = torch.cat([t, t[:, sensed], t.new_full((1, drawn), fill)], dim=1)
    out["critic_state_dict"] = sd
    return out


def reads_physics(loaded: dict) -> bool:
    """Whether a checkpoint's actor reads the drawn physics after its history (``actor_sees_physics``)."""
    return bool(loaded["train_cfg"].get("task", {}).get("actor_sees_physics", False))


def widen_actor_physics(loaded: dict) -> dict:
    """A checkpoint's actor and critic re-expressed with ``actor_sees_physics``'s drawn physics as their
    last ``DRAWN_PHYSICS_DIM`` inputs: zero first-layer weights and a normalizer of mean 0 and std 1 (the
    draws are scaled to about unit range), so both are the checkpoint's until training moves them.
    The optimizer state is not carried over."""
    out = {k: v for k, v in loaded.items() if k != "optimizer_state_dict"}
    for key in ("actor_state_dict", "critic_state_dict"):
        sd = dict(loaded[key])
        w = sd["mlp.0.weight"]  # (hidden, inputs)
        sd["mlp.0.weight"] = torch.cat([w, w.new_zeros(w.shape[0], DRAWN_PHYSICS_DIM)], dim=1)
        for stat, fill in (("_mean", 0.0), ("_var", 1.0), ("_std", 1.0)):
            name = f"obs_normalizer.{stat}"
            if name in sd:
                sd[name] = torch.cat([sd[name], sd[name].new_full((1, DRAWN_PHYSICS_DIM), fill)], dim=1)
        out[key] = sd
    out["obs_dim"] = int(loaded["obs_dim"]) + DRAWN_PHYSICS_DIM
    return out


def without_actor_physics(loaded: dict) -> dict:
    """A privileged teacher's actor without its drawn-physics inputs: a policy on the history alone,
    acting as the teacher would on the robot its normalizer's mean describes (the average draw)."""
    sd = dict(loaded["actor_state_dict"])
    keep = int(loaded["obs_dim"]) - DRAWN_PHYSICS_DIM
    sd["mlp.0.weight"] = sd["mlp.0.weight"][:, :keep]
    for stat in ("_mean", "_var", "_std"):
        name = f"obs_normalizer.{stat}"
        if name in sd:
            sd[name] = sd[name][:, :keep]
    record = dict(loaded["train_cfg"])
    record["task"] = {**record.get("task", {}), "actor_sees_physics": False}
    return {**loaded, "actor_state_dict": sd, "obs_dim": keep, "train_cfg": record}


def save_whole(path: Path, data: dict) -> None:
    """``torch.save`` through a temporary file: a run stopped mid-write never leaves half a checkpoint."""
    tmp = path.with_suffix(".tmp")
    torch.save(data, tmp)
    tmp.replace(path)


def is_policy_file(data: dict) -> bool:
    """Whether a file read by ``load_checkpoint`` is a policy file (an actor, no critic: a shipped policy,
    a distilled student) rather than an rsl-rl training checkpoint."""
    return "actor" in data and "critic_state_dict" not in data


def check_training_checkpoint(path: Path) -> None:
    """A distillation teacher must be an rsl-rl training checkpoint (actor and critic)."""
    data = load_checkpoint(path)
    if not isinstance(data, dict) or "critic_state_dict" not in data:
        raise UserError(f"{str(path)!r} is not a training checkpoint (a shipped policy file has no critic)")


def check_init_from(path: Path, init_std: float | None, critic_warmup_iterations: int) -> None:
    """--init-from needs an rsl-rl training checkpoint, or a policy file with an action std to explore at
    and a warm-up for the critic it lacks."""
    data = load_checkpoint(path)
    if not isinstance(data, dict) or not ("critic_state_dict" in data or "actor" in data):
        raise UserError(f"{str(path)!r} is neither a training checkpoint nor a policy file")
    if is_policy_file(data) and (init_std is None or critic_warmup_iterations <= 0):
        raise UserError(
            f"{str(path)!r} is a policy file (an actor with no critic and no action std): give --init-std and "
            "--critic-warmup-iterations N, so that the fresh critic learns before the actor follows it"
        )


def actor_state_from_policy_file(policy: dict, template: dict) -> dict:
    """A policy file's actor as an rsl-rl actor state dict, ``template`` (the run's fresh actor's) giving
    the keys it lacks (the action std). Its normalizer counts the samples the policy was trained on, so
    that the fine-tune's first batches move the statistics the policy was fitted to only slightly."""
    sd = dict(template)
    sd.update({k: v for k, v in policy["actor"].items() if k.startswith("mlp.")})
    std = policy["actor"]["obs_std"]
    sd["obs_normalizer._mean"], sd["obs_normalizer._std"] = policy["actor"]["obs_mean"], std
    sd["obs_normalizer._var"] = std * std
    sd["obs_normalizer.count"] = torch.tensor(max(int(policy.get("env_steps", 0)), 1), dtype=torch.long)
    return sd


def ship(checkpoint: Path, name: str, command: str) -> tuple[Path, dict]:
    """Copy the checkpoint's actor into the package as shipped policy ``name``; returns (file, its record)."""
    load_actor(checkpoint)  # validates existence and shapes
    data = policy_file_from_checkpoint(load_checkpoint(checkpoint), command)
    out = shipped_policy_path(name)
    torch.save(data, out)
    return out, data
