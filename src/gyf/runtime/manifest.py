"""The deployment manifest: everything the runtime needs besides the four ONNX files.

``gyf export --guardian --out DIR`` writes ``DIR/manifest.json`` beside ``planner.onnx``,
``working.onnx``, ``transition.onnx`` and ``recovery.onnx``. The manifest holds the
observation layout and scales, the action mapping of each controller (already inside its
graph; recorded so a reader can check it), the nominal poses, Kp/Kd, the limits the robot
accepts, the planner's input layout and command rules with their thresholds, and each file's
sha256. The runtime reads only this module, numpy and onnxruntime: no torch, no gyf
training code (``gyf.runtime.guardian_export`` builds the manifest from those).

A loaded manifest is checked: format and version, every file present with its hash.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gyf.errors import UserError
from gyf.files import sha256_file

MANIFEST_FORMAT = "gyf-guardian"
# Raised whenever a field changes meaning; the runtime refuses other versions.
MANIFEST_VERSION = 1
MANIFEST_NAME = "manifest.json"
SKILLS = ("working", "transition", "recovery")


class ManifestError(UserError):
    """A deployment folder the runtime must not run: wrong version, missing or altered file."""


@dataclass(frozen=True)
class ObsLayout:
    """Slices of o_k (46,) as [start, stop) pairs, the history length and the foot-contact threshold."""

    obs_dim: int
    history: int
    ang_vel: tuple[int, int]
    joint_pos: tuple[int, int]
    joint_vel: tuple[int, int]
    gravity: tuple[int, int]
    foot_contact: tuple[int, int]
    last_action: tuple[int, int]
    scales: dict[str, float]  # per part, multiplied into o_k (1.0 everywhere today)
    foot_contact_threshold_n: float

    def part(self, name: str) -> slice:
        a, b = getattr(self, name)
        return slice(a, b)


@dataclass(frozen=True)
class PlannerSpec:
    """planner.onnx: x (1, input_dim) -> logits (1, 3), height_m (1,); x = [history, cmd 1-hot, h_prev, skill 1-hot]."""

    file: str
    sha256: str
    input_dim: int
    cmd_start: int
    prev_height: int
    prev_skill_start: int
    initial_height_m: float
    fresh_height_passes: int


@dataclass(frozen=True)
class Rules:
    """``gyf.controllers.planner_rules``: update_cmd's height threshold, SETTLE_STEPS and reversed_in_obs's tests."""

    low_height_m: float
    settle_steps: int
    reversed_gz_min: float
    reversed_max_ang_speed_rad_s: float
    contact_on: float  # an observed contact value above this counts as a foot down


@dataclass(frozen=True)
class ControllerSpec:
    """One low-level slot: ``policy`` (an ONNX file obs history (1, 138) -> targets (1, 12) rad) or ``damping``."""

    skill: str
    name: str
    kind: str
    file: str | None
    sha256: str | None
    action_space: str | None


@dataclass(frozen=True)
class Limits:
    """(12,) each, JOINT_NAMES order: what the robot accepts and what counts as a sane observation."""

    target_lower_rad: np.ndarray
    target_upper_rad: np.ndarray
    joint_lower_rad: np.ndarray
    joint_upper_rad: np.ndarray
    torque_limit_nm: np.ndarray
    speed_limit_rad_s: np.ndarray
    # Observations past these are sensor faults, not falls (a fall's impact stays well inside).
    obs_joint_margin_rad: float
    obs_max_ang_vel_rad_s: float
    obs_max_joint_vel_rad_s: float
    quat_norm_tolerance: float
    height_range_m: tuple[float, float]  # a planner height estimate outside this is a faulty output


@dataclass(frozen=True)
class Manifest:
    root: Path
    version: int
    gyf_version: str
    guardian: str
    control_dt_s: float
    action_delay_s: float
    joint_names: tuple[str, ...]
    kp: float
    kd: float
    damping_kp: float
    damping_kd: float
    obs: ObsLayout
    planner: PlannerSpec
    rules: Rules
    controllers: tuple[ControllerSpec, ...]
    limits: Limits
    nominal_q_rad: dict[str, np.ndarray]
    action_maps: dict[str, dict[str, list[float]]]

    def path(self, file: str) -> Path:
        return self.root / file


def write_manifest(root: Path, data: dict) -> Path:
    """``data`` (the JSON tree ``guardian_export`` builds) as ``root/manifest.json``, format and version added."""
    out = root / MANIFEST_NAME
    out.write_text(json.dumps({"format": MANIFEST_FORMAT, "version": MANIFEST_VERSION, **data}, indent=1) + "\n")
    return out


def _arr(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def load_manifest(root: Path) -> Manifest:
    """The manifest of deployment folder ``root``; every file's hash is checked (``ManifestError`` otherwise)."""
    path = root / MANIFEST_NAME
    if not path.is_file():
        raise ManifestError(f"{str(path)!r} not found (write one with: gyf export --guardian --out {root})")
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ManifestError(f"malformed manifest {str(path)!r}: {e}") from None
    if not isinstance(d, dict) or d.get("format") != MANIFEST_FORMAT:
        raise ManifestError(f"{str(path)!r} is not a gyf guardian manifest")
    if d.get("version") != MANIFEST_VERSION:
        raise ManifestError(
            f"manifest {str(path)!r} is version {d.get('version')!r}, this runtime reads version {MANIFEST_VERSION}: "
            "export it again with this gyf (gyf export --guardian)"
        )
    try:
        o, p, r, lim = d["observation"], d["planner"], d["rules"], d["limits"]
        m = Manifest(
            root=root,
            version=d["version"],
            gyf_version=d["gyf_version"],
            guardian=d["guardian"],
            control_dt_s=float(d["control_dt_s"]),
            action_delay_s=float(d["action_delay_s"]),
            joint_names=tuple(d["joint_names"]),
            kp=float(d["pd"]["kp"]),
            kd=float(d["pd"]["kd"]),
            damping_kp=float(d["pd"]["damping_kp"]),
            damping_kd=float(d["pd"]["damping_kd"]),
            obs=ObsLayout(
                obs_dim=o["obs_dim"],
                history=o["history"],
                scales=dict(o["scales"]),
                foot_contact_threshold_n=float(o["foot_contact_threshold_n"]),
                **{
                    k: tuple(o["layout"][k])
                    for k in ("ang_vel", "joint_pos", "joint_vel", "gravity", "foot_contact", "last_action")
                },
            ),
            planner=PlannerSpec(**p),
            rules=Rules(**r),
            controllers=tuple(ControllerSpec(**c) for c in d["controllers"]),
            limits=Limits(
                **{
                    k: _arr(lim[k])
                    for k in (
                        "target_lower_rad",
                        "target_upper_rad",
                        "joint_lower_rad",
                        "joint_upper_rad",
                        "torque_limit_nm",
                        "speed_limit_rad_s",
                    )
                },
                obs_joint_margin_rad=float(lim["obs_joint_margin_rad"]),
                obs_max_ang_vel_rad_s=float(lim["obs_max_ang_vel_rad_s"]),
                obs_max_joint_vel_rad_s=float(lim["obs_max_joint_vel_rad_s"]),
                quat_norm_tolerance=float(lim["quat_norm_tolerance"]),
                height_range_m=tuple(lim["height_range_m"]),
            ),
            nominal_q_rad={k: _arr(v) for k, v in d["nominal_q_rad"].items()},
            action_maps=d["action_maps"],
        )
    except (KeyError, TypeError) as e:
        raise ManifestError(f"manifest {str(path)!r} lacks or misnames field {e}") from None
    if tuple(c.skill for c in m.controllers) != SKILLS:
        raise ManifestError(f"manifest {str(path)!r} must list the controllers {', '.join(SKILLS)} in that order")
    files = [(m.planner.file, m.planner.sha256)] + [(c.file, c.sha256) for c in m.controllers if c.kind == "policy"]
    for file, digest in files:
        f = root / file
        if not f.is_file():
            raise ManifestError(f"{str(f)!r} listed in the manifest is missing")
        got = sha256_file(f)
        if got != digest:
            raise ManifestError(
                f"{str(f)!r} has sha256 {got[:12]}…, the manifest expects {digest[:12]}…: not the exported file"
            )
    return m
