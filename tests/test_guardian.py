"""The Guardian: planner-driven switching, the command it feeds back, and its place in the evaluation."""

import numpy as np
import pytest
import torch

from gyf.controllers.base import FallAware
from gyf.controllers.builtin import HoldController
from gyf.controllers.guardian import FRESH_HEIGHT_PASSES, Guardian, dispatch
from gyf.controllers.handover import needs_stand_in
from gyf.controllers.planner import CMD, PREV_HEIGHT, PREV_SIGMA, PlannerNet, planner_record
from gyf.controllers.planner_rules import INITIAL_HEIGHT_M, SETTLE_STEPS, Skill
from gyf.controllers.registry import CONTROLLERS, make_controller
from gyf.evaluation.runner import run_rollouts
from gyf.policy_store import shipped_policy_path
from gyf.sim.batch_sim import SimCfg
from gyf.tasks.fall_env import EnvCfg
from gyf.tasks.modes import NOMINAL, Mode
from gyf.tasks.observations import FOOT_CONTACT, GRAVITY, OBS_DIM, OBS_HISTORY_DIM

POSES = (Mode.STANDING, Mode.REGULAR, Mode.REVERSED)  # working, transition, recovery stand-ins


class ScriptedPlanner:
    """Returns the scripted (choice (n,), height (n,)) of each call after the fresh passes; records its inputs."""

    def __init__(self, script, fresh_height=0.5):
        self.script = list(script)
        self.fresh_height = fresh_height
        self.inputs = []
        self.calls = 0

    def __call__(self, x):
        self.calls += 1
        n = len(x)
        if self.calls <= FRESH_HEIGHT_PASSES:
            return np.zeros((n, 3)), np.full(n, self.fresh_height)
        self.inputs.append(x.copy())
        choice, height = self.script.pop(0)
        return np.eye(3)[np.asarray(choice)] * 5.0, np.asarray(height, dtype=float)


class CountingHold(HoldController):
    def __init__(self, n, mode):
        super().__init__(n, mode)
        self.acts = 0

    def act(self, obs_history):
        self.acts += 1
        return super().act(obs_history)


def guardian(planner, n):
    lows = [CountingHold(n, m) for m in POSES]
    return Guardian(n, planner, *lows), lows


def obs(n, reversed_=False):
    o = np.zeros((n, OBS_HISTORY_DIM))
    last = o[:, -OBS_DIM:]
    last[:, GRAVITY] = (0.0, 0.0, 1.0 if reversed_ else -1.0)
    last[:, FOOT_CONTACT] = 1.0
    return o


def test_the_chosen_controller_drives_each_env():
    planner = ScriptedPlanner([([0, 1, 2], [0.5, 0.5, 0.3]), ([2, 2, 0], [0.5, 0.5, 0.3])])
    g, lows = guardian(planner, 3)
    g.reset(np.arange(3))
    cmd = g.act(obs(3))
    np.testing.assert_array_equal(g.last_choice, [0, 1, 2])
    for i, mode in enumerate(POSES):
        np.testing.assert_array_equal(cmd.q_target[i], NOMINAL[mode].q)
    cmd = g.act(obs(3))
    np.testing.assert_array_equal(cmd.q_target, [NOMINAL[Mode.REVERSED].q] * 2 + [NOMINAL[Mode.STANDING].q])
    assert [c.acts for c in lows] == [2, 1, 2]  # the transition stand-in was not chosen in the second step


def test_dispatch_runs_only_the_controllers_in_use():
    lows = [CountingHold(4, m) for m in POSES]
    cmd = dispatch(np.array([2, 2, 0, 2]), lows, obs(4))
    assert [c.acts for c in lows] == [1, 0, 1]
    np.testing.assert_array_equal(cmd.q_target[2], NOMINAL[Mode.STANDING].q)


def test_planner_sees_its_own_height_and_choice_and_the_command_rule():
    # env 0 falls (transition, then low), env 1 keeps working while low (no fall: cmd stays 0)
    script = [([1, 0], [0.45, 0.30]), ([1, 0], [0.35, 0.30]), ([1, 0], [0.30, 0.30])]
    planner = ScriptedPlanner(script, fresh_height=0.52)
    g, _ = guardian(planner, 2)
    g.reset(np.arange(2))
    for _ in range(3):
        g.act(obs(2))
    first, second, third = planner.inputs
    np.testing.assert_allclose(
        first[:, PREV_HEIGHT], 0.52
    )  # a fresh env: the planner's own estimate, not INITIAL_HEIGHT_M
    np.testing.assert_array_equal(first[:, PREV_SIGMA], [[1, 0, 0], [1, 0, 0]])
    np.testing.assert_allclose(second[:, PREV_HEIGHT], [0.45, 0.30])
    np.testing.assert_array_equal(second[:, PREV_SIGMA], [[0, 1, 0], [1, 0, 0]])
    np.testing.assert_array_equal(second[:, CMD], [[1, 0, 0], [1, 0, 0]])  # 0.45 m is not low yet
    np.testing.assert_array_equal(
        third[:, CMD], [[0, 1, 0], [1, 0, 0]]
    )  # transition chosen and 0.35 m < LOW_HEIGHT_M (0.375 m)
    np.testing.assert_array_equal(g.cmd, [1, 0])


def test_cmd_2_after_the_reversed_mode_is_seen_for_the_settle_time():
    steps = 2 + SETTLE_STEPS
    planner = ScriptedPlanner([([1], [0.30])] * steps + [([2], [0.30])])
    g, _ = guardian(planner, 1)
    g.reset(np.arange(1))
    g.act(obs(1))
    g.act(obs(1))  # cmd 1 from here
    cmds = []
    for _ in range(SETTLE_STEPS):
        g.act(obs(1, reversed_=True))
        cmds.append(int(g.cmd[0]))
    assert cmds == [1] * (SETTLE_STEPS - 1) + [2]
    g.act(obs(1, reversed_=False))
    assert g.cmd[0] == 2  # latched while the recovery turns the robot over
    g.reset(np.arange(1))  # back to work: cmd 0, the working policy, a fresh height
    assert g.cmd[0] == 0 and g.last_choice[0] == Skill.WORKING and g.height_est_m[0] == INITIAL_HEIGHT_M


def test_the_fall_is_over_at_the_first_recovery_choice_after_a_transition():
    # env 0: work, transition, recovery (over from here), transition again (still over);
    # env 1: recovery with no fall before it (never over); env 2: transition, work, recovery.
    script = [([0, 2, 1], [0.5] * 3), ([1, 2, 0], [0.5] * 3), ([2, 0, 0], [0.5] * 3), ([1, 0, 2], [0.5] * 3)]
    g, _ = guardian(ScriptedPlanner(script), 3)
    assert isinstance(g, FallAware) and not isinstance(HoldController(1, Mode.REGULAR), FallAware)
    g.reset(np.arange(3))
    over = []
    for _ in range(4):
        g.act(obs(3))
        over.append(g.fall_over().copy())
    np.testing.assert_array_equal(over, [[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 1]])
    g.reset(np.array([0]))  # a new episode
    np.testing.assert_array_equal(g.fall_over(), [0, 0, 1])


def test_reversed_before_the_fall_does_not_raise_the_command():
    planner = ScriptedPlanner([([0], [0.30])] * (SETTLE_STEPS + 2))
    g, _ = guardian(planner, 1)
    g.reset(np.arange(1))
    for _ in range(SETTLE_STEPS + 2):
        g.act(obs(1, reversed_=True))
    assert g.cmd[0] == 0


@pytest.fixture
def untrained_planner_shipped(tmp_path, monkeypatch):
    """A planner file (untrained weights) and the transition policy standing in for recovery, as if shipped."""
    torch.manual_seed(0)
    planner = tmp_path / "planner.pt"
    torch.save(planner_record(PlannerNet(), command="test"), planner)
    files = {"planner": planner, "recovery": shipped_policy_path("transition")}
    monkeypatch.setattr(
        "gyf.controllers.registry.shipped_policy_path", lambda name: files.get(name, shipped_policy_path(name))
    )


def test_gyf_hold_runs_a_ball_rollout_without_a_working_stand_in(untrained_planner_shipped):
    assert {"gyf", "gyf-hold"} <= set(CONTROLLERS)
    g = make_controller("gyf-hold", 2)
    assert isinstance(g, Guardian) and g.controllers[0].name == "hold[standing]"
    assert not needs_stand_in("gyf-hold", "ball_contact") and needs_stand_in("hold", "ball_contact")
    assert not needs_stand_in("hold", "start")
    # Were a stand-in built, the unknown working name would raise.
    r = run_rollouts(
        "gyf-hold",
        "ball",
        2,
        seed=0,
        env_cfg=EnvCfg(SimCfg(num_envs=2, nthread=1)),
        show_progress=False,
        working="none",
    )
    assert r.summary["controller"] == "gyf-hold" and "working_policy" not in r.summary
    assert r.summary["unstable_resets"] == 0
    assert np.isfinite(r.peaks["peak_contact_force_n"]).all()


def test_gyf_hold_renders_without_a_working_stand_in(untrained_planner_shipped, tmp_path):
    from gyf.evaluation.video import render_rollout

    out = tmp_path / "clip.mp4"
    frames = render_rollout("gyf-hold", "ball", 0, out, width=64, height=48, working="none")
    assert frames == 200 and out.stat().st_size > 1000  # 1 s standing + 3 s at 50 fps
