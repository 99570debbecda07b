"""URDF mimic joints under ``mimic: linear``: a narrowed source range is said in a warning (which
joint and why), a range narrowed to a single point is refused unless ``allow_pinned``
(``system.hand.mimic_pinned: allow``) — PR2's gripper case: a mimic with multiplier -1 and
limits [0, 0.548] on a source with limits [0, 0.548] leaves the source only q = 0."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from dexik.exceptions import ModelError
from dexik.kinematics.urdf import MimicHand, load_urdf

GRIPPER = """<?xml version="1.0"?>
<robot name="gripper">
  <link name="palm"/><link name="left"/><link name="right"/>
  <joint name="l_finger" type="revolute"><parent link="palm"/><child link="left"/>
    <origin xyz="0 0.02 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.548" velocity="0.5" effort="1"/></joint>
  <joint name="r_finger" type="revolute"><parent link="palm"/><child link="right"/>
    <origin xyz="0 -0.02 0"/><axis xyz="0 0 1"/>
    <limit lower="{lower}" upper="0.548" velocity="0.5" effort="1"/>
    <mimic joint="l_finger" multiplier="{multiplier}" offset="0"/></joint>
</robot>
"""
TIPS = {"l": {"link": "left", "offset": None}, "r": {"link": "right", "offset": None}}


def _urdf(tmp_path: Path, multiplier: float, lower: float = 0.0) -> Path:
    path = tmp_path / "gripper.urdf"
    path.write_text(GRIPPER.format(multiplier=multiplier, lower=lower))
    return path


def test_a_range_collapsed_to_a_point_is_refused_unless_allowed(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = _urdf(tmp_path, -1.0)
    with pytest.raises(ModelError) as info:
        load_urdf(path, fingertips=TIPS, mimic="linear")
    message = str(info.value)
    assert "joint 'l_finger', [0, 0.548], are narrowed to [0, 0]" in message
    assert "r_finger (q = -1 q_l_finger + 0, limits [0, 0.548])" in message
    assert "a single point" in message and "mimic_pinned: allow" in message
    with caplog.at_level(logging.WARNING, logger="dexik.kinematics.urdf"):
        hand = load_urdf(path, fingertips=TIPS, mimic="linear", allow_pinned=True)
    assert isinstance(hand, MimicHand)
    assert hand.lower_limits[0] == hand.upper_limits[0] == 0.0
    assert "immobilized" in caplog.text and "'l_finger'" in caplog.text


def test_a_narrowed_range_warns_with_the_joint_and_why(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = _urdf(tmp_path, -1.0, lower=-0.3)  # r = -l in [-0.3, 0.548] -> l in [-0.548, 0.3]
    with caplog.at_level(logging.WARNING, logger="dexik.kinematics.urdf"):
        hand = load_urdf(path, fingertips=TIPS, mimic="linear")
    assert hand.lower_limits[0] == 0.0 and hand.upper_limits[0] == pytest.approx(0.3)
    assert "narrowed to [0, 0.3]" in caplog.text and "r_finger" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="dexik.kinematics.urdf"):
        load_urdf(_urdf(tmp_path, 1.0), fingertips=TIPS, mimic="linear")  # same range: silent
    assert "narrowed" not in caplog.text


def test_yaml_mimic_pinned_allow(tmp_path: Path) -> None:
    from dexik.config.build import build_urdf_hand
    from dexik.config.yamlio import dump_yaml, load_yaml

    path = _urdf(tmp_path, -1.0)
    data = {
        "urdf": str(path),
        "fingertips": ["left", "right"],
        "root": None,
        "mimic": "linear",
        "name": "g",
        "package_path": None,
        "mimic_pinned": "allow",
    }
    node = load_yaml(dump_yaml(data), filename=str(tmp_path / "c.yaml"))
    hand = build_urdf_hand(data, node)
    assert isinstance(hand, MimicHand)
    data["mimic_pinned"] = "refuse"
    with pytest.raises(Exception, match="a single point"):
        build_urdf_hand(data, load_yaml(dump_yaml(data), filename=str(tmp_path / "c.yaml")))
