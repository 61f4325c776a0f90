"""LowCmd/LowState packets, the UDP link, and the simulated Go1 behind it: bad packets never become commands."""

import dataclasses
import socket
import struct
import threading
import time
import zlib

import numpy as np
import pytest

from gyf.runtime.deploy import deploy_sim
from gyf.runtime.manifest import load_manifest
from gyf.runtime.protocol import (
    CMD_SIZE,
    STATE_SIZE,
    SeqFilter,
    UdpRobot,
    decode_cmd,
    decode_state,
    encode_cmd,
    encode_state,
)
from gyf.runtime.runlog import FAULT_CODE, read_log
from gyf.runtime.runtime import RuntimeCfg, run
from model_file_support import bare_robot, scale_masses, write
from runtime_support import exported, standing_state

# The link tests run two processes (or a sender thread) in real time. A loaded 2-core CI machine can
# stall either for a few tens of ms, and these tests are not about that: they tolerate 100 ms of stale
# state. The stale fault itself is tested at the default 40 ms (the silent-robot test below).
LINK_CFG = RuntimeCfg(inference_deadline_s=0.5, stale_periods=5.0)


@pytest.fixture(scope="module")
def m():
    return load_manifest(exported()[0])


def test_packets_have_the_documented_sizes_and_round_trip(m):
    assert (CMD_SIZE, STATE_SIZE) == (260, 224)
    q = np.linspace(-1, 1, 12)
    p = decode_cmd(encode_cmd(7, 1234, q, q * 0, np.full(12, 20.0), np.full(12, 0.5), q * 2, fall_over=True))
    assert (p.seq, p.state_tick, p.fall_over) == (7, 1234, True)
    np.testing.assert_allclose(p.q, q, atol=1e-7)
    np.testing.assert_array_equal(p.kp, 20.0)
    s = standing_state(m, tick=40)
    s.episode, s.gyro_rad_s = 3, np.array([0.1, -0.2, 0.3])
    got = decode_state(encode_state(9, s, accel_b=np.array([0.0, 0.0, 9.81])), received_s=5.0)
    assert (got.seq, got.state.tick, got.state.episode, got.state.received_s, got.state.done) == (9, 40, 3, 5.0, False)
    np.testing.assert_allclose(got.state.gyro_rad_s, s.gyro_rad_s, atol=1e-7)
    np.testing.assert_allclose(got.state.q_rad, s.q_rad, atol=1e-6)
    np.testing.assert_allclose(got.accel_b, (0, 0, 9.81), atol=1e-6)
    # The layout is what the protocol doc says: seq at byte 8, tick at 12, the CRC over everything before it.
    raw = encode_state(9, s)
    assert struct.unpack_from("<II", raw, 8) == (9, 40)
    assert struct.unpack_from("<I", raw, 220)[0] == zlib.crc32(raw[:220])


def bad_packets(m):
    good = encode_state(100, standing_state(m))
    flipped = bytearray(good)
    flipped[60] ^= 0x40  # a joint angle's bits, CRC left alone
    wrong_version = bytearray(good)
    wrong_version[4] = 2
    return {
        "malformed": [good[:100], good + b"\0", b"", bytes(wrong_version)],
        "checksum": [bytes(flipped)],
        "out_of_order": [encode_state(50, standing_state(m))],  # after seq 100
    }


def test_every_bad_packet_is_rejected_and_counted(m):
    f = SeqFilter()
    assert f.accept(decode_state, encode_state(100, standing_state(m))) is not None
    for kind, packets in bad_packets(m).items():
        for p in packets:
            assert f.accept(decode_state, p) is None, kind
    assert f.totals() == (4, 1, 1)
    assert f.accept(decode_state, encode_state(100, standing_state(m))) is None  # a repeat is out of order too


class StateSender:
    """Sends good states at 200 Hz to a UdpRobot, bad ones in between (payloads that would be wild joint angles)."""

    def __init__(self, m, port, stop_after_s=None, bad_every=5):
        self.m, self.port, self.stop_after_s, self.bad_every = m, port, stop_after_s, bad_every
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.good_ticks = set()
        self.running = True
        self.thread = threading.Thread(target=self.loop, daemon=True)

    def loop(self):
        seq, t0 = 1000, time.monotonic()
        while self.running and (self.stop_after_s is None or time.monotonic() - t0 < self.stop_after_s):
            seq += 1
            s = standing_state(self.m, tick=seq)
            self.sock.sendto(encode_state(seq, s), ("127.0.0.1", self.port))
            self.good_ticks.add(seq)
            if seq % self.bad_every == 0:
                wild = standing_state(self.m, tick=10**6 + seq)
                wild.q_rad[:] = 100.0
                raw = bytearray(encode_state(seq + 1, wild))
                raw[-1] ^= 1
                for p in (bytes(raw), bytes(raw[:50]), encode_state(seq - 3, wild)):
                    self.sock.sendto(p, ("127.0.0.1", self.port))
            time.sleep(0.005)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.running = False
        self.thread.join()
        self.sock.close()


def test_bad_packets_on_the_link_never_become_commands_and_are_logged(m, tmp_path):
    robot = UdpRobot(0, ("127.0.0.1", 9))
    try:
        with StateSender(m, robot.port) as sender:
            sent = []
            robot.send = lambda cmd: sent.append(cmd)
            r = run(robot, m, dataclasses.replace(LINK_CFG, duration_s=0.4), tmp_path / "run.gyflog")
    finally:
        robot.close()
    assert r.ok, r.message
    assert all(c.state_tick in sender.good_ticks for c in sent)  # every command from a good state
    assert all((c.kp == 20.0).all() for c in sent[1:])  # and none of them damping: the wild packets never counted
    last = read_log(tmp_path / "run.gyflog").steps[-1]
    malformed, checksums, order = int(last["bad_packets"]), int(last["bad_checksums"]), int(last["out_of_order"])
    assert malformed >= 5 and checksums >= 5 and order >= 5
    assert (malformed, checksums, order) == robot.link_faults()


def test_the_simulated_robot_runs_a_rollout_in_real_time(tmp_path):
    root = exported()[0]
    t0 = time.monotonic()
    r = deploy_sim(root, "drop", 1, 0, tmp_path / "run.gyflog", tmp_path, LINK_CFG, randomize=False)
    wall = time.monotonic() - t0
    assert r.result.fault == "none" and r.sim_returncode == 0, r.result.message
    steps = read_log(tmp_path / "run.gyflog").steps
    assert 140 <= len(steps) <= 160  # 3 s at 50 Hz
    assert wall >= 3.0  # real time: the sim never runs ahead of the clock
    assert r.summary["rollouts"] == 1 and r.summary["unstable"] == 0
    assert 100.0 < r.summary["peak_contact_force_n"]["mean"] < 5000.0
    assert 1 in set(steps["choice"])  # the guardian handed the drop to the transition controller
    assert (steps["state_age_s"] < 0.02).mean() > 0.95  # fresh 200 Hz state nearly every step
    assert (tmp_path / "rollouts.csv").is_file() and (tmp_path / "summary.json").is_file()


def test_the_simulated_robot_runs_the_robot_of_a_model_file(tmp_path):
    path = write(tmp_path, scale_masses(bare_robot(), 1.1))
    r = deploy_sim(exported()[0], "drop", 1, 0, None, tmp_path, LINK_CFG, model_file=path)
    assert r.result.fault == "none" and r.sim_returncode == 0, r.result.message
    assert r.summary["model"] == str(path) and r.summary["rollouts"] == 1 and r.summary["unstable"] == 0


def test_a_simulated_robot_that_goes_silent_is_caught_and_fails_the_run(tmp_path):
    r = deploy_sim(
        exported()[0],
        "drop",
        1,
        0,
        tmp_path / "run.gyflog",
        None,
        RuntimeCfg(inference_deadline_s=0.5, fault_hold_s=0.1),
        stop_state_after_s=0.5,
    )
    assert r.result.fault == "stale_state" and not r.result.ok and "stale" in r.result.message
    steps = read_log(tmp_path / "run.gyflog").steps
    first = int(np.flatnonzero(steps["fault"] == FAULT_CODE["stale_state"])[0])
    # The last fresh state's age when damping came: stale past 40 ms, caught within the next 20 ms step.
    assert 0.040 < steps["state_age_s"][first] <= 0.060 + 0.02
    assert (steps["kp"][first:] == 0.0).all() and (steps["kp"][1:first] == 20.0).all()
