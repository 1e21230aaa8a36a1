"""Robot configs are data: YAML + URDF, validated with clear errors."""
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from omx_control.config import config_path
from omx_control.errors import ConfigError
from omx_control.model import load_robot


def test_omx_yaml_limits_agree_with_its_urdf():
    robot = load_robot("omx_x")
    assert robot.joint_names == ("joint1", "joint2", "joint3", "joint4")
    assert np.array_equal(robot.lower, robot.chain.lower)
    assert np.array_equal(robot.upper, robot.chain.upper)
    assert np.array_equal(robot.velocity_limit, robot.chain.velocity)
    assert np.all(robot.torque_limit == 4.0)


def test_omx_gripper_is_part_of_the_default_model():
    """PARAMETERS.md: 0.0644 kg of gripper on link5 (2 × 0.032218127 kg at y = ±0.0246 m)."""
    robot = load_robot("omx_x")
    assert robot.chain.mass[-1] == pytest.approx(0.14327573 + 2 * 0.032218127, abs=1e-12)
    root = ET.parse(config_path("robots", "omx_x.urdf")).getroot()
    joint1 = next(j for j in root.findall("joint") if j.get("name") == "joint1")
    assert joint1.find("origin").get("xyz").split()[2] == "0.017"   # humble joint1 height


def test_table1_theta_init_offsets():
    kin = load_robot("omx_x").kinematics
    assert np.allclose(kin.theta_offset, [0, np.arctan(128 / 24), -np.arctan(128 / 24), 0], atol=1e-12)
    assert kin.d1 == pytest.approx(0.017 + 0.0595)
    assert kin.a2 == pytest.approx(np.hypot(0.024, 0.128), abs=1e-10)


def test_models_are_cached_and_immutable():
    a, b = load_robot("omx_x"), load_robot("omx_x")
    assert a is b
    with pytest.raises(ValueError):
        a.lower[0] = 0.0
    with pytest.raises(ValueError):
        a.chain.mass[0] = 1.0


def test_unknown_robot_names_the_choices():
    with pytest.raises(ConfigError, match=r"unknown robot 'ur5'.*omx_x"):
        load_robot("ur5")


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_robot(str(tmp_path / "nope.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\njoints: [a]\n")
    with pytest.raises(ConfigError, match="missing 'urdf'"):
        load_robot(str(bad))


def test_joint_not_in_urdf_is_named(tmp_path):
    text = config_path("robots", "omx_x.yaml").read_text().replace("joint4]", "joint9]")
    text = text.replace("urdf: omx_x.urdf", f"urdf: {config_path('robots', 'omx_x.urdf')}")
    path = tmp_path / "r.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="joint9"):
        load_robot(str(path))


def test_wrong_length_limits_are_refused(tmp_path):
    text = config_path("robots", "pelican.yaml").read_text().replace("torque_limit: [15.0, 4.0]",
                                                                     "torque_limit: [15.0]")
    text = text.replace("urdf: pelican.urdf", f"urdf: {config_path('robots', 'pelican.urdf')}")
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="torque_limit.*2 values"):
        load_robot(str(path))


def test_wrong_shaped_joint_arrays_raise():
    robot = load_robot("omx_x")
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        robot.gravity(np.zeros(3))
