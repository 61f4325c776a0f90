"""``gyf export --guardian``: a Guardian as four ONNX files and a manifest, each checked against torch.

planner.onnx: x (n, 145) -> skill logits (n, 3), CoM height estimate (n,) m, the normalization
buffers inside. working/transition/recovery.onnx: obs history (n, 138) -> joint targets (n, 12)
rad (``JointTargetPolicy``: normalizer, MLP and the file's action space). A slot the Guardian
fills with damping gets no file; the manifest says ``damping``.

The check runs the torch Guardian on a short batch of rollouts of a scenario, records every
observation history and planner input it saw, and compares the ONNX outputs with torch's on
them: the inputs the deployed networks will meet, not samples around the normalizer.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

import gyf
from gyf.controllers import planner_rules as rules
from gyf.controllers.guardian import FRESH_HEIGHT_PASSES
from gyf.controllers.planner import CMD, PLANNER_INPUT_DIM, PREV_HEIGHT, PREV_SIGMA, load_planner
from gyf.controllers.policy import load_actor, policy_action_space
from gyf.controllers.registry import GUARDIANS, LEARNED, make_controller
from gyf.errors import UserError
from gyf.files import sha256_file
from gyf.policy_store import shipped_policy_path
from gyf.robot import go1_constants as c
from gyf.runtime.export import JointTargetPolicy, to_onnx
from gyf.runtime.manifest import SKILLS, write_manifest
from gyf.sim.batch_sim import ACTION_DELAY_S, CONTROL_DT_S, SimCfg
from gyf.tasks import observations as ob
from gyf.tasks.actions import ACTION_DEFAULT_RAD, ACTION_SCALE_RAD, Q_AVG_RAD
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import NOMINAL, ModeThresholds

# Observation sanity bounds of the safety layer: far past anything a fall produces in the
# simulation (impacts reach ~20 rad/s body rate and ~40 rad/s joint speed), so only a sensor
# fault or a broken packet trips them.
OBS_JOINT_MARGIN_RAD = 0.5
OBS_MAX_ANG_VEL_RAD_S = 100.0
OBS_MAX_JOINT_VEL_RAD_S = 100.0
QUAT_NORM_TOLERANCE = 0.1
HEIGHT_RANGE_M = (-0.5, 1.5)


@dataclass(frozen=True)
class Check:
    """One file's agreement with torch on the recorded inputs."""

    file: str
    samples: int
    max_abs_diff: float  # rad for controllers; logits and metres for the planner
    choice_agreement: float | None = None  # planner only: share of equal argmax


@dataclass(frozen=True)
class Recording:
    """What the torch Guardian saw and did over T steps of n rollouts.

    obs_history: (T, n, 138); planner_x: (P, 145) every planner input (fresh passes included);
    choice: (T, n) int; cmd: (T, n) int; height_m: (T, n); q_target: (T, n, 12) rad; kp_scale: (T, n).
    """

    obs_history: np.ndarray
    planner_x: np.ndarray
    choice: np.ndarray
    cmd: np.ndarray
    height_m: np.ndarray
    q_target: np.ndarray
    kp_scale: np.ndarray


def record_guardian(
    guardian: str,
    scenario: str,
    num_envs: int,
    steps: int,
    seed: int,
    policies: Mapping[str, Path] | None = None,
    noise: bool = True,
) -> Recording:
    """Step ``FallEnv`` with the torch Guardian ``guardian`` and record its inputs and outputs (one thread)."""
    g = make_controller(guardian, num_envs, policies=policies)
    xs: list[np.ndarray] = []
    planner = g.planner

    def spy(x: np.ndarray):
        xs.append(x.copy())
        return planner(x)

    g.planner = spy
    env = FallEnv(
        _scenario(scenario), EnvCfg(sim=SimCfg(num_envs=num_envs, nthread=1), noise=ob.NoiseCfg(enabled=noise)), seed
    )
    obs = env.reset()
    rec: dict[str, list] = {k: [] for k in ("obs_history", "choice", "cmd", "height_m", "q_target", "kp_scale")}
    for _ in range(steps):
        cmd = g.act(obs)
        for k, v in (
            ("obs_history", obs),
            ("choice", g.last_choice),
            ("cmd", g.cmd),
            ("height_m", g.height_est_m),
            ("q_target", cmd.q_target),
            ("kp_scale", cmd.kp_scale),
        ):
            rec[k].append(np.array(v, copy=True))
        obs = env.step(cmd).obs_history
    return Recording(planner_x=np.concatenate(xs), **{k: np.stack(v) for k, v in rec.items()})


def _scenario(name: str):
    from gyf.tasks.scenarios import SCENARIOS

    if name not in SCENARIOS:
        raise UserError(f"unknown scenario {name!r} (choose from {', '.join(SCENARIOS)})")
    return SCENARIOS[name]


class _PlannerGraph(torch.nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, x):
        return self.net(x)


def _session(path: Path):
    import onnxruntime as ort

    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])


def _sl(s: slice) -> list[int]:
    return [s.start, s.stop]


def manifest_data(guardian: str, controllers: list[dict], planner_file: str, planner_sha: str) -> dict:
    """The manifest's JSON tree (``load_manifest`` reads it back); every constant from its gyf source."""
    th = ModeThresholds()
    return {
        "gyf_version": gyf.__version__,
        "guardian": guardian,
        "control_dt_s": CONTROL_DT_S,
        "action_delay_s": ACTION_DELAY_S,  # [PAPER] what the policies were trained and evaluated under
        "joint_names": list(c.JOINT_NAMES),
        "pd": {"kp": c.KP_DEFAULT, "kd": c.KD_DEFAULT, "damping_kp": 0.0, "damping_kd": c.KD_DEFAULT},
        "observation": {
            "obs_dim": ob.OBS_DIM,
            "history": ob.HISTORY,
            "layout": {
                "ang_vel": _sl(ob.ANG_VEL),
                "joint_pos": _sl(ob.JOINT_POS),
                "joint_vel": _sl(ob.JOINT_VEL),
                "gravity": _sl(ob.GRAVITY),
                "foot_contact": _sl(ob.FOOT_CONTACT),
                "last_action": _sl(ob.LAST_ACTION),
            },
            "scales": {k: 1.0 for k in ("ang_vel", "joint_pos", "joint_vel", "gravity", "foot_contact", "last_action")},
            "foot_contact_threshold_n": ob.FOOT_CONTACT_THRESHOLD_N,
        },
        "planner": {
            "file": planner_file,
            "sha256": planner_sha,
            "input_dim": PLANNER_INPUT_DIM,
            "cmd_start": CMD.start,
            "prev_height": PREV_HEIGHT,
            "prev_skill_start": PREV_SIGMA.start,
            "initial_height_m": rules.INITIAL_HEIGHT_M,
            "fresh_height_passes": FRESH_HEIGHT_PASSES,
        },
        "rules": {
            "low_height_m": rules.LOW_HEIGHT_M,
            "settle_steps": rules.SETTLE_STEPS,
            "reversed_gz_min": th.gz_flat,
            "reversed_max_ang_speed_rad_s": th.max_ang_speed_rad_s,
            "contact_on": 0.5,
        },
        "controllers": controllers,
        "limits": {
            "target_lower_rad": c.TARGET_LOWER_RAD.tolist(),
            "target_upper_rad": c.TARGET_UPPER_RAD.tolist(),
            "joint_lower_rad": c.JOINT_LOWER_RAD.tolist(),
            "joint_upper_rad": c.JOINT_UPPER_RAD.tolist(),
            "torque_limit_nm": c.TORQUE_LIMITS_NM.tolist(),
            "speed_limit_rad_s": c.SPEED_LIMITS_RAD_S.tolist(),
            "obs_joint_margin_rad": OBS_JOINT_MARGIN_RAD,
            "obs_max_ang_vel_rad_s": OBS_MAX_ANG_VEL_RAD_S,
            "obs_max_joint_vel_rad_s": OBS_MAX_JOINT_VEL_RAD_S,
            "quat_norm_tolerance": QUAT_NORM_TOLERANCE,
            "height_range_m": list(HEIGHT_RANGE_M),
        },
        "nominal_q_rad": {m.name.lower(): NOMINAL[m].q.tolist() for m in NOMINAL},
        "action_maps": {
            "half_range": {
                "default": ACTION_DEFAULT_RAD.tolist(),
                "scale": ACTION_SCALE_RAD.tolist(),
                "lower": c.JOINT_LOWER_RAD.tolist(),
                "upper": c.JOINT_UPPER_RAD.tolist(),
            },
            "offset": {
                "default": Q_AVG_RAD.tolist(),
                "scale": [1.0] * 12,
                "lower": c.TARGET_LOWER_RAD.tolist(),
                "upper": c.TARGET_UPPER_RAD.tolist(),
            },
        },
    }


def export_guardian(
    out: Path,
    guardian: str = "gyf",
    policies: Mapping[str, Path] | None = None,
    scenario: str = "drop",
    check_envs: int = 8,
    check_steps: int = 100,
    seed: int = 0,
    recording: Recording | None = None,
) -> tuple[Path, list[Check]]:
    """Write ``out``/{planner,working,transition,recovery}.onnx and manifest.json; returns the manifest and the checks.

    The checks run on ``recording`` or, without one, on ``check_envs`` x ``check_steps`` steps of ``scenario``."""
    if guardian not in GUARDIANS:
        raise UserError(f"unknown guardian {guardian!r} (choose from {', '.join(GUARDIANS)})")
    spec = GUARDIANS[guardian]
    files = dict(policies or {})
    actors = {}  # each learned policy, loaded once and checked before the recording runs it
    for name in (spec.working, spec.transition, spec.recovery):
        if name in LEARNED and name not in actors:
            path = files.get(name) or shipped_policy_path(name)
            actors[name] = load_actor(path)
            if actors[name][1]["obs_dim"] != ob.OBS_HISTORY_DIM:  # the runtime keeps the paper's 3-step history
                raise UserError(
                    f"policy {str(path)!r} reads a longer history; the deployment bundle carries 3-step policies"
                )
    out.mkdir(parents=True, exist_ok=True)
    rec = recording or record_guardian(guardian, scenario, check_envs, check_steps, seed, files)
    history = rec.obs_history.reshape(-1, ob.OBS_HISTORY_DIM).astype(np.float32)
    checks: list[Check] = []

    net, _ = load_planner(files.get("planner") or shipped_policy_path("planner"))
    to_onnx(
        _PlannerGraph(net).eval(), torch.zeros(1, PLANNER_INPUT_DIM), out / "planner.onnx", "x", ["logits", "height_m"]
    )
    with torch.inference_mode():
        lt, ht = (t.numpy() for t in net(torch.from_numpy(rec.planner_x)))
    lo, ho = _session(out / "planner.onnx").run(None, {"x": rec.planner_x})
    diff = max(float(np.abs(lo - lt).max()), float(np.abs(ho - ht).max()))
    agree = float((lo.argmax(axis=1) == lt.argmax(axis=1)).mean())
    checks.append(Check("planner.onnx", len(rec.planner_x), diff, agree))

    slots = []
    for skill, name in zip(SKILLS, (spec.working, spec.transition, spec.recovery)):
        if name == "damping":
            slots.append(
                {"skill": skill, "name": name, "kind": "damping", "file": None, "sha256": None, "action_space": None}
            )
            continue
        if name not in LEARNED:
            raise UserError(
                f"guardian {guardian!r} uses {name!r} as its {skill} controller; only learned policies and damping export"
            )
        actor, info = actors[name]
        space = policy_action_space(info)
        model = JointTargetPolicy(actor, space).eval()
        file = f"{skill}.onnx"
        to_onnx(model, torch.zeros(1, ob.OBS_HISTORY_DIM), out / file, "obs_history", ["joint_targets_rad"])
        with torch.inference_mode():
            expected = model(torch.from_numpy(history)).numpy()
        got = _session(out / file).run(None, {"obs_history": history})[0]
        checks.append(Check(file, len(history), float(np.abs(got - expected).max())))
        slots.append(
            {
                "skill": skill,
                "name": name,
                "kind": "policy",
                "file": file,
                "sha256": sha256_file(out / file),
                "action_space": space,
            }
        )
    manifest = write_manifest(out, manifest_data(guardian, slots, "planner.onnx", sha256_file(out / "planner.onnx")))
    return manifest, checks
