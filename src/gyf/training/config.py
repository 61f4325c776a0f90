"""Typed training configuration, turned into the dicts rsl-rl's PPO expects."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, make_dataclass, replace
from pathlib import Path

from gyf.errors import ConfigError
from gyf.files import sha256_file
from gyf.tasks.registry import TASKS, TaskSpec
from gyf.tasks.rl_task import TaskCfg
from gyf.tasks.transition import TransitionTaskCfg


@dataclass(frozen=True)
class PPOCfg:
    """rsl-rl PPO settings (see docs/training.md for why these values)."""

    num_learning_epochs: int = 2
    num_mini_batches: int = 8
    """2 x 8: the 16 optimizer steps per iteration of 4 x 4 at half the update's FLOPs (docs/training.md, "Speed")."""
    clip_param: float = 0.2
    gamma: float = 0.97
    lam: float = 0.95
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.01
    learning_rate: float = 1.0e-3
    max_grad_norm: float = 1.0
    schedule: str = "adaptive"
    """"adaptive" (rsl-rl's KL-driven rate, floored at 1e-5) or "fixed" (``learning_rate`` throughout, also on resume)."""
    desired_kl: float = 0.01
    use_mixed_precision: bool = True
    """bf16 autocast in collection and update, where the CPU computes bf16 natively (AVX-512 BF16, AMX):
    ~4x faster than fp32 there. Elsewhere torch emulates bf16 ~80x slower, so fp32 runs (``effective_ppo``)."""

    def __post_init__(self):
        if self.schedule not in ("adaptive", "fixed"):
            raise ConfigError(PPOCfg, "schedule", f"must be 'adaptive' or 'fixed', got {self.schedule!r}")


@dataclass(frozen=True)
class PolicyCfg:
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    activation: str = "elu"
    init_std: float = 0.2
    obs_normalization: bool = True


@dataclass(frozen=True)
class TrainCfg:
    """PPO on one task; ``TRAIN_CFGS`` has each registered task's own (``gyf train NAME``)."""

    task: TaskCfg = field(default_factory=TransitionTaskCfg)
    ppo: PPOCfg = field(default_factory=PPOCfg)
    policy: PolicyCfg = field(default_factory=PolicyCfg)
    num_steps_per_env: int = 24
    max_iterations: int = 1000
    """Total PPO iterations; a resumed run continues until it reaches this."""
    seed: int = 0
    torch_threads: int = 2
    checkpoint_every_min: float = 5.0
    log_dir: Path = Path("runs/train/transition")
    resume: Path | None = None
    """Checkpoint to continue from (its config is the default for every other flag)."""
    init_from: Path | None = None
    """Start a new run from this checkpoint's weights: fine-tuning, iteration 0. A policy file (a shipped
    policy, a distilled student) gives the actor alone and needs --init-std and a critic warm-up."""
    init_std: float | None = None
    """With --init-from or --resume: reset the action noise to this std (default: keep the checkpoint's)."""
    critic_warmup_iterations: int = 0
    """This run's first N iterations update the critic alone, at ``critic_warmup_lr`` with the actor
    held: a critic widened by ``--task.critic-sees-physics`` learns its new inputs before the policy
    follows its advantages. Not carried over to a later --resume."""
    critic_warmup_lr: float = 3.0e-4
    hold_actor_normalizer: bool = False
    """Keep the actor's input normalizer at its starting statistics: a fine-tuned policy whose
    statistics were fitted to other rollouts (a distilled student's) otherwise changes as they move,
    with no gradient behind the change."""


def _train_cfg_type(name: str, spec: TaskSpec) -> type[TrainCfg]:
    """``gyf train NAME``'s config: TrainCfg with the task's own config and its registry defaults."""
    cls = make_dataclass(
        f"{''.join(w.capitalize() for w in name.split('_'))}TrainCfg",
        [
            ("task", spec.cfg, field(default_factory=spec.cfg)),
            ("ppo", PPOCfg, field(default_factory=lambda: PPOCfg(gamma=spec.gamma))),
            ("policy", PolicyCfg, field(default_factory=lambda: PolicyCfg(init_std=spec.init_std))),
            ("max_iterations", int, field(default=spec.max_iterations)),
            ("log_dir", Path, field(default=Path("runs/train") / name)),
        ],
        bases=(TrainCfg,),
        frozen=True,
    )
    cls.__doc__ = f"``gyf train {name}``: PPO on {spec.task.__name__}."
    return cls


TRAIN_CFGS: dict[str, type[TrainCfg]] = {name: _train_cfg_type(name, spec) for name, spec in TASKS.items()}


def cfg_to_dict(cfg) -> dict:
    """A (nested) config dataclass as JSON-ready values, for checkpoints and logs."""
    return json.loads(json.dumps(asdict(cfg), default=str))


def device_resident(cfg: TrainCfg) -> TrainCfg:
    """``cfg`` with an MJX backend's state kept on its device (``SimCfg.resident``): the task computes
    there in torch and hands rsl-rl its tensors. The CPU backend's numpy state is unchanged."""
    env = cfg.task.env
    if env.sim.backend == "mujoco":
        return cfg
    return replace(cfg, task=replace(cfg.task, env=replace(env, sim=replace(env.sim, resident=True))))


def run_record(cfg: TrainCfg) -> dict:
    """The config as config.json and the checkpoints record it; a model file's sha256 goes with its path
    (``task.model_sha256``), so that a run resumed on an edited file is refused."""
    out = cfg_to_dict(cfg)
    if cfg.task.model_file is not None:
        out["task"]["model_sha256"] = sha256_file(cfg.task.model_file)
    return out


def effective_ppo(ppo: PPOCfg, native_bf16: bool) -> PPOCfg:
    """``ppo`` with bf16 autocast kept only where the CPU runs bf16 natively."""
    return replace(ppo, use_mixed_precision=ppo.use_mixed_precision and native_bf16)


def rsl_rl_cfg(cfg: TrainCfg) -> dict:
    """The train_cfg dict of rsl-rl 5.x (PPO.construct_algorithm)."""
    p = cfg.policy
    physics = ["physics"] if cfg.task.actor_sees_physics else []
    return {
        "algorithm": {"class_name": "PPO", **asdict(cfg.ppo)},
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": list(p.hidden_dims),
            "activation": p.activation,
            "obs_normalization": p.obs_normalization,
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": p.init_std},
        },
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": list(p.hidden_dims),
            "activation": p.activation,
            "obs_normalization": p.obs_normalization,
        },
        # Asymmetric actor-critic: the critic also sees the privileged state (a teacher's actor, the physics).
        "obs_groups": {"actor": ["policy", *physics], "critic": ["policy", "privileged", *physics]},
        "num_steps_per_env": cfg.num_steps_per_env,
        "multi_gpu": None,
    }
