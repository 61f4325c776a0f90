"""Offscreen video of one rollout (``gyf render``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np

from gyf.controllers.handover import scenario_driver
from gyf.sim.batch_sim import CONTROL_DT_S
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.scenarios import Scenario, get_scenario


def render_rollout(
    controller: str,
    scenario: str | Scenario,
    seed: int,
    out: Path,
    width: int = 640,
    height: int = 480,
    env_cfg: EnvCfg = EnvCfg(),
    checkpoint: Path | None = None,
    strip: Path | None = None,
    working: str = "standing",
) -> int:
    """Render one rollout at the control rate (50 fps) to ``out`` (mp4); returns the frame count.

    ``strip``: also write 8 evenly spaced frames side by side as a PNG (for docs).
    """
    cfg = dataclasses.replace(env_cfg, sim=dataclasses.replace(env_cfg.sim, num_envs=1, nthread=1))
    sc = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    ctrl = scenario_driver(controller, 1, sc.handover, lambda: env.active, working, checkpoint)
    env = FallEnv(sc, cfg.reading(ctrl.history_steps), seed)
    obs = env.reset()
    model = env.sim.batch.get_model(0)
    data = mujoco.MjData(model)
    frames = []
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        for _ in range(env.horizon_steps):
            obs = env.step(ctrl.act(obs)).obs_history
            env.sim.batch.get_data(0, data)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="track")
            frames.append(renderer.render().copy())
    out.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimwrite(out, np.stack(frames), fps=round(1.0 / CONTROL_DT_S), macro_block_size=8)
    if strip is not None:
        picks = np.linspace(0, len(frames) - 1, 8).round().astype(int)
        strip.parent.mkdir(parents=True, exist_ok=True)
        imageio.imwrite(strip, np.concatenate([frames[i] for i in picks], axis=1))
    return len(frames)
