"""The generated URDF: committed file, loaders, geometry, and the inertia checks."""

import xml.etree.ElementTree as ET

import pinocchio as pin
import pytest
import yourdfpy

from mm_pin import InertiaError, MobileManipulator, PaperParams, UrdfError, build_urdf, check_inertials
from mm_pin.urdf import DEFAULT_URDF, FRAME_NAMES, JOINT_NAMES


def test_committed_urdf_equals_generator():
    """``urdf/mobile_manipulator.urdf`` is exactly what the generator writes for Table I."""
    assert DEFAULT_URDF.read_text(encoding="utf-8") == build_urdf(PaperParams())


def test_loads_in_pinocchio_and_yourdfpy(tmp_path):
    """The file loads in Pinocchio with a planar root and passes yourdfpy's validation."""
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF), pin.JointModelPlanar())
    assert (model.nq, model.nv) == (10, 7)
    for name in JOINT_NAMES:
        assert model.existJointName(name)
    for name in FRAME_NAMES:
        assert model.existFrame(name)
    robot = yourdfpy.URDF.load(str(DEFAULT_URDF), build_scene_graph=False, load_meshes=False)
    assert robot.validate()


def test_every_massive_link_is_drawable():
    """Each link with mass has inertial, visual and collision elements of primitive shapes."""
    root = ET.fromstring(build_urdf())
    massive = [link for link in root.iter("link") if link.find("inertial") is not None]
    assert {link.get("name") for link in massive} == {"platform", "wheel_right", "wheel_left", "link1", "link2"}
    for link in massive:
        for tag in ("visual", "collision"):
            geoms = [el.find("geometry") for el in link.findall(tag)]
            assert geoms, (link.get("name"), tag)
            for g in geoms:
                assert g[0].tag in {"box", "cylinder", "sphere"}


def test_parameters_reach_the_file():
    """Changing a parameter changes the generated description where it should."""
    xml = build_urdf(PaperParams(mc=50.0, b=0.25))
    root = ET.fromstring(xml)
    platform = next(link for link in root.iter("link") if link.get("name") == "platform")
    assert float(platform.find("inertial/mass").get("value")) == 50.0
    wheel = next(j for j in root.iter("joint") if j.get("name") == "wheel_left_joint")
    assert wheel.find("origin").get("xyz").split()[1] == "0.25"


def _with_inertial(**changes):
    xml = build_urdf()
    root = ET.fromstring(xml)
    link = next(link for link in root.iter("link") if link.get("name") == "link1")
    for key, value in changes.items():
        if key == "mass":
            link.find("inertial/mass").set("value", str(value))
        else:
            link.find("inertial/inertia").set(key, str(value))
    return ET.tostring(root, encoding="unicode")


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"mass": -4.0}, "mass -4.0 must be finite and > 0"),
        ({"mass": 0.0}, "mass 0.0"),
        ({"izz": -1.0}, "not positive definite"),
        ({"ixx": 10.0}, "triangle inequality"),
        ({"ixy": 5.0}, "not positive definite"),
    ],
)
def test_non_physical_inertia_names_the_link(changes, message):
    """A negative mass or a non-physical inertia tensor is rejected, naming the link."""
    xml = _with_inertial(**changes)
    with pytest.raises(InertiaError, match=message) as info:
        check_inertials(xml)
    assert info.value.link == "link1"
    assert "'link1'" in str(info.value)


def test_pinocchio_alone_accepts_a_negative_mass():
    """Why the library checks inertias itself: Pinocchio loads a negative mass silently."""
    model = pin.buildModelFromXML(_with_inertial(mass=-4.0), pin.JointModelPlanar())
    assert min(i.mass for i in model.inertias) < 0


def test_from_urdf_rejects_negative_mass(tmp_path):
    """Loading such a file through mm_pin raises InertiaError."""
    path = tmp_path / "bad.urdf"
    path.write_text(_with_inertial(mass=-4.0))
    with pytest.raises(InertiaError, match="link1"):
        MobileManipulator.from_urdf(path)


def test_missing_link_and_missing_file(tmp_path):
    """A joint naming a link that does not exist, a missing file, bad XML: UrdfError."""
    root = ET.fromstring(build_urdf())
    for link in list(root.iter("link")):
        if link.get("name") == "link2":
            root.remove(link)
    path = tmp_path / "missing_link.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    with pytest.raises(UrdfError):
        MobileManipulator.from_urdf(path)
    with pytest.raises(UrdfError, match="cannot read URDF"):
        MobileManipulator.from_urdf(tmp_path / "nope.urdf")
    (tmp_path / "broken.urdf").write_text("<robot><link name='a'>")
    with pytest.raises(UrdfError, match="well-formed"):
        MobileManipulator.from_urdf(tmp_path / "broken.urdf")
