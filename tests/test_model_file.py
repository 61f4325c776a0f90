"""Another Go1 model from a file: parts found by name, compared with gyf's, bad files refused in one line."""

import re

import pytest

from gyf.robot.go1_model import SceneCfg, build_model, go1_xml
from gyf.robot.model_file import ModelFileError, compare, describe, load_mjcf
from gyf_cli import run_gyf

OWN = go1_xml(SceneCfg())


def _write(tmp_path, xml, name="go1.xml"):
    path = tmp_path / name
    path.write_text(xml)
    return path


def _leg_block(xml: str, leg: str, next_leg: str) -> str:
    """The text of one leg's body tree, up to the next leg's."""
    return xml[xml.index(f'<body name="{leg}_hip"') : xml.index(f'<body name="{next_leg}_hip"')]


def test_gyfs_own_model_written_to_a_file_compares_equal(tmp_path):
    rows = compare(build_model(), load_mjcf(_write(tmp_path, OWN)), "file")
    assert len(rows) > 60 and all(rel == 0.0 for _, _, _, rel in rows)


def test_masses_scaled_by_10_percent_show_as_plus_10_percent(tmp_path):
    heavy = re.sub(r'mass="([0-9.]+)"', lambda m: f'mass="{1.1 * float(m.group(1)):.6g}"', OWN)
    rows = {k: rel for k, _, _, rel in compare(build_model(), load_mjcf(_write(tmp_path, heavy)), "file")}
    assert rows["trunk mass"] == pytest.approx(0.1, abs=1e-5) and rows["RL_calf mass"] == pytest.approx(0.1, abs=1e-5)
    assert rows["FR_thigh range high"] == 0.0 and rows["FR thigh length"] == 0.0


def test_legs_in_another_order_read_the_same_by_name(tmp_path):
    fr, fl = _leg_block(OWN, "FR", "FL"), _leg_block(OWN, "FL", "RR")
    swapped = OWN.replace(fr + fl, fl + fr)
    model = load_mjcf(_write(tmp_path, swapped))
    assert model.joint(1).name == "FL_hip_joint"  # the file's own order: FL first
    assert describe(model) == describe(build_model())


def test_a_missing_joint_is_one_line_naming_it(tmp_path):
    broken = re.sub(r'<joint name="RL_calf_joint"[^>]*/>', "", OWN)
    broken = re.sub(r'<position name="RL_calf"[^>]*/>', "", broken)  # and its actuator
    with pytest.raises(ModelFileError, match="has no joint 'RL_calf_joint'"):
        describe(load_mjcf(_write(tmp_path, broken)))
    r = run_gyf("model", "--compare", _write(tmp_path, broken, "broken.xml"), timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "RL_calf_joint" in lines[0]


def test_unreadable_files_are_one_line(tmp_path):
    with pytest.raises(ModelFileError, match="not found"):
        load_mjcf(tmp_path / "nope.xml")
    mesh = OWN.replace('<geom name="trunk_geom" type="box"', '<geom name="trunk_geom" type="mesh" mesh="trunk_mesh"')
    mesh = mesh.replace("<asset>", '<asset>\n    <mesh name="trunk_mesh" file="/no/such/trunk.stl"/>')
    with pytest.raises(ModelFileError, match="cannot read model file"):
        load_mjcf(_write(tmp_path, mesh, "mesh.xml"))


def test_gyf_model_compare_prints_the_table(tmp_path):
    r = run_gyf("model", "--compare", _write(tmp_path, OWN), timeout=120)
    assert r.returncode == 0 and "trunk mass" in r.stdout and "RL calf length" in r.stdout and "same" in r.stdout
