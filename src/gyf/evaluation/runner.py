"""Run a controller on a scenario for N seeded rollouts and write the results.

Outputs in ``out_dir``: ``rollouts.csv`` (one row per rollout), ``summary.json``
(means and standard deviations over the stable rollouts; the physics protocol's peaks under
the metric keys, the paper's protocol's under ``paper_protocol``, see ``tasks/safety.py``) and ``series.npz``
(physics-rate non-foot contact force and joint-torque magnitude per rollout).
With ``record_states`` the result also holds every rollout's robot state at
control rate (``RolloutStates``), for phase planes; off by default, it costs
the normal path nothing.

Before a scenario's handover the working policy drives (``working``, by default
the shipped standing policy), except for a guardian, which runs its own working policy
(``controllers/handover.py``); the metrics count from the handover on.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.progress import BarColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from gyf.controllers.base import FallAware
from gyf.controllers.handover import needs_stand_in, scenario_driver
from gyf.controllers.planner_rules import FALL_ACC_M_S2
from gyf.progress import LoggedProgress
from gyf.robot.go1_model import PHYSICS_DT_S, SENSED_BODIES
from gyf.sim.arrays import vec_norm
from gyf.sim.batch_sim import CONTROL_DT_S, SUBSTEPS
from gyf.sim.physics import kinematic_acc, paper_contact_force, peak_acc_magnitude
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import MODE_NAMES, STANDING_CONDITIONS, Mode, upright_on_hind_feet
from gyf.tasks.safety import METRIC_KEYS, PaperProtocolPeaks, SafetyPeaks
from gyf.tasks.scenarios import Scenario, get_scenario

STANDUP_WITHIN_S = 2.0  # standing_success: standing by then, and still standing at the end
STANCE_WINDOW_S = 1.0  # the stance's non-foot ground contact: averaged over the last second
STANCE_TARGET_N = 5.0  # a stance under this counts as on the hind feet alone
# A second verdict beside the last step's: in the standing mode at some step of the closing window.
# On two point feet the pitch is balanced by stepping, and a 20 ms instant may catch a foot up.
STANDING_WINDOW_S = 0.5


@dataclass(frozen=True)
class RolloutStates:
    """Control-rate states of N rollouts of K control steps; index 0 is the start, k the state after step k.

    qpos: (N, K + 1, 19) float32, the robot's generalized positions (trunk xyz, wxyz, 12 joints).
    ball_present: (N, K + 1) bool, the ball launched and not yet taken out of the scene.
    """

    qpos: np.ndarray
    ball_present: np.ndarray


@dataclass(frozen=True)
class EvalResult:
    summary: dict
    peaks: dict[str, np.ndarray]  # metric -> (N,), NaN for unstable rollouts
    paper_peaks: dict[str, np.ndarray]  # the same under the paper's protocol
    final_mode: np.ndarray  # (N,) Mode values
    unstable: np.ndarray  # (N,) bool
    contact_series_n: np.ndarray  # (N, T) float32
    torque_series_nm: np.ndarray  # (N, T) float32
    peak_contact_body: np.ndarray  # (N,) index into SENSED_BODIES bearing the peak contact, -1: none
    wall_s: float
    states: RolloutStates | None = None  # with record_states only


def rollout_progress(show: bool) -> LoggedProgress:
    """A rich progress display counting rollouts (one bar per task)."""
    return LoggedProgress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} rollouts"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        disable=not show,
    )


def run_rollouts(
    controller: str,
    scenario: str | Scenario,
    rollouts: int,
    seed: int,
    env_cfg: EnvCfg = EnvCfg(),
    show_progress: bool = True,
    checkpoint: Path | None = None,
    working: str = "standing",
    policies: Mapping[str, Path] | None = None,
    record_states: bool = False,
    progress: LoggedProgress | None = None,
) -> EvalResult:
    """N seeded rollouts of ``controller`` on ``scenario`` (a name or a ``Scenario``).

    policies: policy files by name replacing the shipped ones (``make_controller``);
    record_states: also return ``RolloutStates``; progress: a live rich progress display to
    add this run's bar to (instead of opening one).
    """
    if rollouts <= 0:
        raise ValueError(f"rollouts must be positive, got {rollouts}")
    sc = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    scenario = sc.name
    batch = min(env_cfg.sim.num_envs, rollouts)
    cfg = dataclasses.replace(env_cfg, sim=dataclasses.replace(env_cfg.sim, num_envs=batch))
    driver = scenario_driver(controller, batch, sc.handover, lambda: env.active, working, checkpoint, policies)
    env = FallEnv(sc, cfg.reading(driver.history_steps), seed)
    steps = env.horizon_steps
    standup_steps = int(round(STANDUP_WITHIN_S / CONTROL_DT_S))
    window_from = steps - int(round(STANDING_WINDOW_S / CONTROL_DT_S))
    stood_up = np.zeros(rollouts, dtype=bool)
    # Whether the robot was still on its hind feet when the disturbance came (working phase held).
    standing_at_disturbance = np.zeros(rollouts, dtype=bool)
    peaks = {k: np.full(rollouts, np.nan) for k in METRIC_KEYS}
    paper_peaks = {k: np.full(rollouts, np.nan) for k in METRIC_KEYS}
    final_mode = np.zeros(rollouts, dtype=np.int64)
    upright_end = np.zeros(rollouts, dtype=bool)  # standup: on the hind legs at the end (a foot may be mid-step)
    in_window = np.zeros(rollouts, dtype=bool)  # standup: in the standing mode at some step of STANDING_WINDOW_S
    time_standing = np.zeros(rollouts)  # standup: share of the steps after STANDUP_WITHIN_S in the standing mode
    spiked = np.zeros(rollouts, dtype=bool)  # standup: the trunk's |a| passed the fall rule after 2 s
    end_conditions = {name: np.zeros(rollouts, dtype=bool) for name in STANDING_CONDITIONS}  # at the last step
    unstable_all = np.zeros(rollouts, dtype=bool)
    peak_body = np.full(rollouts, -1, dtype=np.int64)
    contact = np.zeros((rollouts, steps * SUBSTEPS), dtype=np.float32)
    torque = np.zeros((rollouts, steps * SUBSTEPS), dtype=np.float32)
    if record_states:
        qpos_all = np.zeros((rollouts, steps + 1, 19), dtype=np.float32)
        ball_all = np.zeros((rollouts, steps + 1), dtype=bool)
    t0 = time.perf_counter()
    own = rollout_progress(show_progress)
    with own if progress is None else contextlib.nullcontext(progress) as progress:
        task = progress.add_task(f"{controller} on {scenario}", total=rollouts)
        for start in range(0, rollouts, batch):
            k = min(batch, rollouts - start)
            sl = slice(start, start + k)
            obs = env.reset()
            driver.reset(np.arange(batch))
            trunk_mass = env.sim.body_mass[:, env.sim.trunk_id].copy()
            safety = SafetyPeaks(batch)
            paper = PaperProtocolPeaks(env.sim.qvel[:, 2], CONTROL_DT_S)
            bad = np.zeros(batch, dtype=bool)
            standing_by = np.zeros(batch, dtype=bool)
            falling = np.ones(batch, dtype=bool)
            standing_late = np.zeros(batch, dtype=bool)
            standing_steps = np.zeros(batch, dtype=np.int64)
            spike = np.zeros(batch, dtype=bool)
            if record_states:
                qpos_all[sl, 0], ball_all[sl, 0] = env.sim.qpos[:k, :19], ~env.ball_gone[:k]
            for step in range(steps):
                if sc.disturbance != "none" and step == env.disturbance_step:
                    standing_at_disturbance[sl] = (env.modes() == Mode.STANDING)[:k]
                cmd = driver.act(obs)
                # The paper reports peaks "when falling": a controller that knows when the fall is
                # over (a guardian choosing recovery, which drives unwrapped: no stand-in) ends the peaks there.
                if isinstance(driver, FallAware):
                    falling = ~driver.fall_over()
                out = env.step(cmd)
                r = out.record
                body_contact = vec_norm(r.ground_contact_w)  # (n, S, B)
                counted = (out.active | env.active) & falling  # from the handover step on (the ball's first contact)
                ground = body_contact.sum(axis=-1)  # (n, S)
                acc = kinematic_acc(r.base_acc_w)  # (n, S, 3)
                safety.update(acc, ground, counted, body_contact)
                span = slice(step * SUBSTEPS, (step + 1) * SUBSTEPS)
                contact[sl, span] = ground[:k]
                torque[sl, span] = vec_norm(r.torque[:k])
                paper.update(env.sim.qvel[:, 2], paper_contact_force(r.contact_w, env.sim.non_foot_body_ids), counted)
                bad |= out.unstable
                obs = out.obs_history
                if record_states:
                    qpos_all[sl, step + 1], ball_all[sl, step + 1] = env.sim.qpos[:k, :19], ~env.ball_gone[:k]
                if scenario == "standup":
                    if step >= standup_steps:
                        spike |= peak_acc_magnitude(acc) > FALL_ACC_M_S2
                    standing_now = env.modes() == Mode.STANDING  # classified once for every span
                    standing_by |= standing_now & (step < standup_steps)
                    standing_late |= standing_now & (step >= window_from)
                    standing_steps += standing_now & (step >= standup_steps)
            ok = ~bad[:k]
            res, paper_res = safety.result(trunk_mass), paper.result()
            for key in METRIC_KEYS:
                peaks[key][sl] = np.where(ok, res[key][:k], np.nan)
                paper_peaks[key][sl] = np.where(ok, paper_res[key][:k], np.nan)
            final_mode[sl] = np.where(ok, env.modes()[:k], Mode.NONE)
            conditions = env.standing_conditions()
            upright_end[sl] = ok & upright_on_hind_feet(conditions, env.foot_contact)[:k]
            for name, met in conditions.items():
                end_conditions[name][sl] = met[:k]
            peak_body[sl] = safety.peak_body[:k]
            stood_up[sl] = standing_by[:k]
            in_window[sl] = ok & standing_late[:k]
            time_standing[sl] = standing_steps[:k] / max(steps - standup_steps, 1)
            spiked[sl] = spike[:k]
            unstable_all[sl] = bad[:k]
            progress.update(task, advance=k)
    wall = time.perf_counter() - t0
    summary = _summarize(controller, scenario, rollouts, seed, peaks, final_mode, unstable_all, wall)
    summary["paper_protocol"] = _mean_std(paper_peaks, ~unstable_all)
    summary["peak_contact_body_fraction"] = peak_body_fractions(peak_body[~unstable_all])
    if needs_stand_in(controller, sc.handover):
        summary["working_policy"] = working
    if sc.disturbance != "none":
        ok = ~unstable_all
        summary["standing_at_disturbance_fraction"] = float(standing_at_disturbance[ok].mean()) if ok.any() else 0.0
    if scenario == "standup":
        ok = ~unstable_all
        success = stood_up & (final_mode == Mode.STANDING)
        summary["standing_success_fraction"] = float(success[ok].mean()) if ok.any() else 0.0
        window = stood_up & in_window
        summary["standing_in_last_window_fraction"] = float(window[ok].mean()) if ok.any() else 0.0
        # On two point feet a robot balancing by small steps drops out of the mode for a control step
        # at a time; the verdict at one instant then reads about this share.
        summary["standing_time_fraction"] = float(time_standing[ok].mean()) if ok.any() else 0.0
        # The standing mode wants both hind feet down and the robot settled at the last step; on two
        # point feet the pitch is balanced by stepping. Up in time and, at the end, still on the hind
        # legs with nothing else on the ground (over the last step), whether or not a foot is mid-step:
        on_feet_only = contact[:, -SUBSTEPS:].mean(axis=1) < STANCE_TARGET_N
        upright = stood_up & upright_end & on_feet_only
        summary["upright_on_hind_feet_fraction"] = float(upright[ok].mean()) if ok.any() else 0.0
        # A robot kneeling on its shins stands on more than its feet: the non-foot ground contact
        # it leans on, per rollout averaged over the last second, then over the rollouts.
        last = contact[:, -int(round(STANCE_WINDOW_S / PHYSICS_DT_S)) :].mean(axis=1)
        summary["stance_non_foot_contact_n"] = float(last[ok].mean()) if ok.any() else None
        # A fallen robot on its four feet adds 0 N to that mean: the share under the stance target,
        # and the same two figures over the rollouts that stand.
        summary["stance_under_5n_fraction"] = float((last[ok] < STANCE_TARGET_N).mean()) if ok.any() else None
        summary["standing_conditions_at_end"] = _condition_shares(end_conditions, ok)
        # A Guardian's planner reads a trunk jolt past FALL_ACC_M_S2 as a fall: a working policy whose
        # own stance jolts its trunk that hard hands over to the transition controller unprovoked.
        summary["fall_rule_spike_fraction"] = float(spiked[ok].mean()) if ok.any() else 0.0
        up = success & ok
        summary["stance_of_standing_rollouts"] = {
            "rollouts": int(up.sum()),
            "non_foot_contact_n": float(last[up].mean()) if up.any() else None,
            "under_5n_fraction": float((last[up] < STANCE_TARGET_N).mean()) if up.any() else None,
        }
    states = RolloutStates(qpos_all, ball_all) if record_states else None
    return EvalResult(summary, peaks, paper_peaks, final_mode, unstable_all, contact, torque, peak_body, wall, states)


def peak_body_name(index: int) -> str:
    return SENSED_BODIES[index] if index >= 0 else "none"


def peak_body_fractions(peak_body: np.ndarray) -> dict[str, float]:
    """Share of rollouts whose peak contact each body bore, largest first (``none``: feet only)."""
    if not peak_body.size:
        return {}
    idx, counts = np.unique(peak_body, return_counts=True)
    order = np.argsort(-counts, kind="stable")
    return {peak_body_name(int(idx[i])): float(counts[i] / peak_body.size) for i in order}


def _condition_shares(met: dict[str, np.ndarray], ok: np.ndarray) -> dict[str, dict[str, float]]:
    """Per standing condition, over the ``ok`` rollouts: the share meeting it at the last step
    (``met``) and the share that miss the standing mode on it alone (``only_miss``)."""
    if not ok.any():
        return {}
    missed = sum((~m).astype(int) for m in met.values())  # (N,) conditions unmet
    return {
        name: {"met": float(m[ok].mean()), "only_miss": float((~m & (missed == 1))[ok].mean())}
        for name, m in met.items()
    }


def _mean_std(peaks: dict[str, np.ndarray], ok: np.ndarray) -> dict[str, dict]:
    """Each metric's {mean, std} over the ``ok`` rollouts (None when there are none)."""
    out = {}
    for key in METRIC_KEYS:
        v = peaks[key][ok]
        out[key] = {"mean": float(v.mean()) if v.size else None, "std": float(v.std()) if v.size else None}
    return out


def _summarize(controller, scenario, rollouts, seed, peaks, final_mode, unstable, wall) -> dict:
    ok = ~unstable
    summary: dict = {"controller": controller, "scenario": scenario, "rollouts": rollouts, "seed": seed}
    summary.update(_mean_std(peaks, ok))
    modes = final_mode[ok]
    summary["final_mode_fraction"] = {
        MODE_NAMES[m]: float((modes == m).mean()) if modes.size else 0.0
        for m in (Mode.REGULAR, Mode.REVERSED, Mode.STANDING, Mode.NONE)
    }
    summary["unstable_resets"] = int(unstable.sum())
    summary["wall_s"] = round(wall, 2)
    return summary


def _cell(v: float) -> str:
    return "" if np.isnan(v) else f"{v:.4f}"


def write_results(result: EvalResult, out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "rollouts.csv", "w", newline="") as f:
        w = csv.writer(f)
        paper_keys = [f"paper_{k}" for k in METRIC_KEYS]
        w.writerow(["rollout", *METRIC_KEYS, *paper_keys, "peak_contact_body", "final_mode", "unstable"])
        for i in range(len(result.final_mode)):
            vals = [_cell(result.peaks[k][i]) for k in METRIC_KEYS] + [
                _cell(result.paper_peaks[k][i]) for k in METRIC_KEYS
            ]
            body = peak_body_name(int(result.peak_contact_body[i]))
            w.writerow([i, *vals, body, MODE_NAMES[Mode(result.final_mode[i])], int(result.unstable[i])])
    (out_dir / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    np.savez_compressed(
        out_dir / "series.npz",
        dt_s=PHYSICS_DT_S,
        contact_force_n=result.contact_series_n,
        torque_magnitude_nm=result.torque_series_nm,
        unstable=result.unstable,
    )
