"""What every gyf RL task shares: the falling env, rewards by named term, episodes, logs.

A task (transition, standing, recovery) is a subclass that chooses its starts
(a scenario), the nominal state its distance terms pull towards, the stable
modes that count as success and the weights of the reward terms. Everything else
(stepping, the privileged critic state, time-outs, unstable resets, per-term
logs and the safety metrics of finished episodes) lives here, with no RL-library
types: ``training/vec_env.py`` adapts it to rsl-rl.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from gyf.robot.go1_model import PHYSICS_DT_S
from gyf.sim.arrays import copy, full_ns, like, to_numpy, zeros_like_ns
from gyf.sim.batch_sim import CONTROL_DT_S, SimCfg
from gyf.sim.command import PDCommand
from gyf.sim.physics import ground_contact_force, kinematic_acc, paper_contact_force, peak_acc_magnitude
from gyf.sim.randomization import DRAWN_PHYSICS, drawn_physics
from gyf.tasks.actions import NUM_ACTIONS, ActionSpace, joint_target_map
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import MODE_NAMES, Mode, NominalState
from gyf.tasks.observations import OBS_DIM, projected_gravity
from gyf.tasks.rewards import TERMS, RewardContext, in_goal_mode
from gyf.tasks.safety import SafetyPeaks
from gyf.tasks.scenarios import get_scenario

PRIVILEGED_DIM = 16
# With ``critic_sees_physics``: the noise-free angular velocity (3), joint velocities (12) and
# gravity (3) in the observation's units, then the drawn physics (8).
PHYSICS_PRIVILEGED_DIM = 26
DRAWN_PHYSICS_DIM = len(DRAWN_PHYSICS)  # 8
LOGGED_MODES = (Mode.REGULAR, Mode.REVERSED, Mode.STANDING)


# Training steps the evaluation's physics with the sparse constraint Jacobian (the same equations,
# faster) and a contact impedance ratio of 10 (evaluation: 100): the solver converges in fewer
# iterations, and policies trained with it score the same at 100 (docs/training.md, "Speed").
TRAINING_JACOBIAN = "sparse"
TRAINING_IMPRATIO = 10.0


def training_env(num_envs: int = 4096) -> EnvCfg:
    """The environment a task trains in by default: ``num_envs`` environments, training's contact model."""
    return EnvCfg(sim=SimCfg(num_envs=num_envs, jacobian=TRAINING_JACOBIAN, impratio=TRAINING_IMPRATIO))


@dataclass(frozen=True)
class TaskCfg:
    """Fields every task has; a task's own config subclasses this with its defaults."""

    env: EnvCfg = field(default_factory=training_env)
    episode_s: float = 4.0
    scenario: str = "train"
    action_space: ActionSpace = "half_range"
    """How actions become joint targets (tasks/actions.py); recorded in every policy file."""
    model_file: Path | None = None
    """Another Go1's MJCF to train on instead of gyf's model (``--model FILE``)."""
    critic_sees_physics: bool = False
    """The critic also sees the noise-free gyro, joint velocities and gravity and the randomized
    physics (``sim/randomization.py``'s ``drawn_physics``): ``PHYSICS_PRIVILEGED_DIM`` more inputs."""
    actor_sees_physics: bool = False
    """The actor also reads the randomized physics (``drawn_physics``, ``DRAWN_PHYSICS_DIM`` inputs after
    the history): a privileged teacher for ``gyf train distill``, not a policy a robot can run."""


@dataclass
class TaskStep:
    """obs (n, 46 h), privileged (n, 16 or 42), reward/done/time_out (n,), log: scalars for TensorBoard."""

    obs: np.ndarray
    privileged: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    time_out: np.ndarray
    log: dict[str, float]


class RLTask:
    """Base of the three low-level tasks; subclasses set the class attributes and ``target_index``."""

    num_actions = NUM_ACTIONS
    targets: tuple[NominalState, ...]
    """Nominal states the distance terms pull towards; ``target_index`` picks one per env."""
    goal_modes: tuple[Mode, ...]
    """Stable modes that count as success (bonus term, success fraction)."""

    def __init__(self, cfg: TaskCfg, scales, seed: int):
        self.cfg = cfg
        self.env = FallEnv(get_scenario(cfg.scenario, cfg.model_file), cfg.env, seed)
        self.n = cfg.env.sim.num_envs
        self.num_obs = OBS_DIM * cfg.env.obs_history_steps  # 138 with the paper's 3 steps
        self.num_privileged = PRIVILEGED_DIM + (PHYSICS_PRIVILEGED_DIM if cfg.critic_sees_physics else 0)
        self.num_actor_physics = DRAWN_PHYSICS_DIM if cfg.actor_sees_physics else 0
        self.max_episode_length = int(round(cfg.episode_s / CONTROL_DT_S))
        sim = self.env.sim
        ref, xp = sim.ref, sim.xp
        self.ref, self.xp = ref, xp  # the simulation's namespace: numpy, or torch on a resident device
        self._ones = full_ns(self.n, 1.0, ref)
        self.scales = {f.name: getattr(scales, f.name) for f in fields(scales)}
        for name in self.scales:
            if name not in TERMS:
                raise KeyError(f"no reward term named {name!r}")
        self._nominal_q = like(np.stack([t.q for t in self.targets]), ref)
        self._nominal_h = like(np.array([t.height_m for t in self.targets]), ref)
        self._nominal_g = like(np.stack([t.gravity_b for t in self.targets]), ref)
        self._to_joint_targets = joint_target_map(cfg.action_space)
        self._prev_net_force_z = zeros_like_ns((self.n, len(sim.sensed_body_ids)), ref)
        self._prev_step_acc_z = zeros_like_ns((self.n, len(sim.sensed_body_ids)), ref)
        self._fresh = full_ns(self.n, True, ref, xp.bool)
        self._prev_com = zeros_like_ns((self.n, 3), ref)
        self._goal_streak_s = zeros_like_ns(self.n, ref)
        self._safety = SafetyPeaks(self.n, ref=ref)  # the evaluation's peaks over each episode, for the logs
        self.obs = zeros_like_ns((self.n, self.num_obs), ref)
        self._last_contact_z = zeros_like_ns(self.n, ref)
        self._last_foot_z = zeros_like_ns((self.n, 4), ref)
        self.step_ground_contact_n = zeros_like_ns(self.n, ref)
        self.step_peak_base_acc = zeros_like_ns(self.n, ref)
        self.episode_step = zeros_like_ns(self.n, ref, xp.int64)

    def target_index(self) -> np.ndarray:
        """Index into ``targets`` for every env, (n,) int."""
        return zeros_like_ns(self.n, self.ref, self.xp.int64)

    def terminated(self) -> np.ndarray:
        """(n,) bool: episodes that end here without bootstrapping (a failure); none by default."""
        return zeros_like_ns(self.n, self.ref, self.xp.bool)

    # --- episode bookkeeping -----------------------------------------------------------
    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        self.obs = self.env.reset()
        self._begin(np.arange(self.n))
        # Stagger the first episodes' time-outs so that each rollout mixes every phase of an
        # episode instead of all environments ending in the same iteration.
        self.episode_step[:] = like(self.env.rng.integers(0, self.max_episode_length, size=self.n), self.ref)
        return self.obs, self.privileged()

    def _begin(self, ids: np.ndarray) -> None:
        self._fresh[ids] = True
        self._safety.reset(ids)
        self._last_contact_z[ids] = 0.0
        self._last_foot_z[ids] = 0.0
        self._goal_streak_s[ids] = 0.0
        self.episode_step[ids] = 0

    def privileged(self) -> np.ndarray:
        """Critic-only state, (n, num_privileged): base velocity, height, target, contact loads, ball;
        with ``critic_sees_physics`` also the true sensed state and the randomized physics."""
        s, env = self.env.sim, self.env
        out = zeros_like_ns((self.n, self.num_privileged), self.ref)
        out[:, 0:3] = s.qvel[:, 0:3]
        out[:, 3] = s.qpos[:, 2]
        out[:, 4] = self._nominal_g[self.target_index(), 2]  # -1 regular, +1 reversed, 0 standing
        out[:, 5] = self._last_contact_z / 100.0
        if s.has_ball:
            a, v = s.ball_qpos_adr, s.ball_qvel_adr
            present = ~env.ball_gone
            out[present, 6:9] = s.qpos[present, a : a + 3] - s.qpos[present, 0:3]
            out[present, 9:12] = s.qvel[present, v : v + 3]
        out[:, 12:16] = self._last_foot_z / 50.0
        if self.cfg.critic_sees_physics:
            p = PRIVILEGED_DIM
            out[:, p : p + 3] = s.qvel[:, 3:6]
            out[:, p + 3 : p + 15] = s.qvel[:, 6:18]
            out[:, p + 15 : p + 18] = projected_gravity(s.qpos[:, 3:7])
            out[:, p + 18 : p + 26] = drawn_physics(s)
        return out

    def actor_physics(self) -> np.ndarray:
        """The drawn physics an ``actor_sees_physics`` actor reads, (n, DRAWN_PHYSICS_DIM)."""
        return drawn_physics(self.env.sim)

    # --- stepping --------------------------------------------------------------------
    def step(self, u: np.ndarray) -> TaskStep:
        """u: (n, 12) actions in the task's action space (see ``tasks/actions.py``)."""
        env, sim = self.env, self.env.sim
        xp = self.xp
        last_action = copy(sim.last_action)
        out = env.step(PDCommand(self._to_joint_targets(u), self._ones))
        rec = out.record

        target = self.target_index()
        stable_mode = env.modes()
        body_mass = sim.body_mass[:, sim.sensed_body_ids]
        acc = rec.body_acc_w
        acc_z = kinematic_acc(acc)[..., 2]  # (n, S, B) each sensed body's vertical acceleration
        net_z = body_mass[:, None, :] * acc_z
        prev = xp.where(self._fresh[:, None], net_z[:, 0], self._prev_net_force_z)
        # The trunk's kinematic acceleration (n, S, 3), and the substep before it (n, 3): a fresh
        # episode's own first substep, so that it has no jerk (rewards and logged peaks alike).
        base_acc = kinematic_acc(rec.base_acc_w)
        prev_base_acc = self._safety.previous_acc(base_acc)
        step_acc_z = acc_z.mean(axis=1)  # (n, B): the 20 ms velocity difference
        prev_step_acc_z = xp.where(self._fresh[:, None], step_acc_z, self._prev_step_acc_z)
        com = copy(sim.subtree_com[:, sim.trunk_id])  # (n, 3): the trunk's subtree is the whole robot
        com_vel = xp.where(self._fresh[:, None], 0.0, (com - self._prev_com) / CONTROL_DT_S)
        streak = xp.where(in_goal_mode(stable_mode, self.goal_modes), self._goal_streak_s + CONTROL_DT_S, 0.0)
        ctx = RewardContext(
            q=sim.qpos[:, 7:19],
            height_m=sim.qpos[:, 2],
            gravity_b=projected_gravity(sim.qpos[:, 3:7]),
            target_q=self._nominal_q[target],
            target_height_m=self._nominal_h[target],
            target_gravity_b=self._nominal_g[target],
            contact_w=rec.contact_w,
            non_foot_body_ids=sim.non_foot_body_ids,
            foot_body_ids=sim.foot_body_ids,
            body_acc_w=acc,
            body_mass_kg=body_mass,
            prev_net_force_z=prev,
            prev_base_acc_w=prev_base_acc,
            torque=rec.torque,
            action=sim.last_action,
            last_action=last_action,
            mode=stable_mode,
            goal_modes=self.goal_modes,
            goal_streak_s=streak,
            ang_vel_b=sim.qvel[:, 3:6],
            foot_contact=env.foot_contact,
            physics_dt_s=PHYSICS_DT_S,
            foot_pos_w=sim.xpos[:, sim.foot_body_ids],
            com_w=com,
            com_vel_w=com_vel,
            step_acc_z=step_acc_z,
            prev_step_acc_z=prev_step_acc_z,
            ground_contact_w=rec.ground_contact_w,
        )
        stable = ~out.unstable  # a diverged step's records are not physics: kept out of rewards and logs
        reward = zeros_like_ns(self.n, self.ref)
        log: dict[str, float] = {}
        for name, w in self.scales.items():
            if w == 0.0:
                continue
            value = xp.where(stable, TERMS[name](ctx), 0.0)
            reward += w * value * CONTROL_DT_S
            if stable.any():
                log[f"Reward/{name}"] = float((w * value * CONTROL_DT_S)[stable].mean())
                log[f"Term/{name}"] = float(value[stable].mean())
        self._prev_net_force_z = net_z[:, -1]
        self._prev_step_acc_z = step_acc_z
        self._prev_com = com
        self._goal_streak_s = streak
        self._last_contact_z = xp.where(stable, paper_contact_force(rec.contact_w, sim.non_foot_body_ids), 0.0)
        self._last_foot_z = xp.where(stable[:, None], rec.contact_w[:, -1, sim.foot_body_ids, 2], 0.0)
        ground = ground_contact_force(rec.ground_contact_w)  # (n, S)
        self._safety.update(base_acc, ground, stable)
        self.step_ground_contact_n = ground.mean(axis=1)  # (n,) for a task's terminations
        self.step_peak_base_acc = peak_acc_magnitude(base_acc)  # (n,) m/s², likewise
        self._fresh[:] = False

        self.episode_step += 1
        ended = self.episode_step >= self.max_episode_length
        # An unstable simulation (already reset by the env) ends its episode like a time-out:
        # bootstrapped, so that blowing up the physics is never a way out of negative rewards.
        time_out = ended | out.unstable
        failed = self.terminated() & stable & ~ended
        done = time_out | failed
        if (ended & stable).any():
            ids = xp.nonzero(ended & stable)[0]
            log.update(self._episode_log(ids, stable_mode[ids], body_mass[ids, 0]))
            env.reset(ids)
        log["Episode/terminated"] = float(failed.sum())
        if failed.any():
            env.reset(xp.nonzero(failed)[0])
        if done.any():
            self._begin(xp.nonzero(done)[0])
        log["Episode/unstable_resets"] = float(out.unstable.sum())
        self.obs = env.history.flat() if done.any() else out.obs_history
        return TaskStep(self.obs, self.privileged(), reward, done, time_out, log)

    def _episode_log(self, ids: np.ndarray, modes: np.ndarray, trunk_mass: np.ndarray) -> dict[str, float]:
        modes = to_numpy(modes)
        log = {"Episode/success_fraction": float(np.isin(modes, self.goal_modes).mean())}
        for m in LOGGED_MODES:
            log[f"Episode/{MODE_NAMES[m]}_fraction"] = float((modes == m).mean())
        s = self._safety
        log["Episode/peak_contact_force_n"] = float(s.peak_contact[ids].mean())
        log["Episode/peak_base_jerk_m_s3"] = float(s.peak_jerk[ids].mean())
        log["Episode/peak_base_net_force_n"] = float((s.peak_acc[ids] * trunk_mass).mean())
        return log
