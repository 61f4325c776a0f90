"""The Go1 MJCF and its scene (floor, optional 0.4 m stage, optional 10 kg ball).

The XML is generated from ``go1_constants`` so that the constants module is the
single source of every number. ``gyf model --out go1.xml`` writes it to a file.

Collision filtering (contype / conaffinity bit masks, a pair collides when
either side's contype meets the other's conaffinity):

* bit 1 ``world``: floor and stage;
* bit 2 ``trunk``: trunk and hip cylinders;
* bit 4 ``legs``: thighs, calves and feet (legs collide with each other and
  with the trunk, so that tangled legs are physical);
* bit 8 ``ball``.
MuJoCo already drops parent-child pairs (hip-trunk, thigh-hip, ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco

from gyf.errors import ConfigError
from gyf.robot import go1_constants as c

WORLD_BIT, TRUNK_BIT, LEGS_BIT, BALL_BIT = 1, 2, 4, 8

STAGE_HEIGHT_M = 0.4
STAGE_HALF_SIZE_M = 2.0  # the stage is a 4 m x 4 m block whose edge lies on x = 0
BALL_MASS_KG = 10.0
BALL_RADIUS_M = 0.10
CODE_BALL_RADIUS_M = 0.17  # [CODE] the official code's ball (sheet 1.7)
# Where an unused ball waits: far above and away, gravity-compensated, never in contact.
BALL_PARK_POS = (30.0, 30.0, 10.0)
PHYSICS_DT_S = 0.005
# Ratio of frictional to normal constraint impedance (elliptic cones): 100 makes friction
# nearly hard, so feet and bodies do not creep under load.
IMPRATIO = 100.0
ROBOT_GEOM_FRICTION = 0.2  # contacts take the larger friction: the ground's decides


@dataclass(frozen=True)
class SceneCfg:
    """What the scene holds besides the robot and the floor."""

    stage: bool = False
    ball: bool = False
    ball_radius_m: float = BALL_RADIUS_M
    ball_mass_kg: float = BALL_MASS_KG
    stage_height_m: float = STAGE_HEIGHT_M
    floor_slope_deg: float = 0.0
    """The floor tilted about the world y axis through the origin (downhill towards +x)."""
    model_file: Path | None = None
    """Another Go1's MJCF to simulate instead of gyf's (``robot/model_file.py`` says what it takes from it)."""

    def __post_init__(self):
        for name in ("ball_radius_m", "ball_mass_kg", "stage_height_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(SceneCfg, name, f"must be a positive number, got {v}")
        if not 0.0 <= self.floor_slope_deg < 45.0:
            raise ConfigError(SceneCfg, "floor_slope_deg", f"must lie in [0, 45) degrees, got {self.floor_slope_deg}")

    @property
    def floor_normal(self) -> tuple[float, float, float]:
        """The floor's upward unit normal, world frame."""
        a = math.radians(self.floor_slope_deg)
        return (math.sin(a), 0.0, math.cos(a))


def _vec(v) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _mirror(v, y_sign: float) -> tuple[float, float, float]:
    """Right-side vector -> this leg's (y flipped for left legs)."""
    return (v[0], v[1] * (-y_sign), v[2])


def _leg_xml(leg: str) -> str:
    sx, sy = c.leg_sign(leg)
    rng = [c.HIP_RANGE_RAD, c.THIGH_RANGE_RAD, c.CALF_RANGE_RAD]
    arm = c.ARMATURE_KGM2
    hip_pos = (sx * c.HIP_OFFSET_X, sy * c.HIP_OFFSET_Y, 0.0)
    thigh_pos = (0.0, sy * c.THIGH_OFFSET_Y, 0.0)
    hip_com = (c.HIP_COM[0] * sx, -c.HIP_COM[1] * sy, c.HIP_COM[2])
    thigh_com = _mirror(c.THIGH_COM, sy)
    leg_geom = f'contype="{LEGS_BIT}" conaffinity="{WORLD_BIT | TRUNK_BIT | LEGS_BIT | BALL_BIT}"'
    return f"""
      <body name="{leg}_hip" pos="{_vec(hip_pos)}">
        <inertial pos="{_vec(hip_com)}" mass="{c.HIP_MASS}" diaginertia="{_vec(c.HIP_INERTIA)}"/>
        <site name="{leg}_hip_com" pos="{_vec(hip_com)}"/>
        <joint name="{leg}_hip_joint" axis="1 0 0" range="{_vec(rng[0])}" armature="{arm[0]:.6g}"/>
        <geom name="{leg}_hip_geom" type="cylinder" size="{c.HIP_CYLINDER_RADIUS} {c.HIP_CYLINDER_HALF_LENGTH}"
              pos="0 {sy * 0.02:.4g} 0" zaxis="0 1 0" class="robot"
              contype="{TRUNK_BIT}" conaffinity="{WORLD_BIT | LEGS_BIT | BALL_BIT}"/>
        <body name="{leg}_thigh" pos="{_vec(thigh_pos)}">
          <inertial pos="{_vec(thigh_com)}" mass="{c.THIGH_MASS}" diaginertia="{_vec(c.THIGH_INERTIA)}"/>
          <site name="{leg}_thigh_com" pos="{_vec(thigh_com)}"/>
          <joint name="{leg}_thigh_joint" axis="0 1 0" range="{_vec(rng[1])}" armature="{arm[1]:.6g}"/>
          <geom name="{leg}_thigh_geom" type="capsule" size="{c.THIGH_CAPSULE_RADIUS}"
                fromto="0 0 -0.03 0 0 {-c.THIGH_LENGTH + 0.03:.4g}" class="robot" {leg_geom}/>
          <body name="{leg}_calf" pos="0 0 {-c.THIGH_LENGTH}">
            <inertial pos="{_vec(c.CALF_COM)}" mass="{c.CALF_MASS}" diaginertia="{_vec(c.CALF_INERTIA)}"/>
            <site name="{leg}_calf_com" pos="{_vec(c.CALF_COM)}"/>
            <joint name="{leg}_calf_joint" axis="0 1 0" range="{_vec(rng[2])}" armature="{arm[2]:.6g}"/>
            <geom name="{leg}_calf_geom" type="capsule" size="{c.CALF_CAPSULE_RADIUS}"
                  fromto="0 0 -0.02 0 0 {-c.CALF_LENGTH + 0.03:.4g}" class="robot" {leg_geom}/>
            <body name="{leg}_foot" pos="0 0 {-c.CALF_LENGTH}">
              <inertial pos="0 0 0" mass="{c.FOOT_MASS}" diaginertia="{_vec(c.FOOT_INERTIA)}"/>
              <geom name="{leg}_foot" type="sphere" size="{c.FOOT_RADIUS}" class="robot" {leg_geom}/>
            </body>
          </body>
        </body>
      </body>"""


def _actuators_xml() -> str:
    lines = []
    # The control range is the PD target range, wider than the joint's (c.TARGET_MARGIN_RAD).
    for name, lo, hi, tau in zip(c.JOINT_NAMES, c.TARGET_LOWER_RAD, c.TARGET_UPPER_RAD, c.TORQUE_LIMITS_NM):
        lines.append(
            f'    <position name="{name[:-6]}" joint="{name}" kp="{c.KP_DEFAULT}" kv="{c.KD_DEFAULT}"'
            f' ctrlrange="{lo:.4g} {hi:.4g}" forcerange="{-tau} {tau}"/>'
        )
    return "\n".join(lines)


# The non-foot bodies, in sensordata order: trunk first, then each leg's hip, thigh and calf.
# Each has a CoM accelerometer (the safety rewards need every non-foot body's net force) and,
# after all accelerometers, a sensor of its contact force with the ground (floor and stage: the
# world body's geoms), which the contact-force metric uses: the ball and self-contacts are not
# ground impacts.
SENSED_BODIES = ("trunk",) + tuple(f"{leg}_{part}" for leg in c.LEG_NAMES for part in ("hip", "thigh", "calf"))


def _sensors_xml() -> str:
    acc = [f'    <framelinacc name="{b}_linacc" objtype="site" objname="{b}_com"/>' for b in SENSED_BODIES]
    ground = [
        f'    <contact name="{b}_ground" body1="{b}" body2="world" num="1" reduce="netforce" data="force"/>'
        for b in SENSED_BODIES
    ]
    return "\n".join(acc + ground)


def go1_xml(scene: SceneCfg = SceneCfg()) -> str:
    """The full MJCF (robot + scene) as a string."""
    world_geom = f'contype="{WORLD_BIT}" conaffinity="{TRUNK_BIT | LEGS_BIT | BALL_BIT}"'
    slope = f' euler="0 {math.radians(scene.floor_slope_deg):.6g} 0"' if scene.floor_slope_deg else ""
    stage = ""
    if scene.stage:
        h, s = scene.stage_height_m / 2, STAGE_HALF_SIZE_M
        stage = f'    <geom name="stage" type="box" size="{s} {s} {h}" pos="{-s} 0 {h}" material="stage" {world_geom}/>'
    ball = ""
    if scene.ball:
        ball = f"""    <body name="ball" pos="{_vec(BALL_PARK_POS)}" gravcomp="1">
      <freejoint name="ball_free"/>
      <geom name="ball" type="sphere" size="{scene.ball_radius_m:g}" mass="{scene.ball_mass_kg:g}" material="ball" solmix="0"
            contype="{BALL_BIT}" conaffinity="{WORLD_BIT | TRUNK_BIT | LEGS_BIT}"/>
    </body>"""
    legs = "".join(_leg_xml(leg) for leg in c.LEG_NAMES)
    return f"""<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{PHYSICS_DT_S}" integrator="implicitfast" cone="elliptic" impratio="{IMPRATIO:g}"/>
  <visual><global offwidth="1280" offheight="720"/></visual>
  <default>
    <default class="robot">
      <geom friction="{ROBOT_GEOM_FRICTION}" solmix="0" rgba="0.25 0.25 0.28 1"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.7 0.72 0.75" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
    <material name="stage" rgba="0.55 0.45 0.35 1"/>
    <material name="ball" rgba="0.85 0.2 0.15 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid"{slope} {world_geom}/>
{stage}
    <body name="trunk" pos="0 0 0.4">
      <freejoint name="root"/>
      <inertial pos="{_vec(c.TRUNK_COM)}" mass="{c.TRUNK_MASS}" diaginertia="{_vec(c.TRUNK_INERTIA)}"/>
      <geom name="trunk_geom" type="box" size="{_vec([s / 2 for s in c.TRUNK_BOX_SIZE])}" class="robot"
            contype="{TRUNK_BIT}" conaffinity="{WORLD_BIT | LEGS_BIT | BALL_BIT}"/>
      <site name="trunk_com" pos="{_vec(c.TRUNK_COM)}"/>
      <camera name="track" mode="trackcom" pos="1.2 -1.6 0.7" xyaxes="0.8 0.6 0 -0.25 0.33 0.91"/>{legs}
    </body>
{ball}
  </worldbody>
  <actuator>
{_actuators_xml()}
  </actuator>
  <sensor>
{_sensors_xml()}
  </sensor>
</mujoco>
"""


def scene_spec(scene: SceneCfg = SceneCfg()) -> mujoco.MjSpec:
    """The Go1 scene uncompiled, with the robot of ``scene.model_file`` where one is given: a backend
    edits it before compiling (``mjx_sim`` drops the contact sensors), whichever robot it holds."""
    if scene.model_file is not None:
        from gyf.robot.model_file import spec_from_file  # it builds on this module

        return spec_from_file(scene.model_file, scene)
    return mujoco.MjSpec.from_string(go1_xml(scene))


def build_model(scene: SceneCfg = SceneCfg()) -> mujoco.MjModel:
    """Compile the Go1 scene (``scene_spec``); a model file's that does not compile is one line."""
    spec = scene_spec(scene)
    if scene.model_file is None:
        return spec.compile()
    from gyf.robot.model_file import compile_file_spec

    return compile_file_spec(spec, scene.model_file)
