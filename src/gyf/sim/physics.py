"""Physics quantities that rewards, metrics and the planner's labels share, from a step's records.

a is the kinematic acceleration: MuJoCo's ``framelinacc`` reads a - g (an accelerometer), so
gravity is added back and free fall reads |a| = g and jerk 0.
"""

from __future__ import annotations

import numpy as np

from gyf.sim.arrays import const, vec_norm, xp_of

GRAVITY_W = np.array([0.0, 0.0, -9.81])
CODE_TRUNK_MASS_KG = 5.204  # [CODE] the nominal trunk mass of the paper's net force (facts sheet 8.2)


def kinematic_acc(framelinacc_w: np.ndarray) -> np.ndarray:
    """MuJoCo's framelinacc reads a - g (an accelerometer); return a, same shape (..., 3)."""
    return framelinacc_w + const(GRAVITY_W, framelinacc_w)


def peak_acc_magnitude(acc: np.ndarray) -> np.ndarray:
    """Peak |a| over a control step's substeps: kinematic acceleration (n, S, 3) -> (n,) m/s². The
    metrics' peak base acceleration, the ``safety_base_acc`` reward and the planner's fall rule."""
    return xp_of(acc).max(vec_norm(acc), axis=1)


def ground_contact_force(ground_contact_w: np.ndarray) -> np.ndarray:
    """Total ground contact force on the non-foot bodies: (n, S, B, 3) -> (n, S)."""
    return vec_norm(ground_contact_w).sum(axis=-1)


def jerk_magnitude(acc: np.ndarray, prev_acc: np.ndarray, dt_s: float) -> np.ndarray:
    """|da/dt| per substep by backward differences: acc (n, S, 3), prev_acc (n, 3) -> (n, S)."""
    xp = xp_of(acc)
    full = xp.concat([prev_acc[:, None], acc], axis=1)
    return vec_norm(xp.diff(full, axis=1)) / dt_s


def paper_contact_force(contact_w: np.ndarray, non_foot_body_ids: np.ndarray) -> np.ndarray:
    """The paper protocol's contact force: sum_b |F_z,b| over the non-foot bodies at the step's last
    substep, every contact counted (ground, ball, self): contact_w (n, S, nbody, 3) -> (n,)."""
    return xp_of(contact_w).abs(contact_w[:, -1, non_foot_body_ids, 2]).sum(axis=-1)
