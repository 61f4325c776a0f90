"""The PPO stack end to end on a handful of environments."""

import json
import math
import shutil
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from gyf.controllers.policy import PolicyController, load_actor, policy_action_space
from gyf.errors import ConfigError, PolicyLoadError, UserError
from gyf.evaluation.runner import run_rollouts
from gyf.files import sha256_file
from gyf.policy_store import shipped_policy_path
from gyf.robot import go1_constants as c
from gyf.runtime.export import export_onnx
from gyf.runtime.guardian_export import export_guardian
from gyf.sim.batch_sim import SimCfg
from gyf.sim.randomization import RandomizationCfg, drawn_physics
from gyf.tasks.actions import (
    ACTION_DEFAULT_RAD,
    ACTION_SCALE_RAD,
    Q_AVG_RAD,
    action_to_joint_targets,
    offset_to_joint_targets,
)
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.kinematics import Kinematics, pitched_up_quat
from gyf.tasks.modes import REGULAR, REVERSED, STANDING, Mode
from gyf.tasks.observations import NoiseCfg
from gyf.tasks.recovery import RecoveryTask, RecoveryTaskCfg
from gyf.tasks.rl_task import training_env
from gyf.tasks.scenarios import get_scenario
from gyf.tasks.standing import StandingRewardScales, StandingTask, StandingTaskCfg
from gyf.tasks.starts import sample_near_standing
from gyf.tasks.transition import TransitionTask, TransitionTaskCfg
from gyf.training.checkpoints import (
    saved_train_cfg,
    widen_actor_physics,
    widen_critic,
    widen_history,
    without_actor_physics,
)
from gyf.training.config import TRAIN_CFGS, PPOCfg, TrainCfg, effective_ppo
from gyf.training.trainer import build, init_weights, train
from gyf_cli import run_gyf
from model_file_support import bare_robot, scale_masses, write

TINY = TrainCfg(task=TransitionTaskCfg(env=training_env(8), episode_s=0.2), num_steps_per_env=6, max_iterations=2)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("train")
    report = train(replace(TINY, log_dir=log_dir), show_progress=False)
    return log_dir, report


def test_training_writes_a_loadable_checkpoint_and_curve(trained):
    log_dir, report = trained
    assert report.iterations == 2 and report.env_steps == 2 * 6 * 8
    actor, info = load_actor(report.checkpoint)
    out = actor(torch.zeros(3, 138))
    assert out.shape == (3, 12) and torch.isfinite(out).all()
    rows = (log_dir / "progress.csv").read_text().strip().splitlines()
    assert len(rows) == 3  # header + 2 iterations
    assert json.loads((log_dir / "config.json").read_text())["task"]["env"]["sim"]["num_envs"] == 8


def test_resume_continues_from_the_saved_iteration(trained, tmp_path):
    log_dir, report = trained
    resumed = train(replace(TINY, log_dir=tmp_path, resume=report.checkpoint, max_iterations=3), show_progress=False)
    assert resumed.iterations == 3
    assert resumed.env_steps == 3 * 6 * 8
    assert resumed.wall_s > report.wall_s
    state = torch.load(resumed.checkpoint, weights_only=False)
    assert state["iter"] == 3


def test_a_fixed_schedule_resumes_at_its_configured_rate(trained, tmp_path):
    """The adaptive schedule's checkpoint carries the rate it ended at; a fixed one runs at the flag's."""
    _, report = trained
    ended_at = torch.load(report.checkpoint, weights_only=False)["optimizer_state_dict"]["param_groups"][0]["lr"]
    fixed = replace(TINY.ppo, schedule="fixed", learning_rate=3.0e-6)
    resumed = train(
        replace(TINY, ppo=fixed, log_dir=tmp_path, resume=report.checkpoint, max_iterations=3), show_progress=False
    )
    lr = torch.load(resumed.checkpoint, weights_only=False)["optimizer_state_dict"]["param_groups"][0]["lr"]
    assert ended_at != pytest.approx(3.0e-6) and lr == pytest.approx(3.0e-6)


def test_a_resumed_run_reads_its_checkpoint_once(trained, tmp_path, monkeypatch):
    """The command line's defaults, the model check and the trainer share one read; a rewritten file is read again."""
    from gyf.training import checkpoints

    _, report = trained
    path = tmp_path / "model.pt"
    shutil.copy(report.checkpoint, path)
    reads = []
    monkeypatch.setattr(
        checkpoints, "read_torch_file", lambda p, kind: reads.append(p) or torch.load(p, weights_only=False)
    )
    checkpoints.saved_train_cfg(path)
    checkpoints.check_resume_model(path, None)
    train(replace(TINY, log_dir=tmp_path / "run", resume=path, max_iterations=3), show_progress=False)
    assert len(reads) == 1
    data = torch.load(path, weights_only=False)
    data["iter"] = 7
    torch.save(data, path)
    assert checkpoints.load_checkpoint(path)["iter"] == 7 and len(reads) == 2


def test_onnx_export_matches_torch(trained, tmp_path):
    _, report = trained
    r = export_onnx(report.checkpoint, tmp_path / "p.onnx", samples=64)
    assert r.max_abs_diff_rad < 1e-5


@pytest.mark.parametrize(("asked", "native", "runs"), [(True, True, True), (True, False, False), (False, True, False)])
def test_bf16_autocast_runs_only_where_the_cpu_has_bf16_units(asked, native, runs):
    # Emulated bf16 made a PPO update ~80x slower than fp32 on an AVX2-only CPU.
    assert effective_ppo(PPOCfg(use_mixed_precision=asked), native).use_mixed_precision is runs


def test_training_records_the_precision_it_ran_in(trained):
    log_dir, _ = trained
    ran = json.loads((log_dir / "config.json").read_text())["ppo"]["use_mixed_precision"]
    assert ran is torch.ops.mkldnn._is_mkldnn_bf16_supported()


def test_zero_action_holds_the_regular_pose_and_large_ones_reach_the_limits():
    np.testing.assert_allclose(action_to_joint_targets(np.zeros((1, 12)))[0], REGULAR.q)
    np.testing.assert_allclose(action_to_joint_targets(np.full((1, 12), -5.0))[0], c.JOINT_LOWER_RAD)
    np.testing.assert_allclose(action_to_joint_targets(np.full((1, 12), 5.0))[0], c.JOINT_UPPER_RAD)
    # The reversed pose is within reach: thigh pi + 1.0 from 0.8 is u = 3.34 / 2.59 ~ 1.29.
    u = (REVERSED.q - REGULAR.q) / ((c.JOINT_UPPER_RAD - c.JOINT_LOWER_RAD) / 2)
    np.testing.assert_allclose(action_to_joint_targets(u[None])[0], REVERSED.q)


def test_target_mode_follows_which_way_up_the_trunk_is():
    task = TransitionTask(TransitionTaskCfg(env=training_env(2)), seed=0)
    task.reset()
    task.env.sim.qpos[0, 3:7] = REGULAR.quat_wxyz
    task.env.sim.qpos[1, 3:7] = REVERSED.quat_wxyz
    assert task.target_index().tolist() == [0, 1]
    step = task.step(np.zeros((2, 12)))
    assert step.obs.shape == (2, 138) and step.privileged.shape == (2, 16)
    assert np.isfinite(step.reward).all() and (step.reward < 0).all()
    assert any(k.startswith("Reward/safety") for k in step.log)


def test_mismatched_and_missing_checkpoints_are_rejected(trained, tmp_path):
    _, report = trained
    state = torch.load(report.checkpoint, weights_only=False)
    state["obs_dim"] = 100
    bad = tmp_path / "bad.pt"
    torch.save(state, bad)
    with pytest.raises(PolicyLoadError, match="does not match the task"):
        load_actor(bad)
    with pytest.raises(PolicyLoadError, match="not found"):
        load_actor(tmp_path / "nope.pt")


def run_cli(*args):
    p = run_gyf(*args, timeout=300)
    return p.returncode, p.stderr.strip().splitlines()


@pytest.mark.parametrize(
    "args,needle",
    [
        (
            ["train", "transition", "--resume", "/nonexistent/model.pt"],
            "checkpoint file '/nonexistent/model.pt' not found",
        ),
        (["train", "transition", "--task.bogus-key", "1"], "Unrecognized options"),
        (["train", "juggling"], "train needs a task"),
        (["eval", "--controller", "transition", "--checkpoint", "/nonexistent.pt"], "not found"),
        (["export", "--controller", "damping"], "not a learned controller"),
        (["train", "standing", "--critic-warmup-iterations", "-1"], "--critic-warmup-iterations must be"),
    ],
)
def test_training_bad_inputs(args, needle):
    code, lines = run_cli(*args)
    assert code == 2 and len(lines) == 1 and needle in lines[0], lines


def test_unknown_config_key_in_train_config_file(tmp_path):
    cfg = tmp_path / "t.toml"
    cfg.write_text("[task]\nnum_envs = 8\nbogus = 1\n")
    code, lines = run_cli("train", "transition", "--config", str(cfg))
    assert code == 2 and "unknown key(s) task.bogus" in lines[0]


def test_eval_with_a_trained_checkpoint(trained, tmp_path):
    _, report = trained
    code, lines = run_cli(
        "eval",
        "--controller",
        "transition",
        "--checkpoint",
        str(report.checkpoint),
        "--scenario",
        "drop",
        "--rollouts",
        "2",
        "--env.sim.num-envs",
        "2",
        "--out",
        str(tmp_path),
    )
    assert code == 0, lines
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["controller"] == "transition" and summary["rollouts"] == 2


def test_sigterm_saves_a_checkpoint_and_exits_cleanly(tmp_path):
    import signal
    import time

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gyf.cli",
            "train",
            "transition",
            "--task.env.sim.num-envs",
            "8",
            "--task.episode-s",
            "0.2",
            "--num-steps-per-env",
            "6",
            "--max-iterations",
            "100000",
            "--log-dir",
            str(tmp_path),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    progress = tmp_path / "progress.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not progress.exists() or len(progress.read_text().splitlines()) < 3):
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    state = torch.load(tmp_path / "model_latest.pt", weights_only=False)
    rows = len(progress.read_text().strip().splitlines()) - 1
    assert state["iter"] == rows >= 2
    assert "checkpoint" in out


def test_init_from_copies_the_weights_restarts_the_count_and_resets_the_std(trained, tmp_path):
    _, report = trained
    cfg = TRAIN_CFGS["recovery"](
        task=RecoveryTaskCfg(env=training_env(8), episode_s=0.2),
        num_steps_per_env=6,
        max_iterations=1,
        log_dir=tmp_path,
        init_from=report.checkpoint,
        init_std=0.35,
    )
    env, alg = build(cfg)
    init_weights(alg, report.checkpoint, 0.35, cfg.task.action_space)
    source = torch.load(report.checkpoint, weights_only=False)["actor_state_dict"]
    got = alg.get_policy().state_dict()
    torch.testing.assert_close(got["mlp.0.weight"], source["mlp.0.weight"])
    torch.testing.assert_close(got["obs_normalizer._mean"], source["obs_normalizer._mean"])
    assert torch.allclose(got["distribution.std_param"], torch.full((12,), 0.35))
    r = train(cfg, show_progress=False)
    assert r.iterations == 1 and r.env_steps == 6 * 8  # a new run, not a continuation


def test_init_from_across_action_spaces_keeps_the_joint_targets(trained, tmp_path):
    """A half_range checkpoint fine-tuned in the offset space starts with the same mean joint targets
    and the same std in radians; the offset space no longer clips at the joint range."""
    _, report = trained
    cfg = TRAIN_CFGS["transition"](
        task=TransitionTaskCfg(env=training_env(8), episode_s=0.2, action_space="offset"),
        num_steps_per_env=6,
        max_iterations=1,
        log_dir=tmp_path,
        init_from=report.checkpoint,
    )
    env, alg = build(cfg)
    init_weights(alg, report.checkpoint, None, "offset")
    source = torch.load(report.checkpoint, weights_only=False)
    assert source["train_cfg"]["task"]["action_space"] == "half_range"
    _, old = build(TINY)
    old.actor.load_state_dict(source["actor_state_dict"])
    obs = TensorDict({"policy": torch.randn(5, 138)}, batch_size=[5])
    with torch.no_grad():
        u_half = old.actor(obs, stochastic_output=False).numpy().astype(np.float64)
        u_off = alg.actor(obs, stochastic_output=False).numpy().astype(np.float64)
    # Unclipped targets agree: q_reg + half_range * u_half == q_avg + u_off.
    np.testing.assert_allclose(ACTION_DEFAULT_RAD + ACTION_SCALE_RAD * u_half, Q_AVG_RAD + u_off, atol=1e-5)
    std_old = source["actor_state_dict"]["distribution.std_param"].numpy()
    np.testing.assert_allclose(
        alg.actor.state_dict()["distribution.std_param"].numpy(), std_old * ACTION_SCALE_RAD, rtol=1e-6
    )
    # A calf target 0.3 rad past its lower limit stays past it in the offset space.
    u = np.zeros((1, 12))
    u[0, 2] = c.JOINT_LOWER_RAD[2] - 0.3 - Q_AVG_RAD[2]
    assert offset_to_joint_targets(u)[0, 2] == pytest.approx(c.JOINT_LOWER_RAD[2] - 0.3)


@pytest.mark.parametrize(
    "task_cfg,task_cls,target",
    [(StandingTaskCfg, StandingTask, STANDING), (RecoveryTaskCfg, RecoveryTask, REGULAR)],
)
def test_standing_and_recovery_tasks_pull_towards_their_mode(task_cfg, task_cls, target):
    task = task_cls(task_cfg(env=EnvCfg(SimCfg(num_envs=2, nthread=1))), seed=0)
    obs, priv = task.reset()
    assert obs.shape == (2, 138) and priv.shape == (2, 16)
    np.testing.assert_allclose(task._nominal_q[task.target_index()], np.tile(target.q, (2, 1)))
    step = task.step(np.zeros((2, 12)))
    assert np.isfinite(step.reward).all()
    # The bonus counts exactly the environments the classifier puts in the task's goal mode after the step.
    in_goal = np.isin(task.env.modes(), task.goal_modes).mean()
    assert step.log["Term/stable_mode_bonus"] == pytest.approx(in_goal)


def test_the_stance_streak_counts_unbroken_control_steps_and_restarts_with_the_episode(monkeypatch):
    """Env 0 stands for 3 steps, steps out for one, stands again, then its episode restarts; env 1 never stands."""
    cfg = StandingTaskCfg(
        env=EnvCfg(SimCfg(num_envs=2, nthread=1)), rewards=StandingRewardScales(stable_mode_streak=1.0)
    )
    task = StandingTask(cfg, seed=0)
    task.reset()
    monkeypatch.setattr(task, "terminated", lambda: np.zeros(2, dtype=bool))
    S, N = Mode.STANDING, Mode.NONE
    script = iter([S, S, S, N, S, S])
    monkeypatch.setattr(task.env, "modes", lambda: np.array([next(script), N]))
    streaks = []
    for k in range(6):
        if k == 5:
            task._begin(np.array([0]))
        task.episode_step[:] = 0
        streaks.append(2 * task.step(np.zeros((2, 12))).log["Term/stable_mode_streak"])  # the mean over 2 envs
    np.testing.assert_allclose(streaks, [0.02, 0.04, 0.06, 0.0, 0.02, 0.02])


def test_a_stance_lapse_longer_than_the_limit_ends_the_episode():
    """Limit 0.02 s from 0.04 s on: env 0 stands, steps out for one step (kept), stands, then steps out
    for two (ended at the second); env 1 is out of the mode from the start and is ended at the first
    step past 0.04 s, standing or not before (a gate on having stood was gamed: S36l). At the default
    (no limit) nothing ends. A new episode restarts both clocks."""
    cfg = StandingTaskCfg(
        env=EnvCfg(SimCfg(num_envs=2, nthread=1)), stance_lapse_limit_s=0.02, stance_lapse_from_s=0.04
    )
    task, free = StandingTask(cfg, 0), StandingTask(replace(cfg, stance_lapse_limit_s=math.inf), 0)
    script = [[1, 0], [0, 0], [1, 0], [0, 0], [0, 0]]
    ended = [task.stance_lapsed(np.array(m, dtype=bool)).tolist() for m in script]
    assert ended == [[False, False]] * 2 + [[False, True]] * 2 + [[True, True]]
    assert not any(free.stance_lapsed(np.array(m, dtype=bool)).any() for m in script)
    task._begin(np.array([0, 1]))
    assert [task.stance_lapsed(np.zeros(2, dtype=bool)).tolist() for _ in range(3)] == [[False, False]] * 2 + [
        [True, True]
    ]
    with pytest.raises(ConfigError, match="stance_lapse_limit_s"):
        replace(cfg, stance_lapse_limit_s=-1.0)
    with pytest.raises(ConfigError, match="stance_lapse_from_s"):
        replace(cfg, stance_lapse_from_s=-1.0)


def test_standing_task_rewards_standing_over_lying():
    """Placed in the standing pose the robot earns more than in the regular pose (same step)."""
    task = StandingTask(
        StandingTaskCfg(
            env=EnvCfg(SimCfg(num_envs=2, nthread=1), NoiseCfg(enabled=False), RandomizationCfg(enabled=False))
        ),
        seed=0,
    )
    task.reset()
    kin = Kinematics(get_scenario("standup").scene)
    st_up = get_scenario("standup").sample(kin, np.random.default_rng(0), 1)
    st_stand = sample_near_standing(kin, np.random.default_rng(0), 1)
    qpos = np.concatenate([st_up.qpos, st_stand.qpos])
    qvel = np.zeros((2, task.env.sim.qvel.shape[1]))
    q_target = np.concatenate([st_up.q_target, st_stand.q_target])
    task.env.sim.set_state(np.arange(2), qpos, qvel, q_target)
    u = (q_target - ACTION_DEFAULT_RAD) / ACTION_SCALE_RAD  # hold each start pose
    step = task.step(u)
    assert step.reward[1] > step.reward[0]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["train", "recovery", "--init-from", "/no/such.pt"], "checkpoint file '/no/such.pt' not found"),
        (["train", "standing", "--init-std", "-1"], "--init-std must be positive"),
        (["train", "standing", "--task.kneel-limit-n", "0"], "--task.kneel-limit-n must be positive"),
        (["train", "standing", "--task.jolt-limit-m-s2", "-30"], "--task.jolt-limit-m-s2 must be positive"),
    ],
)
def test_fine_tuning_bad_inputs(args, needle):
    code, lines = run_cli(*args)
    assert code == 2 and len(lines) == 1 and needle in lines[0], lines


@pytest.mark.parametrize("flags", [[], ["--init-std", "0.1"], ["--critic-warmup-iterations", "5"]])
def test_init_from_a_policy_file_needs_a_std_and_a_critic_warmup(flags):
    code, lines = run_cli("train", "recovery", "--init-from", str(shipped_policy_path("transition")), *flags)
    assert code == 2 and len(lines) == 1 and "is a policy file" in lines[0], lines


def test_init_from_a_policy_file_starts_as_that_policy_with_a_fresh_critic(tmp_path):
    """The PPO actor acts as the policy file's net (a distilled student's, say), explores at --init-std
    and keeps the run's freshly built critic for the warm-up to fit."""
    path = shipped_policy_path("transition")
    net, info = load_actor(path)
    cfg = TRAIN_CFGS["recovery"](
        task=RecoveryTaskCfg(env=training_env(8), episode_s=0.2, action_space=policy_action_space(info)),
        max_iterations=1,
        log_dir=tmp_path,
    )
    env, alg = build(cfg)
    fresh_critic = {k: v.clone() for k, v in alg.critic.state_dict().items()}
    init_weights(alg, path, 0.12, cfg.task.action_space)
    obs = torch.randn(6, info["obs_dim"])
    with torch.no_grad():
        got = alg.actor(TensorDict({"policy": obs}, batch_size=[6]), stochastic_output=False)
        torch.testing.assert_close(got, net(obs))
    assert torch.allclose(alg.actor.state_dict()["distribution.std_param"], torch.full((12,), 0.12))
    assert int(alg.actor.state_dict()["obs_normalizer.count"]) == info["env_steps"]
    for k, v in alg.critic.state_dict().items():
        torch.testing.assert_close(v, fresh_critic[k])
    # On another history length it says so instead of loading half a network.
    longer = TRAIN_CFGS["recovery"](task=replace(cfg.task, env=replace(cfg.task.env, obs_history_steps=5)))
    _, alg5 = build(longer)
    with pytest.raises(UserError, match="is fine-tuned on its own inputs"):
        init_weights(alg5, path, 0.12, cfg.task.action_space)


def test_a_fallen_standing_episode_ends_without_bootstrapping():
    task = StandingTask(StandingTaskCfg(env=EnvCfg(SimCfg(num_envs=2, nthread=1))), seed=0)
    task.reset()
    task.episode_step[:] = 0
    task.env.sim.qpos[1, 2] = 0.10  # env 1: trunk on the floor
    step = task.step(np.zeros((2, 12)))
    assert step.done.tolist() == [False, True] and step.time_out.tolist() == [False, False]
    assert step.log["Episode/terminated"] == 1.0 and task.episode_step[1] == 0


def test_standing_episode_fails_once_it_tips_back_after_being_upright():
    task = StandingTask(StandingTaskCfg(env=EnvCfg(SimCfg(num_envs=2, nthread=1))), seed=0)
    task.reset()
    task.episode_step[:] = 0
    task._was_upright[:] = [True, False]  # env 0 stood earlier in this episode
    s = task.env.sim
    s.qpos[:, 3:7] = REGULAR.quat_wxyz  # both now lie flat on four feet (forward axis horizontal)
    s.qpos[:, 2] = REGULAR.height_m
    assert task.terminated().tolist() == [True, False]


def test_a_jolt_past_the_limit_ends_the_standing_episode_once_upright():
    """Held in the air in the standing pose, a step's peak trunk |a| is g (free fall), under a 30 m/s²
    limit. A 31 m/s² jolt ends env 0, still standing, and not env 1, which lies on four feet and has not
    stood; 29 m/s² ends neither, and without a limit (the default) nothing ends."""
    cfg = StandingTaskCfg(
        env=EnvCfg(SimCfg(num_envs=2, nthread=1), NoiseCfg(enabled=False), RandomizationCfg(enabled=False)),
        jolt_limit_m_s2=30.0,
    )
    task, free = StandingTask(cfg, 0), StandingTask(replace(cfg, jolt_limit_m_s2=math.inf), 0)
    kin = Kinematics(get_scenario("standup").scene)
    st = sample_near_standing(kin, np.random.default_rng(0), 2)
    for t in (task, free):
        t.reset()
        t.episode_step[:] = 0
        qpos = st.qpos.copy()
        qpos[:, 2] += 2.0  # well clear of the ground
        t.env.sim.set_state(np.arange(2), qpos, np.zeros((2, t.env.sim.qvel.shape[1])), st.q_target)
        t.step((st.q_target - ACTION_DEFAULT_RAD) / ACTION_SCALE_RAD)
    np.testing.assert_allclose(task.step_peak_base_acc, 9.81, rtol=0.02)
    assert not task.terminated().any()
    for t in (task, free):
        t.env.sim.qpos[1, 3:7] = REGULAR.quat_wxyz
        t.env.sim.qpos[1, 2] = REGULAR.height_m
        t._was_upright[:] = [True, False]  # as if env 1's episode had begun lying
    task.step_peak_base_acc[:] = 31.0
    free.step_peak_base_acc[:] = 31.0
    assert task.terminated().tolist() == [True, False] and not free.terminated().any()
    task.step_peak_base_acc[:] = 29.0
    assert not task.terminated().any()
    with pytest.raises(ConfigError, match="jolt_limit_m_s2"):
        replace(cfg, jolt_limit_m_s2=0.0)


def test_resume_keeps_the_checkpoints_contact_model(trained, tmp_path):
    """A run saved before the contact model was a field stepped impratio 100 and continues at 100; a newer one keeps its
    own; a flat task config of before the config tree moves into env."""
    from gyf.cli.train import train_default

    _, report = trained
    state = torch.load(report.checkpoint, weights_only=False)
    assert state["train_cfg"]["task"]["env"]["sim"]["impratio"] == TINY.task.env.sim.impratio == 10.0
    _, cfg, _ = train_default("transition", ["--resume", str(report.checkpoint)])
    assert cfg.task.env.sim.impratio == 10.0
    env = state["train_cfg"]["task"].pop("env")  # the old flat layout, without the contact model
    state["train_cfg"]["task"].update(num_envs=8, nthread=1, noise=False, randomize=True)
    assert env["sim"]["num_envs"] == 8
    old = tmp_path / "old.pt"
    torch.save(state, old)
    _, cfg, rest = train_default("transition", ["--resume", str(old), "--max-iterations", "5"])
    assert cfg.task.env.sim.impratio == 100.0 and cfg.resume == old and rest == ["--max-iterations", "5"]
    assert cfg.task.env.sim.nthread == 1 and not cfg.task.env.noise.enabled and cfg.task.env.randomization.enabled


@pytest.fixture(scope="module")
def trained_on_file(tmp_path_factory):
    """TINY on gyf's own robot written to a file (``gyf train transition --model FILE``)."""
    d = tmp_path_factory.mktemp("on_file")
    path = write(d, bare_robot())
    cfg = replace(TINY, task=replace(TINY.task, model_file=path), log_dir=d / "run")
    return path, train(cfg, show_progress=False)


def test_training_on_gyfs_own_robot_as_a_model_file_gives_the_same_weights(trained, trained_on_file):
    path, report = trained_on_file
    ours, theirs = (torch.load(r.checkpoint, weights_only=False) for r in (trained[1], report))
    for part in ("actor_state_dict", "critic_state_dict"):
        for k, v in ours[part].items():
            assert torch.equal(theirs[part][k], v), (part, k)
    recorded = json.loads((report.checkpoint.parent / "config.json").read_text())["task"]
    assert recorded["model_file"] == str(path) and recorded["model_sha256"] == sha256_file(path)
    assert theirs["train_cfg"]["task"]["model_sha256"] == sha256_file(path)
    assert "model_sha256" not in ours["train_cfg"]["task"]


def test_resume_keeps_the_checkpoints_model_file(trained, trained_on_file, tmp_path, capsys):
    """As the contact model: a resumed run's model file is the checkpoint's; another file, gyf's model for
    a file or a file for gyf's model, or the file edited since, is refused in one line."""
    from gyf.cli import main
    from gyf.cli.train import train_default

    path, report = trained_on_file
    ckpt = str(report.checkpoint)
    _, cfg, _ = train_default("transition", ["--resume", ckpt])
    assert cfg.task.model_file == path
    other = write(tmp_path, scale_masses(bare_robot(), 1.1))
    edited = tmp_path / "edited.pt"
    state = torch.load(report.checkpoint, weights_only=False)
    state["train_cfg"]["task"]["model_sha256"] = "0" * 64  # as if the file had changed since
    torch.save(state, edited)
    cases = [
        (["--resume", ckpt, "--model", str(other)], f"not model file {str(other)!r}"),
        (["--resume", str(edited)], f"was trained on model file {str(path)!r} (sha256 000000000000)"),
        (["--resume", str(trained[1].checkpoint), "--model", str(path)], "was trained on gyf's model, not model file"),
    ]
    for args, needle in cases:
        assert main(["train", "transition", *args, "--log-dir", str(tmp_path / "resumed")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and "a resumed run keeps its model" in err[0], err
    assert not (tmp_path / "resumed").exists()


@pytest.mark.parametrize("limit_n,ends", [(10.0, True), (math.inf, False)])
def test_standing_episode_ends_when_a_nose_up_robot_kneels(limit_n, ends):
    """Hind knees folded to -2.75 rad under a trunk leaning back 28 deg past upright (f_z = 0.88:
    standing to the classifier, short of the 0.9 that counts as upright) put the shins on the ground
    at the first step (~38 N); with a kneel limit that ends the episode, without one it does not. The
    robot held in the standing pose at the same lean has no non-foot ground contact."""
    env = EnvCfg(SimCfg(num_envs=2, nthread=1), NoiseCfg(enabled=False), RandomizationCfg(enabled=False))
    task = StandingTask(StandingTaskCfg(env=env, action_space="offset", kneel_limit_n=limit_n), seed=0)
    task.reset()
    kin = Kinematics(get_scenario("standup").scene)
    qpos = sample_near_standing(kin, np.random.default_rng(0), 2).qpos
    q_target = np.tile(STANDING.q, (2, 1))
    q_target[1, [7, 10]], q_target[1, [8, 11]] = 2.9, -2.75  # RR, RL thigh and calf
    qpos[:, 7:19] = q_target
    qpos[:, 3:7] = pitched_up_quat(118.0)
    for i in range(2):
        qpos[i, 2] -= kin.lowest_point(qpos[i : i + 1])
    task.env.sim.set_state(np.arange(2), qpos, np.zeros((2, task.env.sim.qvel.shape[1])), q_target)
    step = task.step(q_target - Q_AVG_RAD)
    assert not task._was_upright[0]
    assert task.step_ground_contact_n[0] == 0.0 and not step.done[0]
    assert task.step_ground_contact_n[1] > 30.0
    assert step.done[1] == ends


def test_a_run_resumed_on_a_longer_history_starts_as_its_checkpoint(trained, tmp_path):
    """Five steps of history from a 3-step checkpoint: the older steps' weights start at zero, so actor
    and critic give the checkpoint's outputs; their normalizer statistics are the oldest step's."""
    _, report = trained
    source = torch.load(report.checkpoint, weights_only=False)
    cfg = replace(
        TINY,
        task=replace(TINY.task, env=replace(TINY.task.env, obs_history_steps=5)),
        log_dir=tmp_path,
        resume=report.checkpoint,
        max_iterations=3,
    )
    wide = widen_history(source, 5 * 46)
    env, alg = build(cfg)
    assert env.task.num_obs == 230
    alg.load(wide, {"actor": True, "critic": True}, strict=True)
    _, old = build(TINY)
    old.load(source, {"actor": True, "critic": True}, strict=True)
    x, priv = torch.randn(4, 230), torch.randn(4, 16)
    new_obs = TensorDict({"policy": x, "privileged": priv}, batch_size=[4])
    old_obs = TensorDict({"policy": x[:, 92:], "privileged": priv}, batch_size=[4])
    with torch.no_grad():
        torch.testing.assert_close(alg.actor(new_obs), old.actor(old_obs))
        torch.testing.assert_close(alg.critic(new_obs), old.critic(old_obs))
    mean = wide["actor_state_dict"]["obs_normalizer._mean"]
    torch.testing.assert_close(mean[:, 46:92], source["actor_state_dict"]["obs_normalizer._mean"][:, :46])
    r = train(cfg, show_progress=False)
    assert r.iterations == 3 and torch.load(r.checkpoint, weights_only=False)["obs_dim"] == 230
    _, info = load_actor(r.checkpoint)
    assert info["obs_dim"] == 230
    with pytest.raises(UserError, match="can only be lengthened"):
        widen_history(torch.load(r.checkpoint, weights_only=False), 138)


def test_an_evaluation_keeps_the_history_its_policy_reads(trained, tmp_path):
    """A 3-step policy widened to 6 steps drives as before (to float32 rounding: the first layer sums
    more terms); the environment keeps six steps for it."""
    _, report = trained
    wide = tmp_path / "wide.pt"
    torch.save(widen_history(torch.load(report.checkpoint, weights_only=False), 6 * 46), wide)
    env = EnvCfg(sim=SimCfg(num_envs=2))
    a = run_rollouts("transition", "drop", 2, seed=4, env_cfg=env, show_progress=False, checkpoint=report.checkpoint)
    b = run_rollouts("transition", "drop", 2, seed=4, env_cfg=env, show_progress=False, checkpoint=wide)
    for key in a.peaks:
        np.testing.assert_allclose(a.peaks[key], b.peaks[key], rtol=1e-5)
    np.testing.assert_array_equal(a.final_mode, b.final_mode)
    assert PolicyController("transition", 2, wide).history_steps == 6
    assert export_onnx(wide, tmp_path / "wide.onnx", samples=16).max_abs_diff_rad < 1e-5
    with pytest.raises(UserError, match="deployment bundle carries 3-step policies"):
        export_guardian(tmp_path / "bundle", "gyf", policies={"transition": wide})
    with pytest.raises(UserError, match="--env.obs-history-steps 6"):
        PolicyController("transition", 2, wide).act(np.zeros((2, 138)))


def test_init_std_resets_the_action_noise_of_a_resumed_run(trained, tmp_path):
    _, report = trained
    before = torch.load(report.checkpoint, weights_only=False)["actor_state_dict"]["distribution.std_param"]
    r = train(replace(TINY, log_dir=tmp_path, resume=report.checkpoint, max_iterations=3, init_std=0.05), False)
    after = torch.load(r.checkpoint, weights_only=False)["actor_state_dict"]["distribution.std_param"]
    # One iteration (40 Adam steps of at most ~1e-3) moves it little from 0.05; it started near 0.2.
    assert before.min() > 0.15 and (after - 0.05).abs().max() < 0.045


def test_a_critic_that_sees_the_physics_reads_the_true_state_and_the_drawn_parameters():
    """Ranges pinned to one value: each drawn parameter reads back as its offset from nominal, scaled
    (friction 0.5: -0.5 x 2; restitution 0.4: 1 - damping ratio 0.280, x 1.5; Kp x 1.05: 0.05 x 10;
    Kd x 0.9: -0.1 x 10; trunk +0.5 kg). The sensed columns are the noise-free readings."""
    rand = RandomizationCfg(
        friction=(0.5, 0.5), restitution=(0.4, 0.4), kp_scale=(1.05, 1.05), kd_scale=(0.9, 0.9),
        trunk_mass_delta_kg=(0.5, 0.5), trunk_com_shift_m=0.0,
    )  # fmt: skip
    env = replace(training_env(3), randomization=rand)
    task = StandingTask(StandingTaskCfg(env=env, critic_sees_physics=True), seed=2)
    assert task.num_privileged == 42
    _, priv = task.reset()
    zeta = -math.log(0.4) / math.sqrt(math.pi**2 + math.log(0.4) ** 2)
    want = [-1.0, 1.5 * (1 - zeta), 0.5, -1.0, 0.5, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(priv[:, 34:], np.tile(want, (3, 1)), atol=1e-9)
    out = task.step(np.zeros((3, 12)))
    s = task.env.sim
    np.testing.assert_array_equal(out.privileged[:, 16:19], s.qvel[:, 3:6])
    np.testing.assert_array_equal(out.privileged[:, 19:31], s.qvel[:, 6:18])
    g = out.privileged[:, 31:34]
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0)
    assert np.abs(out.obs[:, -46:][:, 27:30] - g).max() > 0  # the policy's reading is noisy
    plain = StandingTask(StandingTaskCfg(env=env), seed=2)
    assert plain.num_privileged == 16 and plain.reset()[1].shape == (3, 16)
    off = StandingTask(
        StandingTaskCfg(env=replace(env, randomization=RandomizationCfg(enabled=False)), critic_sees_physics=True),
        seed=2,
    )
    np.testing.assert_array_equal(off.reset()[1][:, 34:], 0.0)


def test_a_run_resumed_with_a_critic_that_sees_the_physics_starts_as_its_checkpoint(trained, tmp_path):
    """The physics columns' first-layer weights start at zero: the value is the checkpoint's whatever
    they hold. In the critic's warm-up the actor stays the checkpoint's while the critic learns."""
    _, report = trained
    source = torch.load(report.checkpoint, weights_only=False)
    cfg = replace(
        TINY,
        task=replace(TINY.task, critic_sees_physics=True),
        log_dir=tmp_path,
        resume=report.checkpoint,
        max_iterations=4,
        critic_warmup_iterations=2,
    )
    wide = widen_critic(source, 138 + 42)
    _, alg = build(cfg)
    alg.load(wide, {"actor": True, "critic": True}, strict=True)
    _, old = build(TINY)
    old.load(source, {"actor": True, "critic": True}, strict=True)
    x, priv = torch.randn(4, 138), torch.randn(4, 42)
    with torch.no_grad():
        torch.testing.assert_close(
            alg.critic(TensorDict({"policy": x, "privileged": priv}, batch_size=[4])),
            old.critic(TensorDict({"policy": x, "privileged": priv[:, :16]}, batch_size=[4])),
        )
    mean = wide["critic_state_dict"]["obs_normalizer._mean"]
    old_mean = source["critic_state_dict"]["obs_normalizer._mean"]
    torch.testing.assert_close(mean[:, 154:157], old_mean[:, 92:95])  # gyro: the newest step's reading
    torch.testing.assert_close(mean[:, 169:172], old_mean[:, 119:122])  # gravity
    assert mean.shape == (1, 180) and (mean[:, 172:] == 0).all()
    warm = train(replace(cfg, max_iterations=3), show_progress=False)
    state = torch.load(warm.checkpoint, weights_only=False)
    for k, v in source["actor_state_dict"].items():
        torch.testing.assert_close(state["actor_state_dict"][k], v, rtol=0, atol=0)
    assert not torch.equal(
        state["critic_state_dict"]["mlp.0.weight"][:, :154], source["critic_state_dict"]["mlp.0.weight"]
    )
    assert state["critic_state_dict"]["mlp.0.weight"][:, 154:].abs().max() > 0
    assert (
        state["optimizer_state_dict"]["param_groups"][0]["lr"]
        == source["optimizer_state_dict"]["param_groups"][0]["lr"]
    )
    held_std = source["actor_state_dict"]["distribution.std_param"].mean()
    assert (tmp_path / "progress.csv").read_text().strip().splitlines()[-1].endswith(f",{held_std:.3f}")
    saved = saved_train_cfg(warm.checkpoint)
    assert saved["task"]["critic_sees_physics"] and "critic_warmup_iterations" not in saved
    on = replace(cfg, log_dir=tmp_path / "on", resume=warm.checkpoint, critic_warmup_iterations=0)
    after = train(on, show_progress=False)
    assert after.iterations == 4
    moved = torch.load(after.checkpoint, weights_only=False)["actor_state_dict"]["mlp.0.weight"]
    assert not torch.equal(moved, source["actor_state_dict"]["mlp.0.weight"])
    with pytest.raises(UserError, match="can only be widened"):
        widen_critic(source, 138 + 20)


def test_a_run_resumed_with_an_actor_that_reads_the_physics_starts_as_its_checkpoint(trained, tmp_path):
    """--task.actor-sees-physics: actor and critic read the drawn physics (8) after their inputs, with
    zero first-layer weights, so both are the checkpoint's whatever the physics hold; the file is a
    teacher, which the evaluation refuses in one line, and dropping the columns gives the actor back."""
    _, report = trained
    source = torch.load(report.checkpoint, weights_only=False)
    cfg = replace(TINY, task=replace(TINY.task, actor_sees_physics=True), log_dir=tmp_path, resume=report.checkpoint)
    wide = widen_actor_physics(source)
    env, alg = build(replace(cfg, max_iterations=3))
    obs = env.get_observations()
    assert obs["physics"].shape == (8, 8) and alg.actor.obs_dim == 146 and alg.critic.obs_dim == 162
    np.testing.assert_array_equal(obs["physics"].numpy(), drawn_physics(env.task.env.sim).astype(np.float32))
    alg.load(wide, {"actor": True, "critic": True}, strict=True)
    _, old = build(TINY)
    old.load(source, {"actor": True, "critic": True}, strict=True)
    x, priv, phys = torch.randn(4, 138), torch.randn(4, 16), torch.randn(4, 8) * 3
    new_obs = TensorDict({"policy": x, "privileged": priv, "physics": phys}, batch_size=[4])
    old_obs = TensorDict({"policy": x, "privileged": priv}, batch_size=[4])
    with torch.no_grad():
        torch.testing.assert_close(alg.actor(new_obs), old.actor(old_obs))
        torch.testing.assert_close(alg.critic(new_obs), old.critic(old_obs))
    r = train(replace(cfg, max_iterations=3), show_progress=False)
    teacher = torch.load(r.checkpoint, weights_only=False)
    assert teacher["obs_dim"] == 146 and saved_train_cfg(r.checkpoint)["task"]["actor_sees_physics"]
    with pytest.raises(PolicyLoadError, match="reads the drawn physics"):
        load_actor(r.checkpoint)
    back = without_actor_physics(wide)
    assert back["obs_dim"] == 138
    for k, v in source["actor_state_dict"].items():
        torch.testing.assert_close(back["actor_state_dict"][k], v, rtol=0, atol=0)


def test_a_held_actor_normalizer_keeps_its_statistics_while_the_policy_trains(trained, tmp_path):
    """--hold-actor-normalizer: the update moves the actor's weights and the critic's normalizer,
    never the actor's input statistics (here those of a fresh net: mean 0, std 1, no samples)."""
    report = train(replace(TINY, log_dir=tmp_path, hold_actor_normalizer=True), show_progress=False)
    held = torch.load(report.checkpoint, weights_only=False)
    moved = torch.load(trained[1].checkpoint, weights_only=False)
    actor, critic = held["actor_state_dict"], held["critic_state_dict"]
    assert torch.equal(actor["obs_normalizer._mean"], torch.zeros_like(actor["obs_normalizer._mean"]))
    assert torch.equal(actor["obs_normalizer._std"], torch.ones_like(actor["obs_normalizer._std"]))
    assert int(actor["obs_normalizer.count"]) == 0
    assert int(critic["obs_normalizer.count"]) == int(moved["actor_state_dict"]["obs_normalizer.count"]) > 0
    _, fresh = build(TINY)  # the run's starting weights (same seed): the policy itself did train
    assert not torch.equal(actor["mlp.0.weight"], fresh.actor.state_dict()["mlp.0.weight"])
