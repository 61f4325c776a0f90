"""Unitree Go1 physical facts, each with its source.

Every number the MJCF builder (``go1_model.py``) uses lives here. Sources:

* [URDF]  Unitree ``go1_description`` URDF (link masses, CoM offsets, inertias,
  joint origins, joint limits, foot radius).
* [SPEC]  Unitree Go1 motor specification as mirrored in the URDF ``<limit>``
  tags: effort 23.7 / 23.7 / 35.55 N·m and velocity 30.1 / 30.1 / 20.06 rad/s.
* [ROTOR] Go1 rotor inertia 1.11842e-4 kg·m² and gearing 6:1 (hip, thigh),
  9:1 (knee), as used by mjlab's ``go1_constants.py``; reflected inertia
  (armature) = rotor inertia × gear².
* [PAPER] Wang et al., "Guardians as You Fall": PD gains Kp = 20, Kd = 0.5,
  50 Hz control, 20 ms action delay.

Where the URDF gives a full inertia tensor we keep its diagonal (the
off-diagonal terms are two orders of magnitude smaller). The calf inertia is a
thin-rod approximation of the calf mass over its length.
"""

from __future__ import annotations

import numpy as np

# --- Legs, joints and actuators -------------------------------------------------
LEG_NAMES = ("FR", "FL", "RR", "RL")  # legged_gym / Unitree order
JOINT_KINDS = ("hip", "thigh", "calf")
JOINT_NAMES = tuple(f"{leg}_{kind}_joint" for leg in LEG_NAMES for kind in JOINT_KINDS)
FOOT_NAMES = tuple(f"{leg}_foot" for leg in LEG_NAMES)
NUM_JOINTS = 12

# [URDF] joint ranges (rad): hip, thigh, calf.
HIP_RANGE_RAD = (-0.863, 0.863)
THIGH_RANGE_RAD = (-0.686, 4.501)
CALF_RANGE_RAD = (-2.818, -0.888)
# [SPEC] torque (N·m) and speed (rad/s) limits: hip, thigh, calf.
TORQUE_LIMIT_NM = (23.7, 23.7, 35.55)
SPEED_LIMIT_RAD_S = (30.1, 30.1, 20.06)
# [ROTOR] armature = 1.11842e-4 kg·m² × gear²  (gear 6 for hip/thigh, 9 for knee).
ROTOR_INERTIA_KGM2 = 1.11842e-4
GEAR_RATIO = (6.0, 6.0, 9.0)
ARMATURE_KGM2 = tuple(ROTOR_INERTIA_KGM2 * g**2 for g in GEAR_RATIO)

# [PAPER] PD gains of the joint controller.
KP_DEFAULT = 20.0
KD_DEFAULT = 0.5

# --- Geometry (m) ---------------------------------------------------------------
# [URDF] hip joint origins relative to the trunk origin: (±0.1881, ±0.04675, 0).
HIP_OFFSET_X = 0.1881
HIP_OFFSET_Y = 0.04675
THIGH_OFFSET_Y = 0.08  # [URDF] thigh joint 0.08 m outboard of the hip joint
THIGH_LENGTH = 0.213  # [URDF] thigh joint -> calf joint
CALF_LENGTH = 0.213  # [URDF] calf joint -> foot centre
FOOT_RADIUS = 0.02  # [URDF] foot collision sphere
# [URDF] trunk collision box (full extents) 0.3762 x 0.0935 x 0.114.
TRUNK_BOX_SIZE = (0.3762, 0.0935, 0.114)
HIP_CYLINDER_RADIUS = 0.046  # [URDF] hip collision cylinder
HIP_CYLINDER_HALF_LENGTH = 0.02
THIGH_CAPSULE_RADIUS = 0.0245  # ~ half of the URDF thigh box depth
CALF_CAPSULE_RADIUS = 0.013

# --- Masses (kg), CoM (m) and inertias (kg·m²) ----------------------------------
# Right-side values; the builder mirrors y for left legs.
TRUNK_MASS = 5.204  # [URDF]
TRUNK_COM = (0.0223, 0.002, -0.0005)  # [URDF]
TRUNK_INERTIA = (0.0168128557, 0.063009565, 0.0716547275)  # [URDF] diagonal
HIP_MASS = 0.680  # [URDF]
HIP_COM = (-0.005657, -0.008752, 0.000102)  # [URDF] FR_hip
HIP_INERTIA = (0.000469246, 0.00080749, 0.000552929)  # [URDF] diagonal
THIGH_MASS = 1.009  # [URDF]
THIGH_COM = (-0.003342, 0.018054, -0.033451)  # [URDF] FR_thigh (y towards the body)
THIGH_INERTIA = (0.004431760, 0.004485740, 0.000740312)  # [URDF] diagonal
# [URDF] calf 0.136 kg plus the fixed foot link 0.06 kg: "calf with foot" ~0.196 kg.
CALF_MASS = 0.136
CALF_COM = (0.0, 0.0, -0.1065)  # rod centre
CALF_INERTIA = (
    CALF_MASS * CALF_LENGTH**2 / 12.0,
    CALF_MASS * CALF_LENGTH**2 / 12.0,
    0.5 * CALF_MASS * CALF_CAPSULE_RADIUS**2,
)
FOOT_MASS = 0.06  # [URDF] FR_foot link
FOOT_INERTIA = (0.4 * FOOT_MASS * FOOT_RADIUS**2,) * 3  # solid sphere

TOTAL_MASS = TRUNK_MASS + 4 * (HIP_MASS + THIGH_MASS + CALF_MASS + FOOT_MASS)

# --- Per-joint arrays in JOINT_NAMES order --------------------------------------
JOINT_LOWER_RAD = np.array([HIP_RANGE_RAD[0], THIGH_RANGE_RAD[0], CALF_RANGE_RAD[0]] * 4)
JOINT_UPPER_RAD = np.array([HIP_RANGE_RAD[1], THIGH_RANGE_RAD[1], CALF_RANGE_RAD[1]] * 4)
TORQUE_LIMITS_NM = np.array(TORQUE_LIMIT_NM * 4)
SPEED_LIMITS_RAD_S = np.array(SPEED_LIMIT_RAD_S * 4)
# PD targets may lie this far outside the joint range (the official code does not clip them;
# sheet 2.6-2.7). Past about (tau_max + Kd |q_dot|) / Kp ~ 2 rad beyond the joint the torque is
# saturated anyway, so the bound only keeps a runaway command finite.
TARGET_MARGIN_RAD = np.pi
TARGET_LOWER_RAD = JOINT_LOWER_RAD - TARGET_MARGIN_RAD
TARGET_UPPER_RAD = JOINT_UPPER_RAD + TARGET_MARGIN_RAD


def leg_sign(leg: str) -> tuple[float, float]:
    """(x sign, y sign) of a leg's hip relative to the trunk: FR -> (+1, -1)."""
    return (1.0 if leg[0] == "F" else -1.0, -1.0 if leg[1] == "R" else 1.0)
