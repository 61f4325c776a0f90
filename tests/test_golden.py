"""Behaviour guard: 64-rollout evaluations at a fixed seed must reproduce their recorded summaries.

The summaries in ``tests/golden/`` were recorded before the layout redesign; a refactor that changes
a number here beyond the tolerances below changed behaviour. ``GYF_RECORD_GOLDEN=1 pytest
tests/test_golden.py`` rewrites them, for a change that is meant to alter the physics or the policies.

On the CPU that recorded them the summaries are reproduced exactly. Another CPU (AVX2 instead of
AVX-512 code paths in numpy and MuJoCo) rounds differently in the last bits, and the falls carry
that to ~1e-5 of a peak's mean (measured: at most 5e-5) and, once in 64 guardian rollouts on
``ball``, to the last step's mode of a robot that was just settling. So peaks must agree to 1e-4
relative, counts exactly, and each final-mode fraction to within one rollout.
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
PEAK_RTOL = 1e-4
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
    want = json.loads(path.read_text())
    assert got.keys() == want.keys()
    for key, value in want.items():
        if key == "final_mode_fraction":
            assert got[key].keys() == value.keys()
            for mode, fraction in value.items():
                assert abs(got[key][mode] - fraction) <= 1 / ROLLOUTS + 1e-12, (mode, got[key][mode], fraction)
        else:
            _assert_close(got[key], value, key)


def _assert_close(got, want, where: str) -> None:
    """Floats to PEAK_RTOL relative, everything else exactly, through nested dicts."""
    if isinstance(want, dict):
        assert got.keys() == want.keys(), where
        for k in want:
            _assert_close(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=PEAK_RTOL), where
    else:
        assert got == want, where
