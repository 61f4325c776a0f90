"""The environment-side math runs on torch tensors (the device path of the MJX backends) as on numpy.

A short recipe-task rollout on the CPU backend records real contact-rich steps; every reward term,
the observation, the mode classifier, the safety peaks and the action maps then run on the same
numbers as float32 torch tensors and must agree with numpy's float64 results.
"""

from dataclasses import fields, replace

import numpy as np
import pytest
import torch

import gyf.tasks.rl_task as rl_task
from gyf.sim.arrays import to_numpy, xp_of
from gyf.sim.physics import ground_contact_force, jerk_magnitude, kinematic_acc, paper_contact_force
from gyf.tasks.actions import TO_JOINT_TARGETS
from gyf.tasks.modes import classify_modes
from gyf.tasks.observations import NoiseCfg, ObsHistory, add_noise, observation, projected_gravity
from gyf.tasks.rewards import TERMS
from gyf.tasks.safety import SafetyPeaks
from gyf.tasks.transition_code import CodeTransitionTask, CodeTransitionTaskCfg

N = 32


@pytest.fixture(scope="module")
def recorded():
    """The RewardContext of the last of 25 recipe-task steps on N environments (falls reaching the ground)."""
    seen = []
    orig = rl_task.RewardContext

    def capture(**kw):
        seen.append(orig(**kw))
        return seen[-1]

    rl_task.RewardContext = capture
    try:
        cfg = CodeTransitionTaskCfg(env=replace(rl_task.training_env(N)))
        task = CodeTransitionTask(cfg, seed=4)
        task.reset()
        rng = np.random.default_rng(0)
        for _ in range(25):
            task.step(rng.normal(0.0, 0.3, size=(N, 12)))
    finally:
        rl_task.RewardContext = orig
    return seen[-1], task


def _torch(x):
    if isinstance(x, np.ndarray) and x.dtype.kind == "f":
        return torch.from_numpy(x.astype(np.float32))
    if isinstance(x, np.ndarray) and x.dtype.kind in "bi":
        return torch.from_numpy(x)
    return x


def _close(got, want, rtol=2e-4):
    got = to_numpy(got).astype(np.float64)
    scale = np.abs(want).max() + 1e-6
    np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * scale)


def test_the_recorded_steps_touch_the_ground(recorded):
    ctx, _ = recorded
    assert ground_contact_force(ctx.ground_contact_w).max() > 10.0  # not a rollout in the air only


@pytest.mark.parametrize("name", sorted(TERMS))
def test_every_reward_term_agrees_on_torch(recorded, name):
    ctx, _ = recorded
    tctx = type(ctx)(**{f.name: _torch(getattr(ctx, f.name)) for f in fields(ctx)})
    want = TERMS[name](ctx)
    got = TERMS[name](tctx)
    assert isinstance(got, torch.Tensor) and got.dtype == torch.float32
    _close(got, want)


def test_observation_modes_and_physics_agree_on_torch(recorded):
    ctx, task = recorded
    sim = task.env.sim
    qpos, qvel = sim.qpos[:, :19], sim.qvel[:, :18]
    foot, act = task.env.foot_contact, sim.last_action
    _close(observation(*map(_torch, (qpos, qvel, foot, act))), observation(qpos, qvel, foot, act))
    _close(projected_gravity(_torch(qpos[:, 3:7])), projected_gravity(qpos[:, 3:7]))
    args = (qpos[:, 2], projected_gravity(qpos[:, 3:7]), qvel[:, 0:3], qvel[:, 3:6], foot)
    np.testing.assert_array_equal(to_numpy(classify_modes(*map(_torch, args))), classify_modes(*args))
    acc = kinematic_acc(ctx.body_acc_w[:, :, 0])
    _close(kinematic_acc(_torch(ctx.body_acc_w[:, :, 0])), acc)
    _close(
        jerk_magnitude(_torch(acc), _torch(ctx.prev_base_acc_w), 0.005), jerk_magnitude(acc, ctx.prev_base_acc_w, 0.005)
    )
    ids = sim.non_foot_body_ids
    _close(paper_contact_force(_torch(ctx.contact_w), ids), paper_contact_force(ctx.contact_w, ids))
    for to_targets in TO_JOINT_TARGETS.values():
        u = np.linspace(-2.0, 2.0, N * 12).reshape(N, 12)
        _close(to_targets(_torch(u)), to_targets(u))


def test_safety_peaks_agree_on_torch(recorded):
    ctx, _ = recorded
    acc = kinematic_acc(ctx.body_acc_w[:, :, 0])
    ground = ground_contact_force(ctx.ground_contact_w)
    body = np.linalg.norm(ctx.ground_contact_w, axis=-1)
    host, dev = SafetyPeaks(N), SafetyPeaks(N, ref=torch.zeros(0))
    for split in (slice(0, 2), slice(2, 4)):  # two updates: the second has a predecessor
        host.update(acc[:, split], ground[:, split], body_contact_n=body[:, split])
        dev.update(*map(_torch, (acc[:, split], ground[:, split])), body_contact_n=_torch(body[:, split]))
    for key, want in host.result(np.ones(N)).items():
        _close(dev.result(torch.ones(N))[key], want)
    np.testing.assert_array_equal(to_numpy(dev.peak_body), host.peak_body)


def test_noise_and_history_stay_in_their_namespace():
    obs = torch.zeros(4, 46)
    noisy = add_noise(obs, NoiseCfg(), torch.Generator().manual_seed(0))
    assert noisy.dtype == torch.float32 and 0.0 < noisy[:, 15:27].abs().max() <= 1.5
    assert noisy[:, 30:46].abs().max() == 0.0  # contacts and the last action are exact
    hist = ObsHistory(4, ref=obs)
    hist.reset(np.arange(4), noisy)
    out = hist.push(noisy + 1.0)
    assert xp_of(out) is not np and out.shape == (4, 138)
    assert torch.equal(out[:, 92:], noisy + 1.0) and torch.equal(out[:, :46], noisy)
