"""The URDF parser: real models parse; hostile or broken ones give one exact line."""

from __future__ import annotations

import numpy as np
import pytest

from ftlog.dynamics.model import build_model
from ftlog.dynamics.urdf import MAX_URDF_BYTES, parse_urdf, rpy_to_matrix
from ftlog.errors import ModelError
from tests.conftest import DATA, ROOT

MINI = """<robot name="r"><link name="a"/><link name="b"><inertial><mass value="1"/>
<inertia ixx="1" iyy="1" izz="1"/></inertial></link>
<joint name="j" type="{jtype}"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>
</robot>"""


def test_real_models_parse() -> None:
    ur5 = parse_urdf((DATA / "ur5_robot.urdf").read_text())
    assert ur5.root == "world"
    assert ur5.moving_joints()[0] == "shoulder_pan_joint"
    panda = parse_urdf((DATA / "panda.urdf").read_text())
    assert "panda_finger_joint1" in panda.moving_joints()
    meshes = [g for lk in panda.links.values() for g in lk.collisions if g.kind == "mesh"]
    assert meshes and meshes[0].mesh.startswith("package://")


def test_rpy_is_fixed_axis_xyz() -> None:
    r = rpy_to_matrix(0.3, -0.2, 1.1)

    def rx(a: float) -> np.ndarray:
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def ry(a: float) -> np.ndarray:
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def rz(a: float) -> np.ndarray:
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    np.testing.assert_allclose(r, rz(1.1) @ ry(-0.2) @ rx(0.3), atol=1e-15)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            '<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">]><robot name="x"/>',
            "URDF: a DOCTYPE or ENTITY declaration is not accepted in a URDF",
        ),
        (
            '<!DOCTYPE r SYSTEM "file:///etc/passwd"><robot/>',
            "URDF: a DOCTYPE or ENTITY declaration is not accepted in a URDF",
        ),
        ("<robot><link", "URDF: not well-formed XML (unclosed token: line 1, column 7)"),
        ("<model/>", "URDF: the root element is <model>, not <robot>"),
        ("<robot/>", "URDF: no <link> element"),
        (
            MINI.format(jtype="ball"),
            "URDF: joint 'j' has type 'ball'; supported: revolute, continuous, prismatic, fixed",
        ),
        (
            MINI.replace('<child link="b"/>', '<child link="c"/>').format(jtype="revolute"),
            "URDF: joint 'j' names child link 'c', not defined",
        ),
        (
            MINI.replace('<mass value="1"/>', '<mass value="-1"/>').format(jtype="fixed"),
            "URDF: link 'b' has negative mass -1.0",
        ),
        (
            MINI.replace('<mass value="1"/>', '<mass value="nan"/>').format(jtype="fixed"),
            "URDF: link 'b' mass value is not finite: 'nan'",
        ),
        (
            '<robot><link name="a"/><link name="b"/></robot>',
            "URDF: links must form one tree, found roots ['a', 'b']",
        ),
    ],
)
def test_bad_urdf_exact_message(text: str, message: str) -> None:
    with pytest.raises(ModelError) as err:
        parse_urdf(text)
    assert str(err.value) == message


def test_size_bound() -> None:
    big = "<robot>" + " " * (MAX_URDF_BYTES + 1) + "</robot>"
    with pytest.raises(ModelError, match="more than the 8388608 accepted"):
        parse_urdf(big)


def test_missing_sensor_link_names_the_option() -> None:
    urdf = parse_urdf(MINI.format(jtype="revolute"))
    with pytest.raises(ModelError) as err:
        build_model(urdf, "ft_sensor")
    assert str(err.value) == (
        "the URDF has no link 'ft_sensor' for the sensor frame (links: a, b…); "
        "give the sensor link with --sensor-frame"
    )


def test_fixed_links_below_sensor_form_body_zero() -> None:
    model = build_model(parse_urdf((ROOT / "ftlog/data/ur5_ft.urdf").read_text()), "ft_sensor")
    assert model.bodies[0].mass == pytest.approx(4.0)  # UR5 base_link: constant weight
    assert model.joint_names[0] == "shoulder_pan_joint"
    assert "wrist_3_link" in model.moving_links()


def test_what_is_derived_from_a_description_is_made_once_and_not_copied() -> None:
    """Urdf.memo makes a value once per description and key; a copy starts empty."""
    import dataclasses

    u = parse_urdf((ROOT / "ftlog" / "data" / "ur5_ft.urdf").read_text())
    made: list[int] = []
    assert u.memo("k", lambda: made.append(1) or 5) == 5
    assert u.memo("k", lambda: made.append(1) or 6) == 5 and made == [1]
    copy = dataclasses.replace(u, name="other")
    assert copy.memo("k", lambda: 7) == 7 and u.memo("k", lambda: 8) == 5
