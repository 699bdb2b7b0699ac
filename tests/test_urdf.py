"""The generated URDF: committed file, loaders, geometry, the inertia checks, the xacro file."""

import dataclasses
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pinocchio as pin
import pytest
import yourdfpy
from conftest import OTHER_PARAMS

from mm_pin import (
    InertiaError,
    InputError,
    MissingDependency,
    MobileManipulator,
    PaperParams,
    UrdfError,
    build_urdf,
    check_inertials,
)
from mm_pin.urdf import (
    DEFAULT_URDF,
    DEFAULT_XACRO,
    FRAME_NAMES,
    INERTIA_ATOL,
    INERTIA_RTOL,
    JOINT_NAMES,
    arm_mount_height,
    load_description,
)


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
        ({"mass": -4.0}, "mass -4.0 must be finite and >= 0"),
        ({"mass": 0.0}, "mass 0.0 with a nonzero inertia tensor"),
        ({"izz": -1.0}, "not positive semi-definite"),
        ({"ixx": 10.0}, "triangle inequality"),
        ({"ixy": 5.0}, "not positive semi-definite"),
    ],
)
def test_non_physical_inertia_names_the_link(changes, message):
    """A negative mass or a non-physical inertia tensor is rejected, naming the link."""
    xml = _with_inertial(**changes)
    with pytest.raises(InertiaError, match=message) as info:
        check_inertials(xml)
    assert info.value.link == "link1"
    assert info.value.links == ("link1",)
    assert str(info.value).startswith("link 'link1': ")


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


# --- check_inertials on real descriptions and on each rule --------------------------------

#: Descriptions in example-robot-data that a mobile manipulator is built from: mobile
#: manipulators (TIAGo) and arms to mount on a platform.
_ERD_DESCRIPTIONS = [
    "tiago_description/robots/tiago_no_hand.urdf",
    "tiago_description/robots/tiago.urdf",
    "tiago_description/robots/tiago_dual.urdf",
    "tiago_pro_description/robots/tiago_pro.urdf",
    "panda_description/urdf/panda.urdf",
    "ur_description/urdf/ur3_robot.urdf",
    "ur_description/urdf/ur5_robot.urdf",
    "ur_description/urdf/ur10_robot.urdf",
    "kinova_description/robots/kinova.urdf",
    "xarm_description/urdf/xarm7.urdf",
    "z1_description/urdf/z1.urdf",
]


def _erd_file(relative: str) -> Path:
    import example_robot_data as erd  # a dependency of mm_pin: its absence is a failure, not a skip

    return Path(erd.getModelPath(relative)) / relative


@pytest.mark.parametrize("relative", _ERD_DESCRIPTIONS)
def test_example_robot_data_descriptions_pass(relative):
    """Real mobile-manipulator and arm URDFs (massless frames, point masses, rounding) pass the check."""
    check_inertials(_erd_file(relative).read_text(encoding="utf-8"))


def _tiago_antenna() -> ET.Element:
    root = ET.fromstring(_erd_file("tiago_description/robots/tiago_no_hand.urdf").read_text(encoding="utf-8"))
    return next(link for link in root.iter("link") if link.get("name") == "base_antenna_left_link")


def test_tiago_antenna_is_accepted_by_the_absolute_floor_only():
    """TIAGo's antenna tensor passes thanks to the floor; the same shape 100 times larger does not."""
    link = _tiago_antenna()
    inertia = link.find("inertial/inertia")
    values = {key: float(inertia.get(key)) for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    check_inertials(_one_link(1e-6, **values))
    with pytest.raises(InertiaError, match="triangle inequality"):
        check_inertials(_one_link(1e-4, **{key: 100.0 * v for key, v in values.items()}))


def _one_link(mass, ixx=0.0, ixy=0.0, ixz=0.0, iyy=0.0, iyz=0.0, izz=0.0, name="body"):
    return (
        f'<robot name="t"><link name="{name}"><inertial><mass value="{mass!r}"/>'
        f'<inertia ixx="{ixx!r}" ixy="{ixy!r}" ixz="{ixz!r}" iyy="{iyy!r}" iyz="{iyz!r}" izz="{izz!r}"/>'
        "</inertial></link></robot>"
    )


def test_an_inertia_without_all_six_entries_is_rejected(capfd):
    """An ``<inertia>`` missing an off-diagonal entry is an InertiaError naming the entry: Pinocchio's URDF
    parser does not read it as 0 but prints an error and drops the whole tensor (the given diagonal too: the
    link loads as a point mass), so the check must not pass it (a missing entry is not a zero)."""
    xml = _one_link(2.0, ixx=1.0, iyy=1.0, izz=1.0).replace(' ixy="0.0"', "").replace(' iyz="0.0"', "")
    assert ' ixy="' not in xml and ' ixz="0.0"' in xml
    with pytest.raises(InertiaError, match=r"lacks ixy, iyz") as info:
        check_inertials(xml)
    assert info.value.link == "body"
    model = pin.buildModelFromXML(xml)
    assert max(i.mass for i in model.inertias) == 2.0
    assert all(not i.inertia.any() for i in model.inertias)  # ixx = iyy = izz = 1 given, none loaded
    capfd.readouterr()
    check_inertials(_one_link(2.0, ixx=1.0, iyy=1.0, izz=1.0))  # the same body with its zeros written: accepted


def _diag(a, b, c):
    return {"ixx": a, "iyy": b, "izz": c}


@pytest.mark.parametrize(
    "mass, tensor",
    [
        pytest.param(0.0, {}, id="massless-frame"),
        pytest.param(2.0, {}, id="point-mass"),
        pytest.param(1.0, _diag(0.0, 0.1, 0.1), id="thin-rod-semi-definite"),
        pytest.param(1.0, _diag(0.1, 0.2, 0.3), id="flat-plate-triangle-equality"),
        pytest.param(1.0, _diag(-0.5 * INERTIA_ATOL, 1e-3, 1e-3), id="rounding-below-zero-within-floor"),
        pytest.param(1.0, _diag(-5e-6, 10.0, 10.0), id="rounding-below-zero-within-relative-tolerance"),
        pytest.param(1.0, _diag(1.0, 1.0, 2.0 + 0.5e-6), id="triangle-within-tolerance"),
    ],
)
def test_physical_and_rounding_level_tensors_are_accepted(mass, tensor):
    """Massless frames, point masses, semi-definite tensors and rounding within tolerance pass."""
    check_inertials(_one_link(mass, **tensor))


@pytest.mark.parametrize(
    "mass, tensor, message",
    [
        pytest.param(-1.0, _diag(1.0, 1.0, 1.0), "mass -1.0 must be finite and >= 0", id="negative-mass"),
        pytest.param(math.nan, _diag(1.0, 1.0, 1.0), "mass nan must be finite", id="nan-mass"),
        pytest.param(math.inf, _diag(1.0, 1.0, 1.0), "mass inf must be finite", id="infinite-mass"),
        pytest.param(0.0, _diag(0.1, 0.1, 0.1), "mass 0.0 with a nonzero inertia tensor", id="massless-with-inertia"),
        pytest.param(0.0, {"ixy": 1e-9}, "mass 0.0 with a nonzero inertia tensor", id="massless-with-product"),
        pytest.param(1.0, _diag(math.inf, 1.0, 1.0), "non-finite", id="infinite-moment"),
        pytest.param(1.0, {**_diag(1.0, 1.0, 1.0), "ixy": math.nan}, "non-finite", id="nan-product"),
        pytest.param(1.0, _diag(-2.0 * INERTIA_ATOL, 1e-3, 1e-3), "not positive semi-definite", id="below-floor"),
        pytest.param(1.0, _diag(-2e-5, 10.0, 10.0), "not positive semi-definite", id="below-relative-tolerance"),
        pytest.param(1.0, _diag(-0.01, 0.1, 0.1), "not positive semi-definite", id="minus-0.01-on-0.1"),
        pytest.param(1.0, {**_diag(1.0, 1.0, 1.0), "ixy": 5.0}, "not positive semi-definite", id="indefinite"),
        pytest.param(1.0, _diag(1.0, 1.0, 2.0 + 1e-5), "triangle inequality", id="triangle-beyond-tolerance"),
        pytest.param(1.0, _diag(0.1, 0.1, 1.0), "triangle inequality", id="triangle-broken"),
    ],
)
def test_each_rule_rejects_its_case(mass, tensor, message):
    """Each rule (mass sign and finiteness, massless tensor, finiteness, -tol, triangle) rejects its case."""
    with pytest.raises(InertiaError, match=message) as info:
        check_inertials(_one_link(mass, **tensor))
    assert info.value.links == ("body",)


def test_malformed_inertials_are_rejected():
    """A missing <inertia> or a value that is not a number is rejected, naming the link."""
    xml = '<robot name="t"><link name="body"><inertial><mass value="1"/></inertial></link></robot>'
    with pytest.raises(InertiaError, match="'body': <inertial> needs both <mass> and <inertia>"):
        check_inertials(xml)
    with pytest.raises(InertiaError, match="'body': mass or inertia is not a number"):
        check_inertials(_one_link(1.0, **_diag(1.0, 1.0, 1.0)).replace('value="1.0"', 'value="heavy"'))


def test_tolerance_is_relative_with_an_absolute_floor():
    """The tolerance is max(INERTIA_RTOL * largest moment, INERTIA_ATOL), with the documented values."""
    assert (INERTIA_RTOL, INERTIA_ATOL) == (1e-6, 1e-6)
    for largest in (1e-4, 1.0, 100.0):
        tol = max(INERTIA_RTOL * largest, INERTIA_ATOL)
        check_inertials(_one_link(1.0, **_diag(-0.9 * tol, largest, largest)))
        with pytest.raises(InertiaError, match="not positive semi-definite"):
            check_inertials(_one_link(1.0, **_diag(-1.1 * tol, largest, largest)))


def test_every_bad_link_is_reported_in_one_error():
    """Several bad links give one InertiaError whose message names each link with its problem."""
    root = ET.fromstring(build_urdf())
    links = {link.get("name"): link for link in root.iter("link")}
    links["wheel_left"].find("inertial/mass").set("value", "0")
    links["link1"].find("inertial/mass").set("value", "-4")
    links["link2"].find("inertial/inertia").set("izz", "-1")
    with pytest.raises(InertiaError) as info:
        check_inertials(ET.tostring(root, encoding="unicode"))
    err = info.value
    assert err.link == "wheel_left"
    assert err.links == ("wheel_left", "link1", "link2")
    parts = str(err).split("; ")
    assert parts[0].startswith("link 'wheel_left': mass 0.0 with a nonzero inertia tensor")
    assert parts[1].startswith("link 'link1': mass -4.0 must be finite and >= 0")
    assert parts[2].startswith("link 'link2': inertia tensor is not positive semi-definite")
    assert "triangle inequality" in parts[2]  # a second problem of the same link stays in its part
    assert len(parts) == 3


def test_a_link_with_two_problems_reports_both():
    """A link breaking two rules has both problems in the message."""
    with pytest.raises(InertiaError) as info:
        check_inertials(_one_link(-1.0, **_diag(0.1, 0.1, 1.0)))
    assert str(info.value).startswith("link 'body': mass -1.0 must be finite and >= 0 [kg], and principal moments")
    assert "triangle inequality" in str(info.value)


# --- the platform alone and the arm mount ----------------------------------------------


def _names(root, tag):
    return [el.get("name") for el in root.iter(tag)]


def test_platform_only_description():
    """arm=False keeps the platform, wheels and P0 exactly as in the full robot, and nothing of the arm."""
    params = PaperParams(d=0.12, l1=0.5, l2=0.3, xb=0.08, yb=0.05)
    platform = ET.fromstring(build_urdf(params, arm=False))
    full = ET.fromstring(build_urdf(params))
    assert _names(platform, "link") == ["platform", "wheel_right", "wheel_left", "P0"]
    assert _names(platform, "joint") == ["wheel_right_joint", "wheel_left_joint", "P0_fixed"]
    assert [m.get("name") for m in platform.findall("material")] == ["platform", "wheel", "link1"]  # spokes: link1
    names = set(_names(platform, "link") + _names(platform, "joint"))
    kept = [el for el in full if el.tag in ("link", "joint") and el.get("name") in names]
    for el in [*full, *platform]:
        el.tail = None
    assert [ET.tostring(el) for el in kept] == [ET.tostring(el) for el in platform if el.tag != "material"]
    check_inertials(ET.tostring(platform, encoding="unicode"))
    model = pin.buildModelFromXML(build_urdf(params, arm=False), pin.JointModelPlanar())
    assert (model.nq, model.nv) == (8, 5)
    assert model.existFrame("P0") and not model.existFrame("P_r") and not model.existFrame("end_point")


@pytest.mark.parametrize("params", [PaperParams(), PaperParams(r=0.05, l1=0.5), PaperParams(r=0.2, xb=-0.05)])
def test_arm_mount_height_is_the_arm_base(params):
    """arm_mount_height is r + deck + rod radius, the z of arm_joint1 and of P_r in the generated file."""
    root = ET.fromstring(build_urdf(params))
    origins = {j.get("name"): j.find("origin").get("xyz").split() for j in root.iter("joint")}
    assert float(origins["arm_joint1"][2]) == arm_mount_height(params)
    assert float(origins["P_r_fixed"][2]) == arm_mount_height(params)
    assert arm_mount_height(params) == pytest.approx(params.r + 0.075)
    assert arm_mount_height() == arm_mount_height(PaperParams())


# --- the xacro file and load_description ------------------------------------------------


def _numbers(text):
    out = []
    for word in text.split():
        try:
            out.append(float(word))
        except ValueError:
            out.append(word)
    return out


def _assert_same_xml(got, expected, path="robot"):
    """Same tags, attributes and children in order; numbers equal exactly as floats; comments ignored."""
    assert got.tag == expected.tag, path
    assert sorted(got.attrib) == sorted(expected.attrib), path
    for key, value in expected.attrib.items():
        assert _numbers(got.attrib[key]) == _numbers(value), f"{path}/@{key}: {got.attrib[key]!r} != {value!r}"
    assert (got.text or "").strip() == (expected.text or "").strip(), path
    assert [c.tag for c in got] == [c.tag for c in expected], path
    for i, (a, b) in enumerate(zip(got, expected, strict=True)):
        _assert_same_xml(a, b, f"{path}/{b.tag}[{b.get('name', i)}]")


def _xacro():
    return pytest.importorskip("xacro", reason="the xacro package is not installed (pip install xacro)")


def _mappings(params: PaperParams, **extra: str) -> dict[str, str]:
    return {**{key: repr(value) for key, value in params.as_dict().items()}, **extra}


_XACRO_CASES = {
    "table1-defaults": ({}, PaperParams()),
    "heavier-offset-com": ({"mc": "120", "d": "0.05"}, PaperParams(mc=120.0, d=0.05)),
    "other-arm": (
        {"l1": "0.5", "l2": "0.3", "xb": "0.08", "yb": "0.05"},
        PaperParams(l1=0.5, l2=0.3, xb=0.08, yb=0.05),
    ),
    "offset-com-every-arm-field": (_mappings(OTHER_PARAMS["offset_com"]), OTHER_PARAMS["offset_com"]),
    "small-every-field": (_mappings(OTHER_PARAMS["small"]), OTHER_PARAMS["small"]),
    "short-links": (  # links under 30 mm are drawn thinner: rod_radius(l) = l / 2
        {"l1": "0.02", "l2": "0.025"}, PaperParams(l1=0.02, l2=0.025)
    ),
    "rounding-sensitive": (  # mc * d * d and mc * d**2 differ in the last bit here
        {"mc": "117.1", "d": "0.041", "Ic": "8.44"}, PaperParams(mc=117.1, d=0.041, Ic=8.44)
    ),
}


@pytest.mark.parametrize("case", sorted(_XACRO_CASES))
def test_xacro_expands_to_build_urdf(case):
    """The xacro file with PaperParams fields as arguments expands to exactly build_urdf's XML."""
    xacro = _xacro()
    mappings, params = _XACRO_CASES[case]
    doc = xacro.process_file(str(DEFAULT_XACRO), mappings=dict(mappings))
    _assert_same_xml(ET.fromstring(doc.toxml()), ET.fromstring(build_urdf(params)))


def test_rounding_sensitive_case_is_sensitive():
    """The rounding-sensitive parameters really tell mc * d * d from mc * d**2."""
    mc, d, ic = 117.1, 0.041, 8.44
    assert ic - mc * d * d != ic - mc * d**2


def test_xacro_platform_only_expands_to_build_urdf():
    """arm:=false expands to build_urdf(params, arm=False)."""
    xacro = _xacro()
    params = PaperParams(mc=120.0, d=0.05)
    doc = xacro.process_file(str(DEFAULT_XACRO), mappings={"mc": "120", "d": "0.05", "arm": "false"})
    _assert_same_xml(ET.fromstring(doc.toxml()), ET.fromstring(build_urdf(params, arm=False)))


def test_xacro_defaults_are_table_one():
    """The xacro file's arguments are the PaperParams fields with the Table I defaults, plus arm and standalone."""
    ns = "{http://www.ros.org/wiki/xacro}"
    root = ET.parse(DEFAULT_XACRO).getroot()
    defaults = {arg.get("name"): arg.get("default") for arg in root.iter(f"{ns}arg")}
    assert defaults.pop("arm") == "true" and defaults.pop("standalone") == "true"
    assert {key: float(value) for key, value in defaults.items()} == PaperParams().as_dict()
    assert list(defaults) == [f.name for f in dataclasses.fields(PaperParams)]


def test_xacro_macro_can_be_included(tmp_path):
    """Another xacro file can include the macro (standalone:=false) and call it with its own parameters."""
    _xacro()
    wrapper = tmp_path / "mine.urdf.xacro"
    wrapper.write_text(
        '<?xml version="1.0"?>\n<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="mobile_manipulator">\n'
        '  <xacro:arg name="standalone" default="false"/>\n'
        f'  <xacro:include filename="{DEFAULT_XACRO}"/>\n'
        '  <xacro:mobile_manipulator mc="120" d="0.05" arm="false"/>\n</robot>\n',
        encoding="utf-8",
    )
    expected = build_urdf(PaperParams(mc=120.0, d=0.05), arm=False)
    _assert_same_xml(ET.fromstring(load_description(wrapper)), ET.fromstring(expected))


def test_xml_comparison_detects_one_rounding_step():
    """The XML comparison has no tolerance: one ulp in one number fails it."""
    expected = ET.fromstring(build_urdf())
    got = ET.fromstring(build_urdf())
    inertia = next(el for el in got.iter("inertia"))
    inertia.set("izz", repr(math.nextafter(float(inertia.get("izz")), math.inf)))
    with pytest.raises(AssertionError, match="izz"):
        _assert_same_xml(got, expected)


def test_load_description_reads_urdf_and_expands_xacro():
    """load_description returns a .urdf file's text and a .xacro file's expansion (with mappings)."""
    _xacro()
    assert load_description(DEFAULT_URDF) == build_urdf()
    assert load_description(str(DEFAULT_URDF)) == build_urdf()
    _assert_same_xml(ET.fromstring(load_description(DEFAULT_XACRO)), ET.fromstring(build_urdf()))
    mappings = {"mc": "120", "d": "0.05"}
    expanded = load_description(DEFAULT_XACRO, mappings=mappings)
    _assert_same_xml(ET.fromstring(expanded), ET.fromstring(build_urdf(PaperParams(mc=120.0, d=0.05))))
    assert mappings == {"mc": "120", "d": "0.05"}
    model = pin.buildModelFromXML(expanded, pin.JointModelPlanar())
    assert model.inertias[model.getJointId("root_joint")].mass == 120.0


def test_load_description_errors_name_the_file(tmp_path):
    """A missing file, a broken xacro, bad XML and non-UTF-8 text raise UrdfError naming the file."""
    _xacro()
    with pytest.raises(UrdfError, match="cannot read URDF .*nope.urdf: No such file"):
        load_description(tmp_path / "nope.urdf")
    with pytest.raises(UrdfError, match="cannot read xacro file .*nope.urdf.xacro: No such file"):
        load_description(tmp_path / "nope.urdf.xacro")
    undefined = tmp_path / "undefined.urdf.xacro"
    undefined.write_text('<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="x"><link name="${nope}"/></robot>')
    with pytest.raises(UrdfError, match="xacro cannot expand .*undefined.urdf.xacro.*nope"):
        load_description(undefined)
    malformed = tmp_path / "malformed.urdf.xacro"
    malformed.write_text('<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="x"><link name="a">')
    with pytest.raises(UrdfError, match="malformed.urdf.xacro"):
        load_description(malformed)
    latin1 = tmp_path / "latin1.urdf"
    latin1.write_bytes('<robot name="röbot"/>'.encode("latin-1"))
    with pytest.raises(UrdfError, match="latin1.urdf is not UTF-8"):
        load_description(latin1)
    latin1_xacro = tmp_path / "latin1.urdf.xacro"
    latin1_xacro.write_bytes(latin1.read_bytes())
    with pytest.raises(UrdfError, match="latin1.urdf.xacro is not UTF-8"):
        load_description(latin1_xacro)
    with pytest.raises(InputError, match="mappings apply to .xacro files only"):
        load_description(DEFAULT_URDF, mappings={"mc": "120"})


def test_load_description_without_xacro(monkeypatch):
    """Without the xacro package a .xacro file raises MissingDependency with the install command."""
    monkeypatch.setitem(sys.modules, "xacro", None)  # makes `import xacro` raise ImportError
    with pytest.raises(MissingDependency, match="pip install xacro"):
        load_description(DEFAULT_XACRO)
    assert load_description(DEFAULT_URDF) == build_urdf()


# ---- what ``mm-pin init`` reads from a description (mm_pin.detect) --------------------------------------
def _edited(path: Path, transform) -> Path:
    root = ET.fromstring(build_urdf())
    transform(root)
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def _named(root, tag, name):
    return next(el for el in root.iter(tag) if el.get("name") == name)


def test_detect_drops_a_short_prismatic_tail_from_the_arm(tmp_path):
    """A prismatic joint of 4 cm travel at the end of the arm, not named like a gripper (a sliding pad):
    a gripper's joint, so the arm is the two revolute joints and the slider is locked."""
    from mm_pin.detect import detect

    def slider(root):
        link = ET.SubElement(root, "link", name="pad")
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "mass", value="0.2")
        ET.SubElement(inertial, "inertia", ixx="1e-4", iyy="1e-4", izz="1e-4", ixy="0", ixz="0", iyz="0")
        joint = ET.SubElement(root, "joint", name="slide_joint", type="prismatic")
        ET.SubElement(joint, "parent", link="link2")
        ET.SubElement(joint, "child", link="pad")
        ET.SubElement(joint, "origin", xyz="0.4 0 0", rpy="0 0 0")
        ET.SubElement(joint, "axis", xyz="1 0 0")
        ET.SubElement(joint, "limit", lower="0", upper="0.04", effort="10", velocity="1")

    found = detect(_edited(tmp_path / "slider.urdf", slider))
    assert found.arm_joints == ("arm_joint1", "arm_joint2")
    assert found.locked == {"slide_joint": 0.0}


def test_detect_guesses_the_radius_of_wheels_it_cannot_measure(tmp_path):
    """Wheel joints whose links are boxes (named wheels, no cylinder, sphere or disc mesh): init still
    writes a scenario, with the 0.1 m guess and a note saying why the radius is unknown."""
    from mm_pin.detect import detect

    def boxes(root):
        for side in ("wheel_right", "wheel_left"):
            for tag in ("visual", "collision"):
                geometry = _named(root, "link", side).find(f"{tag}/geometry")
                geometry.remove(geometry.find("cylinder"))
                ET.SubElement(geometry, "box", size="0.15 0.04 0.15")

    found = detect(_edited(tmp_path / "boxes.urdf", boxes))
    assert found.wheel_joints == ("wheel_right_joint", "wheel_left_joint")
    assert found.wheel_radius == 0.1
    note = next(n for n in found.notes["robot.wheel_joints"] if "radius cannot be read" in n)
    assert "no cylinder, sphere or disc mesh" in note


def test_scenario_package_dirs_are_relative_to_the_scenario_folder(tmp_path):
    """The package folders a scenario written by init names are relative to the scenario file's own
    folder (so that the scenario and the description can move together)."""
    from mm_pin.detect import Detection, scenario_document

    (tmp_path / "ws" / "src").mkdir(parents=True)
    (tmp_path / "scenarios").mkdir()
    found = Detection(path=tmp_path / "robot.urdf", wheel_joints=("r", "l"), arm_joints=("a", "b"), end_frame="e",
                      locked={}, start={"a": 0.0, "b": 0.0}, cond_phi=2.0, line_start=(0.5, 0.0),
                      line_velocity=(0.1, 0.1), force=(1.0, 1.0, 1.0, 1.0), wheel_radius=None)
    doc, _, _ = scenario_document(found, tmp_path / "scenarios" / "case.toml",
                                  package_dirs=[str(tmp_path / "ws" / "src")])
    assert doc["robot"]["package_dirs"] == ["../ws/src"]
    assert doc["robot"]["urdf"] == "../robot.urdf"


@pytest.mark.parametrize("changes", [{}, {"xb": 0.4}, {"d": 0.3, "Ic": 20.0}, {"r": 0.2}])
def test_the_deck_reaches_beyond_the_centre_of_mass_the_arm_base_and_the_wheels(changes):
    """The platform's box, centred over P0, reaches 5 cm beyond the centre of mass (at d) and the arm base
    (at xb) and 15 cm beyond the wheels' radius, fore and aft, whichever is farthest."""
    p = PaperParams(**changes)
    platform = next(link for link in ET.fromstring(build_urdf(p)).iter("link") if link.get("name") == "platform")
    length = float(platform.find("visual/geometry/box").get("size").split()[0])
    assert float(platform.find("visual/origin").get("xyz").split()[0]) == 0.0
    reach = max(p.d + 0.05, abs(p.xb) + 0.05, p.r + 0.15)
    assert length / 2 == pytest.approx(reach, abs=1e-12)


def test_a_urdf_is_read_as_the_file_holds_it_line_ends_included(tmp_path):
    """load_description gives a URDF's text unchanged, its Windows line ends too; the robot loads from it."""
    path = tmp_path / "crlf.urdf"
    path.write_bytes(build_urdf().replace("\n", "\r\n").encode())
    assert load_description(path) == path.read_bytes().decode()
    assert MobileManipulator.from_urdf(path).r == PaperParams().r
