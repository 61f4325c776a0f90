"""The transition controller's RL task (paper, "Transition Controller").

From the training mix of starts (in the air; near the regular or reversed mode
and struck by the 10 kg ball) the policy drives the robot into the regular or
the reversed mode — the target chosen each step from which way up the trunk is —
while keeping vertical impacts, effort and action rate small.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from gyf.controllers.base import PDCommand
from gyf.evaluation.metrics import jerk_magnitude, kinematic_acc, non_foot_contact_force
from gyf.robot import go1_constants as c
from gyf.robot.go1_model import PHYSICS_DT_S
from gyf.sim.arrays import vec_norm
from gyf.sim.batch_sim import CONTROL_DT_S
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import REGULAR, REVERSED, Mode
from gyf.sim.randomization import RandomizationCfg
from gyf.tasks.observations import OBS_HISTORY_DIM, NoiseCfg, projected_gravity
from gyf.tasks.rewards import TERMS, RewardContext
from gyf.tasks.scenarios import get_scenario

# Actions u are offsets from the regular pose in units of half each joint's range, so u = 0
# holds the regular mode and |u| ~ 1.3 reaches the reversed pose (thighs near pi + 1).
ACTION_DEFAULT_RAD = REGULAR.q.copy()
ACTION_SCALE_RAD = (c.JOINT_UPPER_RAD - c.JOINT_LOWER_RAD) / 2
PRIVILEGED_DIM = 16


def action_to_joint_targets(u: np.ndarray) -> np.ndarray:
    """Policy output u (n, 12) -> joint targets q_reg + scale * u (rad), clipped to the joint ranges."""
    return np.clip(ACTION_DEFAULT_RAD + ACTION_SCALE_RAD * u, c.JOINT_LOWER_RAD, c.JOINT_UPPER_RAD)


@dataclass(frozen=True)
class TransitionRewardScales:
    """Weight of each reward term (per second: the step reward is sum_i w_i term_i dt)."""

    transition_joint_distance: float = -0.5
    transition_height_distance: float = -4.0
    transition_gravity_distance: float = -2.0
    safety_contact_force_z: float = -6.0e-3
    safety_net_force_z: float = -3.0e-3
    safety_yank_z: float = -3.0e-5
    # Light smoothness costs: heavier ones made the policy shrink its exploration noise
    # (the noise itself pays them) before it had found the stable modes.
    smooth_torque: float = -2.0e-4
    smooth_action_rate: float = -0.02
    stable_mode_bonus: float = 1.0


@dataclass(frozen=True)
class TransitionTaskCfg:
    num_envs: int = 4096
    episode_s: float = 4.0
    scenario: str = "train"  # "train_noball" for the ablation
    action_delay_s: float = 0.02
    nthread: int = 2
    noise: bool = True
    randomize: bool = True
    rewards: TransitionRewardScales = field(default_factory=TransitionRewardScales)


@dataclass
class TaskStep:
    """obs (n, 138), privileged (n, 16), reward/done/time_out (n,), log: scalars for TensorBoard."""

    obs: np.ndarray
    privileged: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    time_out: np.ndarray
    log: dict[str, float]


class TransitionTask:
    num_obs = OBS_HISTORY_DIM
    num_privileged = PRIVILEGED_DIM
    num_actions = 12

    def __init__(self, cfg: TransitionTaskCfg, seed: int):
        self.cfg = cfg
        env_cfg = EnvCfg(
            num_envs=cfg.num_envs,
            action_delay_s=cfg.action_delay_s,
            nthread=cfg.nthread,
            noise=NoiseCfg(enabled=cfg.noise),
            randomization=RandomizationCfg(enabled=cfg.randomize),
        )
        self.env = FallEnv(get_scenario(cfg.scenario), env_cfg, seed)
        self.n = cfg.num_envs
        self.max_episode_length = int(round(cfg.episode_s / CONTROL_DT_S))
        sim = self.env.sim
        self._ones = np.ones(self.n)
        self.scales = {f.name: getattr(cfg.rewards, f.name) for f in fields(cfg.rewards)}
        for name in self.scales:
            if name not in TERMS:
                raise KeyError(f"no reward term named {name!r}")
        self._nominal_q = np.stack([REGULAR.q, REVERSED.q])
        self._nominal_h = np.array([REGULAR.height_m, REVERSED.height_m])
        self._nominal_g = np.stack([REGULAR.gravity_b, REVERSED.gravity_b])
        self._prev_net_force_z = np.zeros((self.n, len(sim.sensed_body_ids)))
        self._fresh = np.ones(self.n, dtype=bool)
        self._peak_contact = np.zeros(self.n)
        self._peak_jerk = np.zeros(self.n)
        self._peak_acc = np.zeros(self.n)
        self._prev_acc = np.zeros((self.n, 3))
        self.obs = np.zeros((self.n, self.num_obs))
        self._last_contact_z = np.zeros(self.n)
        self._last_foot_z = np.zeros((self.n, 4))
        self.episode_step = np.zeros(self.n, dtype=np.int64)

    # --- episode bookkeeping -----------------------------------------------------------
    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        self.obs = self.env.reset()
        self._begin(np.arange(self.n))
        # Stagger the first episodes' time-outs so that each rollout mixes every phase of a
        # fall instead of all environments landing in the same iteration.
        self.episode_step[:] = self.env.rng.integers(0, self.max_episode_length, size=self.n)
        return self.obs, self.privileged()

    def _begin(self, ids: np.ndarray) -> None:
        self._fresh[ids] = True
        self._peak_contact[ids] = 0.0
        self._peak_jerk[ids] = 0.0
        self._peak_acc[ids] = 0.0
        self._last_contact_z[ids] = 0.0
        self._last_foot_z[ids] = 0.0
        self.episode_step[ids] = 0

    def target_mode_index(self) -> np.ndarray:
        """0 (regular) where the belly faces down, 1 (reversed) where the back does, (n,)."""
        g = projected_gravity(self.env.sim.qpos[:, 3:7])
        return (g[:, 2] > 0.0).astype(np.int64)

    def privileged(self) -> np.ndarray:
        """Critic-only state: base velocity, height, target mode, contact loads, ball, (n, 16)."""
        s, env = self.env.sim, self.env
        out = np.zeros((self.n, PRIVILEGED_DIM))
        out[:, 0:3] = s.qvel[:, 0:3]
        out[:, 3] = s.qpos[:, 2]
        out[:, 4] = 2.0 * self.target_mode_index() - 1.0
        out[:, 5] = self._last_contact_z / 100.0
        if s.has_ball:
            a, v = s.ball_qpos_adr, s.ball_qvel_adr
            present = ~env.ball_gone
            out[present, 6:9] = s.qpos[present, a : a + 3] - s.qpos[present, 0:3]
            out[present, 9:12] = s.qvel[present, v : v + 3]
        out[:, 12:16] = self._last_foot_z / 50.0
        return out

    # --- stepping --------------------------------------------------------------------
    def step(self, u: np.ndarray) -> TaskStep:
        """u: (n, 12) normalized actions in [-1, 1]."""
        env, sim = self.env, self.env.sim
        last_action = sim.last_action.copy()
        q_target = action_to_joint_targets(u)
        out = env.step(PDCommand(q_target, self._ones))
        rec = out.record

        target = self.target_mode_index()
        stable_mode = env.modes()
        body_mass = sim.body_mass[:, sim.sensed_body_ids]
        acc = rec.body_acc_w
        net_z = body_mass[:, None, :] * kinematic_acc(acc)[..., 2]
        prev = np.where(self._fresh[:, None], net_z[:, 0], self._prev_net_force_z)
        ctx = RewardContext(
            q=sim.qpos[:, 7:19],
            height_m=sim.qpos[:, 2],
            gravity_b=projected_gravity(sim.qpos[:, 3:7]),
            target_q=self._nominal_q[target],
            target_height_m=self._nominal_h[target],
            target_gravity_b=self._nominal_g[target],
            contact_w=rec.contact_w,
            non_foot_body_ids=sim.non_foot_body_ids,
            body_acc_w=acc,
            body_mass_kg=body_mass,
            prev_net_force_z=prev,
            torque=rec.torque,
            action=sim.last_action,
            last_action=last_action,
            mode=stable_mode,
            physics_dt_s=PHYSICS_DT_S,
        )
        stable = ~out.unstable  # a diverged step's records are not physics: kept out of rewards and logs
        reward = np.zeros(self.n)
        log: dict[str, float] = {}
        for name, w in self.scales.items():
            if w == 0.0:
                continue
            value = np.where(stable, TERMS[name](ctx), 0.0)
            reward += w * value * CONTROL_DT_S
            if stable.any():
                log[f"Reward/{name}"] = float((w * value * CONTROL_DT_S)[stable].mean())
                log[f"Term/{name}"] = float(value[stable].mean())
        self._prev_net_force_z = net_z[:, -1]
        self._last_contact_z = np.where(stable, np.abs(rec.contact_w[:, -1, sim.non_foot_body_ids, 2]).sum(axis=-1), 0.0)
        self._last_foot_z = np.where(stable[:, None], rec.contact_w[:, -1, sim.foot_body_ids, 2], 0.0)

        # Safety metrics of the running episodes (as in evaluation).
        base_acc = kinematic_acc(rec.base_acc_w)
        jerk = jerk_magnitude(base_acc, self._prev_acc, PHYSICS_DT_S)
        jerk[self._fresh, 0] = 0.0
        self._prev_acc = base_acc[:, -1]
        self._fresh[:] = False
        np.maximum(self._peak_jerk, jerk.max(axis=1), out=self._peak_jerk)
        np.maximum(self._peak_acc, vec_norm(base_acc).max(axis=1), out=self._peak_acc)
        contact = non_foot_contact_force(rec.contact_w, sim.non_foot_body_ids)
        np.maximum(self._peak_contact, contact.max(axis=1), out=self._peak_contact)

        self.episode_step += 1
        ended = self.episode_step >= self.max_episode_length
        # An unstable simulation (already reset by the env) ends its episode like a time-out:
        # bootstrapped, so that blowing up the physics is never a way out of negative rewards.
        time_out = ended | out.unstable
        done = time_out
        if (ended & stable).any():
            ids = np.flatnonzero(ended & stable)
            modes = stable_mode[ids]
            log["Episode/stable_mode_fraction"] = float(np.isin(modes, (Mode.REGULAR, Mode.REVERSED)).mean())
            log["Episode/reversed_mode_fraction"] = float((modes == Mode.REVERSED).mean())
            log["Episode/peak_contact_force_n"] = float(self._peak_contact[ids].mean())
            log["Episode/peak_base_jerk_m_s3"] = float(self._peak_jerk[ids].mean())
            log["Episode/peak_base_net_force_n"] = float((self._peak_acc[ids] * body_mass[ids, 0]).mean())
            env.reset(ids)
        if done.any():
            self._begin(np.flatnonzero(done))
        log["Episode/unstable_resets"] = float(out.unstable.sum())
        self.obs = env.history.flat() if done.any() else out.obs_history
        return TaskStep(self.obs, self.privileged(), reward, done, time_out, log)
