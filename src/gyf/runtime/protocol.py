"""The binary LowCmd / LowState packets between the runtime and a robot over UDP, and the runtime's UDP link.

Both mirror the Go1 SDK's structs for the 12 leg motors (FR, FL, RR, RL x hip, thigh, calf),
little-endian, with a sequence number and a CRC-32 (zlib) of every byte before it.

LowCmd, 260 bytes, runtime -> robot::

    0    4  magic  b"GYFC"
    4    2  u16    version (1)
    6    2  u16    flags: bit 0 fall over (the simulated robot's metrics stop; hardware ignores it)
    8    4  u32    seq, +1 per packet
    12   4  u32    state_tick: tick of the LowState the command was computed from
    16 240  f32    12 x (q rad, dq rad/s, Kp N·m/rad, Kd N·m·s/rad, tau N·m)
    256  4  u32    CRC-32 of bytes 0-255

LowState, 224 bytes, robot -> runtime::

    0    4  magic  b"GYFS"
    4    2  u16    version (1)
    6    2  u16    flags: bit 0 done (the simulated robot ran its last rollout)
    8    4  u32    seq, +1 per packet
    12   4  u32    tick, ms (the SDK's tick)
    16   4  u32    episode: rollout number of the simulated robot (0 on hardware)
    20  16  f32    IMU quaternion w, x, y, z
    36  12  f32    IMU gyroscope, body frame, rad/s
    48  12  f32    IMU accelerometer, body frame, m/s²
    60 144  f32    12 x (q rad, dq rad/s, tauEst N·m)
    204 16  f32    foot force FR, FL, RR, RL (N in the simulation)
    220  4  u32    CRC-32 of bytes 0-219

A receiver drops, and counts, every packet that is too short or long, has the wrong magic or
version (malformed), a wrong CRC, or a seq not above the last accepted one (out of order).
"""

from __future__ import annotations

import socket
import struct
import threading
import time
import zlib
from dataclasses import dataclass

import numpy as np

from gyf.runtime.policy_runtime import RobotState

VERSION = 1
CMD_MAGIC, STATE_MAGIC = b"GYFC", b"GYFS"
_CMD_HEAD = struct.Struct("<4sHHII")
_CMD_BODY = struct.Struct("<60f")
_STATE_HEAD = struct.Struct("<4sHHIII")
_STATE_BODY = struct.Struct("<50f")
_CRC = struct.Struct("<I")
CMD_SIZE = _CMD_HEAD.size + _CMD_BODY.size + _CRC.size  # 260
STATE_SIZE = _STATE_HEAD.size + _STATE_BODY.size + _CRC.size  # 224
FLAG_FALL_OVER = 1
FLAG_DONE = 1


@dataclass
class CmdPacket:
    """A decoded LowCmd: (12,) arrays q, dq, kp, kd, tau."""

    seq: int
    state_tick: int
    fall_over: bool
    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau: np.ndarray


@dataclass
class StatePacket:
    """A decoded LowState; accel_b (3,) and tau_est (12,) besides what the runtime uses."""

    seq: int
    state: RobotState
    accel_b: np.ndarray
    tau_est: np.ndarray


def _seal(body: bytes) -> bytes:
    return body + _CRC.pack(zlib.crc32(body))


def encode_cmd(seq: int, state_tick: int, q, dq, kp, kd, tau, fall_over: bool = False) -> bytes:
    motors = np.stack([q, dq, kp, kd, tau], axis=1).astype(np.float32).reshape(-1)
    head = _CMD_HEAD.pack(
        CMD_MAGIC, VERSION, FLAG_FALL_OVER if fall_over else 0, seq & 0xFFFFFFFF, state_tick & 0xFFFFFFFF
    )
    return _seal(head + _CMD_BODY.pack(*motors))


def encode_state(seq: int, s: RobotState, accel_b=np.zeros(3), tau_est=np.zeros(12)) -> bytes:
    motors = np.stack([s.q_rad, s.dq_rad_s, tau_est], axis=1).reshape(-1)
    body = np.concatenate([s.quat_wxyz, s.gyro_rad_s, accel_b, motors, s.foot_force]).astype(np.float32)
    head = _STATE_HEAD.pack(
        STATE_MAGIC, VERSION, FLAG_DONE if s.done else 0, seq & 0xFFFFFFFF, s.tick & 0xFFFFFFFF, s.episode & 0xFFFFFFFF
    )
    return _seal(head + _STATE_BODY.pack(*body))


class PacketError(Exception):
    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind  # "malformed", "checksum" or "out_of_order"


def _open(buf: bytes, size: int, magic: bytes) -> bytes:
    if len(buf) != size:
        raise PacketError("malformed", f"packet of {len(buf)} bytes, expected {size}")
    if buf[:4] != magic or struct.unpack_from("<H", buf, 4)[0] != VERSION:
        raise PacketError("malformed", "wrong magic or protocol version")
    if zlib.crc32(buf[:-4]) != _CRC.unpack_from(buf, size - 4)[0]:
        raise PacketError("checksum", "CRC-32 mismatch")
    return buf[:-4]


def decode_cmd(buf: bytes) -> CmdPacket:
    body = _open(buf, CMD_SIZE, CMD_MAGIC)
    _, _, flags, seq, tick = _CMD_HEAD.unpack_from(body)
    m = np.array(_CMD_BODY.unpack_from(body, _CMD_HEAD.size), dtype=np.float64).reshape(12, 5)
    return CmdPacket(seq, tick, bool(flags & FLAG_FALL_OVER), *(m[:, i].copy() for i in range(5)))


def decode_state(buf: bytes, received_s: float = 0.0) -> StatePacket:
    body = _open(buf, STATE_SIZE, STATE_MAGIC)
    _, _, flags, seq, tick, episode = _STATE_HEAD.unpack_from(body)
    v = np.array(_STATE_BODY.unpack_from(body, _STATE_HEAD.size), dtype=np.float64)
    motors = v[10:46].reshape(12, 3)
    s = RobotState(
        v[0:4],
        v[4:7],
        motors[:, 0].copy(),
        motors[:, 1].copy(),
        v[46:50],
        tick,
        episode,
        received_s,
        bool(flags & FLAG_DONE),
    )
    return StatePacket(seq, s, v[7:10], motors[:, 2].copy())


class SeqFilter:
    """Counts rejected packets by kind and accepts a packet only if its seq is above the last accepted."""

    def __init__(self):
        self.last_seq = -1
        self.counts = {"malformed": 0, "checksum": 0, "out_of_order": 0}

    def accept(self, decode, buf: bytes, *args):
        """The decoded packet, or None (counted) for a bad one."""
        try:
            p = decode(buf, *args)
        except PacketError as e:
            self.counts[e.kind] += 1
            return None
        if p.seq <= self.last_seq:
            self.counts["out_of_order"] += 1
            return None
        self.last_seq = p.seq
        return p

    def totals(self) -> tuple[int, int, int]:
        c = self.counts
        return c["malformed"], c["checksum"], c["out_of_order"]


class UdpRobot:
    """The runtime's end of a UDP robot link (``Robot`` interface): a thread receives LowState into ``latest_state``."""

    def __init__(self, listen_port: int, robot_addr: tuple[str, int], host: str = "127.0.0.1"):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, listen_port))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.robot_addr = robot_addr
        self.filter = SeqFilter()
        self._latest: RobotState | None = None
        self._lock = threading.Lock()
        self._seq = 0
        self._running = True
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        while self._running:
            try:
                buf = self.sock.recv(2048)
            except (TimeoutError, OSError):
                continue
            p = self.filter.accept(decode_state, buf, time.monotonic())
            if p is not None:
                with self._lock:
                    self._latest = p.state

    def latest_state(self) -> RobotState | None:
        with self._lock:
            return self._latest

    def send(self, cmd) -> None:
        self._seq += 1
        pkt = encode_cmd(self._seq, cmd.state_tick, cmd.q, cmd.dq, cmd.kp, cmd.kd, cmd.tau, cmd.fall_over)
        try:
            self.sock.sendto(pkt, self.robot_addr)
        except OSError:
            pass  # nobody listening yet: the watchdog sees the missing state, not the lost command

    def link_faults(self) -> tuple[int, int, int]:
        return self.filter.totals()

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self.sock.close()
