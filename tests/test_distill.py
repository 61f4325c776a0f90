"""Teacher-student distillation (gyf train distill) on a handful of environments."""

import csv
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from gyf.cli.train import teacher_task_cfg
from gyf.controllers.policy import ActorNet, load_actor
from gyf.evaluation.runner import run_rollouts
from gyf.sim.batch_sim import SimCfg
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.observations import FOOT_CONTACT, LAST_ACTION, NoiseCfg
from gyf.tasks.standing import StandingTask, StandingTaskCfg
from gyf.training.distill import (
    DistillCfg,
    _clean_obs,
    distill,
    physics_head,
    physics_r2,
    smoothness_loss,
    student_task_cfg,
    widened_student,
)
from gyf_cli import run_gyf

TEACHER = Path(__file__).resolve().parents[1] / "checkpoints" / "standing_s29q" / "model_latest.pt"


def teacher_task() -> StandingTaskCfg:
    return teacher_task_cfg(TEACHER, "standing")


def tiny(tmp_path, **kw) -> DistillCfg:
    base = DistillCfg(
        teacher=TEACHER, num_envs=8, num_steps_per_env=5, max_iterations=2, minibatches=2, minibatch_size=32
    )
    return replace(base, log_dir=tmp_path, **kw)


def test_the_student_starts_as_its_teacher():
    """Ten steps from the 3-step teacher: the older steps' weights are zero, so whatever they read the
    student gives the teacher's action on the newest three (to float32 rounding)."""
    teacher, _ = load_actor(TEACHER)
    student = widened_student(TEACHER, 10)
    x = torch.randn(5, 460) * 3
    with torch.no_grad():
        torch.testing.assert_close(student(x), teacher(x[:, -138:]), rtol=1e-5, atol=1e-5)
        assert student.obs_mean.shape == (1, 460)
        torch.testing.assert_close(student.obs_mean[:, :46], teacher.obs_mean[:, :46])


def test_the_teachers_readings_are_the_observation_without_its_noise():
    """Stepped with noise, the env's newest reading differs from the teacher's by at most each entry's
    half-width, and not at all on the contacts and the last action; without noise, not at all."""
    for enabled in (True, False):
        env = EnvCfg(sim=SimCfg(num_envs=6), noise=NoiseCfg(enabled=enabled))
        task = StandingTask(replace(StandingTaskCfg(), env=env), seed=3)
        task.reset()
        rng = np.random.default_rng(0)
        for _ in range(4):
            out = task.step(rng.uniform(-0.3, 0.3, (6, 12)))
            diff = out.obs[:, -46:] - _clean_obs(task.env)
            if not enabled:
                np.testing.assert_array_equal(diff, 0.0)
                continue
            assert np.abs(diff[:, 0:3]).max() <= 0.2 and np.abs(diff[:, 15:27]).max() <= 1.5
            assert np.abs(diff[:, 15:27]).max() > 0.5  # the noise is there
            np.testing.assert_array_equal(diff[:, FOOT_CONTACT], 0.0)
            np.testing.assert_array_equal(diff[:, LAST_ACTION], 0.0)


def test_without_noise_the_labels_are_the_students_own_actions(tmp_path):
    """Noise and randomization off, the widened student is the teacher on the same readings: as it steps,
    its actions are the labels to float32 rounding. With the noise they are not."""
    distill(tiny(tmp_path / "clean", noise=False, randomization=False, max_iterations=1), teacher_task(), "t")
    distill(tiny(tmp_path / "noisy", max_iterations=1), teacher_task(), "t")
    clean, noisy = (next(csv.DictReader(open(tmp_path / d / "progress.csv"))) for d in ("clean", "noisy"))
    assert float(clean["rollout_action_rmse"]) < 1e-5
    assert float(noisy["rollout_action_rmse"]) > 0.05


def test_distillation_is_seeded_resumes_and_writes_a_policy_file(tmp_path):
    a = distill(tiny(tmp_path / "a"), teacher_task(), "t")
    b = distill(tiny(tmp_path / "b"), teacher_task(), "t")
    sa, sb = (torch.load(r.student, weights_only=False) for r in (a, b))
    for k in sa["actor"]:
        torch.testing.assert_close(sa["actor"][k], sb["actor"][k], rtol=0, atol=0)
    assert a.iterations == 2 and a.env_steps == 2 * 5 * 8
    r = distill(tiny(tmp_path / "a", resume=a.student, max_iterations=3, learning_rate=1e-4), teacher_task(), "t")
    assert r.iterations == 3 and r.env_steps == 3 * 5 * 8
    rows = list(csv.DictReader(open(tmp_path / "a" / "progress.csv")))
    assert [int(row["iteration"]) for row in rows] == [1, 2, 3]
    assert [float(row["learning_rate"]) for row in rows] == [3e-4, 3e-4, 1e-4]
    saved = torch.load(r.student, weights_only=False)["optimizer_state_dict"]
    assert [g["lr"] for g in saved["param_groups"]] == [1e-4]  # the resumed run stepped at its own rate
    _, info = load_actor(r.student)
    assert info["obs_dim"] == 460 and info["train_cfg"]["task"]["env"]["obs_history_steps"] == 10
    assert info["train_cfg"]["task"]["action_space"] == "offset"  # the teacher's
    ev = run_rollouts("standing", "standup", 2, seed=1, show_progress=False, checkpoint=r.student)
    assert ev.final_mode.shape == (2,)


def test_the_smoothness_loss_is_the_mean_squared_action_step_over_the_pairs():
    torch.manual_seed(0)
    net = ActorNet(6, [8])
    obs, prev = torch.randn(4, 6), torch.randn(4, 6)
    has_prev = torch.tensor([True, False, True, False])
    with torch.no_grad():
        a, b = net(obs), net(prev)
        by_hand = (((a[0] - b[0]) ** 2).sum() + ((a[2] - b[2]) ** 2).sum()) / (2 * 12)
        torch.testing.assert_close(smoothness_loss(net, a, prev, has_prev), by_hand)
        assert float(smoothness_loss(net, a, prev, torch.zeros(4, dtype=torch.bool))) == 0.0


def test_a_smoothness_weight_makes_the_student_step_less(tmp_path):
    """The same seeded run with and without the term: the first iteration's rollout is the same
    student's; after updates weighted heavily towards smoothness, its actions change less per step."""
    kw = dict(max_iterations=4, learning_rate=1e-3, minibatches=4)
    distill(tiny(tmp_path / "plain", **kw), teacher_task(), "t")
    distill(tiny(tmp_path / "smooth", action_smoothness=100.0, **kw), teacher_task(), "t")
    plain, smooth = (list(csv.DictReader(open(tmp_path / d / "progress.csv"))) for d in ("plain", "smooth"))
    assert plain[0]["rollout_action_step_rms"] == smooth[0]["rollout_action_step_rms"]
    assert plain[0]["smoothness_loss"] == "nan" and float(smooth[0]["smoothness_loss"]) > 0
    assert float(smooth[-1]["rollout_action_step_rms"]) < 0.5 * float(plain[-1]["rollout_action_step_rms"])


def test_physics_r2_is_one_for_the_draws_zero_for_their_mean_and_skips_what_never_varies():
    drawn = torch.tensor([[0.0, 1.0, 5.0], [2.0, -1.0, 5.0], [0.0, 1.0, 5.0], [2.0, -1.0, 5.0]])  # variances 1, 1, 0
    assert physics_r2(drawn, drawn) == 1.0
    mean = drawn.mean(dim=0, keepdim=True).expand_as(drawn)
    assert abs(physics_r2(mean, drawn)) < 1e-6
    off = drawn + torch.tensor([1.0, 0.0, 0.0])  # error 1 on a column of variance 1, none on the other
    assert abs(physics_r2(off, drawn) - 0.5) < 1e-6


def test_the_physics_head_reads_the_second_hidden_layer_and_resumes_with_the_student(tmp_path):
    """P1's student [512, 256, 128]: the head maps 256 features to the 8 draws. It is saved beside
    the actor, comes back on resume, and a run without the term resumes the same file without it."""
    p1 = TEACHER.parents[1] / "standing_p1" / "model_latest.pt"
    head = physics_head(widened_student(p1, 3))
    assert (head.in_features, head.out_features) == (256, 8)
    task = teacher_task_cfg(p1, "standing")
    a = distill(tiny(tmp_path, teacher=p1, history_steps=3, physics_estimation=0.1), task, "t")
    first = torch.load(a.student, weights_only=False)
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert all(np.isfinite(float(r["physics_r2"])) for r in rows)
    assert len(first["optimizer_state_dict"]["param_groups"]) == 2
    b = distill(tiny(tmp_path, teacher=p1, history_steps=3, resume=a.student, max_iterations=3), task, "t")
    second = torch.load(b.student, weights_only=False)
    assert "physics_head" not in second and len(second["optimizer_state_dict"]["param_groups"]) == 1
    c = distill(
        tiny(tmp_path, teacher=p1, history_steps=3, resume=a.student, max_iterations=3, physics_estimation=0.1),
        task,
        "t",
    )
    third = torch.load(c.student, weights_only=False)
    moved = third["physics_head"]["weight"] - first["physics_head"]["weight"]
    assert 0 < float(moved.abs().max()) < 0.01  # it went on from the saved head, not a fresh one
    student, _ = load_actor(c.student)  # the head is not part of the policy
    assert student.obs_mean.shape == (1, 138)


def test_the_students_task_is_the_teachers_in_this_runs_environment():
    cfg = student_task_cfg(DistillCfg(num_envs=16, history_steps=7, randomization=False), teacher_task())
    assert cfg.stance == "straight" and cfg.scenario == "train_standing_nudged"  # S29q's
    assert cfg.env.sim.num_envs == 16 and cfg.env.obs_history_steps == 7
    assert cfg.env.noise.enabled and not cfg.env.randomization.enabled


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--history-steps", "2"], "--history-steps must lie in [3, 50], got 2"),
        (["--teacher", "/nonexistent.pt"], "teacher '/nonexistent.pt' not found"),
        (["--teacher", "src/gyf/policies/standing.pt"], "is not a training checkpoint"),
        (["--task", "juggling"], "unknown task 'juggling'"),
        (["--learning-rate", "0"], "--learning-rate must be positive"),
        (["--action-smoothness", "-1"], "--action-smoothness must be non-negative, got -1.0"),
        (["--physics-estimation", "1", "--no-randomization"], "--physics-estimation needs the randomization"),
    ],
)
def test_bad_input_is_one_line(args, needle):
    p = run_gyf("train", "distill", *args, timeout=120)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], p.stderr


def test_a_privileged_teacher_reads_the_physics_and_its_student_does_not(tmp_path):
    """A teacher resumed from S29q with --task.actor-sees-physics (one iteration, no randomization:
    the physics read zero): its student reads the history alone, and without noise acts as the teacher."""
    from gyf.training.config import TRAIN_CFGS
    from gyf.training.trainer import train

    base = TRAIN_CFGS["standing"]()
    task = replace(teacher_task(), env=replace(teacher_task().env, sim=replace(teacher_task().env.sim, num_envs=8)))
    cfg = replace(
        base,
        task=replace(task, actor_sees_physics=True),
        num_steps_per_env=4,
        max_iterations=4483,
        resume=TEACHER,
        log_dir=tmp_path / "teacher",
    )
    teacher = train(cfg, show_progress=False).checkpoint
    run = tiny(tmp_path / "student", teacher=teacher, noise=False, randomization=False, max_iterations=1)
    r = distill(run, teacher_task_cfg(teacher, "standing"), "t")
    row = next(csv.DictReader(open(tmp_path / "student" / "progress.csv")))
    assert float(row["rollout_action_rmse"]) < 1e-5
    _, info = load_actor(r.student)
    assert info["obs_dim"] == 460 and not info["train_cfg"]["task"]["actor_sees_physics"]
