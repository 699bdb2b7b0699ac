"""MobileManipulator construction: from_urdf on other descriptions of the same kind."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import random_states

from mm_pin import MobileManipulator, UrdfError, build_urdf


def _edit(transform) -> str:
    root = ET.fromstring(build_urdf())
    transform(root)
    return ET.tostring(root, encoding="unicode")


def _same_model(a, b, n=5):
    for coords, _, zeta in random_states(a, n, seed=41):
        qa, qb = a.configuration(*coords), b.configuration(*coords)
        ra, rb = a.reduced_dynamics(qa, zeta), b.reduced_dynamics(qb, zeta)
        oa, ob = a.outputs(qa, zeta), b.outputs(qb, zeta)
        for x, y in ((ra.P, rb.P), (ra.xi, rb.xi), (ra.D, rb.D), (ra.Q, rb.Q), (oa.y, ob.y), (oa.Phi, ob.Phi),
                     (oa.Phidot_zeta, ob.Phidot_zeta)):
            assert np.allclose(x, y, rtol=1e-12, atol=1e-12)


def test_flipped_joint_axes_give_the_same_model(tmp_path, robot):
    """A right wheel turning about -y and an elbow about -z: same P, xi, Q, D and outputs in
    the paper's (sign-corrected) coordinates."""

    def flip(root):
        for joint in root.iter("joint"):
            if joint.get("name") == "wheel_right_joint":
                joint.find("axis").set("xyz", "0 -1 0")
            if joint.get("name") == "arm_joint2":
                joint.find("axis").set("xyz", "0 0 -1")

    path = tmp_path / "flipped.urdf"
    path.write_text(_edit(flip))
    other = MobileManipulator.from_urdf(path)
    assert other.signs.tolist() == [-1.0, 1.0, 1.0, -1.0]
    _same_model(robot, other)
    coords = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    assert np.allclose(other.coordinates(other.configuration(*coords)), coords)


def test_missing_marker_frames_are_added(tmp_path, robot):
    """Without P0 and P_r in the file, from_urdf adds them from the wheel and arm geometry."""

    def strip(root):
        for tag in ("link", "joint"):
            for el in list(root.iter(tag)):
                if el.get("name") in {"P0", "P_r", "P0_fixed", "P_r_fixed"}:
                    root.remove(el)

    path = tmp_path / "bare.urdf"
    path.write_text(_edit(strip))
    other = MobileManipulator.from_urdf(path, p0_frame=None, reference_frame=None)
    _same_model(robot, other)


def test_wheel_radius_and_track_from_the_file(tmp_path):
    """``r`` comes from the wheel's cylinder and ``b`` from the wheel joints' positions,
    unless given."""
    from mm_pin import PaperParams
    from mm_pin.urdf import write_urdf

    path = write_urdf(tmp_path / "r.urdf", PaperParams(r=0.1, b=0.25))
    robot = MobileManipulator.from_urdf(path)
    assert (robot.r, robot.b) == pytest.approx((0.1, 0.25))
    assert MobileManipulator.from_urdf(path, wheel_radius=0.2).r == 0.2


def test_extra_joints_and_wrong_axes_are_rejected(tmp_path):
    """A joint that is neither wheel nor arm, or a wheel turning about z, is a UrdfError."""

    def wheel_about_z(root):
        for joint in root.iter("joint"):
            if joint.get("name") == "wheel_left_joint":
                joint.find("axis").set("xyz", "0 0 1")

    path = tmp_path / "z.urdf"
    path.write_text(_edit(wheel_about_z))
    with pytest.raises(UrdfError, match="wheel_left_joint.*y axis"):
        MobileManipulator.from_urdf(path)

    def caster(root):
        link = ET.SubElement(root, "link", name="caster")
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "mass", value="1")
        ET.SubElement(inertial, "inertia", ixx="0.01", iyy="0.01", izz="0.01", ixy="0", ixz="0", iyz="0")
        joint = ET.SubElement(root, "joint", name="caster_joint", type="continuous")
        ET.SubElement(joint, "parent", link="platform")
        ET.SubElement(joint, "child", link="caster")
        ET.SubElement(joint, "axis", xyz="0 0 1")

    path = tmp_path / "caster.urdf"
    path.write_text(_edit(caster))
    with pytest.raises(UrdfError, match="caster_joint"):
        MobileManipulator.from_urdf(path)
