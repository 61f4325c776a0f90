"""The paper's safety metrics, at physics rate (paper, "Metrics").

Per rollout, over the steps the controller under test drives (from the scenario's
handover to the end):

* peak contact force (N): max over substeps of the total contact force between the
  ground (floor, stage) and the robot's rigid bodies except the feet, sum over bodies
  of |F_ground,b|. The ball's own blow is not counted: the paper's safety terms are about
  "collisions between the robot's rigid components (excluding its feet) and the flat
  ground", and its ball-scenario spread (769 ± 971 N for GYF) leaves no room for a
  10 kg ball's impact, which every rollout receives;
* peak base jerk (m/s³): max |a_t - a_{t-1}| / dt of the trunk CoM acceleration;
* peak base net force (N): max |a_t| * m_trunk;
* peak base acceleration (m/s²): max |a_t|.

a_t is the kinematic acceleration (gravity removed from MuJoCo's
``framelinacc``, so free fall reads |a| = g and jerk 0).

Beside these physics-protocol peaks every evaluation also computes the paper's own Table I
protocol (``PaperProtocolPeaks``), as its official code measures it (facts sheet, 8.2): one
sample per 20 ms control step, vertical components only, every contact counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyf.sim.arrays import vec_norm

GRAVITY_W = np.array([0.0, 0.0, -9.81])
CODE_TRUNK_MASS_KG = 5.204  # [CODE] the nominal trunk mass of the paper's net force (sheet 8.2)


def kinematic_acc(framelinacc_w: np.ndarray) -> np.ndarray:
    """MuJoCo's framelinacc reads a - g (an accelerometer); return a, same shape (..., 3)."""
    return framelinacc_w + GRAVITY_W


def ground_contact_force(ground_contact_w: np.ndarray) -> np.ndarray:
    """Total ground contact force on the non-foot bodies: (n, S, B, 3) -> (n, S)."""
    return vec_norm(ground_contact_w).sum(axis=-1)


def jerk_magnitude(acc: np.ndarray, prev_acc: np.ndarray, dt_s: float) -> np.ndarray:
    """|da/dt| per substep by backward differences: acc (n, S, 3), prev_acc (n, 3) -> (n, S)."""
    full = np.concatenate([prev_acc[:, None], acc], axis=1)
    return vec_norm(np.diff(full, axis=1)) / dt_s


@dataclass
class RolloutMetrics:
    """Peaks (n,) and physics-rate series (n, T) of one batch of rollouts."""

    peak_contact_force_n: np.ndarray
    peak_base_jerk_m_s3: np.ndarray
    peak_base_net_force_n: np.ndarray
    peak_base_acc_m_s2: np.ndarray
    contact_force_series_n: np.ndarray
    torque_series_nm: np.ndarray
    peak_contact_body: np.ndarray
    """(n,) int: the body (index into the per-body contacts given) bearing the most force at the
    peak-contact substep, -1 where nothing but the feet touched."""


class MetricAccumulator:
    """Running peaks over control steps; the first substep of a rollout has no jerk."""

    def __init__(self, num_envs: int, num_steps: int, substeps: int, dt_s: float, base_mass_kg: np.ndarray):
        self.dt_s = dt_s
        self.base_mass_kg = base_mass_kg  # (n,)
        self.peak_contact = np.zeros(num_envs)
        self.peak_jerk = np.zeros(num_envs)
        self.peak_acc = np.zeros(num_envs)
        self.prev_acc: np.ndarray | None = None
        self.peak_body = np.full(num_envs, -1, dtype=np.int64)
        self.contact_series = np.zeros((num_envs, num_steps * substeps), dtype=np.float32)
        self.torque_series = np.zeros((num_envs, num_steps * substeps), dtype=np.float32)
        self.k = 0
        self.substeps = substeps

    def update(
        self,
        acc_w: np.ndarray,
        contact_n: np.ndarray,
        torque: np.ndarray,
        active: np.ndarray | None = None,
        body_contact_n: np.ndarray | None = None,
    ) -> None:
        """acc_w (n, S, 3) kinematic acceleration, contact_n (n, S) non-foot force, torque (n, S, 12).

        active (n,) bool: rollouts whose peaks this step counts towards (default all); the
        series record every step. body_contact_n (n, S, B): the same force per body, to record
        which body bears the peak.
        """
        acc_mag = vec_norm(acc_w)
        if self.prev_acc is None:
            jerk = jerk_magnitude(acc_w[:, 1:], acc_w[:, 0], self.dt_s)
        else:
            jerk = jerk_magnitude(acc_w, self.prev_acc, self.dt_s)
        self.prev_acc = acc_w[:, -1]
        if active is None:
            active = np.ones(len(acc_w), dtype=bool)
        self.peak_jerk = np.where(active, np.maximum(self.peak_jerk, jerk.max(axis=1)), self.peak_jerk)
        self.peak_acc = np.where(active, np.maximum(self.peak_acc, acc_mag.max(axis=1)), self.peak_acc)
        step_peak = contact_n.max(axis=1)
        if body_contact_n is not None:
            at = contact_n.argmax(axis=1)
            top = body_contact_n[np.arange(len(at)), at].argmax(axis=1)
            self.peak_body = np.where(active & (step_peak > self.peak_contact), top, self.peak_body)
        self.peak_contact = np.where(active, np.maximum(self.peak_contact, step_peak), self.peak_contact)
        s = slice(self.k * self.substeps, (self.k + 1) * self.substeps)
        self.contact_series[:, s] = contact_n
        self.torque_series[:, s] = vec_norm(torque)
        self.k += 1

    def result(self) -> RolloutMetrics:
        return RolloutMetrics(
            peak_contact_force_n=self.peak_contact.copy(),
            peak_base_jerk_m_s3=self.peak_jerk.copy(),
            peak_base_net_force_n=self.peak_acc * self.base_mass_kg,
            peak_base_acc_m_s2=self.peak_acc.copy(),
            contact_force_series_n=self.contact_series,
            torque_series_nm=self.torque_series,
            peak_contact_body=self.peak_body.copy(),
        )


def paper_contact_force(contact_w: np.ndarray, non_foot_body_ids: np.ndarray) -> np.ndarray:
    """The paper protocol's contact force: sum_b |F_z,b| over the non-foot bodies at the step's last
    substep, every contact counted (ground, ball, self): contact_w (n, S, nbody, 3) -> (n,)."""
    return np.abs(contact_w[:, -1, non_foot_body_ids, 2]).sum(axis=-1)


class PaperProtocolPeaks:
    """Running peaks of the paper's Table I protocol, one sample per control step.

    a_k = (v_k - v_{k-1}) / dt and j_k = (a_k - a_{k-1}) / dt are backward differences of the
    trunk's world vertical velocity at dt = 20 ms; v_0 is the start state's, so a exists from the
    first step and j from the second. Net force = 5.204 kg x |a_z|; contact force from
    ``paper_contact_force``.
    """

    def __init__(self, vel_z0: np.ndarray, dt_s: float):
        self.dt_s = dt_s
        n = len(vel_z0)
        self.prev_v = vel_z0.astype(np.float64).copy()  # (n,)
        self.prev_a: np.ndarray | None = None
        self.peak_contact = np.zeros(n)
        self.peak_jerk = np.zeros(n)
        self.peak_acc = np.zeros(n)

    def update(self, vel_z: np.ndarray, contact_n: np.ndarray, active: np.ndarray) -> None:
        """vel_z (n,) trunk world vertical velocity after the step, contact_n (n,), active (n,) bool."""
        a = (vel_z - self.prev_v) / self.dt_s
        j = np.zeros_like(a) if self.prev_a is None else (a - self.prev_a) / self.dt_s
        self.prev_v, self.prev_a = vel_z.astype(np.float64).copy(), a
        self.peak_acc = np.where(active, np.maximum(self.peak_acc, np.abs(a)), self.peak_acc)
        self.peak_jerk = np.where(active, np.maximum(self.peak_jerk, np.abs(j)), self.peak_jerk)
        self.peak_contact = np.where(active, np.maximum(self.peak_contact, contact_n), self.peak_contact)

    def result(self) -> dict[str, np.ndarray]:
        """Peaks (n,) under the metric keys of the physics protocol."""
        return {
            "peak_contact_force_n": self.peak_contact.copy(),
            "peak_base_jerk_m_s3": self.peak_jerk.copy(),
            "peak_base_net_force_n": CODE_TRUNK_MASS_KG * self.peak_acc,
            "peak_base_acc_m_s2": self.peak_acc.copy(),
        }
