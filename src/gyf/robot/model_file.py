"""Another Go1 model from an MJCF file: read it, find its parts by name, compare it with gyf's, and
simulate it in gyf's scene (``spec_from_file``, behind ``SceneCfg.model_file`` and ``--model FILE``).

Bodies and joints are found by the usual names (``FR_hip_joint`` ... ``RL_calf_joint``; the
trunk as ``trunk`` or ``base``; each leg's ``{leg}_hip``, ``{leg}_thigh``, ``{leg}_calf``
bodies as the parents of its joints), never by position in the file, so a file that orders its
legs differently reads the same. A problem is one ``ModelFileError`` line naming it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from gyf.errors import UserError
from gyf.robot import go1_constants as c
from gyf.robot.go1_model import BALL_BIT, LEGS_BIT, SENSED_BODIES, TRUNK_BIT, WORLD_BIT, SceneCfg, go1_xml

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
        raise ModelFileError(f"cannot read model file {str(path)!r}: {_one_line(e)}") from None


def _one_line(e: Exception) -> str:
    """MuJoCo's error message, its lines joined."""
    return " ".join(line.strip() for line in str(e).splitlines() if line.strip()) or "unreadable"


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
    """The joint's torque limit: its actuator's force range (a motor's control range) times its gear, else
    the joint's own; NaN if it has none."""
    motor = (mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtBias.mjBIAS_NONE)
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or model.actuator_trnid[a, 0] != joint:
            continue
        gear = abs(float(model.actuator_gear[a, 0]))
        if model.actuator_forcelimited[a]:
            return gear * float(model.actuator_forcerange[a, 1])
        if (model.actuator_gaintype[a], model.actuator_biastype[a]) == motor and model.actuator_ctrllimited[a]:
            return gear * float(model.actuator_gainprm[a, 0] * model.actuator_ctrlrange[a, 1])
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


# --- A Go1 from a file as gyf's scene (``--model FILE``) ------------------------------------------
#
# The file gives the robot: its bodies, joints, masses, inertias, joint limits, effort limits and
# collision geoms. gyf gives the rest, so that the model has the layout its sim expects (qpos[7:19]
# in JOINT_NAMES order; bodies world, trunk, then each leg's hip, thigh, calf and foot, then the
# ball): options, floor, stage, ball, light, track camera, PD actuators, sensors and their CoM
# sites, and the robot geoms' collision bit masks and contact parameters. All else in the file
# (actuators, sensors, keyframes, lights, cameras, sites, floors, tendons, contact pairs, extra
# joints, and the geoms, meshes, materials and textures only for looks) is left out.

# A robot geom's contact parameters come from gyf's "robot" default class, so that, as in gyf's
# model, the ground's friction and restitution (and their randomization) decide.
CONTACT_FIELDS = ("friction", "solmix", "condim", "priority")
FOOT_GEOM_FIELDS = ("size", "rgba", "group", "margin", "gap", "solref", "solimp")
ACTUATOR_FIELDS = ("name", "target", "trntype", "dyntype", "gaintype", "biastype", "gainprm", "biasprm",
                   "ctrlrange", "ctrllimited", "forcerange", "forcelimited", "ctrlspec")  # fmt: skip
SENSOR_FIELDS = ("name", "type", "objtype", "objname", "reftype", "refname", "intprm", "datatype", "needstage", "dim")
_SPHERE = mujoco.mjtGeom.mjGEOM_SPHERE


def _compile(spec: mujoco.MjSpec, where: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as e:
        raise ModelFileError(f"cannot read {where}: {_one_line(e)}") from None


def _drop_looks_and_extras(spec: mujoco.MjSpec, trunk: mujoco.MjsBody, base: Path) -> None:
    """Keep the trunk's subtree with its joints, collision geoms and collision assets, and the actuators
    (read for the effort limits, then dropped)."""
    for el in (*spec.sensors, *spec.keys, *spec.tendons, *spec.equalities, *spec.pairs, *spec.excludes,
               *spec.sites, *spec.cameras, *spec.lights, *spec.skins):  # fmt: skip
        spec.delete(el)
    for b in spec.worldbody.bodies:
        if b != trunk:
            spec.delete(b)
    for g in spec.geoms:
        if (g.contype == 0 and g.conaffinity == 0) or g.parent == spec.worldbody:
            spec.delete(g)  # looks only, or the file's floor
        else:
            g.material = ""  # gyf draws the robot in its geoms' colours
    for el in (*spec.materials, *spec.textures):
        spec.delete(el)
    _prune_meshes(spec)
    for mesh in spec.meshes:
        if mesh.file:  # the robot is compiled inside gyf's scene: its files must not depend on where
            mesh.file = str((base / spec.meshdir / mesh.file).resolve())


def _prune_meshes(spec: mujoco.MjSpec) -> None:
    """Drop the meshes no geom uses (an attached spec brings all its assets)."""
    used = {g.meshname for g in spec.geoms}
    for mesh in spec.meshes:
        if mesh.name not in used:
            spec.delete(mesh)


def _check_tree(model: mujoco.MjModel, p: Go1Parts, where: str) -> dict[str, int]:
    """Each leg a chain trunk -> hip -> thigh -> calf, ending in at most one foot body; returns
    {leg: its foot body id, or -1 where the foot is a geom of the calf}."""
    for i, name in enumerate(c.JOINT_NAMES):
        parent = p.trunk if i % 3 == 0 else p.bodies[i - 1]
        if model.body_parentid[p.bodies[i]] != parent or p.bodies[i] in p.bodies[:i]:
            owner = "trunk" if i % 3 == 0 else f"{c.JOINT_NAMES[i - 1]!r}"
            raise ModelFileError(f"{where}: joint {name!r} must move a child body of the {owner} body")
    children = np.bincount(model.body_parentid[1:], minlength=model.nbody)
    feet = {}
    for leg, calf in zip(c.LEG_NAMES, p.bodies[2::3]):
        below = [b for b in range(1, model.nbody) if model.body_parentid[b] == calf]
        if len(below) > 1 or (below and children[below[0]]):
            raise ModelFileError(f"{where}: {leg}'s calf holds more than one foot body")
        feet[leg] = below[0] if below else -1
    known = {p.trunk, *p.bodies, *feet.values()}
    for b in range(1, model.nbody):
        if model.body_rootid[b] == p.trunk and b not in known:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"#{b}"
            raise ModelFileError(f"{where}: body {name!r} is not a Go1 part (trunk, hip, thigh, calf, foot)")
    return feet


def _foot_geom(model: mujoco.MjModel, body: int, leg: str, where: str) -> int:
    """The foot sphere on ``body``: the geom named ``{leg}_foot``, else its sphere farthest from the body's origin."""
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body and model.geom_type[g] == _SPHERE]
    named = [g for g in geoms if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) == f"{leg}_foot"]
    if not geoms:
        raise ModelFileError(f"{where}: {leg} has no foot (a sphere geom named {leg}_foot or at the end of its calf)")
    return named[0] if named else max(geoms, key=lambda g: float(np.linalg.norm(model.geom_pos[g])))


def _rotation(quat: np.ndarray) -> np.ndarray:
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.asarray(quat, dtype=float))
    return r.reshape(3, 3)


def _shift(m: float, d: np.ndarray) -> np.ndarray:
    """(3, 3) the parallel-axis term of mass m at offset d."""
    return m * (d @ d * np.eye(3) - np.outer(d, d))


def _split_foot(mass: float, com: np.ndarray, inertia: np.ndarray, foot: np.ndarray, radius: float, where: str):
    """Split a calf's inertial (mass, com (3,), inertia (3, 3) about com) into a calf without its foot and
    a foot sphere at ``foot`` (3,), so that the two together have the file's calf inertial exactly.

    The foot takes gyf's FOOT_MASS from the calf (the URDF's foot link), halved until the calf's
    remaining inertia stays physical. Returns (calf mass, calf com (3,), calf inertia (3, 3), foot mass)."""
    m_f = c.FOOT_MASS
    for _ in range(30):
        m_c = mass - m_f
        if m_c > 0:
            com_c = (mass * com - m_f * foot) / m_c
            sphere = 0.4 * m_f * radius**2 * np.eye(3)
            i_c = inertia - sphere - _shift(m_f, foot - com) - _shift(m_c, com_c - com)
            ev = np.linalg.eigvalsh(i_c)
            if ev[0] > 0 and ev[0] + ev[1] >= ev[2]:
                return m_c, com_c, i_c, m_f
        m_f /= 2
    raise ModelFileError(f"{where}: a calf's mass and inertia leave nothing for its foot")


def _full(i: np.ndarray) -> list[float]:
    """(3, 3) -> MuJoCo's fullinertia (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)."""
    return [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]


def _freeze_inertial(body: mujoco.MjsBody, model: mujoco.MjModel, b: int) -> None:
    """The compiled inertial as an explicit one: masses stay the file's whatever its compiler settings
    or the geoms left out."""
    body.explicitinertial = True
    body.mass = model.body_mass[b]
    body.ipos = model.body_ipos[b]
    body.ialt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    body.iquat = model.body_iquat[b]
    body.inertia = model.body_inertia[b]
    body.fullinertia = [np.nan, 0, 0, 0, 0, 0]


def _robot(path: Path, robot_geom: mujoco.MjsDefault) -> tuple[mujoco.MjSpec, np.ndarray]:
    """The file's robot alone, named, with a foot body per leg, explicit inertials, gyf's bit masks and
    contact parameters on its geoms and a CoM site per sensed body; and its (12,) effort limits."""
    where = f"model file {str(path)!r}"
    if not path.is_file():
        raise ModelFileError(f"{where} not found")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as e:
        raise ModelFileError(f"cannot read {where}: {_one_line(e)}") from None
    trunk = next((b for n in TRUNK_NAMES if (b := spec.body(n)) is not None), None)
    if trunk is None:
        raise ModelFileError(f"{where} has no trunk body (named {' or '.join(TRUNK_NAMES)})")
    if trunk.parent != spec.worldbody:
        raise ModelFileError(f"{where}: the {trunk.name} body must be a child of the world body")
    spec.compiler.fusestatic = False  # gyf's feet are bodies of their own
    _drop_looks_and_extras(spec, trunk, path.parent)
    model = _compile(spec, where)
    p = find_parts(model, where)
    feet = _check_tree(model, p, where)
    limits = np.array([_effort(model, j) for j in p.joints])
    limits = np.where(np.isfinite(limits), limits, c.TORQUE_LIMITS_NM)
    for a in spec.actuators:
        spec.delete(a)

    # Compiled ids of the elements, taken before any edit (an element's id is its place in the spec).
    bodies = {b.id: b for b in spec.bodies}
    joints = {j.id: j for j in spec.joints}
    geoms = {g.id: g for g in spec.geoms}
    for j, joint in joints.items():  # extra joints weld their bodies; the trunk keeps (or gets) a free joint
        free = model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE and model.jnt_bodyid[j] == p.trunk
        if j not in p.joints and not free:
            spec.delete(joint)
    if not any(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE for j in joints if model.jnt_bodyid[j] == p.trunk):
        trunk.add_freejoint(name="root")
    trunk.name = "trunk"
    for name, b in zip(c.JOINT_NAMES, p.bodies):
        bodies[b].name = name.removesuffix("_joint")
    for b, el in bodies.items():
        if b > 0:
            _freeze_inertial(el, model, b)
    for leg, foot in feet.items():
        calf_id = p.bodies[c.JOINT_NAMES.index(f"{leg}_calf_joint")]
        if foot >= 0:  # already a body: name it and its sphere
            bodies[foot].name = f"{leg}_foot"
            geoms[_foot_geom(model, foot, leg, where)].name = f"{leg}_foot"
            continue
        g = _foot_geom(model, calf_id, leg, where)
        rot = _rotation(model.body_iquat[calf_id])
        inertia = rot @ np.diag(model.body_inertia[calf_id]) @ rot.T
        pos, radius = model.geom_pos[g].copy(), float(model.geom_size[g, 0])
        m_c, com_c, i_c, m_f = _split_foot(
            model.body_mass[calf_id], model.body_ipos[calf_id], inertia, pos, radius, where
        )
        calf = bodies[calf_id]
        calf.mass, calf.ipos, calf.inertia, calf.fullinertia = m_c, com_c, [0, 0, 0], _full(i_c)
        body = calf.add_body(name=f"{leg}_foot", pos=pos, mass=m_f, ipos=[0, 0, 0], explicitinertial=True,
                             inertia=[0.4 * m_f * radius**2] * 3)  # fmt: skip
        sphere = _fields(geoms[g], FOOT_GEOM_FIELDS)
        spec.delete(geoms[g])
        body.add_geom(name=f"{leg}_foot", type=_SPHERE, **sphere)
    for g in spec.geoms:
        legs = g.parent.name.rsplit("_", 1)[-1] in ("thigh", "calf", "foot")
        g.contype = LEGS_BIT if legs else TRUNK_BIT
        g.conaffinity = WORLD_BIT | TRUNK_BIT | LEGS_BIT | BALL_BIT if legs else WORLD_BIT | LEGS_BIT | BALL_BIT
        for f in CONTACT_FIELDS:
            setattr(g, f, getattr(robot_geom, f))
    for name in SENSED_BODIES:
        body = spec.body(name)
        body.add_site(name=f"{name}_com", pos=body.ipos)
    return spec, limits


def spec_from_file(path: Path, scene: SceneCfg) -> mujoco.MjSpec:
    """gyf's scene (``scene``: a ``SceneCfg``, its ``model_file`` aside) with the robot of the MJCF at ``path``,
    uncompiled (``go1_model.scene_spec``).

    A file that cannot be read as a Go1 is one ``ModelFileError`` line naming the problem."""
    bare = dataclasses.replace(scene, model_file=None)
    out = mujoco.MjSpec.from_string(go1_xml(bare))
    robot, limits = _robot(path, out.find_default("robot").geom)
    cam = out.camera("track")
    track = robot.body("trunk").add_camera(name="track", mode=cam.mode, pos=cam.pos)
    track.alt = cam.alt
    # gyf's actuators and sensors go with its robot when that is deleted: keep their settings.
    actuators = [_fields(a, ACTUATOR_FIELDS) for a in out.actuators]
    sensors = [_fields(s, SENSOR_FIELDS) for s in out.sensors]
    out.delete(out.body("trunk"))
    if scene.ball:  # deleted and attached again below, so that it follows the robot in the body list
        donor = mujoco.MjSpec.from_string(go1_xml(bare))
        for el in (*donor.materials, *donor.textures):
            donor.delete(el)
        out.delete(out.body("ball"))
    # Legs are attached one by one in JOINT_NAMES order, whatever the file's order.
    legs = robot.copy()
    for leg in c.LEG_NAMES:
        robot.delete(robot.body(f"{leg}_hip"))
    for g in legs.body("trunk").geoms:
        legs.delete(g)
    _prune_meshes(robot)
    _prune_meshes(legs)
    _attach(out, out.worldbody, robot.body("trunk"), "robot/")
    for leg in c.LEG_NAMES:
        _attach(out, out.body("trunk"), legs.body(f"{leg}_hip"), f"{leg}/")
    if scene.ball:
        _attach(out, out.worldbody, donor.body("ball"), "ball/")
        out.geom("ball").material = "ball"
    for a, tau in zip(actuators, limits):
        out.add_actuator(**{**a, "forcerange": [-tau, tau]})
    for s in sensors:
        out.add_sensor(**s)
    return out


def compile_file_spec(spec: mujoco.MjSpec, path: Path) -> mujoco.MjModel:
    """``spec_from_file(path, ...)`` compiled; a failure is one ``ModelFileError`` line naming the file."""
    return _compile(spec, f"model file {str(path)!r}")


def _fields(el, names: tuple[str, ...]) -> dict:
    """An element's settings by name, arrays copied (they are views into the spec)."""
    return {f: np.copy(v) if isinstance(v := getattr(el, f), np.ndarray) else v for f in names}


def _attach(spec: mujoco.MjSpec, parent: mujoco.MjsBody, body: mujoco.MjsBody, prefix: str) -> None:
    """Attach a copy of ``body``'s subtree under ``parent``, with the names it had (a prefix keeps the
    attached default classes and assets apart; the names gyf looks up lose it again)."""
    parent.add_frame().attach_body(body, prefix, "")
    for el in (*spec.bodies, *spec.joints, *spec.geoms, *spec.sites, *spec.cameras):
        if el.name.startswith(prefix):
            el.name = el.name.removeprefix(prefix)
