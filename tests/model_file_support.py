"""Shared by the --model tests: gyf's own robot as an MJCF file, to transform and write."""

import xml.etree.ElementTree as ET

from gyf.robot.go1_model import SceneCfg, go1_xml


def bare_robot() -> ET.Element:
    """gyf's MJCF without what gyf adds to a model file: actuators, sensors, light and floor."""
    root = ET.fromstring(go1_xml(SceneCfg()))
    for tag in ("actuator", "sensor"):
        root.remove(root.find(tag))
    world = root.find("worldbody")
    world.remove(world.find("light"))
    world.remove(world.find("geom[@name='floor']"))
    return root


def body(root: ET.Element, name: str) -> ET.Element:
    return root.find(f".//body[@name='{name}']")


def write(tmp_path, root: ET.Element, name: str = "go1.xml"):
    path = tmp_path / name
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def scale_masses(root: ET.Element, k: float) -> ET.Element:
    """Every body's mass times k (inertias kept)."""
    for inertial in root.iter("inertial"):
        inertial.set("mass", repr(k * float(inertial.get("mass"))))
    return root
