"""Behaviour guard: 64-rollout evaluations at a fixed seed must reproduce their recorded summaries exactly.

The summaries in ``tests/golden/`` were recorded before the layout redesign; a refactor that changes
any number here changed behaviour. ``GYF_RECORD_GOLDEN=1 pytest tests/test_golden.py`` rewrites
them, for a change that is meant to alter the physics or the policies.
"""

import json
import os
from pathlib import Path

import pytest

from gyf.evaluation.runner import run_rollouts
from gyf.sim.batch_sim import SimCfg
from gyf.tasks.fall_env import EnvCfg

GOLDEN = Path(__file__).parent / "golden"
ROLLOUTS, SEED = 64, 11
CASES = [(c, sc) for sc in ("stage", "ball", "drop") for c in ("gyf", "damping", "transition")]


def _summary(controller: str, scenario: str) -> dict:
    r = run_rollouts(controller, scenario, ROLLOUTS, SEED, EnvCfg(SimCfg(num_envs=ROLLOUTS)), show_progress=False)
    return {k: v for k, v in r.summary.items() if k != "wall_s"}


@pytest.mark.parametrize("controller,scenario", CASES)
def test_evaluation_reproduces_its_recorded_summary(controller, scenario):
    path = GOLDEN / f"{scenario}_{controller}.json"
    got = _summary(controller, scenario)
    if os.environ.get("GYF_RECORD_GOLDEN") == "1":
        path.write_text(json.dumps(got, indent=2) + "\n")
    assert got == json.loads(path.read_text())
