"""The paper's safety metrics as running peaks: one accumulator for evaluation, training logs and the sim robot.

Two protocols, computed from the same steps:

* **physics protocol** (``SafetyPeaks``, ours: what the robot feels), at physics rate, 3-D:
  peak contact force = max over substeps of sum_b |F_ground,b| over the non-foot bodies (ground
  contacts only: the ball's blow and self-contacts are not impacts with the ground); peak base
  jerk = max |a_t - a_{t-1}| / dt of the trunk CoM's kinematic acceleration; peak base net force
  = max |a_t| x m_trunk; peak base acceleration = max |a_t|;
* **paper protocol** (``PaperProtocolPeaks``): the paper's Table I as its official code measures it
  (facts sheet, 8.2): one sample per 20 ms control step, vertical components only, every contact
  counted.

``docs/simulation.md`` ("Metrics") defines both with their sources.
"""

from __future__ import annotations

import numpy as np

from gyf.robot.go1_model import PHYSICS_DT_S
from gyf.sim.arrays import copy, device_of, xp_of, zeros_like_ns
from gyf.sim.physics import CODE_TRUNK_MASS_KG, jerk_magnitude, peak_acc_magnitude

METRIC_KEYS = ("peak_contact_force_n", "peak_base_jerk_m_s3", "peak_base_net_force_n", "peak_base_acc_m_s2")


class SafetyPeaks:
    """Per-environment running peaks of the physics protocol over control steps.

    A fresh environment's first substep has no jerk (its predecessor is itself); ``reset`` makes
    environments fresh and zeroes their peaks. ``peak_body`` (n,) is the body (an index into the
    per-body contacts given) that bore the most force at the peak-contact substep, -1 while only
    the feet have touched.
    """

    def __init__(self, num_envs: int, dt_s: float = PHYSICS_DT_S, ref=None):
        """ref: an array whose namespace, float dtype and device the peaks take (default numpy float64)."""
        ref = np.zeros(0) if ref is None else ref
        xp = xp_of(ref)
        self.dt_s = dt_s
        self.peak_contact = zeros_like_ns(num_envs, ref)
        self.peak_jerk = zeros_like_ns(num_envs, ref)
        self.peak_acc = zeros_like_ns(num_envs, ref)
        self.peak_body = xp.full(num_envs, -1, dtype=xp.int64, device=device_of(ref))
        self._prev_acc = zeros_like_ns((num_envs, 3), ref)
        self._fresh = xp.ones(num_envs, dtype=xp.bool, device=device_of(ref))

    def reset(self, ids: np.ndarray) -> None:
        self.peak_contact[ids] = 0.0
        self.peak_jerk[ids] = 0.0
        self.peak_acc[ids] = 0.0
        self.peak_body[ids] = -1
        self._fresh[ids] = True

    def previous_acc(self, acc_w: np.ndarray) -> np.ndarray:
        """(n, 3) the acceleration before this step's first substep: its own for a fresh environment."""
        return xp_of(acc_w).where(self._fresh[:, None], acc_w[:, 0], self._prev_acc)

    def update(
        self,
        acc_w: np.ndarray,
        contact_n: np.ndarray,
        active: np.ndarray | None = None,
        body_contact_n: np.ndarray | None = None,
    ) -> None:
        """acc_w (n, S, 3) trunk kinematic acceleration, contact_n (n, S) non-foot ground force.

        active (n,) bool: environments whose peaks this step counts towards (default all); the
        jerk's predecessor advances for every environment. body_contact_n (n, S, B): the same
        force per body, to record which body bears the peak.
        """
        xp = xp_of(acc_w)
        jerk = xp.max(jerk_magnitude(acc_w, self.previous_acc(acc_w), self.dt_s), axis=1)
        self._prev_acc = copy(acc_w[:, -1])
        self._fresh[:] = False
        if active is None:
            active = xp.ones(acc_w.shape[0], dtype=xp.bool, device=device_of(acc_w))
        self.peak_jerk = xp.where(active, xp.maximum(self.peak_jerk, jerk), self.peak_jerk)
        self.peak_acc = xp.where(active, xp.maximum(self.peak_acc, peak_acc_magnitude(acc_w)), self.peak_acc)
        step_peak = xp.max(contact_n, axis=1)
        if body_contact_n is not None:
            at = xp.argmax(contact_n, axis=1)
            top = xp.argmax(body_contact_n[xp.arange(at.shape[0], device=device_of(at)), at], axis=1)
            self.peak_body = xp.where(active & (step_peak > self.peak_contact), top, self.peak_body)
        self.peak_contact = xp.where(active, xp.maximum(self.peak_contact, step_peak), self.peak_contact)

    def result(self, trunk_mass_kg: np.ndarray) -> dict[str, np.ndarray]:
        """Peaks (n,) by metric key; net force with each environment's trunk mass (n,)."""
        return {
            "peak_contact_force_n": copy(self.peak_contact),
            "peak_base_jerk_m_s3": copy(self.peak_jerk),
            "peak_base_net_force_n": self.peak_acc * trunk_mass_kg,
            "peak_base_acc_m_s2": copy(self.peak_acc),
        }


class PaperProtocolPeaks:
    """Running peaks of the paper's Table I protocol, one sample per control step.

    a_k = (v_k - v_{k-1}) / dt and j_k = (a_k - a_{k-1}) / dt are backward differences of the
    trunk's world vertical velocity at dt = 20 ms; v_0 is the start state's, so a exists from the
    first step and j from the second. Net force = 5.204 kg x |a_z|; the contact force is
    ``sim.physics.paper_contact_force``.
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
        """Peaks (n,) by metric key."""
        return {
            "peak_contact_force_n": self.peak_contact.copy(),
            "peak_base_jerk_m_s3": self.peak_jerk.copy(),
            "peak_base_net_force_n": CODE_TRUNK_MASS_KG * self.peak_acc,
            "peak_base_acc_m_s2": self.peak_acc.copy(),
        }
