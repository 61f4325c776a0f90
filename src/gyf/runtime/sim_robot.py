"""A simulated Go1 in its own process: MuJoCo stepped at 200 Hz in wall-clock real time behind UDP.

``python -m gyf.runtime.sim_robot --scenario drop --rollouts N`` (``gyf deploy --robot sim``
starts it). After every 5 ms physics step it sends a LowState (``protocol.py``) to the
runtime and takes in any LowCmd that arrived. Joint PD runs in the engine like the
evaluation's (``BatchSim``): Kp and Kd of a command scale this robot's randomized gains
(Kp 20 -> its Kp, Kp 0 -> damping), torques clamped at the motor limits.

Delay: a command computed from the state of tick T acts from T + 20 ms, the evaluation's
action delay, however long the runtime and the network took (a command later than that acts
at once). Each rollout starts as the evaluation's does (the scenario's start, randomization,
observation-noise equivalents on the sensors, the ball and its removal); the robot holds the
start's pose, re-sending its first state, until the runtime's first command, then runs
``horizon`` seconds and starts the next. The metrics are the evaluation's
(``SafetyPeaks`` over the ground-contact sensors), counted from the handover until the
runtime flags the fall over. Results go to ``--out``: rollouts.csv and summary.json.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gyf.robot import go1_constants as c
from gyf.robot.go1_model import PHYSICS_DT_S, SENSED_BODIES
from gyf.runtime.policy_runtime import RobotState
from gyf.runtime.protocol import SeqFilter, decode_cmd, encode_state
from gyf.sim.arrays import vec_norm
from gyf.sim.batch_sim import ACTION_DELAY_S, CONTROL_DT_S, SUBSTEPS, BatchSim, SimCfg
from gyf.sim.physics import kinematic_acc
from gyf.sim.randomization import RandomizationCfg, apply_randomization
from gyf.tasks.fall_env import BALL_TIMEOUT_S
from gyf.tasks.kinematics import Kinematics
from gyf.tasks.observations import NoiseCfg, quat_rotate_inverse
from gyf.tasks.safety import METRIC_KEYS, SafetyPeaks
from gyf.tasks.scenarios import get_scenario

_IDS = np.zeros(1, dtype=np.int64)


@dataclass(frozen=True)
class SimRobotCfg:
    scenario: str = "drop"
    rollouts: int = 1
    seed: int = 0
    randomize: bool = True
    noise: bool = True
    port: int = 0  # where commands arrive (0: any free port, printed on stdout)
    runtime_port: int = 9100  # where states go, on 127.0.0.1
    stop_state_after_s: float | None = None  # fault injection: go silent after this long of the first rollout
    out: Path | None = None
    model_file: Path | None = None  # another Go1's MJCF to simulate instead of gyf's model


def _small_rotation(rng: np.random.Generator, half_width: float) -> np.ndarray:
    """A quaternion rotating by U(-w, w) about body x and y: gravity noise of about w per component."""
    v = np.array([rng.uniform(-half_width, half_width), rng.uniform(-half_width, half_width), 0.0])
    a = np.linalg.norm(v)
    if a == 0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.r_[math.cos(a / 2), math.sin(a / 2) * v / a]


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


class SimGo1:
    """One Go1 of a scenario stepped one 5 ms physics step at a time."""

    def __init__(self, cfg: SimRobotCfg):
        self.cfg = cfg
        self.sc = get_scenario(cfg.scenario, cfg.model_file)
        self.sim = BatchSim(SimCfg(num_envs=1, action_delay_s=0.0, nthread=1), self.sc.scene)
        self.kin = Kinematics(self.sc.scene)
        self.rng = np.random.default_rng(cfg.seed)
        self.noise = NoiseCfg(enabled=cfg.noise)
        self.horizon_steps = int(round((self.sc.working_s + self.sc.horizon_s) / CONTROL_DT_S))
        self.disturbance_step = int(round(self.sc.working_s / CONTROL_DT_S))
        self.delay_substeps = int(round(ACTION_DELAY_S / PHYSICS_DT_S))
        self.foot_ids = self.sim.foot_body_ids
        self._ctrl = np.zeros((1, 1, c.NUM_JOINTS))
        self.tick = 0  # physics steps since the process started, across rollouts (the state's tick is 5 ms each)
        self.start_tick = 0

    # --- rollout ----------------------------------------------------------------
    def reset(self) -> None:
        st = self.sc.sample(self.kin, self.rng, 1)
        apply_randomization(self.sim, _IDS, RandomizationCfg(enabled=self.cfg.randomize), self.rng)
        self.sim.set_state(_IDS, st.qpos, st.qvel, st.q_target)
        self.q_target = st.q_target[0].copy()
        self.kp_cmd = np.full(12, c.KP_DEFAULT)
        self.kd_cmd = np.full(12, c.KD_DEFAULT)
        self.pending: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        self.start_tick = self.tick
        self.step_count = 0
        self.strike = True if st.strike is None else bool(st.strike[0])
        self.active = self.sc.handover == "start"
        self.falling = True
        self.ball_touched = False
        self.ball_launch_step = 0
        v = self.sim.ball_qvel_adr if self.sim.has_ball else 0
        self.ball_gone = not (self.sim.has_ball and np.any(st.qvel[0, v : v + 3] != 0.0))
        self.unstable = False
        self.acc = SafetyPeaks(1)
        self._buf = {k: [] for k in ("acc", "body", "ball")}
        self.foot_force = np.zeros(4)
        self.acc_w = np.zeros(3)

    @property
    def done(self) -> bool:
        return self.step_count >= self.horizon_steps or self.unstable

    def command(self, state_tick: int, q, kp, kd) -> bool:
        """A command computed from the state of ``state_tick`` acts 20 ms after it; one from before this
        rollout's start is dropped (False)."""
        if state_tick < self.start_tick:
            return False
        self.pending.append((state_tick + self.delay_substeps, q, kp, kd))
        return True

    def _set_gains(self) -> None:
        # Kp/Kd of the command scale this robot's (randomized) nominal gains; BatchSim keeps them as model params.
        kp = self.sim.kp[0] * self.kp_cmd / c.KP_DEFAULT
        kd = self.sim.kd[0] * self.kd_cmd / c.KD_DEFAULT
        self.sim.set_gains(_IDS, kp[None], kd[None])

    def step(self) -> None:
        """One physics substep with the command due now; every SUBSTEPS the evaluation's per-step bookkeeping."""
        due = [p for p in self.pending if p[0] <= self.tick]
        if due:
            _, q, kp, kd = due[-1]
            self.pending = [p for p in self.pending if p[0] > self.tick]
            self.q_target = np.clip(q, c.TARGET_LOWER_RAD, c.TARGET_UPPER_RAD)
            self.kp_cmd, self.kd_cmd = np.clip(kp, 0.0, 1e3), np.clip(kd, 0.0, 1e2)
        self._set_gains()
        self._ctrl[0, 0] = self.q_target
        s = self.sim
        warn0 = s.batch.warning[0, :, 1].sum()
        out = s.batch.rollout(1, control=self._ctrl, record=("sensordata", "cfrc_ext"))
        self.tick += 1
        sensed = out["sensordata"].reshape(1, 1, 2, len(SENSED_BODIES), 3)
        b = self._buf
        b["acc"].append(sensed[:, :, 0, 0])
        self.acc_w = sensed[0, 0, 0, 0]
        b["body"].append(vec_norm(sensed[:, :, 1]))
        cf = out["cfrc_ext"][0, 0]
        self.foot_force = vec_norm(cf[self.foot_ids, 3:6])
        if s.has_ball:
            b["ball"].append(vec_norm(cf[s.ball_body_id, 3:6]) > 0)
        bad = s.batch.warning[0, :, 1].sum() > warn0 or not np.isfinite(s.qpos[0]).all()
        self.unstable |= bool(bad)
        if len(b["acc"]) == SUBSTEPS:
            self._control_step()

    def _control_step(self) -> None:
        b = self._buf
        acc = np.concatenate(b["acc"], axis=1)
        body = np.concatenate(b["body"], axis=1)
        was_active = self.active
        self.step_count += 1
        if self.sc.disturbance != "none" and self.step_count == self.disturbance_step:
            self._disturb()
        if self.sim.has_ball:
            self._update_ball(any(b["ball"]))
        self.acc.update(
            kinematic_acc(acc), body.sum(axis=-1), np.array([(was_active or self.active) and self.falling]), body
        )
        for v in b.values():
            v.clear()

    def _disturb(self) -> None:
        sc, s = self.sc, self.sim
        if not self.strike:
            return
        if sc.disturbance_probability < 1.0 and self.rng.random() >= sc.disturbance_probability:
            return
        s.launch_ball(_IDS, *sc.ball_launch(self.kin, self.rng, s.qpos[:1]))
        self.ball_gone, self.ball_touched, self.ball_launch_step = False, False, self.step_count

    def _update_ball(self, in_contact: bool) -> None:
        """``FallEnv._update_ball`` for one robot: hand over at first contact, park the ball once it left or missed."""
        first = in_contact and not self.ball_touched
        self.ball_touched |= in_contact
        if self.sc.handover == "ball_contact" and first:
            self.active = True
        timeout = (self.step_count - self.ball_launch_step) * CONTROL_DT_S >= BALL_TIMEOUT_S
        if not self.ball_gone and ((self.ball_touched and not in_contact) or timeout):
            self.sim.park_ball(_IDS)
            self.ball_gone = True
            if self.sc.handover == "ball_contact":
                self.active = True

    def state(self, tick_ms: int, episode: int) -> tuple[RobotState, np.ndarray]:
        """The sensed state (with the evaluation's observation noise on the sensors) and the body-frame accelerometer."""
        s, n, rng = self.sim, self.noise, self.rng
        qpos, qvel = s.qpos[0, :19], s.qvel[0, :18]
        quat, gyro, q, dq = qpos[3:7].copy(), qvel[3:6].copy(), qpos[7:19].copy(), qvel[6:18].copy()
        if n.enabled:
            gyro += rng.uniform(-1, 1, 3) * n.ang_vel_rad_s
            q += rng.uniform(-1, 1, 12) * n.joint_pos_rad
            dq += rng.uniform(-1, 1, 12) * n.joint_vel_rad_s
            quat = _quat_mul(quat, _small_rotation(rng, n.gravity))
        accel_b = quat_rotate_inverse(qpos[None, 3:7], self.acc_w[None])[0]
        return RobotState(quat, gyro, q, dq, self.foot_force.copy(), tick_ms, episode, done=False), accel_b

    def result(self) -> dict[str, float]:
        r = self.acc.result(self.sim.body_mass[:, self.sim.trunk_id])
        return {k: float(r[k][0]) for k in METRIC_KEYS}


def _summary(rows: list[dict], cfg: SimRobotCfg, wall_s: float, max_lag_s: float) -> dict:
    ok = [r for r in rows if not r["unstable"]]
    out: dict = {
        "controller": "gyf (deployed runtime)",
        "scenario": cfg.scenario,
        "rollouts": len(rows),
        "seed": cfg.seed,
        "model": None if cfg.model_file is None else str(cfg.model_file),  # None: gyf's model
    }
    for k in METRIC_KEYS:
        v = np.array([r[k] for r in ok])
        out[k] = {"mean": float(v.mean()) if v.size else None, "std": float(v.std()) if v.size else None}
    out["unstable"] = len(rows) - len(ok)
    out["wall_s"] = round(wall_s, 2)
    out["max_real_time_lag_s"] = round(max_lag_s, 4)
    return out


def serve(cfg: SimRobotCfg) -> dict:
    """Run ``cfg.rollouts`` rollouts in real time against whatever runtime sends commands; returns the summary."""
    robot = SimGo1(cfg)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", cfg.port))
    sock.setblocking(False)
    print(f"sim robot listening on 127.0.0.1:{sock.getsockname()[1]}", flush=True)
    dest = ("127.0.0.1", cfg.runtime_port)
    filt = SeqFilter()
    seq, rows, max_lag = 0, [], 0.0
    t_begin = time.monotonic()

    def publish(episode: int) -> None:
        nonlocal seq
        seq += 1
        st, accel = robot.state(robot.tick * 5, episode)
        try:
            sock.sendto(encode_state(seq, st, accel), dest)
        except OSError:
            pass

    def receive() -> bool:
        got = False
        while True:
            try:
                buf = sock.recv(2048)
            except (BlockingIOError, OSError):
                return got
            p = filt.accept(decode_cmd, buf)
            if p is None:
                continue
            if robot.command(p.state_tick // 5, p.q, p.kp, p.kd):
                got = True
                robot.falling = not p.fall_over

    for episode in range(cfg.rollouts):
        robot.reset()
        # Hold the start, its first state re-sent, until the runtime answers it.
        while not robot.pending:
            publish(episode)
            receive()
            time.sleep(PHYSICS_DT_S)
        t_next = time.monotonic()
        while not robot.done:
            robot.step()
            if (
                cfg.stop_state_after_s is None
                or (robot.tick - robot.start_tick) * PHYSICS_DT_S < cfg.stop_state_after_s
            ):
                publish(episode)
            receive()
            t_next += PHYSICS_DT_S
            lag = time.monotonic() - t_next
            max_lag = max(max_lag, lag)
            if lag < 0:
                time.sleep(-lag)
        rows.append({"rollout": episode, **robot.result(), "unstable": robot.unstable})
    # Tell the runtime the run is over (a few times: UDP may drop one).
    for _ in range(10):
        seq += 1
        st, _ = robot.state(robot.tick * 5, cfg.rollouts)
        st.done = True
        sock.sendto(encode_state(seq, st), dest)
        time.sleep(PHYSICS_DT_S)
    summary = _summary(rows, cfg, time.monotonic() - t_begin, max_lag)
    summary["rejected_commands"] = dict(filt.counts)
    if cfg.out is not None:
        cfg.out.mkdir(parents=True, exist_ok=True)
        with open(cfg.out / "rollouts.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["rollout", *METRIC_KEYS, "unstable"])
            w.writeheader()
            w.writerows(rows)
        (cfg.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    sock.close()
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gyf.runtime.sim_robot", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="drop")
    ap.add_argument("--rollouts", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-randomize", action="store_true")
    ap.add_argument("--no-noise", action="store_true")
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--runtime-port", type=int, default=9100)
    ap.add_argument("--stop-state-after-s", type=float, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--model", type=Path, default=None)
    a = ap.parse_args(argv)
    cfg = SimRobotCfg(
        a.scenario,
        a.rollouts,
        a.seed,
        not a.no_randomize,
        not a.no_noise,
        a.port,
        a.runtime_port,
        a.stop_state_after_s,
        a.out,
        a.model,
    )
    summary = serve(cfg)
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
