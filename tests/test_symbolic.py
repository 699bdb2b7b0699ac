"""The symbolic terms (mm_pin.symbolic) on CasADi's numbers, without compiling them: the same terms as the
Pinocchio path for the paper's robot and for small robots built here from URDF text (a spatial arm with a
prismatic joint, a redundant planar arm), and what the compiled backend refuses.

Skipped where CasADi is not installed (the compiled backend's optional dependency).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from conftest import OTHER_PARAMS

from mm_pin import MobileManipulator
from mm_pin import symbolic as Y
from mm_pin.dynamics import evaluate


def _link(name: str, mass: float, com: str, extra: str = "") -> str:
    return (f'<link name="{name}"><inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{mass}"/>'
            '<inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.03" iyz="0.003" izz="0.025"/></inertial>'
            f"{extra}</link>")


def _joint(name: str, kind: str, parent: str, child: str, xyz: str, axis: str, rpy: str = "0 0 0") -> str:
    limit = '<limit lower="-3" upper="3" effort="100" velocity="10"/>' if kind != "continuous" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{limit}</joint>')


#: Small arms for :func:`small_robot` (joint type, origin, axis, rpy per joint, base first): kernels that build
#: in a few seconds and take each branch of the generated code that the paper's robot does not.
SMALL_ARMS = {
    # a spatial arm of 3 joints for its 3 end-point rows (not redundant): a turn about z, a turn about an axis
    # off every frame axis in a tilted joint frame (so the last joint's parent has an angular acceleration), a
    # prismatic joint in a frame turned by pi/2 about x (entries of 2e-16 for cos(pi/2) in its rotation)
    "spatial": [("revolute", "0.1 0.02 0.3", "0 0 1", "0 0 0"), ("revolute", "0 0 0.1", "0.36 0.8 0.48", "0.3 0 0"),
                ("prismatic", "0.2 0 0.05", "0 0 1", "1.5707963267948966 0 0")],
    # a planar arm of 3 joints for its 2 end-point rows (redundant: the posture law), one joint about -z
    "planar3": [("revolute", "0.1 0.02 0.3", "0 0 1", "0 0 0"), ("revolute", "0.3 0 0", "0 0 -1", "0 0 0"),
                ("revolute", "0.25 0 0", "0 0 1", "0 0 0")],
}


def small_robot(folder: Path, arm: str, scale: float = 1.0) -> MobileManipulator:
    """A platform with two wheels of radius 0.1 m whose centres are 0.03 m above its origin (so P0 lies 0.07 m
    below it, 0.04 m behind it and 0.01 m to its left: the left wheel is 0.22 m out, the right one 0.2 m) and
    one of :data:`SMALL_ARMS`, written to ``folder`` as a URDF; its end point 0.25 m out on the last link; the
    reference point 0.4 m ahead of P0; the arm bent at home (cond(Phi) within 50 there: no state the tests
    draw is near a singular arm). ``scale`` shortens the arm (its joints' offsets after the first and the end
    point's) with the structure kept: the same kernel serves it."""
    wheel = ('<collision><origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>'
             '<geometry><cylinder radius="0.1" length="0.04"/></geometry></collision>')
    parts = [_link("platform", 40.0, "0.05 0.01 0.12"), _link("wheel_r", 2.0, "0 0 0", wheel),
             _link("wheel_l", 2.0, "0 0 0", wheel),
             _joint("wheel_right_joint", "continuous", "platform", "wheel_r", "-0.04 -0.2 0.03", "0 1 0"),
             _joint("wheel_left_joint", "continuous", "platform", "wheel_l", "-0.04 0.22 0.03", "0 1 0")]
    parent = "platform"
    for i, (kind, xyz, axis, rpy) in enumerate(SMALL_ARMS[arm], start=1):
        xyz = xyz if i == 1 else " ".join(f"{scale * float(x):.12g}" for x in xyz.split())
        parts += [_link(f"l{i}", 1.5 - 0.2 * i, f"0.1 0.02 {0.01 * i}"),
                  _joint(f"arm_joint{i}", kind, parent, f"l{i}", xyz, axis, rpy)]
        parent = f"l{i}"
    tip = " ".join(f"{scale * x:.12g}" for x in (0.25, 0.03, -0.02))
    parts += ['<link name="tip"/><joint name="tip_joint" type="fixed">'
              f'<parent link="{parent}"/><child link="tip"/><origin xyz="{tip}" rpy="0 0 0"/></joint>']
    path = folder / f"small_{arm}_{scale:g}.urdf"
    path.write_text('<robot name="small">' + "".join(parts) + "</robot>")
    return MobileManipulator.from_urdf(path, arm_joints=[f"arm_joint{i}" for i in range(1, len(SMALL_ARMS[arm]) + 1)],
                                       end_frame="tip", reference_point=(0.4, 0.0),
                                       home={"arm_joint1": 0.5, "arm_joint2": 0.05, "arm_joint3": 1.0})


def _on_numbers(robot: MobileManipulator, coords: np.ndarray, zeta: np.ndarray) -> dict[str, np.ndarray]:
    """:meth:`SymbolicTerms.terms` of ``robot`` evaluated by CasADi at ``(coords, zeta)`` with the robot's
    inertial parameters and geometry."""
    ca = pytest.importorskip("casadi")
    sym = Y.SymbolicTerms(robot)
    params = Y.inertial_parameters(robot.model)
    c, z = ca.SX.sym("c", robot.n_coordinates), ca.SX.sym("z", robot.nzeta)
    p, g = ca.SX.sym("p", len(params)), ca.SX.sym("g", len(sym.geometry))
    T = sym.terms(ca, c, z, p, g)
    keys = ("P", "xi", "D", "y", "Phi", "Phidot_zeta", "potential", "r", "c", "p0_height")
    f = ca.Function("f", [c, z, p, g], [ca.densify(ca.SX(T[k])) for k in keys])
    return {k: np.array(v) for k, v in zip(keys, f(coords, zeta, params, sym.geometry), strict=True)}


def _relative(got: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(got) - np.asarray(ref)))) / max(float(np.max(np.abs(ref))), 1e-300)


@pytest.mark.parametrize("name", ["offset_com", "spatial", "planar3"])
def test_the_terms_on_casadis_numbers_are_pinocchios(name, tmp_path):
    """The expressions themselves, before any code is generated: P, xi, D, y, Phi, Phidot zeta and the
    potential energy equal Pinocchio's to 1e-12 of each term's largest entry (rounding of sums of a few
    dozen products, each entry of order 1 to 100) at random states far from home, for the paper's robot
    (an arm base off the platform's centre, d > 0), a spatial arm with a prismatic lift and a tilted turning
    axis (the height row; P0 below and behind the platform's origin) and a redundant planar arm with a joint
    about -z; the wheel radius, half track and P0's height are the robot's."""
    robot = MobileManipulator.paper(OTHER_PARAMS[name]) if name in OTHER_PARAMS else small_robot(tmp_path, name)
    rng = np.random.default_rng(4)
    for _ in range(4):
        coords = robot.home + rng.uniform(-3.0, 3.0, robot.n_coordinates)
        zeta = rng.uniform(-5.0, 5.0, robot.nzeta)
        q = robot.configuration_from_coordinates(coords)
        rd, out = evaluate(robot, q, zeta)
        got = _on_numbers(robot, coords, zeta)
        nz, m = robot.nzeta, robot.n_outputs
        pairs = ((rd.P, got["P"].reshape(nz, nz)), (rd.xi, got["xi"].ravel()), (rd.D, got["D"]),
                 (out.y, got["y"].ravel()), (out.Phi, got["Phi"].reshape(m, nz)),
                 (out.Phidot_zeta, got["Phidot_zeta"].ravel()))
        for ref, value in pairs:
            assert ref.shape == value.shape and _relative(value, ref) < 1e-12
        potential = got["potential"].item()
        assert abs(potential - robot.potential_energy(q)) <= 1e-12 * max(abs(potential), 1.0)
        assert (got["r"].item(), got["c"].item(), got["p0_height"].item()) == pytest.approx(
            (robot.r, robot.c, robot.p0_height), rel=1e-15, abs=1e-15)


def test_what_the_compiled_backend_refuses_is_named():
    """``unsupported`` names orientation outputs, a chain of more than MAX_KERNEL_JOINTS wheel and arm joints
    (MAX_KERNEL_JOINTS itself is accepted) and a joint past the root that is not 1-DOF (the planar root,
    3-DOF, is accepted); ``SymbolicTerms`` refuses such a robot with that reason."""
    model = MobileManipulator.paper().model
    assert Y.unsupported(SimpleNamespace(orientation=False, nzeta=4, model=model)) is None
    assert Y.unsupported(SimpleNamespace(orientation=False, nzeta=Y.MAX_KERNEL_JOINTS, model=model)) is None
    long_chain = Y.unsupported(SimpleNamespace(orientation=False, nzeta=Y.MAX_KERNEL_JOINTS + 1, model=model))
    assert long_chain is not None and f"{Y.MAX_KERNEL_JOINTS + 1} wheel and arm joints" in long_chain
    assert f"more than the {Y.MAX_KERNEL_JOINTS}" in long_chain
    orientation = Y.unsupported(SimpleNamespace(orientation=True, nzeta=4, model=model))
    assert orientation is not None and "orientation" in orientation
    ball = pin.Model()
    root = ball.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "root")
    arm = ball.addJoint(root, pin.JointModelRZ(), pin.SE3.Identity(), "turn")
    ball.addJoint(arm, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    why = Y.unsupported(SimpleNamespace(orientation=False, nzeta=4, model=ball))
    assert why is not None and "'ball'" in why and "not a 1-DOF joint" in why
    with pytest.raises(ValueError, match="orientation"):
        Y.SymbolicTerms(SimpleNamespace(orientation=True, nzeta=4, model=model))


def test_the_inertial_parameters_are_each_bodys_mass_centre_and_inertia():
    """``inertial_parameters``: 10 numbers a body, joint 1 to the last, that rebuild each body's
    pin.Inertia exactly (mass, centre of mass, the rotational inertia with its products of inertia from
    Pinocchio's Symmetric3 order xx, xy, yy, xz, yz, zz)."""
    model = pin.Model()
    parent = 0
    rng = np.random.default_rng(2)
    for j in range(3):
        parent = model.addJoint(parent, pin.JointModelRY(), pin.SE3.Identity(), f"j{j}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
        model.inertias[parent] = pin.Inertia(float(rng.uniform(1, 3)), rng.normal(size=3), (lambda a: a @ a.T)(
            rng.normal(size=(3, 3))))
    out = Y.inertial_parameters(model)
    assert out.shape == (Y.PARAMETERS_PER_BODY * 3,)
    for j in range(1, 4):
        xx, xy, yy, xz, yz, zz = out[10 * (j - 1) + 4 : 10 * j]
        inertia = model.inertias[j]
        assert out[10 * (j - 1)] == inertia.mass
        assert np.array_equal(out[10 * (j - 1) + 1 : 10 * (j - 1) + 4], inertia.lever)
        assert np.array_equal(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]), inertia.inertia)


def test_the_geometry_inputs_hold_no_rounding_residue_of_0_or_1(tmp_path):
    """A joint frame turned by pi/2 (URDF rpy, whose rotation has entries of 2e-16 for cos(pi/2)): those entries
    are taken as exactly 0 and 1, constants of the code, so no geometry input lies within ROUNDING of 0 or
    +-1, and the structure (what names the kernel) is that of the exact rotation."""
    robot = small_robot(tmp_path, "spatial")
    joint = robot.model.getJointId("arm_joint3")
    rotation = np.asarray(robot.model.jointPlacements[joint].rotation)
    assert 0.0 < np.min(np.abs(rotation[rotation != 0.0])) <= Y.ROUNDING  # the residue is there to snap
    sym = Y.SymbolicTerms(robot)
    g = np.abs(sym.geometry)
    assert np.all(g > Y.ROUNDING) and np.all(np.abs(g - 1.0) > Y.ROUNDING)
    exact = robot.model.copy()
    exact.jointPlacements[joint].rotation = np.round(rotation)
    assert Y.SymbolicTerms(SimpleNamespace(**{**vars(robot), "model": exact})).structure == sym.structure
