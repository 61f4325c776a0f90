import numpy as np
import pytest

from gyf.errors import ConfigError, UserError
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.modes import REGULAR, REVERSED, STANDING
from gyf.tasks.observations import (
    OBS_DIM,
    OBS_HISTORY_DIM,
    NoiseCfg,
    ObsHistory,
    add_noise,
    history_tail,
    observation,
    projected_gravity,
)


def test_projected_gravity_of_the_three_modes():
    quats = np.stack([REGULAR.quat_wxyz, REVERSED.quat_wxyz, STANDING.quat_wxyz])
    g = projected_gravity(quats)
    np.testing.assert_allclose(g, [[0, 0, -1], [0, 0, 1], [-1, 0, 0]], atol=1e-12)


def test_observation_layout_is_the_papers_46_dims():
    qpos = np.zeros((1, 19))
    qpos[0, 3] = 1.0
    qpos[0, 7:19] = np.arange(12)
    qvel = np.zeros((1, 18))
    qvel[0, 3:6] = [0.1, 0.2, 0.3]
    qvel[0, 6:18] = -np.arange(12)
    obs = observation(qpos, qvel, np.array([[1, 0, 1, 0]]), np.full((1, 12), 7.0))
    assert obs.shape == (1, OBS_DIM) == (1, 46)
    np.testing.assert_allclose(obs[0, :3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(obs[0, 3:15], np.arange(12))
    np.testing.assert_allclose(obs[0, 15:27], -np.arange(12))
    np.testing.assert_allclose(obs[0, 27:30], [0, 0, -1])
    np.testing.assert_allclose(obs[0, 30:34], [1, 0, 1, 0])
    np.testing.assert_allclose(obs[0, 34:46], 7.0)


def test_history_is_oldest_first_and_138_wide():
    h = ObsHistory(2)
    h.reset(np.arange(2), np.zeros((2, OBS_DIM)))
    h.push(np.ones((2, OBS_DIM)))
    out = h.push(np.full((2, OBS_DIM), 2.0))
    assert out.shape == (2, OBS_HISTORY_DIM) == (2, 138)
    np.testing.assert_allclose(out[:, :46], 0.0)
    np.testing.assert_allclose(out[:, 46:92], 1.0)
    np.testing.assert_allclose(out[:, 92:], 2.0)


def test_a_longer_history_ends_with_the_papers_three_steps():
    h = ObsHistory(2, steps=5)
    h.reset(np.arange(2), np.zeros((2, OBS_DIM)))
    for k in range(1, 5):
        out = h.push(np.full((2, OBS_DIM), float(k)))
    assert out.shape == (2, 230)
    np.testing.assert_allclose(out[:, ::OBS_DIM], [[0, 1, 2, 3, 4]] * 2)
    np.testing.assert_allclose(history_tail(out, OBS_HISTORY_DIM)[:, ::OBS_DIM], [[2, 3, 4]] * 2)
    with pytest.raises(UserError, match="keeps 5 observation steps, a consumer reads 6"):
        history_tail(out, 6 * OBS_DIM)
    assert EnvCfg().reading(2).obs_history_steps == 3 and EnvCfg().reading(8).obs_history_steps == 8
    with pytest.raises(ConfigError, match="obs_history_steps must lie in"):
        EnvCfg(obs_history_steps=2)


def test_noise_is_bounded_and_spares_contacts_and_actions():
    rng = np.random.default_rng(0)
    obs = np.zeros((1000, OBS_DIM))
    noisy = add_noise(obs, NoiseCfg(), rng)
    assert np.abs(noisy[:, 3:15]).max() <= 0.01
    assert np.abs(noisy[:, 15:27]).max() <= 1.5
    assert np.abs(noisy[:, 15:27]).max() > 1.4
    np.testing.assert_array_equal(noisy[:, 30:], 0.0)
    np.testing.assert_array_equal(add_noise(obs, NoiseCfg(enabled=False), rng), obs)
