"""The Go1 through Unitree's ``unitree_legged_sdk`` Python module (``robot_interface``), low-level UDP.

As the SDK's low-level example (``example_position.py``): ``UDP(LOWLEVEL, 8080,
"192.168.123.10", 8007)``, ``Safety(LeggedType.Go1)``. A thread runs at 500 Hz: it
receives LowState, and sends a LowCmd that repeats the latest targets between the 50 Hz
policy steps, after the SDK's ``PowerProtect``. It sends nothing before the runtime's first
command, and the runtime's commands are damping (Kp 0, Kd 0.5) until a valid state is in.

``state_from_sdk`` and ``fill_sdk_cmd`` map between the SDK's structs and the runtime's
``RobotState`` / ``MotorCommand``, the types the simulated robot's packets decode to, so
everything past them (observation, safety layer, loop) is the code the simulated robot tests.
They touch only the SDK's field names and are tested on stand-in structs (``tests/test_runtime_go1.py``).
Motor order: the SDK's ``FR_0 .. RL_2`` (hip, thigh, calf of FR, FL, RR, RL) is the runtime's.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from gyf.errors import UserError
from gyf.runtime.policy_runtime import RobotState

LOWLEVEL = 0xFF
LOCAL_PORT, ROBOT_IP, ROBOT_PORT = 8080, "192.168.123.10", 8007
COMMAND_RATE_HZ = 500.0
POWER_PROTECT_LEVEL = 1  # the SDK example's: the lowest power limit (1-10)
INSTALL = (
    "gyf deploy --robot go1 needs Unitree's Python module robot_interface: build unitree_legged_sdk v3.8 for the Go1 "
    "(github.com/unitreerobotics/unitree_legged_sdk, cmake -DPYTHON_BUILD=TRUE .. && make) and add the folder "
    "holding robot_interface*.so to PYTHONPATH"
)


def import_sdk():
    try:
        import robot_interface  # type: ignore[import-not-found]
    except ImportError:
        raise UserError(INSTALL) from None
    return robot_interface


def state_from_sdk(low, received_s: float) -> RobotState:
    """A RobotState from an SDK ``LowState`` (imu.quaternion w, x, y, z; imu.gyroscope; motorState[0:12]; footForce)."""
    motors = low.motorState
    return RobotState(
        quat_wxyz=np.array(low.imu.quaternion[:4], dtype=np.float64),
        gyro_rad_s=np.array(low.imu.gyroscope[:3], dtype=np.float64),
        q_rad=np.array([motors[i].q for i in range(12)], dtype=np.float64),
        dq_rad_s=np.array([motors[i].dq for i in range(12)], dtype=np.float64),
        foot_force=np.array(low.footForce[:4], dtype=np.float64),
        tick=int(low.tick),
        received_s=received_s,
    )


def fill_sdk_cmd(cmd, low_cmd) -> None:
    """Write a MotorCommand into an SDK ``LowCmd`` (motorCmd[i].q, dq, Kp, Kd, tau)."""
    for i in range(12):
        mc = low_cmd.motorCmd[i]
        mc.q, mc.dq, mc.Kp, mc.Kd, mc.tau = (
            float(cmd.q[i]),
            float(cmd.dq[i]),
            float(cmd.kp[i]),
            float(cmd.kd[i]),
            float(cmd.tau[i]),
        )


class Go1Robot:
    """The runtime's ``Robot`` on a Go1 (run on the robot's network, 192.168.123.x)."""

    def __init__(self, sdk=None):
        sdk = sdk or import_sdk()
        self.udp = sdk.UDP(LOWLEVEL, LOCAL_PORT, ROBOT_IP, ROBOT_PORT)
        self.safe = sdk.Safety(sdk.LeggedType.Go1)
        self.low_cmd, self.low_state = sdk.LowCmd(), sdk.LowState()
        self.udp.InitCmdData(self.low_cmd)
        self._lock = threading.Lock()
        self._latest: RobotState | None = None
        self._last_tick = -1
        self._cmd = None
        self._running = True
        self._thread = threading.Thread(target=self._stream, daemon=True)
        self._thread.start()

    def _stream(self) -> None:
        period = 1.0 / COMMAND_RATE_HZ
        t_next = time.monotonic()
        while self._running:
            self.udp.Recv()
            self.udp.GetRecv(self.low_state)
            now = time.monotonic()
            # A state whose tick did not advance is the SDK's copy of the last one, not fresh.
            if self.low_state.tick != self._last_tick:
                self._last_tick = self.low_state.tick
                s = state_from_sdk(self.low_state, now)
                with self._lock:
                    self._latest = s
            with self._lock:
                cmd = self._cmd
            if cmd is not None:
                fill_sdk_cmd(cmd, self.low_cmd)
                self.safe.PowerProtect(self.low_cmd, self.low_state, POWER_PROTECT_LEVEL)
                self.udp.SetSend(self.low_cmd)
                self.udp.Send()
            t_next += period
            time.sleep(max(0.0, t_next - time.monotonic()))

    def latest_state(self) -> RobotState | None:
        with self._lock:
            return self._latest

    def send(self, cmd) -> None:
        with self._lock:
            self._cmd = cmd

    def link_faults(self) -> tuple[int, int, int]:
        return (0, 0, 0)  # the SDK checks its own CRC and drops bad packets without counting them

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
