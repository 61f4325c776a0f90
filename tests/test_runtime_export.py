"""gyf export --guardian: the ONNX files and manifest agree with torch, and the runtime with the Guardian."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from gyf.controllers import planner_rules as rules
from gyf.runtime.manifest import MANIFEST_NAME, ManifestError, load_manifest
from gyf.runtime.policy_runtime import GuardianPolicy, RobotState, observation, reversed_in_obs, update_cmd
from gyf.tasks import observations as ob
from gyf.tasks.modes import STANDING
from runtime_support import RECORD_ENVS, RECORD_STEPS, exported


def test_every_onnx_file_matches_torch_on_recorded_observations():
    _, rec, checks = exported()
    assert [c.file for c in checks] == ["planner.onnx", "working.onnx", "transition.onnx", "recovery.onnx"]
    assert checks[0].samples == len(rec.planner_x) == RECORD_STEPS * RECORD_ENVS + 2 * RECORD_ENVS  # + fresh passes
    assert checks[0].choice_agreement == 1.0
    assert all(c.max_abs_diff < 1e-4 for c in checks)


def test_recording_covers_every_skill_and_command():
    _, rec, _ = exported()
    assert set(np.unique(rec.choice)) == {0, 1, 2}
    assert set(np.unique(rec.cmd)) == {0, 1, 2}


def test_runtime_reproduces_the_torch_guardian_step_for_step():
    root, rec, _ = exported()
    policy = GuardianPolicy(load_manifest(root))
    for i in range(RECORD_ENVS):
        policy.reset()
        for k in range(RECORD_STEPS):
            d = policy.act(rec.obs_history[k, i])
            assert (d.choice, d.cmd) == (rec.choice[k, i], rec.cmd[k, i]), (i, k)
            assert d.height_m == pytest.approx(rec.height_m[k, i], abs=1e-4)
            np.testing.assert_allclose(d.q_target, rec.q_target[k, i], atol=1e-4)
            assert d.kp == 20.0 * rec.kp_scale[k, i] and d.kd == 0.5


def test_manifest_carries_the_constants_the_runtime_needs():
    m = load_manifest(exported()[0])
    assert (m.kp, m.kd, m.damping_kp, m.damping_kd) == (20.0, 0.5, 0.0, 0.5)
    assert (m.rules.low_height_m, m.rules.settle_steps, m.planner.fresh_height_passes) == (0.375, 10, 2)
    assert (m.planner.input_dim, m.planner.cmd_start, m.planner.prev_height, m.planner.prev_skill_start) == (
        145,
        138,
        141,
        142,
    )
    assert m.obs.part("gravity") == ob.GRAVITY and m.obs.foot_contact_threshold_n == 1.0
    np.testing.assert_array_equal(m.nominal_q_rad["standing"], STANDING.q)
    # working, transition (the official recipe's space), recovery
    assert [c.action_space for c in m.controllers] == ["half_range", "offset", "half_range"]


def test_numpy_rules_equal_the_planner_rules():
    m = load_manifest(exported()[0])
    rng = np.random.default_rng(1)
    n = 400
    cmd, prev, settled = rng.integers(0, 3, n), rng.integers(0, 3, n), rng.random(n) < 0.5
    height = rng.uniform(0.2, 0.5, n)
    expected = rules.update_cmd(cmd, prev, height, settled)
    assert [
        update_cmd(int(c), int(p), float(h), bool(s), m.rules) for c, p, h, s in zip(cmd, prev, height, settled)
    ] == list(expected)
    hist = np.zeros((n, ob.OBS_HISTORY_DIM))
    o = hist[:, -ob.OBS_DIM :]
    o[:, ob.GRAVITY] = rng.normal(size=(n, 3))
    o[:, ob.FOOT_CONTACT] = rng.random((n, 4)) < 0.9
    o[:, ob.ANG_VEL] = rng.normal(scale=1.0, size=(n, 3))
    o[: n // 2, ob.GRAVITY] = (0.0, 0.0, 0.95)
    exp = rules.reversed_in_obs(hist)
    assert 20 < exp.sum() < n - 20
    assert [reversed_in_obs(h[-ob.OBS_DIM :], m) for h in hist] == list(exp)


def test_observation_from_robot_state_equals_the_task_observation():
    m = load_manifest(exported()[0])
    rng = np.random.default_rng(2)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    qpos = np.r_[0.0, 0.0, 0.3, quat, rng.uniform(-1, 1, 12)]
    qvel = rng.normal(size=18)
    force = np.array([0.5, 3.0, 0.0, 20.0])
    last = rng.uniform(-1, 1, 12)
    s = RobotState(quat, qvel[3:6], qpos[7:], qvel[6:], force)
    expected = ob.observation(qpos[None], qvel[None], (force > 1.0)[None], last[None])[0]
    np.testing.assert_allclose(observation(s, last, m, 1.0), expected, atol=1e-12)


def test_an_altered_onnx_file_is_refused(tmp_path):
    root = tmp_path / "g"
    shutil.copytree(exported()[0], root)
    data = bytearray((root / "transition.onnx").read_bytes())
    data[-1] ^= 0xFF
    (root / "transition.onnx").write_bytes(bytes(data))
    with pytest.raises(ManifestError, match="transition.onnx.*sha256"):
        load_manifest(root)


def test_a_manifest_of_another_version_is_refused(tmp_path):
    root = tmp_path / "g"
    shutil.copytree(exported()[0], root)
    d = json.loads((root / MANIFEST_NAME).read_text())
    d["version"] = 99
    (root / MANIFEST_NAME).write_text(json.dumps(d))
    with pytest.raises(ManifestError, match="version 99.*reads version 1"):
        load_manifest(root)
    (root / "planner.onnx").unlink()
    d["version"] = 1
    (root / MANIFEST_NAME).write_text(json.dumps(d))
    with pytest.raises(ManifestError, match="planner.onnx.*missing"):
        load_manifest(root)


def test_the_runtime_imports_neither_torch_nor_training_code():
    code = (
        "import sys; import gyf.runtime.runtime, gyf.runtime.policy_runtime, gyf.runtime.manifest, gyf.runtime.protocol; "
        "bad = [m for m in sys.modules if m == 'torch' or m.startswith(('gyf.controllers', 'gyf.tasks', "
        "'gyf.training', 'gyf.evaluation'))]; print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
