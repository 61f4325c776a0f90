"""The falling environment: batched sim + a scenario's starts + noise, randomization and the ball.

Reached by evaluation and (later) training through ``reset`` and ``step``; no
RL-library types appear here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from gyf.errors import ConfigError
from gyf.sim.arrays import copy, full_ns, like, to_numpy, vec_norm, zeros_like_ns
from gyf.sim.batch_sim import CONTROL_DT_S, SimCfg, StepRecord, make_sim
from gyf.sim.command import PDCommand
from gyf.sim.randomization import RandomizationCfg, apply_randomization
from gyf.tasks.kinematics import Kinematics
from gyf.tasks.modes import classify_modes, standing_conditions
from gyf.tasks.observations import (
    ANG_VEL,
    GRAVITY,
    HISTORY,
    MAX_HISTORY,
    NoiseCfg,
    ObsHistory,
    add_noise,
    foot_down,
    observation,
    projected_gravity,
)
from gyf.tasks.scenarios import Scenario

# A ball that has not touched the robot by then has missed it and is taken away.
BALL_TIMEOUT_S = 1.0


@dataclass(frozen=True)
class EnvCfg:
    """The falling environment: the batched simulation, observation noise and domain randomization.

    Evaluation, training tasks and planner data all embed this one tree (``--env.sim.impratio``,
    ``--task.env.noise.ang-vel-rad-s``)."""

    sim: SimCfg = field(default_factory=lambda: SimCfg(num_envs=256))
    noise: NoiseCfg = field(default_factory=NoiseCfg)
    randomization: RandomizationCfg = field(default_factory=RandomizationCfg)
    obs_history_steps: int = HISTORY
    """Observation steps the history keeps (the paper's 3; more for a policy trained on a longer one)."""

    def reading(self, steps: int) -> EnvCfg:
        """This config with a history long enough for a controller that reads ``steps`` steps."""
        return replace(self, obs_history_steps=max(self.obs_history_steps, steps))

    def __post_init__(self):
        if not (HISTORY <= self.obs_history_steps <= MAX_HISTORY):
            raise ConfigError(
                EnvCfg, "obs_history_steps", f"must lie in [{HISTORY}, {MAX_HISTORY}], got {self.obs_history_steps}"
            )


@dataclass
class EnvStep:
    """One control step's result.

    obs_history: (n, 46 h) observations after the step (h = ``EnvCfg.obs_history_steps``).
    record: physics-rate records of the step (see ``StepRecord``).
    active: (n,) True where the controller under test drove this step.
    unstable: (n,) True where the simulation went unstable and was reset.
    """

    obs_history: np.ndarray
    record: StepRecord
    active: np.ndarray
    unstable: np.ndarray


class FallEnv:
    def __init__(self, scenario: Scenario, cfg: EnvCfg, seed: int):
        self.scenario = scenario
        self.cfg = cfg
        self.n = cfg.sim.num_envs
        self.rng = np.random.default_rng(seed)  # starts, randomization, ball launches: drawn on the host
        self.sim = make_sim(cfg.sim, scenario.scene)
        self.kin = Kinematics(scenario.scene)
        ref, xp, n = self.sim.ref, self.sim.xp, self.n
        # Observation noise: numpy's stream on the CPU backend, a torch generator on a resident device.
        self.noise_rng = self.rng if xp is np else self._torch_generator(ref, seed)
        self.history = ObsHistory(n, ref, cfg.obs_history_steps)
        i64, flag = xp.int64, xp.bool
        self.step_count = zeros_like_ns(n, ref, i64)
        self.active = zeros_like_ns(n, ref, flag)
        self.ball_touched = zeros_like_ns(n, ref, flag)
        self.ball_gone = full_ns(n, True, ref, flag)
        self.foot_contact = zeros_like_ns((n, 4), ref, flag)
        self.initial_q_target = zeros_like_ns((n, 12), ref)
        self.ball_launch_step = zeros_like_ns(n, ref, i64)
        self.strike = full_ns(n, True, ref, flag)  # the disturbance reaches this env's start
        self.handover_step = full_ns(n, -1, ref, i64)  # when the fall started (-1: not yet)
        self._imu = zeros_like_ns((n, 6), ref)  # the gyro and gravity readings an IMU dropout holds
        self.unstable_resets = 0
        self.disturbance_step = int(round(scenario.working_s / CONTROL_DT_S))

    @staticmethod
    def _torch_generator(ref, seed: int):
        import torch

        return torch.Generator(device=ref.device).manual_seed(seed)

    @property
    def horizon_steps(self) -> int:
        return int(round((self.scenario.working_s + self.scenario.horizon_s) / CONTROL_DT_S))

    def reset(self, ids: np.ndarray | None = None) -> np.ndarray:
        """Draw fresh starts for ``ids`` (all by default); returns the (n, 46 h) history."""
        ids = np.arange(self.n) if ids is None else to_numpy(ids)  # starts are drawn on the host
        ref = self.sim.ref
        st = self.scenario.sample(self.kin, self.rng, len(ids))
        apply_randomization(self.sim, ids, self.cfg.randomization, self.rng)
        self.sim.set_state(ids, st.qpos, st.qvel, st.q_target)
        self.initial_q_target[ids] = like(st.q_target, ref)
        self.strike[ids] = True if st.strike is None else like(st.strike, ref)
        self.step_count[ids] = 0
        self.active[ids] = self.scenario.handover == "start"
        self.handover_step[ids] = 0 if self.scenario.handover == "start" else -1
        self.ball_touched[ids] = False
        self.ball_launch_step[ids] = 0
        if self.sim.has_ball:  # starts without a strike leave the ball parked
            v = self.sim.ball_qvel_adr
            self.ball_gone[ids] = like(~np.any(st.qvel[:, v : v + 3] != 0.0, axis=1), ref)
        else:
            self.ball_gone[ids] = True
        self.foot_contact[ids] = False
        obs = self._observe(ids)
        self.history.reset(ids, obs)
        return self.history.flat()

    def _observe(self, ids: np.ndarray) -> np.ndarray:
        s = self.sim
        obs = observation(s.qpos[ids, :19], s.qvel[ids, :18], self.foot_contact[ids], s.last_action[ids])
        obs = add_noise(obs, self.cfg.noise, self.noise_rng)
        drop = self.cfg.noise.imu_dropout_steps
        if drop:
            # From the step after the fall starts, for ``drop`` steps, the IMU repeats its reading then.
            since = self.step_count[ids] - self.handover_step[ids]
            frozen = (self.handover_step[ids] >= 0) & (since > 0) & (since <= drop)
            xp = self.sim.xp
            imu = xp.concat([obs[:, ANG_VEL], obs[:, GRAVITY]], axis=1)
            imu = xp.where(frozen[:, None], self._imu[ids], imu)
            self._imu[ids] = imu
            obs[:, ANG_VEL], obs[:, GRAVITY] = imu[:, :3], imu[:, 3:]
        return obs

    def step(self, cmd: PDCommand) -> EnvStep:
        xp = self.sim.xp
        rec = self.sim.step(cmd.q_target, cmd.kp_scale, cmd.kd_scale)
        was_active = copy(self.active)
        self.step_count += 1
        if self.scenario.disturbance != "none":
            due = xp.nonzero(self.step_count == self.disturbance_step)[0]
            if due.shape[0]:
                self._disturb(due)
        self.foot_contact = foot_down(rec.contact_w[:, -1, self.sim.foot_body_ids])
        if self.sim.has_ball:
            self._update_ball(rec)
        started = self.active & (self.handover_step < 0)
        self.handover_step[started] = self.step_count[started]
        unstable = rec.unstable
        if unstable.any():
            bad = xp.nonzero(unstable)[0]
            self.unstable_resets += int(bad.shape[0])
            self.reset(bad)
        obs = self._observe(self.sim._all)
        return EnvStep(self.history.push(obs), rec, was_active, unstable)

    def _disturb(self, ids: np.ndarray) -> None:
        """The scenario's disturbance after the working phase: a ball strike."""
        sc, s = self.scenario, self.sim
        ids = ids[self.strike[ids]]
        if not ids.shape[0]:
            return
        if sc.disturbance_probability < 1.0:  # drawn only then: scenarios that always strike keep their random stream
            ids = ids[like(self.rng.random(ids.shape[0]) < sc.disturbance_probability, ids)]
            if not ids.shape[0]:
                return
        s.launch_ball(ids, *sc.ball_launch(self.kin, self.rng, to_numpy(s.qpos[ids])))
        self.ball_gone[ids] = False
        self.ball_touched[ids] = False
        self.ball_launch_step[ids] = self.step_count[ids]

    def _update_ball(self, rec: StepRecord) -> None:
        """Hand over at first contact; take the ball away once it has left the robot (or missed)."""
        in_contact = (vec_norm(rec.contact_w[:, :, self.sim.ball_body_id]) > 0).any(axis=1)
        first = in_contact & ~self.ball_touched
        self.ball_touched |= in_contact
        if self.scenario.handover == "ball_contact":
            self.active |= first
        timeout = (self.step_count - self.ball_launch_step) * CONTROL_DT_S >= BALL_TIMEOUT_S
        remove = ~self.ball_gone & ((self.ball_touched & ~in_contact) | timeout)
        if remove.any():
            ids = self.sim.xp.nonzero(remove)[0]
            self.sim.park_ball(ids)
            self.ball_gone[ids] = True
            if self.scenario.handover == "ball_contact":
                self.active[ids] = True  # a ball that missed still hands over

    def _mode_state(self) -> dict[str, np.ndarray]:
        s = self.sim
        return {
            "height_m": s.qpos[:, 2],
            "gravity_b": projected_gravity(s.qpos[:, 3:7]),
            "lin_vel_w": s.qvel[:, 0:3],
            "ang_vel_b": s.qvel[:, 3:6],
            "foot_contact": self.foot_contact,
        }

    def modes(self) -> np.ndarray:
        """Current stable mode of every environment, (n,) (values of ``Mode``)."""
        return classify_modes(**self._mode_state())

    def standing_conditions(self) -> dict[str, np.ndarray]:
        """Which of the standing mode's conditions each environment meets now (``modes.standing_conditions``)."""
        return standing_conditions(**self._mode_state())
