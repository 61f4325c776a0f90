"""Typed training configuration, turned into the dicts rsl-rl's PPO expects."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

from gyf.tasks.recovery import RecoveryTaskCfg
from gyf.tasks.standing import StandingTaskCfg
from gyf.tasks.transition import TransitionTaskCfg
from gyf.tasks.transition_code import CodeTransitionTaskCfg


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
    desired_kl: float = 0.01
    use_mixed_precision: bool = True
    """bf16 autocast in the update: runs on the CPU's AMX/AVX-512 units, ~4x faster than fp32 here."""


@dataclass(frozen=True)
class PolicyCfg:
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    activation: str = "elu"
    init_std: float = 0.2
    obs_normalization: bool = True


@dataclass(frozen=True)
class TrainCfg:
    """``gyf train transition``: PPO on the transition controller's task."""

    task: TransitionTaskCfg = field(default_factory=TransitionTaskCfg)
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
    """Start a new run from this checkpoint's (or policy file's) weights: fine-tuning, iteration 0."""
    init_std: float | None = None
    """With --init-from: reset the action noise to this std (default: keep the checkpoint's)."""


@dataclass(frozen=True)
class StandingTrainCfg(TrainCfg):
    """``gyf train standing``: PPO on the working policy's task (stand on the hind feet)."""

    task: StandingTaskCfg = field(default_factory=StandingTaskCfg)
    # Balancing on two feet does not survive the transition task's exploration noise
    # (0.2 = 0.52 rad at the thighs): with it every standing start fell within a second.
    policy: PolicyCfg = field(default_factory=lambda: PolicyCfg(init_std=0.07))
    max_iterations: int = 1000
    log_dir: Path = Path("runs/train/standing")


@dataclass(frozen=True)
class RecoveryTrainCfg(TrainCfg):
    """``gyf train recovery``: PPO on the recovery controller's task (reversed -> regular)."""

    task: RecoveryTaskCfg = field(default_factory=RecoveryTaskCfg)
    max_iterations: int = 500
    log_dir: Path = Path("runs/train/recovery")


# 200 M samples at 4096 envs x 24 steps (the official run: 3.7e8, sheet 7).
CODE_RECIPE_ITERATIONS = 2035


@dataclass(frozen=True)
class CodeTransitionTrainCfg(TrainCfg):
    """``gyf train transition_code``: the official code's transition recipe (tasks/transition_code.py).

    Its PPO differs from ours where the code's does: gamma 0.99 and an initial action std of
    1 rad (sheet 7). The loop keeps ours (2 epochs x 8 minibatches, bf16) for speed."""

    task: CodeTransitionTaskCfg = field(default_factory=CodeTransitionTaskCfg)
    ppo: PPOCfg = field(default_factory=lambda: PPOCfg(gamma=0.99))
    policy: PolicyCfg = field(default_factory=lambda: PolicyCfg(init_std=1.0))
    max_iterations: int = CODE_RECIPE_ITERATIONS
    log_dir: Path = Path("runs/train/transition_code")


TRAIN_CFGS: dict[str, type[TrainCfg]] = {
    "transition": TrainCfg,
    "transition_code": CodeTransitionTrainCfg,
    "standing": StandingTrainCfg,
    "recovery": RecoveryTrainCfg,
}


def rsl_rl_cfg(cfg: TrainCfg) -> dict:
    """The train_cfg dict of rsl-rl 5.x (PPO.construct_algorithm)."""
    p = cfg.policy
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
        # Asymmetric actor-critic: the critic also sees the privileged state.
        "obs_groups": {"actor": ["policy"], "critic": ["policy", "privileged"]},
        "num_steps_per_env": cfg.num_steps_per_env,
        "multi_gpu": None,
    }
