"""The model/workspace split (``mm_pin.workspace``): the robot is immutable, the per-state terms live in
workspaces that each controller, observer and simulation owns, and either backend fills them alike."""

from __future__ import annotations

import ast
import copy
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mm_pin import MobileManipulator
from mm_pin import kernel as K
from mm_pin.control import DecouplingController
from mm_pin.observer import DiscreteMomentumObserver, MomentumObserver
from mm_pin.workspace import Evaluation, Workspace

PACKAGE = Path(__file__).resolve().parent.parent / "mm_pin"
#: The modules above the robot: they read per-state terms from workspaces only.
ABOVE = ("control.py", "qp.py", "tasks.py", "observer.py", "simulate.py", "mujoco_plant.py", "kernel.py",
         "results.py", "sweep.py", "scenario.py", "cli.py")
#: The robot's per-state methods and the free functions on its default workspace.
PER_STATE = {"refresh", "refresh_projected", "reduced_mass", "arm_relative_acceleration", "potential_energy",
             "reduced_dynamics", "outputs", "evaluate", "forward_dynamics", "output_terms", "project_dynamics"}


def _states(robot: MobileManipulator, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(np.asarray(robot.home) + rng.uniform(-1.0, 1.0, robot.n_coordinates),
             rng.uniform(-2.0, 2.0, robot.nzeta)) for _ in range(n)]


@pytest.fixture(scope="module")
def paper() -> MobileManipulator:
    """The paper's robot, this module's own (the tests change nothing on it but its workspaces' state)."""
    return MobileManipulator.paper()


@pytest.fixture(scope="module")
def tiago() -> MobileManipulator:
    return MobileManipulator.from_name("tiago")


def test_a_workspace_gives_what_the_robots_methods_give(paper, tiago):
    """``Workspace.terms(coords, zeta)`` is ``robot.evaluate(configuration, zeta)`` to the last bit (the same
    calls), and leaves that configuration in ``q``; ``dynamics_at`` is its dynamics alone."""
    for robot in (paper, tiago):
        work = robot.create_workspace()
        for coords, zeta in _states(robot, 4, 3):
            rd, out = work.terms(coords, zeta)
            q = robot.configuration_from_coordinates(coords)
            rd_r, out_r = robot.evaluate(q, zeta)
            assert np.array_equal(work.q, q)
            for got, ref in zip((*rd, *out), (*rd_r, *out_r), strict=True):
                assert np.array_equal(got, ref)
            assert np.array_equal(work.dynamics_at(coords, zeta).P, rd_r.P)
            assert work.potential_energy(q) == robot.potential_energy(q)


def test_the_free_functions_are_the_default_workspaces(paper, tiago):
    """``mm_pin.dynamics``' and ``mm_pin.outputs``' free functions (the API before the split) give the robot's
    default workspace's terms, to the last bit, each from whatever state that workspace was left at; with
    ``refreshed=True`` ``outputs`` trusts the data as it is (no second refresh)."""
    from mm_pin import dynamics, outputs

    oriented = MobileManipulator.from_name("tiago", orientation=True)
    for robot in (paper, tiago, oriented):
        work = robot.create_workspace()
        (away, still), *states = _states(robot, 3, 13)
        for coords, zeta in states:
            q = robot.configuration_from_coordinates(coords)
            tau, w = np.linspace(-3.0, 3.0, robot.nzeta), np.linspace(-20.0, 20.0, robot.n_disturbance)
            rd, out = work.evaluate(q, zeta)
            calls = ((dynamics.reduced_dynamics, None, rd), (dynamics.evaluate, 0, rd), (outputs.outputs, None, out),
                     (dynamics.evaluate, 1, out))
            for function, part, want in calls:
                robot.workspace.terms(away, still)  # the default workspace left at another state
                got = function(robot, q, zeta)
                got = got if part is None else got[part]
                assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
            robot.workspace.terms(away, still)
            assert np.array_equal(dynamics.forward_dynamics(robot, q, zeta, tau, w), rd.accelerations(tau, w))
            G = robot.refresh_projected(q, zeta)
            assert np.array_equal(robot.workspace.project(q, zeta), G)  # with P_r's rows by default
            assert all(np.array_equal(a, b) for a, b in zip(dynamics.project_dynamics(robot, G), rd, strict=True))
            k = robot.n_end
            J_ang = G[:, 5 + k : 8 + k].T if robot.orientation else None
            again = outputs.output_terms(robot, q, zeta, G[:, 3 + k : 5 + k].T, G[:, 3 : 3 + k].T, J_ang)
            assert all(np.array_equal(a, b) for a, b in zip(again, out, strict=True))
            trusted = outputs.outputs(robot, q, zeta, refreshed=True)  # the data is at (q, zeta) already
            assert all(np.array_equal(a, b) for a, b in zip(trusted, out, strict=True))
            robot.workspace.terms(away, still)
            stale = outputs.outputs(robot, q, zeta, refreshed=True)  # not refreshed: the other state's frames
            assert not np.array_equal(stale.Phi, out.Phi)


def test_the_reduced_mass_reads_the_upper_triangle_only(paper, tiago):
    """``P = S^T M S`` does not depend on what CRBA leaves in the lower triangle of ``data.M`` (Pinocchio
    fills the upper one; which memory order the flattening reads must match the projector's)."""
    for robot in (paper, tiago):
        work = robot.create_workspace()
        coords, zeta = _states(robot, 1, 17)[0]
        P = work.dynamics_at(coords, zeta).P
        M = work.data.M
        M[np.tril_indices(robot.nv, -1)] = 1e6  # garbage below the diagonal
        assert np.array_equal(work.reduced_mass(), P)


def test_a_workspace_evaluates_once_per_state(paper, tiago, monkeypatch):
    """``frames`` at the state just evaluated hands back that data without refreshing it (a task on another
    frame costs no second ``computeAllTerms``); at another state, or after a refresh at another velocity, it
    refreshes."""
    import mm_pin.workspace as W

    calls = []
    real = W.pin.computeAllTerms
    monkeypatch.setattr(W.pin, "computeAllTerms", lambda *a: (calls.append(1), real(*a))[1])
    (c1, z1), (c2, z2) = _states(paper, 2, 19)
    work = paper.create_workspace()
    work.terms(c1, z1)
    work.frames(work.q, z1)
    assert len(calls) == 1
    work.frames(work.q, z2)
    assert len(calls) == 2
    work.frames(paper.configuration_from_coordinates(c2), z2)
    work.frames(paper.configuration_from_coordinates(c2), z2)
    assert len(calls) == 3
    work.refresh(paper.configuration_from_coordinates(c2), np.zeros(paper.nv))
    work.frames(paper.configuration_from_coordinates(c2), z2)
    assert len(calls) == 5
    assert repr(work) == "Workspace('end_point', backend='reference')" == repr(paper.workspace)
    assert repr(tiago.workspace) == "Workspace('tiago', backend='reference')"


def test_workspaces_of_one_robot_do_not_share_state(paper):
    """Two workspaces hold two states: evaluating one leaves the other's data where it was (a controller's
    model and a plant, an observer and its controller, evaluated in turn)."""
    (c1, z1), (c2, z2) = _states(paper, 2, 5)
    a, b = paper.create_workspace(), paper.create_workspace()
    _, out_a = a.terms(c1, z1)
    b.terms(c2, z2)
    placement = a.data.oMf[paper.frame_end].translation.copy()
    assert not np.allclose(placement, b.data.oMf[paper.frame_end].translation)
    assert a.frames(a.q, z1) is a.data and np.array_equal(a.data.oMf[paper.frame_end].translation, placement)
    assert np.array_equal(a.terms(c1, z1)[1].y, out_a.y)
    # the robot's own methods use its default workspace, which neither of them is
    paper.outputs(paper.configuration_from_coordinates(c2), z2)
    assert np.array_equal(a.data.oMf[paper.frame_end].translation, placement)
    owners = (DecouplingController(paper), MomentumObserver(paper), DiscreteMomentumObserver(paper))
    spaces = [paper.workspace, *(owner.workspace for owner in owners)]
    assert len({id(w) for w in spaces}) == len(spaces) and all(w.robot is paper for w in spaces)


def test_frames_are_refreshed_where_the_state_is_another(paper):
    """``frames(q, zeta)`` is the data at that state: the last evaluation's when it was there, else refreshed
    (a task on another frame reads it; a stale one would give the last state's frame)."""
    (c1, z1), (c2, z2) = _states(paper, 2, 7)
    work = paper.create_workspace()
    work.terms(c1, z1)
    q2 = paper.configuration_from_coordinates(c2)
    data = work.frames(q2, z2)
    fresh = paper.model.createData()
    pin.forwardKinematics(paper.model, fresh, q2, paper.S @ z2)
    pin.updateFramePlacements(paper.model, fresh)
    end = pin.updateFramePlacement(paper.model, data, paper.frame_end)  # as the tasks read a frame
    assert np.allclose(end.translation, fresh.oMf[paper.frame_end].translation, atol=1e-14)
    work.refresh(q2, np.zeros(paper.nv))  # another velocity than S zeta: frames() must not trust it
    v = pin.getFrameVelocity(paper.model, work.frames(q2, z2), paper.frame_end, pin.LOCAL_WORLD_ALIGNED).linear
    assert np.allclose(v, pin.getFrameVelocity(paper.model, fresh, paper.frame_end, pin.LOCAL_WORLD_ALIGNED).linear,
                       atol=1e-14) and np.linalg.norm(v) > 1e-3


def test_a_copy_of_a_robot_evaluates_the_copy(paper):
    """``copy.copy(robot)`` (and ``with_model``) gets a default workspace of its own, bound to the copy: an
    attribute changed on the copy is what its methods read, and the original is untouched."""
    geared = copy.copy(paper)
    geared.Q = np.diag([2.0, 0.5, 1.5, 3.0])
    q = paper.configuration_from_coordinates(np.asarray(paper.home))
    zeta = np.zeros(paper.nzeta)
    assert geared.workspace is not paper.workspace and geared.workspace.robot is geared
    assert np.array_equal(geared.reduced_dynamics(q, zeta).Q, geared.Q)
    assert np.array_equal(paper.reduced_dynamics(q, zeta).Q, np.eye(4))
    heavier = paper.with_payload(2.0)
    assert heavier.workspace.robot is heavier and heavier.workspace.model is heavier.model
    assert heavier.reduced_dynamics(q, zeta).P[2, 2] > paper.reduced_dynamics(q, zeta).P[2, 2]


def test_the_kernel_fills_the_same_workspace(paper, tiago):
    """:class:`KernelWorkspace` gives Pinocchio's terms at random states within ``TERMS_TOLERANCE`` (relative to
    each term's largest entry), for a plant of the same structure with other inertias too (its parameters
    are inputs), and the same configuration, frames, potential energy and ``Pdot zeta``."""
    if K.available() is not None:
        pytest.skip(f"no compiled backend here: {K.available()}")
    heavier = paper.with_payload(1.5)
    for robot, plant in ((paper, paper), (paper, heavier), (tiago, tiago)):
        kernel = K.kernel_for(robot)
        assert kernel is not None
        fast = K.KernelWorkspace(kernel, plant, K.kernel_for(plant).params)
        ref = plant.create_workspace()
        for coords, zeta in _states(plant, 3, 11):
            rd_k, out_k = fast.terms(coords, zeta)
            rd, out = ref.terms(coords, zeta)
            for name, got, want in zip(("P", "xi", "Q", "D", "y", "Phi", "Phidot_zeta"), (*rd_k, *out_k),
                                       (*rd, *out), strict=True):
                scale = max(float(np.max(np.abs(want))), 1e-300)
                assert float(np.max(np.abs(got - want))) / scale <= K.TERMS_TOLERANCE, name
            assert np.array_equal(fast.q, ref.q)
            assert fast.potential_energy(fast.q) == pytest.approx(ref.potential_energy(ref.q), rel=1e-12, abs=1e-12)
            assert np.allclose(fast.pdot_zeta(fast.q, zeta), ref.pdot_zeta(ref.q, zeta), rtol=1e-12, atol=1e-12)
            end = plant.frame_end
            assert np.array_equal(pin.updateFramePlacement(plant.model, fast.frames(fast.q, zeta), end).translation,
                                  ref.data.oMf[end].translation)
    assert fast.backend == "fast" and ref.backend == "reference"


def test_both_workspaces_have_what_the_layers_above_read():
    """Every name of the :class:`Evaluation` protocol is on both workspaces (the simulator, the MuJoCo runner
    and the QP read only these)."""
    names = [n for n in vars(Evaluation) if not n.startswith("_")] + list(Evaluation.__annotations__)
    assert {"terms", "dynamics_at", "frames", "potential_energy", "pdot_zeta", "backend", "q"} <= set(names)
    for cls in (Workspace, K.KernelWorkspace):
        for name in names:
            assert name in dir(cls) or name in ("q",), (cls, name)


def test_no_layer_above_the_robot_evaluates_on_the_robot():
    """The controllers, tasks, observer, simulators, MuJoCo runner, kernel and result checks read per-state
    terms from workspaces: none calls a per-state method on a robot (``robot.outputs(...)``,
    ``model.reduced_dynamics(...)``, ``robot.data``) or imports the free functions that use the robot's
    default workspace. (Before the split, ``simulate`` and ``control`` called ``evaluate(robot, ...)``.)"""
    receivers = {"robot", "model", "plant", "geared"}
    found = []
    for name in ABOVE:
        tree = ast.parse((PACKAGE / name).read_text(), name)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module in ("dynamics", "outputs") and node.level == 1:
                found += [f"{name}: from .{node.module} import {a.name}" for a in node.names if a.name in PER_STATE]
            if isinstance(node, ast.Attribute) and (node.attr in PER_STATE or node.attr == "data"):
                base = node.value
                who = base.id if isinstance(base, ast.Name) else base.attr if isinstance(base, ast.Attribute) else ""
                if who in receivers:
                    found.append(f"{name}:{node.lineno}: {who}.{node.attr}")
    assert not found, found
