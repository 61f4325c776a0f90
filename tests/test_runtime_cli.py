"""gyf export --guardian, gyf deploy, gyf deploy bench and gyf deploy plot from the command line."""

import json
import shutil
import sys

import pytest

import gyf.runtime.guardian_export as guardian_export
from gyf.cli import main
from gyf.runtime.manifest import MANIFEST_NAME
from gyf.runtime.runtime import RuntimeCfg, run
from runtime_support import ScriptedRobot, exported, standing_state


def test_export_guardian_prints_each_files_check(monkeypatch, tmp_path, capsys):
    root, _, checks = exported()
    monkeypatch.setattr(guardian_export, "export_guardian", lambda out, name: (root / MANIFEST_NAME, checks))
    assert main(["export", "--guardian", "--out", str(tmp_path / "g")]) == 0
    out = capsys.readouterr().out
    assert out.count("onnxruntime matches torch") == 4 and "manifest.json" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["export", "--guardian", "--out", "x.onnx"], "writes a folder"),
        (["export", "--guardian", "--checkpoint", "a.pt", "--out", "d"], "--checkpoint"),
        (["deploy", "--guardian", "/nonexistent/g"], "not found"),
        (["deploy", "--scenario", "nope"], "unknown scenario"),
        (["deploy", "--rollouts", "0"], "--rollouts must be positive"),
        (["deploy", "--robot", "go1", "--model", "go1.xml"], "--model is for the simulated robot (--robot sim)"),
        (["deploy", "plot", "/nonexistent/run.gyflog"], "not found"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_deploy_refuses_a_manifest_of_another_version(tmp_path, capsys):
    root = tmp_path / "g"
    shutil.copytree(exported()[0], root)
    d = json.loads((root / MANIFEST_NAME).read_text())
    (root / MANIFEST_NAME).write_text(json.dumps({**d, "version": 0}))
    assert main(["deploy", "--guardian", str(root), "--out", str(tmp_path / "o")]) == 2
    assert "version 0" in capsys.readouterr().err


def test_deploy_go1_without_the_sdk_says_what_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "robot_interface", None)
    assert main(["deploy", "--robot", "go1", "--guardian", str(exported()[0]), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "robot_interface" in err and "unitree_legged_sdk" in err


def test_deploy_sim_exits_non_zero_when_the_robot_goes_silent(tmp_path, capsys):
    argv = [
        "deploy",
        "--robot",
        "sim",
        "--guardian",
        str(exported()[0]),
        "--out",
        str(tmp_path),
        "--stop-state-after-s",
        "0.3",
        "--inference-deadline-ms",
        "500",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "stale" in err and "damping held" in err and (tmp_path / "run.gyflog").is_file()


def test_bench_reports_period_and_inference_percentiles(capsys):
    assert main(["deploy", "bench", "--guardian", str(exported()[0]), "--steps", "30"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "30 steps" in lines[0] and [ln.split()[0] for ln in lines[1:]] == ["loop", "period", "inference"]


def test_plot_draws_a_run(tmp_path, capsys):
    from gyf.runtime.manifest import load_manifest

    m = load_manifest(exported()[0])
    run(
        ScriptedRobot(lambda i: standing_state(m, 20 * i)),
        m,
        RuntimeCfg(duration_s=0.2, inference_deadline_s=0.5),
        tmp_path / "run.gyflog",
    )
    assert main(["deploy", "plot", str(tmp_path / "run.gyflog")]) == 0
    assert (tmp_path / "run.png").stat().st_size > 10_000
