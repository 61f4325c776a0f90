"""The policies shipped inside the package load and drive a short rollout."""

import numpy as np
import torch

from gyf.controllers.policy import load_actor, shipped_policy_path
from gyf.evaluation.runner import run_rollouts
from gyf.tasks.fall_env import EnvCfg


def test_shipped_transition_policy_loads_with_its_record():
    net, info = load_actor(shipped_policy_path("transition"))
    assert info["obs_dim"] == 138 and info["num_actions"] == 12
    assert info["hidden_dims"] == [512, 256, 128]
    assert info["command"].startswith("gyf train transition")
    assert info["env_steps"] > 0 and info["train_cfg"]["task"]["scenario"] == "train"
    out = net(torch.zeros(2, 138))
    assert torch.isfinite(out).all()


def test_shipped_transition_policy_smoke_rollout():
    r = run_rollouts("transition", "drop", 4, seed=0, env_cfg=EnvCfg(num_envs=4), show_progress=False)
    for key in ("peak_contact_force_n", "peak_base_jerk_m_s3", "peak_base_net_force_n"):
        assert np.isfinite(r.peaks[key]).all()
    assert r.summary["unstable_resets"] == 0
