"""The planner: labelling rules, data collection, network, supervised training and its command."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from gyf.cli import main
from gyf.controllers.guardian import FRESH_HEIGHT_PASSES
from gyf.controllers.planner import (
    CMD,
    PLANNER_INPUT_DIM,
    PREV_HEIGHT,
    PREV_SIGMA,
    PlannerNet,
    load_planner,
    planner_input,
)
from gyf.controllers.planner_rules import (
    FALL_ACC_M_S2,
    INITIAL_HEIGHT_M,
    LOW_HEIGHT_M,
    SETTLE_STEPS,
    LabelStateMachine,
    Skill,
    reversed_in_obs,
    update_cmd,
)
from gyf.errors import UserError
from gyf.sim.batch_sim import SimCfg
from gyf.sim.command import PDCommand
from gyf.sim.physics import kinematic_acc, peak_acc_magnitude
from gyf.sim.randomization import RandomizationCfg
from gyf.tasks.fall_env import EnvCfg, FallEnv
from gyf.tasks.modes import REGULAR, Mode
from gyf.tasks.observations import ANG_VEL, FOOT_CONTACT, GRAVITY, OBS_DIM, OBS_HISTORY_DIM
from gyf.tasks.scenarios import get_scenario
from gyf.training.planner_data import PlannerDataCfg, collect, com_height_m, load_dataset, save_dataset
from gyf.training.planner_train import PlannerTrainCfg, false_alarm_fraction, fit, loss_terms, outputs, split_rollouts
from gyf_cli import run_gyf

# Low-level controllers that need no trained file besides the shipped transition policy; the
# regular pose held by PD is knocked over by the ball, so the rollouts fall.
TINY = PlannerDataCfg(
    rollouts=6,
    env=EnvCfg(SimCfg(num_envs=4, nthread=1)),
    working="hold-regular",
    recovery="hold-reversed",
    working_s=0.2,
    horizon_s=0.8,
    ball_probability=0.75,
    drop_fraction=0.0,
    standing_fraction=0.0,
    ledge_fraction=0.0,
)


@pytest.fixture(scope="module")
def tiny_data():
    return collect(TINY, show_progress=False)


# --- rules --------------------------------------------------------------------------


def run_machine(acc, prev_h, mode, armed, airborne=None, airborne_steps=0):
    """Feed one env's hand-built sequences (T,) through the label machine; (cmd, sigma, prev_sigma, done) as (T,) arrays."""
    m = LabelStateMachine(1, airborne_steps)
    m.reset(np.arange(1))
    airborne = np.zeros(len(acc), dtype=bool) if airborne is None else airborne
    rows = [
        m.step(np.array([a]), np.array([h]), np.array([md]), np.array([ar]), np.array([air]))
        for a, h, md, ar, air in zip(acc, prev_h, mode, armed, airborne)
    ]
    return tuple(np.array([getattr(r, k)[0] for r in rows]) for k in ("cmd", "sigma", "prev_sigma", "done"))


def test_label_machine_fall_low_height_reversed_recovery_and_end():
    n1, n2 = 5, 3 + SETTLE_STEPS + 4
    T = n1 + n2 + SETTLE_STEPS
    acc = np.full(T, 5.0)
    acc[1] = 80.0  # a spike while not armed (the rise) is no fall
    acc[n1] = 45.0
    prev_h = np.full(T, 0.52)
    prev_h[n1 + 2 :] = 0.33  # low from the step after next
    mode = np.full(T, Mode.NONE)
    mode[n1 + 3 : n1 + n2] = Mode.REVERSED
    mode[n1 + n2 :] = Mode.REGULAR
    armed = np.arange(T) >= 3
    cmd, sigma, prev_sigma, done = run_machine(acc, prev_h, mode, armed)

    assert (sigma[:n1] == Skill.WORKING).all() and (cmd[:n1] == 0).all()
    assert sigma[n1] == Skill.TRANSITION and cmd[n1] == 0  # the spike switches the target at once
    assert cmd[n1 + 1] == 0  # previous height 0.52 m: still up
    assert cmd[n1 + 2] == 1 and sigma[n1 + 2] == Skill.TRANSITION  # previous target transition, previous height 0.33 m
    first_settled = n1 + 3 + SETTLE_STEPS - 1
    assert (cmd[n1 + 2 : first_settled] == 1).all()
    assert cmd[first_settled] == 2 and sigma[first_settled] == Skill.RECOVERY
    assert (sigma[first_settled:] == Skill.RECOVERY).all()  # latched while turning over and once regular
    np.testing.assert_array_equal(prev_sigma[1:], sigma[:-1])
    assert prev_sigma[0] == Skill.WORKING
    assert not done[: T - 1].any() and done[T - 1]  # regular for SETTLE_STEPS after the fall: the rollout ends


def test_label_machine_regular_start_does_not_end_a_rollout_and_a_small_knock_is_no_fall():
    T = 3 * SETTLE_STEPS
    acc = np.full(T, FALL_ACC_M_S2 - 1.0)
    cmd, sigma, _, done = run_machine(acc, np.full(T, 0.30), np.full(T, Mode.REGULAR), np.ones(T, dtype=bool))
    assert (sigma == Skill.WORKING).all() and (cmd == 0).all() and not done.any()


def test_the_fall_rule_reads_the_trunk_acceleration_without_gravity_at_the_substeps_peak():
    """An accelerometer at rest reads -g (|a| = 0), in free fall 0 (|a| = g); a 31 m/s² substep passes the rule."""
    g = 9.81
    rest = np.tile([0.0, 0.0, g], (4, 1))  # a - g with a = 0 (gravity along -z)
    free_fall = np.zeros((4, 3))
    jolt = rest.copy()
    jolt[2, 0] = 31.0  # one substep of 31 m/s² forward
    peak = peak_acc_magnitude(kinematic_acc(np.stack([rest, free_fall, jolt])))  # (3 environments, 4 substeps, 3)
    np.testing.assert_allclose(peak, [0.0, g, 31.0], atol=0.01)
    assert list(peak > FALL_ACC_M_S2) == [False, False, True]


def test_label_machine_can_take_a_free_fall_for_a_fall_once_armed():
    """Over an edge |a| reads 9.8 (no spike): with airborne_steps = 3, 3 steps with no foot down switch the target."""
    T = 12
    airborne = np.zeros(T, dtype=bool)
    airborne[1:3] = True  # a 2-step hop while not armed, then one while armed: neither is a fall
    airborne[4:6] = True
    airborne[7:] = True  # over the edge
    armed = np.arange(T) >= 4
    args = (np.full(T, 9.8), np.full(T, 0.45), np.full(T, Mode.NONE))
    _, sigma, _, _ = run_machine(*args, armed, airborne, airborne_steps=3)
    assert (sigma[:9] == Skill.WORKING).all() and (sigma[9:] == Skill.TRANSITION).all()
    # Off by default (the shipped planner's rules), and never before the trigger is armed.
    _, sigma, _, _ = run_machine(*args, armed, airborne)
    assert (sigma == Skill.WORKING).all()
    _, sigma, _, _ = run_machine(*args, np.zeros(T, bool), np.ones(T, bool), airborne_steps=3)
    assert (sigma == Skill.WORKING).all()


def test_label_machine_treats_a_robot_on_its_back_as_fallen_even_without_a_spike():
    T = 2 + SETTLE_STEPS
    mode = np.array([Mode.NONE] + [Mode.REVERSED] * (T - 1))
    cmd, sigma, _, _ = run_machine(np.zeros(T), np.full(T, 0.30), mode, np.zeros(T, dtype=bool))
    assert sigma[0] == Skill.WORKING and sigma[1] == Skill.TRANSITION
    assert cmd[1] == 0 and cmd[2] == 1 and cmd[-1] == 2 and sigma[-1] == Skill.RECOVERY


def test_update_cmd_needs_the_transition_choice_and_a_low_height():
    cmd0 = np.zeros(4, dtype=np.int64)
    prev_sigma = np.array([Skill.WORKING, Skill.TRANSITION, Skill.TRANSITION, Skill.RECOVERY])
    h = np.array([0.30, 0.30, LOW_HEIGHT_M + 0.01, 0.30])
    np.testing.assert_array_equal(update_cmd(cmd0, prev_sigma, h, np.zeros(4, dtype=bool)), [0, 1, 0, 0])
    # cmd 2 needs cmd 1 first; once raised it never drops, whatever the inputs.
    np.testing.assert_array_equal(
        update_cmd(np.array([0, 1, 2]), np.zeros(3, int), np.full(3, 0.5), np.ones(3, bool)), [0, 2, 2]
    )


def flat_obs(gravity_z: float, feet: int, ang_vel: float) -> np.ndarray:
    o = np.zeros((1, OBS_HISTORY_DIM))
    last = o[:, -OBS_DIM:]
    last[:, GRAVITY] = (0.0, 0.0, gravity_z)
    last[:, FOOT_CONTACT][:, :feet] = 1.0
    last[:, ANG_VEL] = (ang_vel, 0.0, 0.0)
    return o


def test_reversed_is_judged_from_gravity_feet_and_body_rate():
    assert reversed_in_obs(flat_obs(0.97, 4, 0.1))[0]
    assert not reversed_in_obs(flat_obs(-0.97, 4, 0.1))[0]  # regular
    assert not reversed_in_obs(flat_obs(0.97, 3, 0.1))[0]  # a foot in the air
    assert not reversed_in_obs(flat_obs(0.97, 4, 2.0))[0]  # still rolling
    assert not reversed_in_obs(flat_obs(0.70, 4, 0.1))[0]  # on its side


# --- CoM height ---------------------------------------------------------------------


def test_batched_com_height_is_the_kinematic_com_and_leaves_the_dynamics_alone():
    cfg = EnvCfg(SimCfg(num_envs=3, nthread=1), randomization=RandomizationCfg(enabled=False))
    probed, plain = (FallEnv(get_scenario("drop"), cfg, seed=5) for _ in range(2))
    probed.reset()
    plain.reset()
    hold = PDCommand(np.tile(REGULAR.q, (3, 1)), np.ones(3))
    for _ in range(12):  # falling and landing: the CoM moves at up to ~1.4 m/s
        h = com_height_m(probed.sim)
        probed.step(hold)
        plain.step(hold)
    h = com_height_m(probed.sim)
    ref = np.array([probed.kin.robot_com(q)[2] for q in probed.sim.qpos])
    np.testing.assert_allclose(h, ref, atol=1e-9)
    assert 0.05 < h.min() and h.max() < 0.5
    np.testing.assert_array_equal(probed.sim.qpos, plain.sim.qpos)
    np.testing.assert_array_equal(probed.sim.qvel, plain.sim.qvel)


# --- data ---------------------------------------------------------------------------


def test_dataset_shapes_and_labels_follow_the_rules(tiny_data):
    ds = tiny_data
    n = len(ds.sigma)
    assert ds.obs_history.shape == (n, 138) and ds.obs_history.dtype == np.float32
    for k in ("cmd", "prev_height_m", "prev_sigma", "sigma", "height_m", "mode", "rollout", "step"):
        assert getattr(ds, k).shape == (n,)
    assert ds.num_rollouts == 6 and ds.rollout_end.shape == (6,)
    max_steps = round((TINY.working_s + TINY.horizon_s) / 0.02)
    np.testing.assert_array_equal(ds.rollout, np.sort(ds.rollout))  # stored rollout after rollout
    for r in range(ds.num_rollouts):
        m = ds.rollout == r
        np.testing.assert_array_equal(ds.step[m], np.arange(m.sum()))
        assert m.sum() <= max_steps
        assert ds.cmd[m][0] == 0 and ds.sigma[m][0] == Skill.WORKING and ds.prev_sigma[m][0] == Skill.WORKING
        np.testing.assert_array_equal(ds.prev_sigma[m][1:], ds.sigma[m][:-1])
        # The previous-height input is the true previous CoM height plus 2 cm noise.
        err = ds.prev_height_m[m][1:] - ds.height_m[m][:-1]
        assert np.abs(err).max() < 5 * TINY.height_input_noise_m and 0.005 < err.std() < 0.04
        if not ds.rollout_ball[r]:
            assert (ds.sigma[m] == Skill.WORKING).all()  # PD-held regular pose, no ball: nothing falls
    np.testing.assert_array_equal(ds.sigma == Skill.RECOVERY, ds.cmd == 2)
    assert ((ds.cmd >= 1) <= (ds.sigma >= Skill.TRANSITION)).all()  # cmd 1 only after the fall
    assert ds.stats["rollouts_fallen"] >= 2 and ds.stats["rollouts_with_ball"] == int(ds.rollout_ball.sum())
    assert 0 < ds.rollout_ball.sum() < 6  # ball_probability 0.75
    assert 0.1 < ds.height_m.min() and ds.height_m.max() < 0.45  # the regular pose and lower


def test_collection_is_seeded(tiny_data):
    again = collect(TINY, show_progress=False)
    for k in ("obs_history", "cmd", "prev_height_m", "sigma", "height_m", "rollout"):
        np.testing.assert_array_equal(getattr(again, k), getattr(tiny_data, k))
    other = collect(replace(TINY, rollouts=2, seed=1), show_progress=False)
    assert not np.array_equal(other.height_m[:20], tiny_data.height_m[:20])


def test_dataset_round_trip_and_bad_files(tiny_data, tmp_path):
    path = tmp_path / "d.npz"
    save_dataset(tiny_data, path)
    back = load_dataset(path)
    np.testing.assert_array_equal(back.obs_history, tiny_data.obs_history)
    assert back.config["seed"] == TINY.seed and back.config["working"] == "hold-regular"
    assert back.stats == tiny_data.stats
    with pytest.raises(UserError, match="not found"):
        load_dataset(tmp_path / "none.npz")
    (tmp_path / "text.npz").write_text("not data")
    with pytest.raises(UserError, match="not an .npz archive"):
        load_dataset(tmp_path / "text.npz")
    bad = replace(tiny_data, obs_history=tiny_data.obs_history[:, :100])
    save_dataset(bad, tmp_path / "bad.npz")
    with pytest.raises(UserError, match=r"obs_history has shape \(\d+, 100\)"):
        load_dataset(tmp_path / "bad.npz")
    short = replace(tiny_data, cmd=tiny_data.cmd[:-1])
    save_dataset(short, tmp_path / "short.npz")
    with pytest.raises(UserError, match="cmd has shape"):
        load_dataset(tmp_path / "short.npz")


# --- network and training -----------------------------------------------------------


def test_planner_input_layout_and_output_shapes():
    obs = np.arange(2 * 138, dtype=np.float64).reshape(2, 138)
    x = planner_input(obs, np.array([0, 2]), np.array([0.3, 0.5]), np.array([1, 0]))
    assert x.shape == (2, PLANNER_INPUT_DIM) == (2, 145) and x.dtype == np.float32
    np.testing.assert_array_equal(x[:, CMD], [[1, 0, 0], [0, 0, 1]])
    np.testing.assert_array_equal(x[:, PREV_SIGMA], [[0, 1, 0], [1, 0, 0]])
    np.testing.assert_allclose(x[:, PREV_HEIGHT], [0.3, 0.5])
    logits, h = PlannerNet().predict(x)
    assert logits.shape == (2, 3) and h.shape == (2,)


def test_normalization_leaves_the_one_hots_alone():
    net = PlannerNet((16,))
    x = torch.randn(50, PLANNER_INPUT_DIM) * 3 + 1
    net.fit_normalization(x, torch.rand(50))
    assert torch.all(net.input_mean[CMD] == 0) and torch.all(net.input_std[PREV_SIGMA] == 1)
    assert abs(float(net.input_mean[PREV_HEIGHT]) - float(x[:, PREV_HEIGHT].mean())) < 1e-6


def synthetic(n: int, seed: int):
    """Skill = cmd, except transition where o_k's first value is large; height linear in another value."""
    g = np.random.default_rng(seed)
    obs = g.normal(size=(n, 138))
    cmd = g.integers(0, 3, size=n)
    sigma = np.where((cmd == 0) & (obs[:, 0] > 0.5), 1, cmd)
    h = 0.3 + 0.05 * obs[:, 1]
    x = planner_input(obs, cmd, h + 0.01 * g.normal(size=n), g.integers(0, 3, size=n))
    return torch.from_numpy(x), torch.from_numpy(sigma), torch.from_numpy(h.astype(np.float32))


def test_a_few_epochs_reduce_the_loss():
    torch.manual_seed(0)
    net = PlannerNet()
    cfg = PlannerTrainCfg(epochs=4, batch_size=256)
    train, val = synthetic(3000, 0), synthetic(500, 1)
    net.fit_normalization(train[0], train[2])
    before = sum(float(v) for v in loss_terms(net, *outputs(net, val[0]), val[1], val[2]))
    history = fit(net, cfg, train, val, show_progress=False)
    assert len(history) == 4
    assert history[-1]["val_loss"] < 0.3 * before
    assert history[-1]["train_loss"] < history[0]["train_loss"]


def test_held_out_split_is_by_whole_rollouts():
    train, val = split_rollouts(20, 0.1, seed=0)
    assert len(val) == 2 and len(train) == 18 and not set(train) & set(val)
    assert sorted([*train, *val]) == list(range(20))
    assert len(split_rollouts(2, 0.01, seed=0)[1]) == 1
    with pytest.raises(UserError, match="at least 2"):
        split_rollouts(1, 0.1, seed=0)


# --- gyf train planner ----------------------------------------------------------------

TINY_FLAGS = [
    "--collect.rollouts", "4", "--collect.env.sim.num-envs", "4", "--collect.env.sim.nthread", "1", "--collect.working", "hold-regular",
    "--collect.recovery", "hold-reversed", "--collect.working-s", "0.2", "--collect.horizon-s", "0.6", "--epochs", "2",
    "--false-alarm-rollouts", "4",
]  # fmt: skip


def _constant_planner(skill: Skill):
    """A planner stand-in that always picks ``skill`` and estimates the standing height."""

    def predict(x):
        logits = np.zeros((len(x), 3))
        logits[:, skill] = 1.0
        return logits, np.full(len(x), 0.45)

    return predict


def test_false_alarms_count_the_starts_that_leave_the_working_policy_before_the_ball():
    cfg = replace(TINY, recovery="hold-reversed")
    assert false_alarm_fraction(_constant_planner(Skill.WORKING), cfg, 4) == 0.0
    assert false_alarm_fraction(_constant_planner(Skill.TRANSITION), cfg, 4) == 1.0

    calls = []

    def late(x):  # the working policy for 10 steps (after the fresh height passes), then transition in robot 0 only
        calls.append(len(x))
        logits, h = _constant_planner(Skill.WORKING)(x)
        if len(calls) > FRESH_HEIGHT_PASSES + 10:
            logits[0] = [0.0, 1.0, 0.0]
        return logits, h

    assert false_alarm_fraction(late, cfg, 4) == 0.25


def test_train_planner_end_to_end_and_ship(tmp_path, monkeypatch, capsys):
    shipped = tmp_path / "shipped" / "planner.pt"
    shipped.parent.mkdir()
    monkeypatch.setattr("gyf.training.planner_train.shipped_policy_path", lambda name: shipped.parent / f"{name}.pt")
    log = tmp_path / "log"
    assert main(["train", "planner", *TINY_FLAGS, "--log-dir", str(log), "--ship"]) == 0
    out = capsys.readouterr().out
    assert "held-out rollouts 1" in out and "accuracy" in out and "false alarms" in out
    metrics = json.loads((log / "metrics.json").read_text())
    held = metrics["held_out"]
    assert 0.0 <= held["accuracy"] <= 1.0 and np.sum(held["confusion"]) == held["steps"] > 0
    assert 0.0 < held["height_mae_m"] < 0.2
    assert (
        "| target \\ chosen |" in (log / "report.md").read_text() and "false alarms" in (log / "report.md").read_text()
    )
    assert metrics["false_alarm_rollouts"] == 4 and metrics["false_alarm_fraction"] in (0.0, 0.25, 0.5, 0.75, 1.0)
    net, info = load_planner(shipped)
    assert info["command"].startswith("gyf train planner --collect.rollouts 4")
    assert (
        info["data_cfg"]["rollouts"] == 4
        and info["train_cfg"]["epochs"] == 2
        and info["hidden_dims"] == [512, 256, 128]
    )
    assert torch.equal(
        torch.load(log / "planner.pt", weights_only=False)["state_dict"]["mlp.0.weight"], net.mlp[0].weight
    )
    # Training again from the saved data collects nothing and reads the same rollouts.
    assert (
        main(
            [
                "train",
                "planner",
                "--data",
                str(log / "data.npz"),
                "--epochs",
                "1",
                "--false-alarm-rollouts",
                "0",
                "--log-dir",
                str(tmp_path / "again"),
            ]
        )
        == 0
    )
    again = json.loads((tmp_path / "again" / "metrics.json").read_text())
    assert again["held_out"]["steps"] == held["steps"] and "false_alarm_fraction" not in again


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--data", "/no/such/data.npz"], "planner data file '/no/such/data.npz' not found"),
        (["--collect.working", "jetpack"], "unknown controller 'jetpack'"),
        (["--collect.working", "hold", "--collect.working-checkpoint", "x.pt"], "takes no --checkpoint"),
        (["--collect.rollouts", "0"], "must be positive"),
        (["--epochs", "0"], "--epochs must be positive"),
        (["--false-alarm-rollouts", "-1"], "--false-alarm-rollouts must be 0 (off) or positive"),
    ],
)
def test_train_planner_bad_input_is_one_line(args, needle, tmp_path):
    p = run_gyf("train", "planner", "--log-dir", tmp_path, *args, timeout=120)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], p.stderr


def test_standing_starts_are_labelled_working_until_the_ball():
    # working = the standing pose held by PD: it stands until the ball (always, here) knocks it over.
    cfg = replace(TINY, rollouts=4, standing_fraction=0.5, working="hold", standing_working_s=0.4, ball_probability=1.0)
    ds = collect(cfg, show_progress=False)
    ball_step = int(round(0.4 / 0.02))
    for r in (2, 3):  # after the two rollouts that start near the regular mode
        steps = np.flatnonzero(ds.rollout == r)
        assert ds.height_m[steps[0]] > 0.35  # a standing start (CoM 0.28 m in the regular mode)
        assert (ds.sigma[steps[:ball_step]] == Skill.WORKING).all()
    assert ds.rollout_ball[2:].all()
    assert ds.stats["rollouts_fallen_before_ball_step"] == 0


def test_drop_starts_are_labelled_falling_from_the_first_step():
    ds = collect(replace(TINY, rollouts=4, drop_fraction=0.5), show_progress=False)
    firsts = [int(np.flatnonzero(ds.rollout == r)[0]) for r in range(ds.num_rollouts)]
    # Two rollouts from the standing-up scenario, then two drops (in the air, never the working policy).
    assert [int(ds.sigma[i]) for i in firsts] == [Skill.WORKING, Skill.WORKING, Skill.TRANSITION, Skill.TRANSITION]
    drops = np.isin(ds.rollout, [2, 3])
    assert (ds.sigma[drops] != Skill.WORKING).all()
    # The first step switches away from the working policy a fresh Guardian starts with.
    assert [int(ds.prev_sigma[i]) for i in firsts[2:]] == [Skill.WORKING, Skill.WORKING]
    assert not ds.rollout_ball[2:].any()
    # The first previous-height input is the Guardian's start value (the regular mode's 0.30 m) plus
    # the 2 cm noise, wherever the robot starts: a drop's CoM is higher, and the planner must see that.
    first_in = ds.prev_height_m[firsts]
    assert np.abs(first_in - INITIAL_HEIGHT_M).max() < 5 * TINY.height_input_noise_m
    assert (ds.height_m[firsts[2:]] > INITIAL_HEIGHT_M + 0.05).all()
    told = collect(replace(TINY, rollouts=4, drop_fraction=0.5, true_first_height=True), show_progress=False)
    np.testing.assert_array_equal(told.height_m, ds.height_m)  # the input does not change the rollouts
    err = told.prev_height_m[firsts] - told.height_m[firsts]
    assert np.abs(err).max() < 5 * TINY.height_input_noise_m


def test_drop_scenarios_share_the_drops_and_flight_reads_working_until_touchdown():
    cfg = replace(TINY, rollouts=4, drop_fraction=0.5, drop_scenarios=("drop", "drop_code"), drop_prev_working=True)
    ds = collect(cfg, show_progress=False)
    code_start = np.flatnonzero(ds.rollout == 3)[0]
    # Rollout 3 starts as drop_code does: nose up near vertical (pitch -90 deg +- 69 deg), so the
    # trunk's forward axis points up and gravity in the body frame has a negative x component.
    g_x = ds.obs_history[code_start, -OBS_DIM:][GRAVITY][0]
    assert g_x < -np.sin(np.radians(90 - 69)) + 0.1
    for r in (2, 3):
        steps = np.flatnonzero(ds.rollout == r)
        contact = (ds.obs_history[steps, -OBS_DIM:][:, FOOT_CONTACT] > 0.5).any(axis=1)
        first_touch = int(np.argmax(contact))
        assert contact.any() and first_touch > 0
        # Until a foot is down the input says "working"; the label says transition throughout.
        assert (ds.prev_sigma[steps[:first_touch]] == Skill.WORKING).all()
        assert (ds.sigma[steps] == Skill.TRANSITION).all()
        assert (ds.prev_sigma[steps[first_touch + 1 :]] == ds.sigma[steps[first_touch:-1]]).all()


def test_a_drop_scenario_that_is_not_a_drop_is_refused():
    with pytest.raises(UserError, match="drop-scenarios: 'stage' is not a drop"):
        collect(replace(TINY, drop_fraction=0.5, drop_scenarios=("stage",)), show_progress=False)


def test_a_handover_lag_keeps_the_working_policy_driving_and_the_input_says_so():
    cfg = replace(TINY, rollouts=8, drop_fraction=0.5)  # rollouts 4-7 start in the air, labelled falling
    lagged = collect(replace(cfg, handover_lag_steps=8), show_progress=False)
    prompt = collect(cfg, show_progress=False)
    leads = []
    for ds in (lagged, prompt):
        for r in range(4, 8):
            steps = np.flatnonzero(ds.rollout == r)
            assert (ds.sigma[steps] == Skill.TRANSITION).all()  # the labels do not lag
            lead = int(np.argmax(ds.prev_sigma[steps] != Skill.WORKING))  # steps whose input says "working"
            assert (ds.prev_sigma[steps[lead:]] == Skill.TRANSITION).all()
            leads.append(lead)
    # Without a lag only the first step follows the working policy a fresh Guardian starts with; with
    # one, the working policy drove for U{0..8} steps, and the hold-regular pose it drove in the air
    # leaves different states behind.
    assert leads[4:] == [1, 1, 1, 1]
    assert all(1 <= lead <= 9 for lead in leads[:4]) and max(leads[:4]) > 1
    longest = 4 + int(np.argmax(leads[:4]))
    a, b = (np.flatnonzero(ds.rollout == longest) for ds in (lagged, prompt))
    assert not np.allclose(lagged.obs_history[a[3]], prompt.obs_history[b[3]])


def test_a_negative_handover_lag_is_refused():
    with pytest.raises(UserError, match="handover-lag-steps must be 0"):
        collect(replace(TINY, handover_lag_steps=-1), show_progress=False)
