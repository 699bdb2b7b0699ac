"""ROS descriptions without ROS: package lookup, xacro arguments, honest wheel geometry, dummy inertias."""

from __future__ import annotations

import json
import shutil

import pytest
from ros_tree import ARM_JOINTS, WHEEL_JOINTS, make_tree

from mm_pin import MobileManipulator, UrdfError
from mm_pin.cli import main
from mm_pin.errors import InertiaError, PackageNotFound
from mm_pin.packages import PackageIndex

URDF_FLAGS = ["--wheel-joints", *WHEEL_JOINTS, "--arm-joints", *ARM_JOINTS, "--end-frame", "tool_link"]


@pytest.fixture()
def tree(tmp_path):
    """The xacro file of the test package tree (see ``ros_tree.py``)."""
    return make_tree(tmp_path)


def _load(path, **kwargs):
    return MobileManipulator.from_urdf(path, wheel_joints=WHEEL_JOINTS, arm_joints=ARM_JOINTS, end_frame="tool_link",
                                       **kwargs)


def test_index_finds_packages_by_their_package_xml_name(tree, tmp_path):
    """A package is named by package.xml's <name>, not by its folder; ignored and hidden folders are skipped."""
    src = tmp_path / "ws" / "src"
    (src / ".hidden" / "x").mkdir(parents=True)
    (src / ".hidden" / "x" / "package.xml").write_text("<package><name>hidden_pkg</name></package>")
    (src / "skipped").mkdir()
    (src / "skipped" / "COLCON_IGNORE").write_text("")
    (src / "skipped" / "package.xml").write_text("<package><name>skipped_pkg</name></package>")
    index = PackageIndex([src], environ={})
    assert index.packages() == {"demo_description": src / "demo_description", "demo_gripper": src / "gripper-pkg"}
    assert index.resolve("package://demo_gripper/urdf/gripper.xacro") == src / "gripper-pkg" / "urdf" / "gripper.xacro"
    assert index.resolve("package://nothere/a.stl") is None


def test_ros_package_path_and_ament_prefix_path_are_honoured(tree, tmp_path):
    """ROS_PACKAGE_PATH folders are crawled; AMENT_PREFIX_PATH prefixes are read through the ament index."""
    src = tmp_path / "ws" / "src"
    assert PackageIndex(environ={"ROS_PACKAGE_PATH": str(src)}).find("demo_gripper") == src / "gripper-pkg"
    prefix = tmp_path / "install"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "installed_pkg").write_text("")
    (prefix / "share" / "installed_pkg").mkdir()
    assert PackageIndex(environ={"AMENT_PREFIX_PATH": str(prefix)}).find("installed_pkg") == (
        prefix / "share" / "installed_pkg")


def test_find_and_package_uris_resolve_without_ros(tree):
    """The xacro file's $(find) of two packages (one in a folder of another name) expands with no ROS
    installed, and its package:// wheel meshes give the radius (a disc of 0.1 m)."""
    robot = _load(tree)
    assert robot.r == pytest.approx(0.1, rel=1e-6)  # the STL's rim vertices are at 0.1 m, written with 6 decimals
    assert any("bounding box of mesh package://demo_description/meshes/wheel.stl" in n for n in robot.notes)


def test_a_package_not_found_names_it_and_where_it_looked(tree, tmp_path, capsys, monkeypatch):
    """A $(find) of a package that is nowhere is one line naming the package and the places searched, exit 2;
    --package-dir pointing at it fixes it."""
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    moved = tmp_path / "elsewhere"
    shutil.move(str(tmp_path / "ws" / "src" / "gripper-pkg"), str(moved))
    with pytest.raises(PackageNotFound) as info:
        _load(tree)
    assert info.value.name == "demo_gripper" and "ROS_PACKAGE_PATH (unset)" in str(info.value)
    assert main(["model", "--urdf", str(tree), *URDF_FLAGS]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ROS package 'demo_gripper' not found" in err and "--package-dir" in err
    assert main(["model", "--urdf", str(tree), *URDF_FLAGS, "--package-dir", str(moved)]) == 0


def test_xacro_args_from_the_command_line(tree, capsys):
    """``--xacro-arg upper_arm:=0.45`` reaches the file (the default P_r, the stretched arm's end point,
    moves out by 0.1 m); a malformed one exits 2."""
    assert main(["model", "--urdf", str(tree), *URDF_FLAGS, "--xacro-arg", "upper_arm:=0.45"]) == 0
    assert "(lx, ly) = (0.91, 0) m" in capsys.readouterr().out  # 0.81 m with the default 0.35 m
    assert main(["model", "--urdf", str(tree), *URDF_FLAGS, "--xacro-arg", "upper_arm=0.45"]) == 2
    assert "NAME:=VALUE" in capsys.readouterr().err
    assert main(["model", "--xacro-arg", "a:=1"]) == 2
    assert "give --urdf too" in capsys.readouterr().err


def test_wheel_axes_off_by_a_rounded_rpy_are_refused_with_the_angle(tree):
    """A right wheel rolled by 0.8 mrad (a file's 1.57 for pi/2) is refused naming the angle and the
    tolerance to pass; with a wider tolerance it loads and the note says the axes were taken as collinear."""
    with pytest.raises(UrdfError, match=r"0\.8 mrad off the line through the wheel centres.*wheel_axis_tolerance"):
        _load(tree, xacro_args={"wheel_tilt": "0.0008"})
    robot = _load(tree, xacro_args={"wheel_tilt": "0.0008"}, wheel_axis_tolerance=1e-3)
    assert any("taken as exactly collinear" in n for n in robot.notes)
    assert _load(tree, xacro_args={"wheel_tilt": "3.7e-6"}).r > 0  # a 1.5708 for pi/2 is within the tolerance


def test_unequal_wheel_radii_are_refused_with_both(tree, capsys):
    """Radii 0.1002 and 0.1 m are refused giving both; --wheel-radius uses one for both (said in the notes)."""
    with pytest.raises(UrdfError, match=r"'wheel_right_joint' 0\.1002 m, 'wheel_left_joint' 0\.1 m .*wheel_radius="):
        _load(tree, xacro_args={"right_radius": "0.1002"})
    assert main(["model", "--urdf", str(tree), *URDF_FLAGS, "--xacro-arg", "right_radius:=0.1002",
                 "--wheel-radius", "0.1001"]) == 0
    out = capsys.readouterr().out
    assert "wheel radius r = 0.1001 m" in out and "0.1001 m given, used for both wheels" in out


def test_a_wheel_joint_that_is_not_a_wheel(tree, capsys):
    """Naming the head's joint as a wheel is one line naming it, exit 2."""
    assert main(["model", "--urdf", str(tree), "--wheel-joints", "wheel_right_joint", "head_pan_joint",
                 "--arm-joints", *ARM_JOINTS, "--end-frame", "tool_link"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "wheel joint 'head_pan_joint' is not a wheel: it turns about" in err
    assert main(["model", "--urdf", str(tree), "--wheel-joints", "wheel_right_joint", "caster_wheel_joint",
                 "--arm-joints", *ARM_JOINTS, "--end-frame", "tool_link"]) == 2
    assert "'caster_wheel_joint' is not a wheel of the platform" in capsys.readouterr().err


def test_dummy_inertias_of_locked_fingers_are_dropped_and_said(tree):
    """The fingers' mass-0, tensor-1 inertials are dropped (they are locked, welded into the forearm, which
    has a valid mass), each with a note; the same inertial on an arm link is still an InertiaError."""
    robot = _load(tree)
    dropped = [n for n in robot.notes if "dropped, the link counts as massless" in n]
    assert len(dropped) == 2 and all("welded into 'forearm_link'" in n for n in dropped)
    text = tree.read_text().replace('<inertial><origin xyz="0.15 0 0"/><mass value="1.5"/>',
                                    '<inertial><origin xyz="0.15 0 0"/><mass value="0"/>')
    tree.write_text(text)
    with pytest.raises(InertiaError) as info:
        _load(tree)
    assert "forearm_link" in info.value.links


def test_replay_of_a_urdf_result_keeps_xacro_args_wheel_radius_and_package_dirs(tree, tmp_path):
    """The result's metadata holds the xacro arguments, the given wheel radius and package folders, and
    the robot rebuilt from it has the same radius and P_r."""
    from mm_pin.control import DecouplingController
    from mm_pin.simulate import SimulationResult, simulate
    from mm_pin.trajectory import Line

    robot = _load(tree, xacro_args={"upper_arm": "0.4"}, wheel_radius=0.0995,
                  package_dirs=[str(tmp_path / "ws" / "src")], home={"shoulder_pitch_joint": 0.3, "elbow_joint": 0.8})
    run = simulate(robot, DecouplingController(robot, Line((0.9, 0.0, 0.5), (0.0, 0.0, 0.0))), duration=0.02)
    run.save_csv(tmp_path / "r.csv")
    meta = json.loads((tmp_path / "r.json").read_text())
    source = meta["robot"]
    assert source["xacro_args"] == {"upper_arm": "0.4"} and source["wheel_radius"] == 0.0995
    assert source["package_dirs"] == [str(tmp_path / "ws" / "src")]
    again = MobileManipulator.from_metadata(SimulationResult.load(tmp_path / "r.csv").metadata)
    assert again.r == robot.r and again.reference_point == robot.reference_point
    assert robot.locked and again.locked == robot.locked and again.model.nq == robot.model.nq  # the same joints locked


def test_replay_package_flags_need_urdf(tmp_path, capsys):
    """``mm-pin replay --package-dir`` without ``--urdf`` exits 2 saying so (the recorded robot keeps its own)."""
    assert main(["replay", str(tmp_path / "r.csv"), "--html", str(tmp_path / "r.html"), "--package-dir",
                 str(tmp_path)]) == 2
    assert "--xacro-arg and --package-dir apply to --urdf only" in capsys.readouterr().err


def test_an_ignored_folder_hides_only_itself(tmp_path):
    """A folder marked COLCON_IGNORE is skipped, and the packages beside it (after it in order) are still found."""
    src = tmp_path / "src"
    (src / "a_ignored").mkdir(parents=True)
    (src / "a_ignored" / "COLCON_IGNORE").write_text("")
    (src / "b_pkg").mkdir()
    (src / "b_pkg" / "package.xml").write_text("<package><name>b_pkg</name></package>")
    assert PackageIndex([src], environ={}).packages() == {"b_pkg": src / "b_pkg"}


def test_a_package_not_found_says_where_it_looked_and_which_option_helps(tmp_path):
    """The error's ``looked`` names the folders given and each AMENT_PREFIX_PATH prefix, says
    ROS_PACKAGE_PATH is unset, and the message names --package-dir (package_dirs=) as words of their own."""
    import os

    given, one, two = tmp_path / "given", tmp_path / "install_a", tmp_path / "install_b"
    given.mkdir()
    index = PackageIndex([given], environ={"AMENT_PREFIX_PATH": f"{one}{os.pathsep}{two}"})
    with pytest.raises(PackageNotFound) as info:
        index.find("nowhere_pkg", needed_by="robot.urdf.xacro")
    err = info.value
    assert str(given) in err.looked and "ROS_PACKAGE_PATH (unset)" in err.looked
    ament = err.looked.split("AMENT_PREFIX_PATH", 1)[1]
    assert str(one) in ament and str(two) in ament
    assert err.looked in str(err) and "robot.urdf.xacro" in str(err)
    words = str(err).split()
    assert "--package-dir" in words and "(package_dirs=)" in words


def test_with_no_ros_variables_both_are_said_to_be_unset():
    """An environment without ROS_PACKAGE_PATH and AMENT_PREFIX_PATH: both are reported unset, and no
    prefix is searched."""
    index = PackageIndex(environ={})
    assert index.ros_package_path == () and index.ament_prefixes == ()
    looked = index.where_looked()
    assert "ROS_PACKAGE_PATH (unset)" in looked and "AMENT_PREFIX_PATH (unset)" in looked


def test_every_folder_of_ros_package_path_is_searched(tmp_path):
    """ROS_PACKAGE_PATH holds several folders separated by the path separator; each is searched."""
    import os

    one, two = tmp_path / "one", tmp_path / "two"
    for folder, name in ((one, "a_pkg"), (two, "b_pkg")):
        (folder / name).mkdir(parents=True)
        (folder / name / "package.xml").write_text(f"<package><name>{name}</name></package>")
    index = PackageIndex(environ={"ROS_PACKAGE_PATH": f"{one}{os.pathsep}{two}"})
    assert index.ros_package_path == (str(one), str(two))
    assert index.find("a_pkg") == one / "a_pkg" and index.find("b_pkg") == two / "b_pkg"


def test_the_folders_given_are_listed_in_order_comma_separated(tmp_path):
    """Where it looked names the package folders given, in order, separated by ", "."""
    first, second = tmp_path / "first", tmp_path / "second"
    looked = PackageIndex([first, second], environ={}).where_looked()
    assert looked.startswith(f"package folders ({first}, {second}),")


def test_a_package_not_found_names_every_place_searched_as_set_and_nothing_it_was_not_asked(tmp_path):
    """Not found with ROS_PACKAGE_PATH and AMENT_PREFIX_PATH set, the message lists each variable's folders as
    the variable holds them (joined by the path separator); looked for without a ``needed_by``, it says
    nothing of what needed the package."""
    import os

    ros = f"{tmp_path / 'ws1'}{os.pathsep}{tmp_path / 'ws2'}"
    index = PackageIndex(environ={"ROS_PACKAGE_PATH": ros, "AMENT_PREFIX_PATH": str(tmp_path / "install")})
    assert index.where_looked() == (f"package folders (none given), ROS_PACKAGE_PATH ({ros}), "
                                    f"AMENT_PREFIX_PATH ({tmp_path / 'install'})")
    with pytest.raises(PackageNotFound) as info:
        index.find("nowhere_pkg")
    assert info.value.needed_by == "" and str(info.value).startswith("ROS package 'nowhere_pkg' not found: looked")


def test_a_package_reached_through_a_symlinked_folder_is_found(tmp_path):
    """A workspace whose ``src`` links to packages kept elsewhere (a common layout): the search follows
    a linked folder, a package itself or a folder of packages, as ROS's does, and names the package by
    the path it was reached through."""
    checkouts = tmp_path / "checkouts"
    for name in ("arm_description", "base_description"):
        (checkouts / name).mkdir(parents=True)
        (checkouts / name / "package.xml").write_text(f"<package><name>{name}</name></package>")
    src = tmp_path / "ws" / "src"
    src.mkdir(parents=True)
    (src / "arm_description").symlink_to(checkouts / "arm_description", target_is_directory=True)
    (src / "more").mkdir()
    (src / "more" / "vendor").symlink_to(checkouts, target_is_directory=True)
    assert PackageIndex([src], environ={}).packages() == {
        "arm_description": src / "arm_description", "base_description": src / "more" / "vendor" / "base_description"}


def test_every_prefix_of_ament_prefix_path_is_read_and_the_first_one_wins(tmp_path):
    """AMENT_PREFIX_PATH holds several install prefixes separated by the path separator (empty entries
    ignored, a space inside a folder's name kept); each one's ament index is read (an entry counts only
    with its ``share`` folder), and a package in two prefixes is the one of the first (as in ROS 2, where
    an overlay comes first)."""
    import os

    def install(prefix, *names):
        index = prefix / "share" / "ament_index" / "resource_index" / "packages"
        index.mkdir(parents=True)
        for name in names:
            (index / name).write_text("")
            (prefix / "share" / name).mkdir()

    overlay, underlay = tmp_path / "my overlay" / "install", tmp_path / "opt" / "ros"
    install(overlay, "a_pkg", "both_pkg")
    install(underlay, "b_pkg", "both_pkg")
    # an index entry whose share folder is gone names no package; a prefix without an index adds none
    (underlay / "share" / "ament_index" / "resource_index" / "packages" / "removed_pkg").write_text("")
    bare = tmp_path / "bare"
    (bare / "share" / "c_pkg").mkdir(parents=True)
    prefixes = [overlay, "", underlay, bare]
    index = PackageIndex(environ={"AMENT_PREFIX_PATH": os.pathsep + os.pathsep.join(map(str, prefixes))})
    assert index.ament_prefixes == (str(overlay), str(underlay), str(bare))
    assert index.packages() == {"a_pkg": overlay / "share" / "a_pkg", "both_pkg": overlay / "share" / "both_pkg",
                                "b_pkg": underlay / "share" / "b_pkg"}


def test_a_folder_reached_again_through_a_symlink_is_crawled_once(tmp_path):
    """Symbolic links back up the tree (``src/zy -> .``, ``src/zz -> .``) would make the crawl walk ever longer
    paths through the same folders: each real folder is crawled once, so the package beside the links is found
    once and the crawl ends (at most three packages are taken, so a looping crawl fails, not hangs)."""
    import itertools
    import os

    from mm_pin.packages import _crawl

    src = tmp_path / "src"
    (src / "pkg").mkdir(parents=True)
    (src / "pkg" / "package.xml").write_text("<package><name>loop_pkg</name></package>")
    for link in ("zy", "zz"):
        os.symlink(".", src / link)
    found = list(itertools.islice(_crawl(src), 3))
    assert [(name, path.name) for name, path in found] == [("loop_pkg", "pkg")]
    assert PackageIndex([src], environ={}).find("loop_pkg") == src / "pkg"
