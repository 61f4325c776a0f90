"""The policies shipped inside the package load and drive a short rollout."""

import numpy as np
import pytest
import torch

from gyf.controllers.policy import load_actor
from gyf.evaluation.runner import run_rollouts
from gyf.policy_store import shipped_policy_path
from gyf.sim.batch_sim import SimCfg
from gyf.tasks.fall_env import EnvCfg

# name -> (training scenario recorded in the policy, a scenario to smoke-test it on)
SHIPPED = {
    "transition": ("train_code_drops", "drop"),
    "recovery": ("train_recovery", "reversed"),
    "standing": ("train_standing", "standup"),
}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_policy_loads_with_its_record(name):
    net, info = load_actor(shipped_policy_path(name))
    assert info["obs_dim"] == 138 and info["num_actions"] == 12
    assert info["hidden_dims"] == [512, 256, 128]
    assert info["command"].startswith(f"gyf train {name}")
    assert info["env_steps"] > 0 and info["train_cfg"]["task"]["scenario"] == SHIPPED[name][0]
    out = net(torch.zeros(2, 138))
    assert torch.isfinite(out).all()


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_policy_smoke_rollout(name):
    r = run_rollouts(name, SHIPPED[name][1], 4, seed=0, env_cfg=EnvCfg(SimCfg(num_envs=4)), show_progress=False)
    for key in ("peak_contact_force_n", "peak_base_jerk_m_s3", "peak_base_net_force_n"):
        assert np.isfinite(r.peaks[key]).all()
    assert r.summary["unstable_resets"] == 0


def test_gyf_keeps_the_working_policy_until_the_ball():
    """Closed loop with the shipped planner: a robot standing from the start is not a fall."""
    from gyf.controllers.planner_rules import Skill
    from gyf.controllers.registry import make_controller
    from gyf.tasks.fall_env import FallEnv
    from gyf.tasks.modes import Mode
    from gyf.tasks.scenarios import get_scenario

    n = 8
    env = FallEnv(get_scenario("ball"), EnvCfg(SimCfg(num_envs=n, nthread=1)), seed=0)
    g = make_controller("gyf", n)
    obs = env.reset()
    g.reset(np.arange(n))
    hit_step = np.full(n, -1)
    choices = []
    for k in range(env.horizon_steps):
        cmd = g.act(obs)
        choices.append(g.last_choice.copy())
        obs = env.step(cmd).obs_history
        hit_step[env.active & (hit_step < 0)] = k  # the ball's first contact (the handover)
    choices = np.stack(choices, axis=1)  # (n, K)
    assert (hit_step > 40).all()  # the ball comes after 1 s of standing (50 steps)
    for i in range(n):
        assert (choices[i, : hit_step[i]] == Skill.WORKING).all()
    # A robot the ball knocked over was caught by the transition controller; one that never left
    # the working policy is still standing.
    caught = (choices == Skill.TRANSITION).any(axis=1)
    assert caught.sum() >= n // 2
    assert (env.modes()[~caught] == Mode.STANDING).all()
