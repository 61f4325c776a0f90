"""Environment throughput against raw MuJoCo on the same model and states (``gyf bench``).

Both sides step the same drop-scenario starts with the regular pose as PD
target, on the same number of threads. Raw = one ``Batch.step`` call per
control step with nothing else; env = the full evaluation loop (delayed PD
commands, domain randomization, observations with noise, controller, metrics,
ball and mode bookkeeping). Throughput counts physics substeps.

``backend_bench`` compares an MJX backend with the CPU one in the same run: the simulation's
``step`` alone (physics substeps/s) and PPO training end to end (samples/s).
"""

from __future__ import annotations

import csv
import dataclasses
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from gyf.evaluation.runner import run_rollouts
from gyf.sim.arrays import like
from gyf.sim.batch_sim import CONTROL_DT_S, SUBSTEPS, Backend, SimCfg, make_sim
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.kinematics import Kinematics
from gyf.tasks.modes import REGULAR
from gyf.tasks.rl_task import training_env
from gyf.tasks.scenarios import get_scenario
from gyf.tasks.transition import TransitionTaskCfg
from gyf.training.config import TrainCfg
from gyf.training.trainer import train


@dataclass(frozen=True)
class BenchResult:
    raw_substeps_per_s: float
    env_substeps_per_s: float
    threadpool_substeps_per_s: float  # the alternative design: a Python thread pool over MjData

    @property
    def ratio(self) -> float:
        return self.env_substeps_per_s / self.raw_substeps_per_s


def _drop_starts(num_envs: int, seed: int, model_file: Path | None):
    sc = get_scenario("drop", model_file)
    kin = Kinematics(sc.scene)
    return kin, sc.sample(kin, np.random.default_rng(seed), num_envs)


def _drop_steps() -> int:
    """Control steps in one ``drop`` rollout."""
    return int(round(get_scenario("drop").horizon_s / CONTROL_DT_S))


def threadpool_throughput(num_envs: int, steps: int, seed: int, nthread: int, model_file: Path | None = None) -> float:
    """One MjData per environment, mj_step (which releases the GIL) on a thread pool, recording
    the same per-substep quantities as the batch: what the batch replaces."""
    kin, st = _drop_starts(num_envs, seed, model_file)
    m = kin.model
    datas = [mujoco.MjData(m) for _ in range(num_envs)]
    for d, qpos, qvel in zip(datas, st.qpos, st.qvel):
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, qvel, REGULAR.q
        mujoco.mj_forward(m, d)
    sensors = np.zeros((num_envs, SUBSTEPS, m.nsensordata))
    contact = np.zeros((num_envs, SUBSTEPS, m.nbody, 6))
    torque = np.zeros((num_envs, SUBSTEPS, m.nu))

    def work(ids: range) -> None:
        for i in ids:
            d = datas[i]
            for j in range(SUBSTEPS):
                mujoco.mj_step(m, d)
                sensors[i, j], contact[i, j], torque[i, j] = d.sensordata, d.cfrc_ext, d.actuator_force

    chunks = [range(k, num_envs, nthread) for k in range(nthread)]
    with ThreadPoolExecutor(nthread) as pool:
        t0 = time.perf_counter()
        for _ in range(steps):
            list(pool.map(work, chunks))
        return num_envs * steps * SUBSTEPS / (time.perf_counter() - t0)


def raw_throughput(num_envs: int, steps: int, seed: int, nthread: int, model_file: Path | None = None) -> float:
    kin, st = _drop_starts(num_envs, seed, model_file)
    b = mjbatch.Batch(kin.model, num_envs, nthread=nthread)
    b.bind("qpos")[:] = st.qpos
    b.bind("qvel")[:] = st.qvel
    b.bind("ctrl")[:] = REGULAR.q
    b.forward()
    t0 = time.perf_counter()
    for _ in range(steps):
        b.step(nstep=SUBSTEPS)
    return num_envs * steps * SUBSTEPS / (time.perf_counter() - t0)


def env_throughput(num_envs: int, seed: int, nthread: int, model_file: Path | None = None) -> float:
    res = run_rollouts(
        "hold-regular",
        get_scenario("drop", model_file),
        num_envs,
        seed,
        EnvCfg(sim=SimCfg(num_envs=num_envs, nthread=nthread)),
        show_progress=False,
    )
    steps = res.contact_series_n.shape[1]
    return num_envs * steps / res.wall_s


def bench(
    num_envs: int = 64, seed: int = 0, nthread: int = 2, repeats: int = 3, model_file: Path | None = None
) -> BenchResult:
    """Best of ``repeats`` for each side, interleaved so both see the same machine load; ``model_file``:
    another Go1's MJCF instead of gyf's."""
    steps = _drop_steps()
    raw, env, pool = [], [], []
    for _ in range(repeats):
        raw.append(raw_throughput(num_envs, steps, seed, nthread, model_file))
        env.append(env_throughput(num_envs, seed, nthread, model_file))
        pool.append(threadpool_throughput(num_envs, steps, seed, nthread, model_file))
    return BenchResult(max(raw), max(env), max(pool))


@dataclass(frozen=True)
class BackendBenchResult:
    """One backend against the CPU one, both measured in the same run on the same number of environments."""

    physics_substeps_per_s: float
    cpu_physics_substeps_per_s: float
    train_samples_per_s: float
    cpu_train_samples_per_s: float


def bench_sim(cfg: SimCfg, seed: int, model_file: Path | None = None):
    """The simulation ``sim_throughput`` steps: ``cfg``'s backend on the drop scene (of ``model_file``'s
    robot), set to drop starts."""
    _, st = _drop_starts(cfg.num_envs, seed, model_file)
    sim = make_sim(cfg, get_scenario("drop", model_file).scene)
    sim.set_state(np.arange(cfg.num_envs), st.qpos, st.qvel, st.q_target)
    return sim


def sim_throughput(cfg: SimCfg, steps: int, seed: int, model_file: Path | None = None) -> float:
    """Physics substeps/s of ``SimBase.step`` alone on drop starts, the PD holding the regular pose.

    A first step before the clock starts compiles what the backend compiles; reading one state
    value at the end waits for a GPU's queued steps."""
    sim = bench_sim(cfg, seed, model_file)
    action = like(np.tile(REGULAR.q, (cfg.num_envs, 1)), sim.ref)
    sim.step(action)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(action)
    float(sim.qpos[0, 0])
    return cfg.num_envs * steps * SUBSTEPS / (time.perf_counter() - t0)


def bench_train_cfg(sim: SimCfg, seed: int, iterations: int, log_dir: Path, model_file: Path | None = None) -> TrainCfg:
    """The PPO run ``train_throughput`` times: the transition task on ``sim`` (and ``model_file``'s robot)."""
    env = dataclasses.replace(training_env(), sim=sim)
    task = TransitionTaskCfg(env=env, model_file=model_file)
    return TrainCfg(task=task, max_iterations=iterations, seed=seed, log_dir=log_dir)


def train_throughput(sim: SimCfg, seed: int, iterations: int, model_file: Path | None = None) -> float:
    """Samples/s of PPO on the transition task over the last of ``iterations`` iterations (the earlier
    ones carry the compilation)."""
    with tempfile.TemporaryDirectory() as log_dir:
        cfg = bench_train_cfg(sim, seed, iterations, Path(log_dir), model_file)
        train(cfg, show_progress=False)
        with open(Path(log_dir) / "progress.csv", newline="") as f:
            return float(list(csv.DictReader(f))[-1]["samples_per_s"])


def backend_bench(
    backend: Backend,
    device: str,
    num_envs: int,
    seed: int = 0,
    nthread: int = 2,
    iterations: int = 2,
    model_file: Path | None = None,
) -> BackendBenchResult:
    """``backend`` on ``device`` (its state on the device, as training runs it) against the CPU backend on
    ``nthread`` threads, ``num_envs`` environments each; ``model_file``: both step that file's robot."""
    steps = _drop_steps()
    base = dataclasses.replace(training_env(num_envs).sim, nthread=nthread)
    other = dataclasses.replace(base, backend=backend, device=device, resident=True)
    return BackendBenchResult(
        physics_substeps_per_s=sim_throughput(other, steps, seed, model_file),
        cpu_physics_substeps_per_s=sim_throughput(base, steps, seed, model_file),
        train_samples_per_s=train_throughput(other, seed, iterations, model_file),
        cpu_train_samples_per_s=train_throughput(base, seed, iterations, model_file),
    )
