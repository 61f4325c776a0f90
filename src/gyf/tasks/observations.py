"""The paper's observation o_k = [omega, q, q_dot, g, c, a_{k-1}] (46,) and its 3-step history.

An environment may keep more steps (``EnvCfg.obs_history_steps``) for a policy that reads a longer
history; every consumer reads its own last steps, so the paper's 3-step controllers are unchanged."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from gyf.errors import ConfigError, UserError
from gyf.sim.arrays import const, copy, device_of, vec_norm, xp_of, zeros_like_ns
from gyf.sim.batch_sim import CONTROL_DT_S

OBS_DIM = 46
HISTORY = 3
OBS_HISTORY_DIM = OBS_DIM * HISTORY  # 138
MAX_HISTORY = 50  # 1 s at 50 Hz
FOOT_CONTACT_THRESHOLD_N = 1.0


def foot_down(force_w: np.ndarray) -> np.ndarray:
    """(..., 3) contact forces on feet -> (...) bool: the foot carries more than FOOT_CONTACT_THRESHOLD_N."""
    return vec_norm(force_w) > FOOT_CONTACT_THRESHOLD_N


# Slices of o_k.
ANG_VEL = slice(0, 3)
JOINT_POS = slice(3, 15)
JOINT_VEL = slice(15, 27)
GRAVITY = slice(27, 30)
FOOT_CONTACT = slice(30, 34)
LAST_ACTION = slice(34, 46)


@dataclass(frozen=True)
class NoiseCfg:
    """Uniform observation noise half-widths (legged_gym's defaults for a quadruped)."""

    enabled: bool = True
    ang_vel_rad_s: float = 0.2
    joint_pos_rad: float = 0.01
    joint_vel_rad_s: float = 1.5
    gravity: float = 0.05
    imu_dropout_s: float = 0.0
    """An IMU that stops updating when the fall starts (the scenario's handover): the gyro and gravity
    readings stay at their value then for this long (whole control steps; 0: off)."""

    def __post_init__(self):
        for name in ("ang_vel_rad_s", "joint_pos_rad", "joint_vel_rad_s", "gravity"):
            v = getattr(self, name)
            if not (v >= 0.0):
                raise ConfigError(NoiseCfg, name, f"must be a non-negative half-width, got {v}")
        steps = self.imu_dropout_s / CONTROL_DT_S
        if not (self.imu_dropout_s >= 0.0 and abs(steps - round(steps)) < 1e-9):
            raise ConfigError(
                NoiseCfg,
                "imu_dropout_s",
                f"must be a non-negative multiple of the {CONTROL_DT_S} s control step, got {self.imu_dropout_s}",
            )

    @property
    def imu_dropout_steps(self) -> int:
        return int(round(self.imu_dropout_s / CONTROL_DT_S))


def quat_rotate_inverse(quat_wxyz: np.ndarray, v_w: np.ndarray) -> np.ndarray:
    """World vectors v_w (n, 3) expressed in the body frames of quat_wxyz (n, 4)."""
    xp = xp_of(quat_wxyz)
    w = quat_wxyz[:, :1]
    u = quat_wxyz[:, 1:]
    t = 2.0 * xp.linalg.cross(u, v_w)
    return v_w - w * t + xp.linalg.cross(u, t)


def projected_gravity(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unit gravity direction in the body frame, (n, 3); (0, 0, -1) when level."""
    down = zeros_like_ns((quat_wxyz.shape[0], 3), quat_wxyz)
    down[:, 2] = -1.0
    return quat_rotate_inverse(quat_wxyz, down)


def observation(qpos: np.ndarray, qvel: np.ndarray, foot_contact: np.ndarray, last_action: np.ndarray) -> np.ndarray:
    """o_k, (n, 46), from robot qpos (n, 19), qvel (n, 18), foot_contact (n, 4), last_action (n, 12)."""
    obs = xp_of(qpos).empty((qpos.shape[0], OBS_DIM), dtype=qpos.dtype, device=device_of(qpos))
    obs[:, ANG_VEL] = qvel[:, 3:6]  # free-joint angular velocity is already in the body frame
    obs[:, JOINT_POS] = qpos[:, 7:19]
    obs[:, JOINT_VEL] = qvel[:, 6:18]
    obs[:, GRAVITY] = projected_gravity(qpos[:, 3:7])
    obs[:, FOOT_CONTACT] = foot_contact
    obs[:, LAST_ACTION] = last_action
    return obs


def add_noise(obs: np.ndarray, cfg: NoiseCfg, rng) -> np.ndarray:
    """o_k plus uniform noise on the sensed parts (contacts and last action are exact).

    rng: a numpy Generator for numpy observations, a torch Generator on their device for tensors."""
    if not cfg.enabled:
        return obs
    return obs + uniform(rng, -1.0, 1.0, obs.shape, obs) * const(_noise_scale(cfg), obs)


@functools.cache
def _noise_scale(cfg: NoiseCfg) -> np.ndarray:
    """(46,) the noise half-width of each entry of o_k, one array per setting (read-only)."""
    scale = np.zeros(OBS_DIM)
    scale[ANG_VEL] = cfg.ang_vel_rad_s
    scale[JOINT_POS] = cfg.joint_pos_rad
    scale[JOINT_VEL] = cfg.joint_vel_rad_s
    scale[GRAVITY] = cfg.gravity
    scale.flags.writeable = False
    return scale


def uniform(rng, low: float, high: float, shape: tuple[int, ...], ref) -> np.ndarray:
    """U(low, high) draws of ``shape`` from ``rng``, in ``ref``'s namespace, dtype and device."""
    if isinstance(rng, np.random.Generator):
        return rng.uniform(low, high, shape)
    import torch  # a torch Generator draws on its own device

    return low + (high - low) * torch.rand(shape, generator=rng, dtype=ref.dtype, device=ref.device)


def history_tail(obs_history: np.ndarray, width: int) -> np.ndarray:
    """The newest ``width`` columns of a flat history (n, 46 h), for a consumer that reads fewer steps."""
    if obs_history.shape[1] < width:
        raise UserError(
            f"the environment keeps {obs_history.shape[1] // OBS_DIM} observation steps, a consumer reads "
            f"{width // OBS_DIM}: pass --env.obs-history-steps {width // OBS_DIM}"
        )
    return obs_history[:, obs_history.shape[1] - width :]


class ObsHistory:
    """[o_{k-h+1}, ..., o_k] per environment, (n, 46 h), oldest first (h = 3: the paper's 138)."""

    def __init__(self, num_envs: int, ref=None, steps: int = HISTORY):
        """ref: an array whose namespace, dtype and device the buffer takes (default numpy float64)."""
        self.buf = zeros_like_ns((num_envs, steps, OBS_DIM), np.zeros(0) if ref is None else ref)

    def reset(self, ids: np.ndarray, obs: np.ndarray) -> None:
        """Fill the history of ``ids`` with their first observation (k, 46)."""
        self.buf[ids] = obs[:, None, :]

    def push(self, obs: np.ndarray) -> np.ndarray:
        self.buf[:, :-1] = copy(self.buf[:, 1:])  # torch refuses an overlapping in-place copy
        self.buf[:, -1] = obs
        return self.flat()

    def flat(self) -> np.ndarray:
        return copy(self.buf.reshape(self.buf.shape[0], -1))
