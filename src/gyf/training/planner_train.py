"""Supervised training of the planner (``gyf train planner``).

Collects a dataset (or reads ``--data``), holds out a share of the rollouts (whole
rollouts, so held-out steps are never neighbours of training steps), fits
cross-entropy on the skill plus MSE on the normalized CoM height with Adam, and scores
the held-out rollouts: accuracy, the 3x3 confusion matrix and the mean absolute height
error. The scores are teacher-forced (the previous-step inputs come from the labels);
closed-loop behaviour is what ``gyf eval --controller gyf`` measures. One closed-loop check
runs here, because held-out accuracy cannot show it: the false alarms, the share of ``ball``
starts (standing still on the hind feet) in which the Guardian with the new planner leaves the
working policy before the ball is launched.

Writes to ``log_dir``: ``data.npz`` (when collected), ``planner.pt`` (weights, configs,
command, scores; the shipped file has the same format), ``metrics.json`` and ``report.md``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from torch.nn import functional as F

from gyf.controllers.guardian import Guardian, PlannerFn
from gyf.controllers.planner import PlannerNet, planner_input, planner_record
from gyf.controllers.planner_rules import NUM_SKILLS, Skill
from gyf.errors import UserError
from gyf.policy_store import shipped_policy_path
from gyf.progress import LoggedProgress
from gyf.tasks.fall_env import FallEnv
from gyf.tasks.scenarios import get_scenario
from gyf.training.config import cfg_to_dict
from gyf.training.planner_data import (
    PlannerDataCfg,
    PlannerDataset,
    collect,
    collection_controllers,
    load_dataset,
    save_dataset,
)

PLANNER_FILE = "planner.pt"


@dataclass(frozen=True)
class PlannerTrainCfg:
    """``gyf train planner``: collect (or read) planner data, fit the planner, score held-out rollouts."""

    data: Path | None = None
    """A dataset written by an earlier run (LOG_DIR/data.npz); without it, data are collected with --collect.*."""
    collect: PlannerDataCfg = field(default_factory=PlannerDataCfg)
    epochs: int = 10
    batch_size: int = 2048
    learning_rate: float = 1.0e-3
    height_loss_weight: float = 1.0
    """Weight of the height MSE (in units of the training heights' std) against the cross-entropy."""
    val_fraction: float = 0.1
    """Share of the rollouts held out for scoring."""
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    seed: int = 0
    torch_threads: int = 2
    log_dir: Path = Path("runs/train/planner")
    false_alarm_rollouts: int = 200
    """``ball`` starts for the false-alarm check (seed 0; 0: skip it). It drives the ``--collect.*``
    controllers, which with ``--data`` need not be those the data were collected with."""
    ship: bool = False
    """Also copy the trained planner to the package (gyf/policies/planner.pt)."""


@dataclass
class PlannerReport:
    """What a training run produced; ``metrics`` is what ``metrics.json`` holds."""

    metrics: dict
    planner_file: Path
    shipped_file: Path | None


def split_rollouts(num_rollouts: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Rollout indices (train, held-out); at least one of each."""
    if num_rollouts < 2:
        raise UserError(f"the planner data hold {num_rollouts} rollout(s); a held-out split needs at least 2")
    if not 0.0 < val_fraction < 1.0:
        raise UserError(f"--val-fraction must be in (0, 1), got {val_fraction}")
    order = np.random.default_rng(seed).permutation(num_rollouts)
    k = min(max(1, round(val_fraction * num_rollouts)), num_rollouts - 1)
    return np.sort(order[k:]), np.sort(order[:k])


def _tensors(ds: PlannerDataset, steps: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Inputs (m, 145), skill targets (m,) and heights (m,) of the dataset rows ``steps``."""
    x = planner_input(
        ds.obs_history[steps],
        ds.cmd[steps].astype(np.int64),
        ds.prev_height_m[steps],
        ds.prev_sigma[steps].astype(np.int64),
    )
    return torch.from_numpy(x), torch.from_numpy(ds.sigma[steps].astype(np.int64)), torch.from_numpy(ds.height_m[steps])


def loss_terms(
    net: PlannerNet, logits: torch.Tensor, h_norm: torch.Tensor, sigma: torch.Tensor, height_m: torch.Tensor
):
    """Cross-entropy of the skill and MSE of the height in training-std units, scalars."""
    ce = F.cross_entropy(logits, sigma)
    mse = F.mse_loss(h_norm, (height_m - net.height_mean_m) / net.height_std_m)
    return ce, mse


def outputs(net: PlannerNet, x: torch.Tensor, chunk: int = 65536) -> tuple[torch.Tensor, torch.Tensor]:
    """``net.forward_normalized`` over x (m, 145) in chunks (the hidden layers of a whole dataset would not fit)."""
    with torch.inference_mode():
        out = [net.forward_normalized(x[i : i + chunk]) for i in range(0, len(x), chunk)]
    return torch.cat([o[0] for o in out]), torch.cat([o[1] for o in out])


def score(net: PlannerNet, x: torch.Tensor, sigma: torch.Tensor, height_m: torch.Tensor) -> dict:
    """Accuracy, confusion matrix (rows: target, columns: chosen) and height error on (x, sigma, height)."""
    logits, h_norm = outputs(net, x)
    h = net.height_mean_m + net.height_std_m * h_norm
    chosen = logits.argmax(dim=1).numpy()
    target = sigma.numpy()
    confusion = np.zeros((NUM_SKILLS, NUM_SKILLS), dtype=np.int64)
    np.add.at(confusion, (target, chosen), 1)
    recall = {
        s.name.lower(): float(confusion[s, s] / confusion[s].sum()) if confusion[s].sum() else None for s in Skill
    }
    return {
        "steps": int(len(target)),
        "accuracy": float((chosen == target).mean()),
        "recall": recall,
        "confusion": confusion.tolist(),
        "height_mae_m": float((h - height_m).abs().mean()),
    }


def fit(net: PlannerNet, cfg: PlannerTrainCfg, train, val, show_progress: bool = True) -> list[dict]:
    """Adam over shuffled minibatches; returns one row per epoch (train and held-out losses)."""
    x, sigma, height = train
    net.fit_normalization(x, height)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.learning_rate)
    gen = torch.Generator().manual_seed(cfg.seed)
    batches = math.ceil(len(x) / cfg.batch_size)
    history = []
    with LoggedProgress(
        TextColumn("[bold]planner[/] epoch {task.fields[epoch]}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        disable=not show_progress,
    ) as progress:
        bar = progress.add_task("planner", total=cfg.epochs * batches, epoch=1, status="")
        for epoch in range(1, cfg.epochs + 1):
            net.train()
            order = torch.randperm(len(x), generator=gen)
            total = 0.0
            for b in range(batches):
                idx = order[b * cfg.batch_size : (b + 1) * cfg.batch_size]
                ce, mse = loss_terms(net, *net.forward_normalized(x[idx]), sigma[idx], height[idx])
                loss = ce + cfg.height_loss_weight * mse
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
                progress.update(bar, advance=1, epoch=epoch)
            net.eval()
            val_ce, val_mse = (float(v) for v in loss_terms(net, *outputs(net, val[0]), val[1], val[2]))
            val_loss = val_ce + cfg.height_loss_weight * val_mse
            row = {
                "epoch": epoch,
                "train_loss": total / len(x),
                "val_loss": val_loss,
                "val_ce": val_ce,
                "val_height_mse": val_mse,
            }
            history.append(row)
            progress.update(bar, status=f"train loss {row['train_loss']:.4f}  held-out loss {val_loss:.4f}")
    return history


def false_alarm_fraction(planner: PlannerFn, collect_cfg: PlannerDataCfg, rollouts: int, seed: int = 0) -> float:
    """Share of ``rollouts`` seeded ``ball`` starts in which a Guardian with ``planner`` and the collection's
    controllers chooses anything but the working policy before the ball is launched (the robot stands still
    until then, so every such choice is a false alarm)."""
    n = rollouts
    env_cfg = dataclasses.replace(collect_cfg.env, sim=dataclasses.replace(collect_cfg.env.sim, num_envs=n))
    working, transition, recovery = collection_controllers(collect_cfg, n)
    guardian = Guardian(n, planner, working=working, transition=transition, recovery=recovery)
    env = FallEnv(get_scenario("ball", collect_cfg.model_file), env_cfg.reading(guardian.history_steps), seed)
    obs = env.reset()
    guardian.reset(np.arange(n))
    alarmed = np.zeros(n, dtype=bool)
    for _ in range(env.disturbance_step):
        obs = env.step(guardian.act(obs)).obs_history
        alarmed |= guardian.last_choice != Skill.WORKING
    return float(alarmed.mean())


def train_planner(cfg: PlannerTrainCfg, command: str, show_progress: bool = True) -> PlannerReport:
    if cfg.false_alarm_rollouts < 0:
        raise UserError(f"--false-alarm-rollouts must be 0 (off) or positive, got {cfg.false_alarm_rollouts}")
    for name in ("epochs", "batch_size", "torch_threads"):
        if getattr(cfg, name) <= 0:
            raise UserError(f"--{name.replace('_', '-')} must be positive, got {getattr(cfg, name)}")
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    log_dir = Path(cfg.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if cfg.data is not None:
        ds, data_file = load_dataset(Path(cfg.data)), Path(cfg.data)
    else:
        ds, data_file = collect(cfg.collect, show_progress), log_dir / "data.npz"
        save_dataset(ds, data_file)
    collect_s = time.perf_counter() - t0
    train_ids, val_ids = split_rollouts(ds.num_rollouts, cfg.val_fraction, cfg.seed)
    train = _tensors(ds, np.flatnonzero(np.isin(ds.rollout, train_ids)))
    val = _tensors(ds, np.flatnonzero(np.isin(ds.rollout, val_ids)))
    net = PlannerNet(cfg.hidden_dims)
    history = fit(net, cfg, train, val, show_progress)
    metrics = {
        "held_out": score(net, *val),
        "train": score(net, *train),
        "held_out_rollouts": int(len(val_ids)),
        "train_rollouts": int(len(train_ids)),
        "epochs": history,
        "data_file": str(data_file),
        "data_stats": ds.stats,
        "data_s": round(collect_s, 1),
        "fit_s": round(time.perf_counter() - t0 - collect_s, 1),
    }
    if cfg.false_alarm_rollouts:
        metrics["false_alarm_fraction"] = false_alarm_fraction(net.predict, cfg.collect, cfg.false_alarm_rollouts)
        metrics["false_alarm_rollouts"] = cfg.false_alarm_rollouts
    record = planner_record(
        net,
        train_cfg=cfg_to_dict(cfg),
        data_cfg=ds.config,
        metrics=metrics,
        command=command,
        samples=int(len(train[0])),
    )
    planner_file = log_dir / PLANNER_FILE
    torch.save(record, planner_file)
    (log_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (log_dir / "report.md").write_text(report_markdown(metrics, command))
    shipped = None
    if cfg.ship:
        shipped = shipped_policy_path("planner")
        torch.save(record, shipped)
    return PlannerReport(metrics, planner_file, shipped)


def report_markdown(metrics: dict, command: str) -> str:
    """The held-out scores as a short markdown report."""
    held = metrics["held_out"]
    names = [s.name.lower() for s in Skill]
    lines = [
        "# Planner: held-out scores",
        "",
        f"`{command}`",
        "",
        f"{metrics['held_out_rollouts']} held-out rollouts ({held['steps']} steps), "
        f"{metrics['train_rollouts']} training rollouts; teacher-forced inputs.",
        "",
        f"* accuracy: **{100 * held['accuracy']:.2f} %** (training rollouts: {100 * metrics['train']['accuracy']:.2f} %)",
        f"* CoM height error (mean absolute): **{1000 * held['height_mae_m']:.1f} mm**",
    ]
    if "false_alarm_fraction" in metrics:
        lines.append(
            f"* false alarms (closed loop): the Guardian leaves the working policy before the ball in "
            f"**{100 * metrics['false_alarm_fraction']:.1f} %** of {metrics['false_alarm_rollouts']} `ball` starts (seed 0)"
        )
    lines += [
        "",
        "| target \\ chosen | " + " | ".join(names) + " | recall |",
        "|---|" + "---|" * (len(names) + 1),
    ]
    for i, name in enumerate(names):
        r = held["recall"][name]
        row = " | ".join(str(v) for v in held["confusion"][i])
        lines.append(f"| {name} | {row} | {'-' if r is None else f'{100 * r:.1f} %'} |")
    return "\n".join(lines) + "\n"
