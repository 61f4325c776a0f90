"""The Guardian on onnxruntime: observation from robot state, planner state, controller choice.

Reads only a ``Manifest`` (no torch, no gyf training code) and reproduces
``gyf.controllers.guardian.Guardian`` for one robot: the fresh height passes, the
reversed-mode counter, ``update_cmd``, the argmax choice and the chosen controller's
joint targets. ``tests/test_runtime_export.py`` pins the equality on recorded rollouts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyf.runtime.manifest import Manifest, Rules

WORKING, TRANSITION, RECOVERY = 0, 1, 2


@dataclass
class RobotState:
    """One low-level state (LowState), JOINT_NAMES order.

    quat_wxyz (4,) IMU orientation; gyro_rad_s (3,) body rates; q_rad, dq_rad_s (12,);
    foot_force (4,) per foot (N in the simulation; the Go1's raw sensor units);
    tick (SDK ms counter); episode (the simulated robot's rollout number, 0 on hardware);
    received_s: time.monotonic() when it arrived; done: the simulated robot finished its rollouts.
    """

    quat_wxyz: np.ndarray
    gyro_rad_s: np.ndarray
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    foot_force: np.ndarray
    tick: int = 0
    episode: int = 0
    received_s: float = 0.0
    done: bool = False


@dataclass
class Decision:
    """One 50 Hz step of the guardian: skill chosen, command, height estimate (m), logits (3,), targets (12,) rad, gains."""

    choice: int
    cmd: int
    height_m: float
    logits: np.ndarray
    q_target: np.ndarray
    kp: float
    kd: float
    fall_over: bool


def projected_gravity(quat_wxyz: np.ndarray) -> np.ndarray:
    """(3,) unit gravity in the body frame of a (4,) quaternion, normalized first; (0, 0, -1) when level."""
    q = quat_wxyz / np.linalg.norm(quat_wxyz)
    w, u = q[0], q[1:]
    v = np.array([0.0, 0.0, -1.0])
    t = 2.0 * np.cross(u, v)
    return v - w * t + np.cross(u, t)


def observation(state: RobotState, last_action: np.ndarray, m: Manifest, contact_threshold: float) -> np.ndarray:
    """o_k (46,) float64 from a state and the last joint targets sent (12,); foot down where force > threshold."""
    lay = m.obs
    o = np.empty(lay.obs_dim)
    o[lay.part("ang_vel")] = state.gyro_rad_s * lay.scales["ang_vel"]
    o[lay.part("joint_pos")] = state.q_rad * lay.scales["joint_pos"]
    o[lay.part("joint_vel")] = state.dq_rad_s * lay.scales["joint_vel"]
    o[lay.part("gravity")] = projected_gravity(state.quat_wxyz) * lay.scales["gravity"]
    o[lay.part("foot_contact")] = (state.foot_force > contact_threshold) * lay.scales["foot_contact"]
    o[lay.part("last_action")] = last_action * lay.scales["last_action"]
    return o


def update_cmd(cmd: int, prev_skill: int, prev_height_m: float, reversed_settled: bool, r: Rules) -> int:
    """``gyf.controllers.planner_rules.update_cmd`` for one robot: 0 -> 1 after the transition controller below the low
    height, 1 -> 2 once the reversed mode has settled; never back."""
    if cmd == 0 and prev_skill == TRANSITION and prev_height_m < r.low_height_m:
        cmd = 1
    if cmd == 1 and reversed_settled:
        cmd = 2
    return cmd


def reversed_in_obs(o: np.ndarray, m: Manifest) -> bool:
    """``gyf.controllers.planner_rules.reversed_in_obs`` on o_k (46,): back down, four feet in contact, body rate low."""
    r, lay = m.rules, m.obs
    return bool(
        o[lay.part("gravity")][2] > r.reversed_gz_min
        and (o[lay.part("foot_contact")] > r.contact_on).all()
        and np.linalg.norm(o[lay.part("ang_vel")]) < r.reversed_max_ang_speed_rad_s
    )


def onnx_session(path, threads: int = 1):
    """An onnxruntime CPU session on ``threads`` threads (one core by default: the loop's budget)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


class GuardianPolicy:
    """The planner and three low-level controllers of a manifest, for one robot."""

    def __init__(self, m: Manifest):
        self.m = m
        self.planner = onnx_session(m.path(m.planner.file))
        self.controllers = [onnx_session(m.path(c.file)) if c.kind == "policy" else None for c in m.controllers]
        self._x = np.zeros((1, m.planner.input_dim), dtype=np.float32)
        self._h = np.zeros((1, m.obs.obs_dim * m.obs.history), dtype=np.float32)
        self.reset()

    def reset(self) -> None:
        """A fresh Guardian: cmd 0, the working policy as previous choice, the initial height, fresh passes due."""
        self.cmd = 0
        self.last_choice = WORKING
        self.height_m = self.m.planner.initial_height_m
        self.reversed_steps = 0
        self.fresh = True
        self.fell = False
        self.fall_over = False

    def _plan(self) -> tuple[np.ndarray, float]:
        p = self.m.planner
        x = self._x
        x[0, self._h.shape[1] :] = 0.0
        x[0, : self._h.shape[1]] = self._h[0]
        x[0, p.cmd_start + self.cmd] = 1.0
        x[0, p.prev_height] = self.height_m
        x[0, p.prev_skill_start + self.last_choice] = 1.0
        logits, height = self.planner.run(None, {"x": x})
        return logits[0], float(height[0])

    def act(self, obs_history: np.ndarray) -> Decision:
        """obs_history (138,) = [o_{k-2}, o_{k-1}, o_k] -> the step's decision (the Guardian's ``act`` for n = 1)."""
        m = self.m
        self._h[0] = obs_history
        if self.fresh:
            for _ in range(m.planner.fresh_height_passes):
                self.height_m = self._plan()[1]
            self.fresh = False
        o = obs_history[-m.obs.obs_dim :]
        self.reversed_steps = self.reversed_steps + 1 if reversed_in_obs(o, m) else 0
        self.cmd = update_cmd(
            self.cmd, self.last_choice, self.height_m, self.reversed_steps >= m.rules.settle_steps, m.rules
        )
        logits, self.height_m = self._plan()
        self.last_choice = int(np.argmax(logits))
        self.fell |= self.last_choice == TRANSITION
        self.fall_over |= self.fell and self.last_choice == RECOVERY
        session = self.controllers[self.last_choice]
        if session is None:  # a damping slot: hold the measured pose with Kp 0
            q, kp, kd = o[m.obs.part("joint_pos")].copy(), m.damping_kp, m.damping_kd
        else:
            q, kp, kd = session.run(None, {"obs_history": self._h})[0][0].astype(np.float64), m.kp, m.kd
        return Decision(self.last_choice, self.cmd, self.height_m, logits, q, kp, kd, self.fall_over)
