"""Another Go1 model from an MJCF file: read it, find its parts by name, compare it with gyf's.

Bodies and joints are found by the usual names (``FR_hip_joint`` ... ``RL_calf_joint``; the
trunk as ``trunk`` or ``base``; each leg's ``{leg}_hip``, ``{leg}_thigh``, ``{leg}_calf``
bodies as the parents of its joints), never by position in the file, so a file that orders its
legs differently reads the same. A problem is one ``ModelFileError`` line naming it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from gyf.errors import UserError
from gyf.robot import go1_constants as c

TRUNK_NAMES = ("trunk", "base")


class ModelFileError(UserError):
    """An MJCF file that cannot be read as a Go1."""


def load_mjcf(path: Path) -> mujoco.MjModel:
    """Compile the MJCF at ``path``; a missing file, bad XML or missing mesh is one line."""
    if not path.is_file():
        raise ModelFileError(f"model file {str(path)!r} not found")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else "unreadable"
        raise ModelFileError(f"cannot read model file {str(path)!r}: {first}") from None


@dataclass(frozen=True)
class Go1Parts:
    """Ids in a compiled model: trunk body, per joint (JOINT_NAMES order) its joint and its body."""

    trunk: int
    joints: np.ndarray  # (12,) joint ids
    bodies: np.ndarray  # (12,) the body each joint moves: hip, thigh, calf of FR, FL, RR, RL


def find_parts(model: mujoco.MjModel, where: str = "model") -> Go1Parts:
    """The Go1's trunk and its 12 joints by name; a missing one is a ``ModelFileError`` naming it."""
    trunk = next((mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in TRUNK_NAMES
                  if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) >= 0), -1)  # fmt: skip
    if trunk < 0:
        raise ModelFileError(f"{where} has no trunk body (named {' or '.join(TRUNK_NAMES)})")
    joints = []
    for name in c.JOINT_NAMES:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise ModelFileError(f"{where} has no joint {name!r} (a Go1 needs {', '.join(c.JOINT_NAMES)})")
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ModelFileError(f"{where}: joint {name!r} is not a hinge")
        joints.append(j)
    joints = np.array(joints)
    return Go1Parts(trunk, joints, model.jnt_bodyid[joints].copy())


def _effort(model: mujoco.MjModel, joint: int) -> float:
    """The joint's torque limit: its actuator's force range, else the joint's own; NaN if it has none."""
    for a in range(model.nu):
        if model.actuator_trnid[a, 0] == joint and model.actuator_forcelimited[a]:
            return float(model.actuator_forcerange[a, 1])
    if model.jnt_actfrclimited[joint]:
        return float(model.jnt_actfrcrange[joint, 1])
    return float("nan")


def describe(model: mujoco.MjModel, where: str = "model") -> dict[str, float]:
    """The quantities ``compare`` lists, by row name: masses (kg), diagonal inertias (kg·m²), joint
    ranges (rad), link lengths (m, joint to joint along each leg) and effort limits (N·m)."""
    p = find_parts(model, where)
    out = {"trunk mass": float(model.body_mass[p.trunk])}
    out.update({f"trunk inertia {ax}": float(v) for ax, v in zip("xyz", model.body_inertia[p.trunk])})
    for i, name in enumerate(c.JOINT_NAMES):
        link = name.removesuffix("_joint")
        b = p.bodies[i]
        out[f"{link} mass"] = float(model.body_mass[b])
        out[f"{link} inertia (max axis)"] = float(model.body_inertia[b].max())
        lo, hi = model.jnt_range[p.joints[i]]
        out[f"{link} range low"], out[f"{link} range high"] = float(lo), float(hi)
        out[f"{link} effort"] = _effort(model, p.joints[i])
    for leg in c.LEG_NAMES:
        calf = p.bodies[c.JOINT_NAMES.index(f"{leg}_calf_joint")]
        out[f"{leg} thigh length"] = float(np.linalg.norm(model.body_pos[calf]))  # thigh joint -> calf joint
        # The calf's length: to the foot body when there is one, else to the farthest calf geom's centre.
        feet = [b for b in range(model.nbody) if model.body_parentid[b] == calf]
        if feet:
            out[f"{leg} calf length"] = float(np.linalg.norm(model.body_pos[feet[0]]))
        else:
            geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == calf]
            out[f"{leg} calf length"] = max(
                (float(np.linalg.norm(model.geom_pos[g])) for g in geoms), default=float("nan")
            )
    return out


def compare(ours: mujoco.MjModel, theirs: mujoco.MjModel, where: str) -> list[tuple[str, float, float, float]]:
    """Rows (quantity, gyf's, the file's, relative change) for every quantity ``describe`` lists."""
    a, b = describe(ours, "gyf's model"), describe(theirs, where)
    rows = []
    for key, va in a.items():
        vb = b[key]
        rel = (vb - va) / abs(va) if va != 0 and np.isfinite(va) and np.isfinite(vb) else float("nan")
        rows.append((key, va, vb, rel))
    return rows
