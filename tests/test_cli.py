"""Bad input: one line on stderr naming the problem, exit status 2, no traceback."""

import json

import pytest

from gyf.cli import main
from gyf_cli import run_gyf


def run_cli(*args):
    p = run_gyf(*args, timeout=120)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize(
    "args,needle",
    [
        (["eval", "--scenario", "moon"], "unknown scenario 'moon'"),
        (["eval", "--controller", "jetpack"], "unknown controller 'jetpack'"),
        (["eval", "--rollouts", "0"], "--rollouts must be positive"),
        (["eval", "--rollouts", "-5"], "--rollouts must be positive"),
        (["eval", "--rollouts", "many"], "--rollouts"),
        (["eval", "--out", "/proc/gyf-cannot-write"], "cannot write to '/proc/gyf-cannot-write'"),
        (["eval", "--no-such-flag"], "Unrecognized options"),
        (["render", "--out", "clip.gif"], "--out must end in .mp4"),
        (
            ["fly"],
            "unknown command 'fly' (choose from eval, suite, bench, render, export, ship, curves, model, deploy, train, reproduce, robustness)",
        ),
        (
            ["eval", "--env.sim.action-delay-s", "0.013"],
            "--env.sim.action-delay-s must be a non-negative multiple of the 0.005 s",
        ),
        (["eval", "--env.sim.action-delay-s", "-0.02"], "--env.sim.action-delay-s must be a non-negative multiple"),
        (["eval", "--env.sim.num-envs", "0"], "--env.sim.num-envs must be positive"),
        (["eval", "--env.randomization.friction", "0", "1"], "--env.randomization.friction must be positive"),
        (["eval", "--env.noise.gravity", "-1"], "--env.noise.gravity must be a non-negative half-width"),
        (["eval", "--env.noise.imu-dropout-s", "0.03"], "--env.noise.imu-dropout-s must be a non-negative multiple"),
        (["eval", "--env.sim.effort-scale", "0"], "--env.sim.effort-scale must be a positive number"),
        (["eval", "--controller", "damping", "--checkpoint", "x.pt"], "takes no --checkpoint"),
        (["eval", "--env.sim.impratio", "0"], "--env.sim.impratio must be a positive number"),
        (["eval", "--controller", "gyf", "--policy", "transition"], "--policy expects NAME=FILE"),
        (
            ["eval", "--controller", "damping", "--policy", "transition=x.pt"],
            "loads no policy 'transition' (it loads: standing)",
        ),
        (["eval", "--controller", "gyf", "--policy", "transition=/no/t.pt"], "policy file '/no/t.pt' not found"),
        (
            ["train", "transition", "--task.env.sim.impratio", "nan"],
            "--task.env.sim.impratio must be a positive number",
        ),
        (["train", "planner", "--collect.env.sim.nthread", "0"], "--collect.env.sim.nthread must be positive"),
        (["train", "transition", "--task.scenario", "moon"], "unknown scenario 'moon'"),
        (["train", "transition", "--ppo.schedule", "linear"], "--ppo.schedule must be 'adaptive' or 'fixed'"),
        (["train", "transition", "--resume=/no/such.pt"], "checkpoint file '/no/such.pt' not found"),
        (["curves", "--progress", "/no/progress.csv"], "not found"),
    ],
)
def test_bad_input_gives_one_line_error(args, needle):
    code, out, err = run_cli(*args)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0]
    assert "Traceback" not in err


def test_malformed_and_unknown_config_files(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("rollouts = [\n")
    assert main(["eval", "--config", str(bad)]) == 2
    assert "malformed config file" in capsys.readouterr().err
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("rollout = 5\n")
    assert main(["eval", "--config", str(unknown)]) == 2
    assert "unknown key(s) rollout" in capsys.readouterr().err
    wrong_type = tmp_path / "type.json"
    wrong_type.write_text(json.dumps({"rollouts": "ten"}))
    assert main(["eval", "--config", str(wrong_type)]) == 2
    assert "key 'rollouts' must be int" in capsys.readouterr().err
    missing = tmp_path / "missing.toml"
    assert main(["eval", "--config", str(missing)]) == 2
    assert "cannot read config file" in capsys.readouterr().err


def test_config_file_sets_defaults_and_flags_override(tmp_path):
    cfg = tmp_path / "eval.toml"
    out = tmp_path / "res"
    cfg.write_text(
        f'controller = "hold"\nscenario = "drop"\nrollouts = 3\nseed = 7\nout = "{out}"\n[env.sim]\nnum_envs = 3\n'
    )
    assert main(["eval", "--config", str(cfg), "--rollouts", "2", "--env.sim.num-envs", "2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "hold" and summary["seed"] == 7 and summary["rollouts"] == 2


def test_render_writes_an_mp4(tmp_path):
    out = tmp_path / "clip.mp4"
    code, stdout, err = run_cli("render", "--scenario", "drop", "--out", str(out), "--width", "96", "--height", "64")
    assert code == 0, err
    data = out.read_bytes()
    assert len(data) > 1000 and data[4:8] == b"ftyp"  # an MP4 container
    assert "150 frames" in stdout


def _progress_csv(path, rows):
    from gyf.training.trainer import CURVE_COLUMNS

    lines = [",".join(CURVE_COLUMNS)]
    for it in range(1, rows + 1):
        values = {"iteration": it, "env_steps": it * 1000, "wall_s": it * 2.0, "mean_step_reward": -1.0 / it}
        lines.append(",".join(str(values.get(c, 0.5)) for c in CURVE_COLUMNS))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_curves_compares_runs_against_wall_clock(tmp_path):
    a, b = _progress_csv(tmp_path / "a.csv", 5), _progress_csv(tmp_path / "b.csv", 8)
    out = tmp_path / "cmp.png"
    code, _, err = run_cli(
        "curves", "--progress", str(a), str(b), "--labels", "a", "b", "--x", "wall", "--out", str(out)
    )
    assert code == 0, err
    assert out.stat().st_size > 10_000
    code, _, err = run_cli("curves", "--progress", str(a), str(b), "--labels", "only-one", "--out", str(out))
    assert code == 2 and "--labels gives 1 name(s) for 2 progress file(s)" in err
    code, _, err = run_cli("curves", "--progress", str(a), "--max-steps", "3000", "--out", str(out))
    assert code == 0, err
    code, _, err = run_cli("curves", "--progress", str(a), "--max-steps", "10", "--out", str(out))
    assert code == 2 and "no iteration within 10 environment steps" in err
    (tmp_path / "short.csv").write_text("iteration,env_steps\n1,2\n")
    code, _, err = run_cli("curves", "--progress", str(tmp_path / "short.csv"), "--out", str(out))
    assert code == 2 and "lacks the column(s) wall_s" in err


def test_policy_flag_repeats_and_every_entry_counts():
    from gyf.cli.evaluate import EvalCmd
    from gyf.cli.parsing import parse

    cmd = parse("eval", EvalCmd, ["--policy", "transition=a.pt", "--policy", "planner=b.pt"])
    assert cmd.policy == ("transition=a.pt", "planner=b.pt")
