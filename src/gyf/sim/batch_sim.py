"""N Go1 simulations stepped together, at physics rate, behind one interface on every backend.

``SimBase`` holds what every backend shares: the model, the body ids, per-simulation PD gains
and model parameters (domain randomization), the delayed action history and the step's records.
``BatchSim`` is the CPU backend; ``gyf.sim.mjx_sim`` has the MJX ones (MuJoCo Warp, MJX-JAX), and
``make_sim`` builds the one a ``SimCfg`` names.

The CPU backend is built on ``mujoco.batch.Batch``: every simulation is one state row (including
the solver warm start, so consecutive control steps continue exactly as a single
``MjData`` would), and one C call runs all simulations' substeps across the
cores and records what the metrics and rewards need after every substep. No
Python runs per simulation or per substep.

Joint PD runs inside the engine (position actuators): ``tau = kp (q* - q) - kd
q_dot``, clamped at the torque limits. ``kp`` and ``kd`` are per simulation
(domain randomization), and a controller can scale ``kp`` per simulation every
step (``kp_scale = 0`` is the Damping mode).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Literal, get_args

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from gyf.errors import ConfigError
from gyf.robot import go1_constants as c
from gyf.robot.go1_model import BALL_PARK_POS, IMPRATIO, PHYSICS_DT_S, SENSED_BODIES, SceneCfg, build_model
from gyf.sim.arrays import const, device_of, full_ns, like, xp_of, zeros_like_ns

CONTROL_DT_S = 0.02  # [PAPER] 50 Hz controllers
ACTION_DELAY_S = 0.02  # [PAPER] 20 ms motor delay
SUBSTEPS = round(CONTROL_DT_S / PHYSICS_DT_S)
# A simulation whose speed passes this has blown up even without a MuJoCo warning.
DIVERGED_QVEL = 1.0e3
BALL_QUAT = np.array([1.0, 0.0, 0.0, 0.0])  # the ball's orientation wherever it is put
Jacobian = Literal["auto", "dense", "sparse"]
Backend = Literal["mujoco", "mjx-warp", "mjx-jax"]
BACKENDS: tuple[Backend, ...] = get_args(Backend)
# "cpu", or a CUDA GPU as "cuda" / "cuda:N" (the MJX backends only).
DEVICE_PATTERN = re.compile(r"cpu|cuda(:\d+)?")
JACOBIANS = {
    "auto": mujoco.mjtJacobian.mjJAC_AUTO,
    "dense": mujoco.mjtJacobian.mjJAC_DENSE,
    "sparse": mujoco.mjtJacobian.mjJAC_SPARSE,
}


@dataclass(frozen=True)
class SimCfg:
    """Batched simulation settings; the scene (stage, ball) comes with the scenario. Checked when built."""

    num_envs: int = 64
    action_delay_s: float = ACTION_DELAY_S
    nthread: int = 2  # both cores of the reference machine
    jacobian: Jacobian = "auto"
    """Constraint Jacobian layout: "auto" (MuJoCo's choice, dense at this nv), "dense" or "sparse".

    The same equations either way (states agree to 1e-13 after a step). Sparse is ~18 % faster
    on training states here: it keeps the parked ball's 6 DoFs out of the robot's factorization.
    Evaluation keeps "auto", so the published report stays bit-reproducible."""
    effort_scale: float = 1.0
    """The motors' torque limits as a share of the Go1's (23.7 / 23.7 / 35.55 N·m): weaker or stronger motors."""
    impratio: float = IMPRATIO
    """Frictional/normal impedance ratio of the contact model. Evaluation keeps the model's 100;
    training defaults to 10, whose solver converges in fewer iterations (``tasks/rl_task.py``)."""
    backend: Backend = "mujoco"
    """Physics engine: "mujoco" (``mujoco.batch`` on the CPU threads, float64), "mjx-warp" (MuJoCo Warp)
    or "mjx-jax" (MJX's JAX implementation); the MJX ones need ``pip install -e ".[gpu]"`` and run in
    float32 (docs/simulation.md, "Backends")."""
    device: str = "cpu"
    """Where an MJX backend runs: "cpu" or "cuda[:N]". The "mujoco" backend runs on the CPU only."""
    cuda_graph: bool = True
    """MuJoCo Warp on a CUDA device: replay each control step's kernels as one CUDA graph (captured at
    the first step) instead of launching them one by one. No effect elsewhere."""
    resident: bool = False
    """MJX backends: keep the state, the records and everything the task computes from them on the
    device as torch tensors (float32), with no copy to the host per step. Training sets it; evaluation
    keeps host numpy arrays for its controllers. The "mujoco" backend's state is host memory anyway."""

    def __post_init__(self):
        if self.num_envs <= 0:
            raise ConfigError(SimCfg, "num_envs", f"must be positive, got {self.num_envs}")
        if self.nthread <= 0:
            raise ConfigError(SimCfg, "nthread", f"must be positive, got {self.nthread}")
        steps = self.action_delay_s / PHYSICS_DT_S
        if not math.isfinite(steps) or self.action_delay_s < 0 or abs(steps - round(steps)) > 1e-9:
            raise ConfigError(
                SimCfg,
                "action_delay_s",
                f"must be a non-negative multiple of the {PHYSICS_DT_S} s physics step, got {self.action_delay_s}",
            )
        if self.jacobian not in JACOBIANS:
            raise ConfigError(SimCfg, "jacobian", f"must be one of {', '.join(JACOBIANS)}, got {self.jacobian!r}")
        if not (math.isfinite(self.effort_scale) and self.effort_scale > 0):
            raise ConfigError(SimCfg, "effort_scale", f"must be a positive number, got {self.effort_scale}")
        if not (math.isfinite(self.impratio) and self.impratio > 0):
            raise ConfigError(SimCfg, "impratio", f"must be a positive number, got {self.impratio}")
        if self.backend not in BACKENDS:
            raise ConfigError(SimCfg, "backend", f"must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if not DEVICE_PATTERN.fullmatch(self.device):
            raise ConfigError(SimCfg, "device", f"must be cpu, cuda or cuda:N, got {self.device!r}")
        if self.backend == "mujoco" and self.device != "cpu":
            raise ConfigError(SimCfg, "device", f"must be cpu for the mujoco backend, got {self.device!r}")


@dataclass
class StepRecord:
    """What one control step recorded, at physics rate (S = SUBSTEPS substeps).

    base_acc_w: (n, S, 3) trunk CoM accelerometer reading (a - g), world frame (m/s²).
    body_acc_w: (n, S, B, 3) the same for every non-foot body (SENSED_BODIES order, trunk first).
    contact_w:  (n, S, nbody, 3) net contact force on each body, world frame (N).
    ground_contact_w: (n, S, B, 3) contact force between each non-foot body and the ground
                (floor, stage), as MuJoCo's contact sensor reports it (body on ground; N).
    torque:     (n, S, 12) joint torques (N·m).
    unstable:   (n,) True where the simulation went unstable during the step.
    """

    base_acc_w: np.ndarray
    body_acc_w: np.ndarray
    contact_w: np.ndarray
    ground_contact_w: np.ndarray
    torque: np.ndarray
    unstable: np.ndarray


@dataclass
class Substeps:
    """What a backend's engine recorded over one control step (S substeps), before ``StepRecord``.

    body_acc_w: (n, S, B, 3), ground_contact_w: (n, S, B, 3), contact_w: (n, S, nbody, 3),
    torque: (n, S, 12), as in ``StepRecord``; warned: (n,) the engine warned (e.g. a bad acceleration).
    """

    body_acc_w: np.ndarray
    ground_contact_w: np.ndarray
    contact_w: np.ndarray
    torque: np.ndarray
    warned: np.ndarray


class SimBase:
    """The Go1 scene replicated ``num_envs`` times; a backend supplies the engine.

    Arrays are in the namespace, dtype and device of ``ref`` (numpy float64 on the CPU backend, torch
    float32 on an MJX backend's device when ``SimCfg.resident``); ids may be numpy or of that namespace.
    A backend sets, before calling ``_start``: ``qpos`` (n, nq), ``qvel`` (n, nv), ``xpos`` and
    ``subtree_com`` (n, nbody, 3) (body positions and each subtree's centre of mass at the last
    substep's kinematics), ``warmstart`` (n, nv), ``ctrl`` (n, 12), the
    per-simulation model parameters ``geom_friction`` (n, ngeom, 3), ``geom_solref`` (n, ngeom, 2),
    ``body_mass`` (n, nbody), ``body_ipos`` (n, nbody, 3), ``_gain`` / ``_bias`` (n, 12, 10), and
    implements ``_reset_rows``, ``_forward`` and ``_substeps``.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    xpos: np.ndarray
    subtree_com: np.ndarray
    warmstart: np.ndarray
    ctrl: np.ndarray
    geom_friction: np.ndarray
    geom_solref: np.ndarray
    body_mass: np.ndarray
    body_ipos: np.ndarray
    _gain: np.ndarray
    _bias: np.ndarray

    def __init__(self, cfg: SimCfg, scene: SceneCfg = SceneCfg(), ref=None, model: mujoco.MjModel | None = None):
        """ref: an empty array of the state's namespace, dtype and device (default numpy float64);
        model: the scene's ``compiled_model``, where the backend needed it first."""
        delay_substeps = cfg.action_delay_s / PHYSICS_DT_S
        self.ref = np.zeros(0) if ref is None else ref
        self.xp = xp = xp_of(self.ref)
        self.cfg = cfg
        self.n = cfg.num_envs
        self.model = m = self.compiled_model(cfg, scene) if model is None else model
        self.nbody = m.nbody
        # Per-simulation nominal PD gains (randomized per episode), (n, 12).
        self.kp = full_ns((self.n, c.NUM_JOINTS), c.KP_DEFAULT, self.ref)
        self.kd = full_ns((self.n, c.NUM_JOINTS), c.KD_DEFAULT, self.ref)

        self.delay_substeps = int(round(delay_substeps))
        # Action history at control rate; slot 0 is the newest.
        self._history_len = math.ceil(self.delay_substeps / SUBSTEPS) + 1
        self._actions = zeros_like_ns((self._history_len, self.n, c.NUM_JOINTS), self.ref)
        self._kp_scales = full_ns((self._history_len, self.n), 1.0, self.ref)
        self._kd_scales = full_ns((self._history_len, self.n), 1.0, self.ref)
        # Substep j of a step uses the action issued at (j - delay) substeps.
        self._ctrl_slot = np.array([math.ceil((self.delay_substeps - j) / SUBSTEPS) for j in range(SUBSTEPS)])
        self._ctrl = zeros_like_ns((self.n, SUBSTEPS, c.NUM_JOINTS), self.ref)
        self._all = xp.arange(self.n, device=device_of(self.ref))
        self._qpos0 = like(m.qpos0, self.ref)

        self.trunk_id = m.body("trunk").id
        # The model's own trunk inertial (a --model file's need not be gyf's): randomization's nominal.
        self.trunk_mass_kg = float(m.body_mass[self.trunk_id])
        self.trunk_com_b = m.body_ipos[self.trunk_id].copy()  # (3,) trunk frame
        self.foot_body_ids = np.array([m.body(f).id for f in c.FOOT_NAMES])
        robot = [i for i in range(m.nbody) if m.body_rootid[i] == self.trunk_id]
        self.non_foot_body_ids = np.array([i for i in robot if i not in self.foot_body_ids])
        self.ground_geom_ids = np.array(
            [m.geom(g).id for g in ("floor", "stage") if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) >= 0]
        )
        self.has_ball = scene.ball
        if self.has_ball:
            jnt = m.joint("ball_free")
            self.ball_qpos_adr = int(jnt.qposadr[0])
            self.ball_qvel_adr = int(jnt.dofadr[0])
            self.ball_body_id = m.body("ball").id
        self.robot_qvel = slice(0, 18)
        self.sensed_body_ids = np.array([m.body(b).id for b in SENSED_BODIES])
        self.sensed_body_mass = m.body_mass[self.sensed_body_ids].copy()  # nominal (B,)

    @staticmethod
    def compiled_model(cfg: SimCfg, scene: SceneCfg) -> mujoco.MjModel:
        """The scene's model with ``cfg``'s solver settings and effort scale."""
        model = build_model(scene)
        model.opt.jacobian = JACOBIANS[cfg.jacobian]
        model.opt.impratio = cfg.impratio
        model.actuator_forcerange[:] *= cfg.effort_scale
        return model

    def _start(self) -> None:
        """Every simulation at the model defaults with nominal gains; a backend calls it last in ``__init__``."""
        ones = full_ns(self.n, 1.0, self.ref)
        self.reset_default(self._all)
        self._apply_gains(self._all, ones, ones)

    # --- engine -----------------------------------------------------------------
    def _reset_rows(self, ids: np.ndarray) -> None:
        """Simulations ``ids`` back to the model defaults (qpos0, at rest, no warm start)."""
        self.qpos[ids] = self._qpos0
        self.qvel[ids] = 0.0
        self.warmstart[ids] = 0.0
        self.ctrl[ids] = 0.0

    def _forward(self, ids: np.ndarray) -> None:
        """Recompute the derived quantities (``xpos``, ``subtree_com``) of simulations ``ids`` from their state."""
        raise NotImplementedError

    def _substeps(self, ctrl: np.ndarray) -> Substeps:
        """Step every simulation SUBSTEPS physics steps with ctrl (n, S, 12) and record each substep."""
        raise NotImplementedError

    # --- state ----------------------------------------------------------------
    def reset_default(self, ids: np.ndarray) -> None:
        """Model defaults (ball parked), zero actions."""
        self._reset_rows(ids)
        self._actions[:, ids] = 0.0
        self._kp_scales[:, ids] = 1.0
        self._kd_scales[:, ids] = 1.0

    def set_state(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, q_target: np.ndarray) -> None:
        """Start simulations ``ids`` at (qpos (k, nq), qvel (k, nv)).

        The action history is filled with ``q_target`` (k, 12), so the delayed
        first substeps hold that pose rather than zero angles.
        """
        qpos, qvel, q_target = (like(x, self.ref) for x in (qpos, qvel, q_target))
        self._reset_rows(ids)
        self.qpos[ids] = qpos
        self.qvel[ids] = qvel
        self.warmstart[ids] = 0.0
        self.ctrl[ids] = q_target
        self._actions[:, ids] = q_target[None]
        self._kp_scales[:, ids] = 1.0
        self._kd_scales[:, ids] = 1.0
        self._forward(ids)

    def park_ball(self, ids: np.ndarray) -> None:
        """Take the ball out of the scene for simulations ``ids``."""
        a, v = self.ball_qpos_adr, self.ball_qvel_adr
        self.qpos[ids, a : a + 3] = const(BALL_PARK_POS, self.ref)
        self.qpos[ids, a + 3 : a + 7] = const(BALL_QUAT, self.ref)
        self.qvel[ids, v : v + 6] = 0.0

    def launch_ball(self, ids: np.ndarray, pos_w: np.ndarray, vel_w: np.ndarray) -> None:
        """Put the ball at pos_w (k, 3) flying at vel_w (k, 3) in simulations ``ids``."""
        a, v = self.ball_qpos_adr, self.ball_qvel_adr
        self.qpos[ids, a : a + 3] = like(pos_w, self.ref)
        self.qpos[ids, a + 3 : a + 7] = const(BALL_QUAT, self.ref)
        self.qvel[ids, v : v + 3] = like(vel_w, self.ref)
        self.qvel[ids, v + 3 : v + 6] = 0.0

    # --- gains ----------------------------------------------------------------
    def _apply_gains(self, ids: np.ndarray, kp_scale: np.ndarray, kd_scale: np.ndarray) -> None:
        self.set_gains(ids, self.kp[ids] * kp_scale[:, None], self.kd[ids] * kd_scale[:, None])

    def set_gains(self, ids: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
        """PD gains kp, kd (k, 12) of simulations ``ids`` in the engine until the next control step sets them."""
        self._gain[ids, :, 0] = kp
        self._bias[ids, :, 1] = -kp
        self._bias[ids, :, 2] = -kd

    # --- stepping ---------------------------------------------------------------
    def step(
        self, action: np.ndarray, kp_scale: np.ndarray | None = None, kd_scale: np.ndarray | None = None
    ) -> StepRecord:
        """Advance every simulation by one control step.

        action: (n, 12) joint targets (rad), clipped to the PD target range (c.TARGET_*).
        kp_scale, kd_scale: (n,) multipliers of each simulation's Kp and Kd this step (Kp 0 = damping).
        """
        xp, ref = self.xp, self.ref
        self._actions = xp.roll(self._actions, 1, axis=0)
        self._actions[0] = xp.clip(like(action, ref), const(c.TARGET_LOWER_RAD, ref), const(c.TARGET_UPPER_RAD, ref))
        # Gains are model parameters, fixed within one batch call: a Kp switch (e.g. to damping)
        # takes the delay of the step's first substep, rounded to whole control steps.
        self._kp_scales = xp.roll(self._kp_scales, 1, axis=0)
        self._kp_scales[0] = 1.0 if kp_scale is None else like(kp_scale, ref)
        self._kd_scales = xp.roll(self._kd_scales, 1, axis=0)
        self._kd_scales[0] = 1.0 if kd_scale is None else like(kd_scale, ref)
        slot = self._ctrl_slot[0]
        self._apply_gains(self._all, self._kp_scales[slot], self._kd_scales[slot])
        self._ctrl[:] = xp.permute_dims(self._actions[self._ctrl_slot], (1, 0, 2))
        sub = self._substeps(self._ctrl)
        bad_state = ~xp.all(xp.isfinite(self.qpos), axis=1) | ~xp.all(xp.isfinite(self.qvel), axis=1)
        bad_state |= xp.max(xp.abs(self.qvel[:, self.robot_qvel]), axis=1) > DIVERGED_QVEL
        return StepRecord(
            base_acc_w=sub.body_acc_w[:, :, 0],
            body_acc_w=sub.body_acc_w,
            contact_w=sub.contact_w,
            ground_contact_w=sub.ground_contact_w,
            torque=sub.torque,
            unstable=sub.warned | bad_state,
        )

    @property
    def last_action(self) -> np.ndarray:
        """(n, 12) the newest action, as clipped and sent to the motors."""
        return self._actions[0]


class BatchSim(SimBase):
    """The CPU backend: ``mujoco.batch`` on ``nthread`` threads, float64."""

    def __init__(self, cfg: SimCfg, scene: SceneCfg = SceneCfg()):
        super().__init__(cfg, scene)
        self.batch = mjbatch.Batch(self.model, cfg.num_envs, nthread=cfg.nthread)
        self.qpos = self.batch.bind("qpos")  # (n, nq) live state view
        self.qvel = self.batch.bind("qvel")  # (n, nv)
        self.xpos = self.batch.bind("xpos")  # (n, nbody, 3)
        self.subtree_com = self.batch.bind("subtree_com")  # (n, nbody, 3)
        self.warmstart = self.batch.bind("qacc_warmstart")
        self.ctrl = self.batch.bind("ctrl")
        self._gain = self.batch.expand("actuator_gainprm")  # (n, 12, 10)
        self._bias = self.batch.expand("actuator_biasprm")  # (n, 12, 10)
        self.geom_friction = self.batch.expand("geom_friction")  # (n, ngeom, 3)
        self.geom_solref = self.batch.expand("geom_solref")  # (n, ngeom, 2)
        self.body_mass = self.batch.expand("body_mass")  # (n, nbody)
        self.body_ipos = self.batch.expand("body_ipos")  # (n, nbody, 3)
        self._warn_total = np.zeros(self.n, dtype=np.int64)
        self._out: dict = {}
        self._start()

    def _reset_rows(self, ids: np.ndarray) -> None:
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._warn_total[ids] = self.batch.warning[ids, :, 1].sum(axis=1)

    def _forward(self, ids: np.ndarray) -> None:
        self.batch.forward(ids)
        self._warn_total[ids] = self.batch.warning[ids, :, 1].sum(axis=1)

    def _substeps(self, ctrl: np.ndarray) -> Substeps:
        out = self.batch.rollout(
            SUBSTEPS,
            control=ctrl,
            record=("sensordata", "cfrc_ext", "actuator_force"),
            out=self._out or None,
        )
        self._out = out
        warn = self.batch.warning[:, :, 1].sum(axis=1)
        warned = warn > self._warn_total
        self._warn_total = warn
        sensed = out["sensordata"].reshape(self.n, SUBSTEPS, 2, len(SENSED_BODIES), 3)
        return Substeps(
            body_acc_w=sensed[:, :, 0].copy(),
            ground_contact_w=sensed[:, :, 1].copy(),
            contact_w=out["cfrc_ext"][:, :, :, 3:6].copy(),
            torque=out["actuator_force"].copy(),
            warned=warned,
        )


def make_sim(cfg: SimCfg, scene: SceneCfg = SceneCfg()) -> SimBase:
    """The simulation of ``cfg.backend`` (the MJX backends are imported only when chosen)."""
    if cfg.backend == "mujoco":
        return BatchSim(cfg, scene)
    from gyf.sim.mjx_sim import make_mjx_sim

    return make_mjx_sim(cfg, scene)
