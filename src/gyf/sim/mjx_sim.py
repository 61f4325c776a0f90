"""The MJX backends behind ``SimBase``: MuJoCo Warp ("mjx-warp") and MJX's JAX implementation ("mjx-jax").

Two ways to hold the state. By default (``WarpSim``, ``JaxSim``) it stays in host numpy arrays, as
the CPU backend's views do, for evaluation's numpy controllers: every control step copies the
state, the step's controls and the per-simulation model parameters to the device, runs the
SUBSTEPS physics steps there with their records, and copies the new state and the records back.
With ``SimCfg.resident`` (training sets it) it stays on the device instead, as torch tensors the
tasks compute on in torch (``gyf.sim.arrays``): ``WarpDeviceSim`` holds views of Warp's own arrays,
and ``JaxSim`` hands its tensors to JAX and back by DLPack, so nothing goes through the host per
step. Both engines compute in float32.

What differs from the CPU backend (measured in docs/simulation.md, "Backends"):

* MJX-JAX has no contact sensor on bodies, so the ground contact force of each sensed body is
  summed from the solver's contact forces (the same quantity the CPU's sensor reports).
* MJX-JAX collides a box with a plane through its convex routine, which keeps only the corners
  within 1 mm of the deepest one; MuJoCo keeps every corner below the plane. So its model has a
  massless sphere of CORNER_RADIUS_M at each corner of such a box, which alone meets the plane
  (``_box_corners_on_planes``): MuJoCo's contacts, and in float64 MuJoCo's drops.
* MJX-JAX keeps the velocity derivative of an actuator clamped at its forcerange in the implicit
  step; MuJoCo and MuJoCo Warp drop it (it matters only while a motor is at its torque limit).
* Neither engine has MuJoCo's warning counters: a simulation is unstable when its state is not
  finite or its speed passes ``DIVERGED_QVEL``, and on MuJoCo Warp also when its contacts or
  constraint rows overflowed the buffers (``NCONMAX``, ``NJMAX`` per simulation).
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import mujoco
import numpy as np

from gyf.errors import UserError
from gyf.robot.go1_model import SENSED_BODIES, SceneCfg, scene_spec
from gyf.sim.arrays import like, zeros_like_ns
from gyf.sim.batch_sim import SUBSTEPS, SimBase, SimCfg, Substeps

# Model parameters that differ per simulation (domain randomization and the PD gains write them).
PARAMS = ("actuator_gainprm", "actuator_biasprm", "geom_friction", "geom_solref", "body_mass", "body_ipos")
# Contacts per simulation MuJoCo Warp makes room for (the drops of tests/test_backends.py never fill it).
NCONMAX = 64
# Constraint rows: an elliptic condim-3 contact takes 3, and the 12 joint limits one each.
NJMAX = 3 * NCONMAX + 12
B = len(SENSED_BODIES)
# The spheres that stand in for a box's corners on MJX-JAX (``_box_corners_on_planes``): float32
# cannot tell their contacts from the corners' own.
CORNER_RADIUS_M = 1e-9
# What a corner sphere takes from its box: every geom setting a contact's parameters mix from.
CONTACT_FIELDS = ("friction", "solref", "solimp", "solmix", "condim", "margin", "gap", "priority")


def _require(backend: str, *modules: str) -> None:
    for module in modules:
        if importlib.util.find_spec(module) is None:
            raise UserError(f"backend {backend} needs {module}: install the extra with pip install -e '.[gpu]'")


class _OwnStateSim(SimBase):
    """State and per-simulation parameters in arrays of its own (host numpy, or torch tensors on the
    device where ``SimCfg.resident``), which each step hands to the engine and takes back."""

    def __init__(self, cfg: SimCfg, scene: SceneCfg, ref=None):
        super().__init__(cfg, scene, ref)
        m, n = self.model, self.n

        def rows(a: np.ndarray):
            return like(np.repeat(a[None], n, axis=0), self.ref)

        self.qpos = rows(m.qpos0)  # (n, nq)
        self.qvel = rows(np.zeros(m.nv))
        self.xpos = rows(np.zeros((m.nbody, 3)))
        self.subtree_com = rows(np.zeros((m.nbody, 3)))
        self.warmstart = rows(np.zeros(m.nv))
        self.ctrl = rows(np.zeros(m.nu))
        self._gain = rows(m.actuator_gainprm)  # (n, 12, 10)
        self._bias = rows(m.actuator_biasprm)  # (n, 12, 10)
        self.geom_friction = rows(m.geom_friction)  # (n, ngeom, 3)
        self.geom_solref = rows(m.geom_solref)  # (n, ngeom, 2)
        self.body_mass = rows(m.body_mass)  # (n, nbody)
        self.body_ipos = rows(m.body_ipos)  # (n, nbody, 3)

    def _params(self) -> dict[str, np.ndarray]:
        """The per-simulation model parameters by MuJoCo field name, (n, ...)."""
        own = (self._gain, self._bias, self.geom_friction, self.geom_solref, self.body_mass, self.body_ipos)
        return dict(zip(PARAMS, own))


class _WarpEngine:
    """MuJoCo Warp's model and data for n worlds, and one control step of SUBSTEPS steps with records."""

    def __init__(self, cfg: SimCfg, model: mujoco.MjModel, n: int):
        _require(cfg.backend, "warp", "mujoco_warp")
        import warp as wp

        wp.config.log_level = wp.LOG_WARNING  # no banner and no line per compiled kernel module
        import mujoco_warp as mjw

        self.wp, self.mjw = wp, mjw
        if cfg.device != "cpu" and not wp.get_cuda_device_count():
            raise UserError(f"device {cfg.device} not found: Warp sees no CUDA GPU (use --env.sim.device cpu)")
        self.device = wp.get_device(cfg.device)
        with wp.ScopedDevice(self.device):
            self.m = mjw.put_model(model, batch_sizes=dict.fromkeys(PARAMS, n))
            self.d = mjw.put_data(model, mujoco.MjData(model), nworld=n, nconmax=NCONMAX, njmax=NJMAX)
            d = self.d
            self.ctrl_seq = wp.zeros((SUBSTEPS, n, model.nu), dtype=d.ctrl.dtype)  # (S, n, 12)
            # Per-substep records, (S, n, ...).
            self.rec = {
                name: wp.zeros((SUBSTEPS, *getattr(d, name).shape), dtype=getattr(d, name).dtype)
                for name in ("sensordata", "cfrc_ext", "actuator_force")
            }
        self.lost = int(mjw.OverflowType.NEFC | mjw.OverflowType.BROADPHASE | mjw.OverflowType.NARROWPHASE)
        self.stream = None  # Warp's own stream of the device, unless share_torch_stream
        self.scope = lambda: wp.ScopedDevice(self.device)
        self.capture = cfg.cuda_graph and self.device.is_cuda
        self.graph = None

    def share_torch_stream(self) -> None:
        """Run Warp's kernels on torch's current stream of the device, so that what torch writes into
        the shared arrays is ordered before each step and the records after it (CUDA; a no-op on the CPU)."""
        if self.device.is_cuda:
            self.stream = stream = self.wp.stream_from_torch(self.wp.device_to_torch(self.device))
            self.scope = lambda: self.wp.ScopedStream(stream)

    def forward(self) -> None:
        with self.scope():
            self.mjw.forward(self.m, self.d)

    def run(self) -> None:
        """SUBSTEPS physics steps with the controls in ``ctrl_seq``, each substep's records kept.

        On a CUDA device the first call runs the kernels one by one (loading them) and then records
        them as one CUDA graph, which every later call replays: one launch per control step."""
        wp = self.wp
        if self.graph is not None:
            wp.capture_launch(self.graph, stream=self.stream)
            return
        self._launch()
        if self.capture:
            with wp.ScopedCapture(device=self.device, stream=self.stream) as cap:
                self._launch()  # recorded, not run
            self.graph = cap.graph

    def _launch(self) -> None:
        wp, d = self.wp, self.d
        with self.scope():
            d.overflow.zero_()
            for j in range(SUBSTEPS):
                wp.copy(d.ctrl, self.ctrl_seq[j])
                self.mjw.step(self.m, d)
                for name, buf in self.rec.items():
                    wp.copy(buf[j], getattr(d, name))


class WarpSim(_OwnStateSim):
    """MuJoCo Warp (the engine MJX's "warp" implementation runs), one world per simulation."""

    def __init__(self, cfg: SimCfg, scene: SceneCfg = SceneCfg()):
        super().__init__(cfg, scene)
        self._engine = _WarpEngine(cfg, self.model, self.n)
        self._start()

    def _upload(self) -> None:
        d, m = self._engine.d, self._engine.m
        d.qpos.assign(self.qpos)
        d.qvel.assign(self.qvel)
        d.qacc_warmstart.assign(self.warmstart)
        d.ctrl.assign(self.ctrl)
        for name, value in self._params().items():
            getattr(m, name).assign(value)

    def _download(self) -> None:
        d = self._engine.d
        self.qpos[:] = d.qpos.numpy()
        self.qvel[:] = d.qvel.numpy()
        self.warmstart[:] = d.qacc_warmstart.numpy()
        self.ctrl[:] = d.ctrl.numpy()
        self.xpos[:] = d.xpos.numpy()
        self.subtree_com[:] = d.subtree_com.numpy()

    def _forward(self, ids: np.ndarray) -> None:
        self._upload()
        self._engine.forward()
        self._download()

    def _substeps(self, ctrl: np.ndarray) -> Substeps:
        e = self._engine
        self._upload()
        e.ctrl_seq.assign(np.ascontiguousarray(ctrl.transpose(1, 0, 2)))
        e.run()
        self._download()
        n = self.n
        sensed = e.rec["sensordata"].numpy().transpose(1, 0, 2).reshape(n, SUBSTEPS, 2, B, 3)
        return Substeps(
            body_acc_w=sensed[:, :, 0].astype(np.float64),
            ground_contact_w=sensed[:, :, 1].astype(np.float64),
            contact_w=e.rec["cfrc_ext"].numpy().transpose(1, 0, 2, 3)[..., 3:6].astype(np.float64),
            torque=e.rec["actuator_force"].numpy().transpose(1, 0, 2).astype(np.float64),
            warned=(e.d.overflow.numpy() & e.lost) != 0,  # contacts or constraint rows did not fit
        )


class WarpDeviceSim(SimBase):
    """MuJoCo Warp with the state of record on the device (``SimCfg.resident``): ``qpos``, ``qvel``,
    the per-simulation parameters and the records are torch views of Warp's own arrays (DLPack, no
    copies), so a control step moves nothing through the host."""

    def __init__(self, cfg: SimCfg, scene: SceneCfg = SceneCfg()):
        import torch

        model = SimBase.compiled_model(cfg, scene)
        n = cfg.num_envs
        self._engine = e = _WarpEngine(cfg, model, n)
        e.share_torch_stream()
        view = e.wp.to_torch
        super().__init__(cfg, scene, torch.zeros(0, dtype=torch.float32, device=view(e.d.qpos).device), model)
        d, m = e.d, e.m
        self.qpos, self.qvel, self.xpos = view(d.qpos), view(d.qvel), view(d.xpos)
        self.subtree_com = view(d.subtree_com)
        self.warmstart, self.ctrl = view(d.qacc_warmstart), view(d.ctrl)
        self._gain, self._bias = view(m.actuator_gainprm), view(m.actuator_biasprm)
        self.geom_friction, self.geom_solref = view(m.geom_friction), view(m.geom_solref)
        self.body_mass, self.body_ipos = view(m.body_mass), view(m.body_ipos)
        self._ctrl_seq = view(e.ctrl_seq)
        self._rec = {name: view(buf) for name, buf in e.rec.items()}
        self._overflow = view(d.overflow)
        self._start()

    def _forward(self, ids) -> None:
        self._engine.forward()

    def _substeps(self, ctrl) -> Substeps:
        self._ctrl_seq.copy_(ctrl.permute(1, 0, 2))
        self._engine.run()
        n, rec = self.n, self._rec
        sensed = rec["sensordata"].permute(1, 0, 2).reshape(n, SUBSTEPS, 2, B, 3)
        return Substeps(
            body_acc_w=sensed[:, :, 0],
            ground_contact_w=sensed[:, :, 1],
            contact_w=rec["cfrc_ext"].permute(1, 0, 2, 3)[..., 3:6].clone(),
            torque=rec["actuator_force"].permute(1, 0, 2).clone(),
            warned=(self._overflow & self._engine.lost) != 0,
        )


class JaxSim(_OwnStateSim):
    """MJX's JAX implementation: one jitted call vmaps the worlds and scans the substeps.

    Its arrays are host numpy, or with ``SimCfg.resident`` torch tensors on the device, which JAX
    reads and returns by DLPack (no copies through the host)."""

    def __init__(self, cfg: SimCfg, scene: SceneCfg = SceneCfg()):
        _require(cfg.backend, "jax", "mujoco.mjx")
        import jax
        import jax.numpy as jp
        from mujoco import mjx

        ref = None
        if cfg.resident:
            import torch

            ref = torch.zeros(0, dtype=torch.float32, device=cfg.device)
            self._to_jax, self._from_jax = (lambda x: jax.dlpack.from_dlpack(x.contiguous())), torch.from_dlpack
        super().__init__(cfg, scene, ref)
        if jax.config.jax_compilation_cache_dir is None:  # compiles are cached on disk, as Warp's kernels are
            cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "gyf" / "jax"
            jax.config.update("jax_compilation_cache_dir", str(cache))
        platform, _, index = cfg.device.partition(":")
        try:
            self._device = jax.devices(platform)[int(index or 0)]
        except (RuntimeError, IndexError):
            raise UserError(f"device {cfg.device} not found: JAX sees {jax.devices()}") from None
        self._jax = jax
        mjm, geom_of = _jax_model(self.model, scene)
        mx = mjx.put_model(mjm, device=self._device)
        d0 = mjx.make_data(mx, device=self._device)
        if not (np.asarray(d0._impl.contact.dim) == 3).all():
            raise UserError("backend mjx-jax: every contact must have condim 3 (elliptic cone rows)")
        # Each possible contact has a fixed slot and fixed constraint rows (normal, two tangents).
        rows = np.asarray(d0._impl.contact.efc_address)[:, None] + np.arange(3)  # (ncon, 3)
        geom_body, geom_of = jp.asarray(mjm.geom_bodyid), jp.asarray(geom_of)
        sensed = jp.asarray(self.sensed_body_ids)[:, None]  # (B, 1)

        def ground_contact(d) -> jax.Array:
            """(B, 3) ground contact force on each sensed body, world frame, from the constraint forces."""
            impl = d._impl
            body = geom_body[impl.contact.geom]  # (ncon, 2)
            f_w = jp.einsum("ci,cij->cj", impl.efc_force[rows], impl.contact.frame)  # first geom on second
            # As MuJoCo's contact sensor: the body's force on the ground (world geoms are on body 0).
            body_first = (body[None, :, 0] == sensed) & (body[None, :, 1] == 0)
            body_second = (body[None, :, 1] == sensed) & (body[None, :, 0] == 0)
            return (body_first.astype(f_w.dtype) - body_second.astype(f_w.dtype)) @ f_w

        def substep(m, d, u):
            d = mjx.step(m, d.replace(ctrl=u))
            rec = (d.sensordata, d._impl.cfrc_ext[:, 3:6], d.actuator_force, ground_contact(d))
            return d, rec

        def model(params) -> mjx.Model:
            """mx with one simulation's parameters (``self.model``'s geoms: a corner sphere takes its box's)."""
            return mx.tree_replace({k: v[geom_of] if k.startswith("geom_") else v for k, v in params.items()})

        def world(params, qpos, qvel, warm, ctrls):
            m = model(params)
            d = d0.replace(qpos=qpos, qvel=qvel, qacc_warmstart=warm)
            d, rec = jax.lax.scan(lambda d, u: substep(m, d, u), d, ctrls)
            return (d.qpos, d.qvel, d.qacc_warmstart, d.xpos, d.subtree_com), rec

        def forward(params, qpos, qvel):
            d = mjx.forward(model(params), d0.replace(qpos=qpos, qvel=qvel))
            return d.xpos, d.subtree_com

        self._rollout = jax.jit(jax.vmap(world))
        self._kinematics = jax.jit(jax.vmap(forward))
        self._start()

    def _to_jax(self, x: np.ndarray):
        """x on the device in JAX's float (float32 unless JAX_ENABLE_X64 is set)."""
        return self._jax.device_put(np.asarray(x, dtype=self._jax.dtypes.canonicalize_dtype(np.float64)), self._device)

    def _from_jax(self, x) -> np.ndarray:
        return np.asarray(x, dtype=np.float64)

    def _device_params(self) -> dict:
        return {k: self._to_jax(v) for k, v in self._params().items()}

    def _forward(self, ids: np.ndarray) -> None:
        xpos, com = self._kinematics(self._device_params(), self._to_jax(self.qpos), self._to_jax(self.qvel))
        self.xpos[:], self.subtree_com[:] = self._from_jax(xpos), self._from_jax(com)

    def _substeps(self, ctrl: np.ndarray) -> Substeps:
        put = self._to_jax
        state, rec = self._rollout(
            self._device_params(), put(self.qpos), put(self.qvel), put(self.warmstart), put(ctrl)
        )
        self.qpos[:], self.qvel[:], self.warmstart[:], self.xpos[:], self.subtree_com[:] = (
            self._from_jax(x) for x in state
        )
        self.ctrl[:] = ctrl[:, -1]
        sensor, contact, torque, ground = (self._from_jax(x) for x in rec)
        return Substeps(
            body_acc_w=sensor.reshape(self.n, SUBSTEPS, B, 3),
            ground_contact_w=ground,
            contact_w=contact,
            torque=torque,
            warned=zeros_like_ns(self.n, self.ref, self.xp.bool),
        )


def _jax_model(model: mujoco.MjModel, scene: SceneCfg) -> tuple[mujoco.MjModel, np.ndarray]:
    """The scene's model (gyf's robot or a model file's) for MJX-JAX, with ``model``'s settings: no contact
    sensors (MJX-JAX has none on bodies), and MuJoCo's box-plane contacts (``_box_corners_on_planes``).
    Also the (ngeom,) ids in ``model`` of its geoms, whose per-simulation parameters they take."""
    spec = scene_spec(scene)
    for sensor in list(spec.sensors):
        if sensor.type == mujoco.mjtSensor.mjSENS_CONTACT:
            spec.delete(sensor)
    out, geom_of = _box_corners_on_planes(spec)
    out.opt.jacobian, out.opt.impratio = model.opt.jacobian, model.opt.impratio
    out.actuator_forcerange[:] = model.actuator_forcerange
    return out, geom_of


def _collide(a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether geoms of (contype, conaffinity) a and b collide, as MuJoCo's bit masks decide."""
    return bool(a[0] & b[1] or b[0] & a[1])


def _box_corners_on_planes(spec: mujoco.MjSpec) -> tuple[mujoco.MjModel, np.ndarray]:
    """``spec`` compiled with MuJoCo's box-plane contacts for MJX-JAX, and the (ngeom,) ids its geoms
    had before (a corner's: its box's).

    MuJoCo (``mjc_PlaneBox``) puts a contact at every corner within the margin of the plane, among the
    four on the box's side towards it (all of them while the box's centre is above the plane);
    MJX-JAX's convex routine (``plane_convex``) only at those within 1 mm of the deepest, so a box
    landing on an edge gets one contact where MuJoCo has two or three. Here a sphere of
    CORNER_RADIUS_M at each corner, with the box's contact parameters and on its body (massless:
    inertials stay), collides with the planes alone, and the box with everything else it did: it
    takes a bit of its own (one per contype and conaffinity of such boxes), which the geoms it
    collided with accept."""
    model = spec.compile()
    geoms = list(spec.geoms)
    old_id = {g: g.id for g in geoms}  # read now: an edit of the spec may reset them until it compiles
    bits = {g: (g.contype, g.conaffinity) for g in geoms}
    planes = [g for g in geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]
    body = model.geom_bodyid
    boxes = [g for g in geoms if g.type == mujoco.mjtGeom.mjGEOM_BOX
             and any(body[old_id[g]] != body[old_id[p]] and _collide(bits[g], bits[p]) for p in planes)]  # fmt: skip
    if not boxes:
        return model, np.arange(model.ngeom)
    used = np.bitwise_or.reduce([b for pair in bits.values() for b in pair])
    fresh = (1 << k for k in range(31) if not used >> k & 1)
    corner_bit = next(fresh)
    own_bit = {pair: next(fresh) for pair in dict.fromkeys(bits[b] for b in boxes)}
    plane_contype = int(np.bitwise_or.reduce([bits[p][0] for p in planes]))
    for g in geoms:
        if g.type != mujoco.mjtGeom.mjGEOM_PLANE:
            g.conaffinity |= sum(bit for pair, bit in own_bit.items() if _collide(pair, bits[g]))
    for p in planes:
        if any(_collide(bits[b], bits[p]) for b in boxes):
            p.conaffinity |= corner_bit
    corner_of = {}
    for b in boxes:
        i = old_id[b]
        b.contype = own_bit[bits[b]]
        b.conaffinity &= ~plane_contype
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[i])
        contact = {f: getattr(model, f"geom_{f}")[i].tolist() for f in CONTACT_FIELDS}
        for k in range(8):  # mjc_PlaneBox's order: bit 0 the corner's x sign, bit 1 its y, bit 2 its z
            corner = model.geom_size[i] * [1 if k >> a & 1 else -1 for a in range(3)]
            pos = model.geom_pos[i] + rot.reshape(3, 3) @ corner
            sphere = b.parent.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[CORNER_RADIUS_M, 0, 0], pos=pos,
                                       contype=corner_bit, conaffinity=0, mass=0, **contact)  # fmt: skip
            corner_of[sphere] = i
    out = spec.compile()
    geom_of = np.empty(out.ngeom, dtype=np.int64)
    for g, i in (old_id | corner_of).items():
        geom_of[g.id] = i
    return out, geom_of


def make_mjx_sim(cfg: SimCfg, scene: SceneCfg = SceneCfg()) -> SimBase:
    """The MJX backend ``cfg.backend`` names (its device-resident form where ``cfg.resident``)."""
    if cfg.backend == "mjx-warp":
        return WarpDeviceSim(cfg, scene) if cfg.resident else WarpSim(cfg, scene)
    return JaxSim(cfg, scene)
