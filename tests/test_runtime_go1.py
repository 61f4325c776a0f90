"""The Go1 bridge without a Go1: the SDK struct mapping on stand-ins, the 500 Hz stream, the missing-module error."""

import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from gyf.errors import UserError
from gyf.runtime.go1_robot import Go1Robot, fill_sdk_cmd, import_sdk, state_from_sdk
from gyf.runtime.runtime import MotorCommand


def sdk_low_state(tick=7):
    """An SDK LowState stand-in: the field names of unitree_legged_sdk's Python bindings (20 motors, 4 feet)."""
    motors = [SimpleNamespace(q=0.1 * i, dq=-0.2 * i, tauEst=0.0) for i in range(20)]
    imu = SimpleNamespace(quaternion=[0.9, 0.1, 0.2, 0.3], gyroscope=[1.0, 2.0, 3.0], accelerometer=[0.0, 0.0, 9.8])
    return SimpleNamespace(imu=imu, motorState=motors, footForce=[10, 0, 25, 3], tick=tick)


def test_sdk_state_maps_onto_the_runtime_state():
    s = state_from_sdk(sdk_low_state(), received_s=2.5)
    np.testing.assert_allclose(s.quat_wxyz, (0.9, 0.1, 0.2, 0.3))
    np.testing.assert_allclose(s.q_rad, 0.1 * np.arange(12))  # motors 0-11: FR, FL, RR, RL x hip, thigh, calf
    np.testing.assert_allclose(s.dq_rad_s, -0.2 * np.arange(12))
    np.testing.assert_array_equal(s.foot_force, (10, 0, 25, 3))
    assert (s.tick, s.received_s, s.episode) == (7, 2.5, 0)


def test_runtime_command_fills_the_sdk_command():
    low = SimpleNamespace(motorCmd=[SimpleNamespace(q=0.0, dq=0.0, Kp=0.0, Kd=0.0, tau=0.0) for _ in range(20)])
    q = np.arange(12) / 10
    fill_sdk_cmd(MotorCommand(q, np.zeros(12), np.full(12, 20.0), np.full(12, 0.5), np.zeros(12)), low)
    assert [mc.q for mc in low.motorCmd[:12]] == pytest.approx(list(q))
    assert {mc.Kp for mc in low.motorCmd[:12]} == {20.0} and {mc.Kd for mc in low.motorCmd[:12]} == {0.5}
    assert low.motorCmd[12].Kp == 0.0  # the 8 unused motor slots stay untouched


class FakeSdk:
    """robot_interface's classes as used by the low-level example, recording what is sent."""

    LeggedType = SimpleNamespace(Go1="Go1")

    def __init__(self):
        self.sent, self.protected = [], 0
        sdk = self

        class UDP:
            def __init__(self, level, local_port, ip, port):
                assert (level, local_port, ip, port) == (0xFF, 8080, "192.168.123.10", 8007)
                self.tick = 0

            def InitCmdData(self, cmd):
                pass

            def Recv(self):
                self.tick += 2

            def GetRecv(self, state):
                state.tick = self.tick // 4  # the robot's state advances slower than we poll: repeats are not fresh

            def SetSend(self, cmd):
                sdk.sent.append(cmd.motorCmd[0].q)

            def Send(self):
                pass

        class Safety:
            def __init__(self, legged):
                assert legged == "Go1"

            def PowerProtect(self, cmd, state, level):
                sdk.protected += 1

        self.UDP, self.Safety = UDP, Safety
        self.LowCmd = lambda: SimpleNamespace(
            motorCmd=[SimpleNamespace(q=0.0, dq=0.0, Kp=0.0, Kd=0.0, tau=0.0) for _ in range(20)]
        )
        self.LowState = sdk_low_state


def test_the_bridge_repeats_the_latest_targets_at_500_hz_through_power_protect():
    sdk = FakeSdk()
    robot = Go1Robot(sdk)
    try:
        time.sleep(0.05)
        assert sdk.sent == []  # nothing goes out before the runtime's first command
        robot.send(MotorCommand(np.full(12, 0.3), np.zeros(12), np.full(12, 20.0), np.full(12, 0.5), np.zeros(12)))
        time.sleep(0.2)
    finally:
        robot.close()
    assert len(sdk.sent) >= 40  # 500 Hz for 0.2 s is 100; a loaded machine may manage less
    assert set(sdk.sent) == {0.3} and sdk.protected == len(sdk.sent)
    assert robot.latest_state() is not None


def test_without_the_sdk_module_the_error_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "robot_interface", None)  # import fails
    with pytest.raises(UserError, match="unitree_legged_sdk.*PYTHONPATH"):
        import_sdk()
