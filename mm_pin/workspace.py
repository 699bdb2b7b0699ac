"""The workspace of one evaluation: Pinocchio's ``Data`` to the robot's ``Model``.

A :class:`~mm_pin.model.MobileManipulator` is the robot: its Pinocchio model, the constraint basis
``S``, the frames, the names; it does not change while a run goes on. A :class:`Workspace` is where
the per-state terms of that robot are computed and kept: Pinocchio's ``data``, the work buffers,
and, after :meth:`Workspace.terms`, the reduced dynamics ``P, xi, Q, D`` (section II.B,
:mod:`mm_pin.dynamics`) and the outputs ``y, Phi, Phidot zeta`` (eq. 8, :mod:`mm_pin.outputs`) at
one ``(coordinates, zeta)``. Everything above the robot (the controllers, the tasks, the observer,
the simulators, the MuJoCo runner) reads the terms from a workspace, never from the robot, so that
another evaluation backend can fill them: :class:`mm_pin.kernel.KernelWorkspace` computes the same
terms with the compiled kernel and has the same :meth:`~Workspace.terms` and :meth:`~Workspace.frames`.

Each controller, observer and simulation owns its workspaces (``robot.create_workspace()``, as
Pinocchio's ``model.createData()``); the robot keeps one default workspace, ``robot.workspace``,
for its own validating methods (``robot.reduced_dynamics``, ``robot.outputs``, ...) and for the
free functions of :mod:`mm_pin.dynamics` and :mod:`mm_pin.outputs`.

The reduced dynamics, from Pinocchio's unconstrained model and ``v = S zeta``:
``P = S^T M S`` (CRBA, upper triangle), ``xi = -S^T h`` (nonlinear effects, gravity included),
``Q = S^T B`` and ``D = S^T [J_P0^T  J_e^T]`` (world-aligned frame Jacobians). The outputs:
``Phi[0:2] = J_{P_r} S``, ``Phi[2:4] = R_{P0}^T J_e S_arm``, and the drifts are the frames'
classical accelerations at zero ``zeta_dot`` (``Sdot = 0``): P_r's under the full motion, the end
point's under the arm's motion alone, rotated into the platform frame.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import pinocchio as pin

from .terms import Outputs, ReducedDynamics

__all__ = ["Workspace", "Evaluation", "RobotStructure", "configuration", "platform_pose", "pdot_zeta"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class RobotStructure(Protocol):
    """What a workspace reads of its robot (a :class:`~mm_pin.model.MobileManipulator`): the model, the
    constraint basis, the frames and the sizes; nothing that changes while a run goes on. (So this module
    needs nothing from :mod:`mm_pin.model`, which builds on it.)"""

    @property
    def model(self) -> pin.Model: ...
    @property
    def S(self) -> np.ndarray: ...
    @property
    def S_T(self) -> np.ndarray: ...
    @property
    def Q(self) -> np.ndarray: ...
    @property
    def mass_projector(self) -> object: ...
    @property
    def frame_p0(self) -> int: ...
    @property
    def frame_end(self) -> int: ...
    @property
    def frame_ref(self) -> int: ...
    @property
    def end_frame(self) -> str: ...
    @property
    def preset(self) -> str | None: ...
    @property
    def nzeta(self) -> int: ...
    @property
    def n_end(self) -> int: ...
    @property
    def n_outputs(self) -> int: ...
    @property
    def n_disturbance(self) -> int: ...
    @property
    def orientation(self) -> bool: ...
    @property
    def orientation_reference(self) -> np.ndarray: ...
    @property
    def signs(self) -> np.ndarray: ...
    @property
    def root_q(self) -> int: ...
    @property
    def idx_q(self) -> tuple[int, ...]: ...
    @property
    def idx_v(self) -> tuple[int, ...]: ...
    @property
    def nq_joint(self) -> tuple[int, ...]: ...
    @property
    def p0_offset(self) -> tuple[float, float]: ...
    @property
    def p0_height(self) -> float: ...


class Evaluation(Protocol):
    """What the layers above the robot read from a workspace, whichever backend fills it
    (:class:`Workspace`, :class:`mm_pin.kernel.KernelWorkspace`)."""

    #: ``"reference"`` (Pinocchio) or ``"fast"`` (the compiled kernel).
    backend: str
    #: The configuration of the last :meth:`terms` call.
    q: np.ndarray

    def terms(self, coords: np.ndarray, zeta: np.ndarray) -> tuple[ReducedDynamics, Outputs]:
        """The reduced dynamics and the outputs at ``(coordinates, zeta)``."""

    def dynamics_at(self, coords: np.ndarray, zeta: np.ndarray) -> ReducedDynamics:
        """The reduced dynamics alone."""

    def frames(self, q: np.ndarray, zeta: np.ndarray) -> pin.Data:
        """Pinocchio's data refreshed at ``(q, S zeta)``."""

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravity's potential energy [J]."""

    def pdot_zeta(self, q: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """``Pdot zeta`` [N m]."""


def configuration(robot: RobotStructure, coords: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Pinocchio's ``q`` from ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]``, written into ``out``
    (unchecked): P0's position and the heading give the root joint's, each coordinate times its
    joint's sign the joint's angle (``(cos, sin)`` for a continuous joint)."""
    q = out
    x0, y0, phi = coords[0], coords[1], coords[2]
    cphi, sphi = math.cos(phi), math.sin(phi)
    ax, ay = robot.p0_offset
    i = robot.root_q
    q[i] = x0 - (cphi * ax - sphi * ay)
    q[i + 1] = y0 - (sphi * ax + cphi * ay)
    q[i + 2] = cphi
    q[i + 3] = sphi
    signs, idx_q, nq_joint = robot.signs, robot.idx_q, robot.nq_joint
    for k in range(robot.nzeta):
        angle = signs[k] * coords[3 + k]
        j = idx_q[k]
        if nq_joint[k] == 2:
            q[j] = math.cos(angle)
            q[j + 1] = math.sin(angle)
        else:
            q[j] = angle
    return q


def pdot_zeta(robot: RobotStructure, q: np.ndarray, zeta: np.ndarray, data: pin.Data) -> np.ndarray:
    """``Pdot zeta = S^T (C + C^T) S zeta`` [N m] with Pinocchio's Coriolis matrix at ``v = S zeta``,
    computed in ``data``."""
    v = robot.S @ zeta
    C = pin.computeCoriolisMatrix(robot.model, data, q, v)
    return robot.S_T @ (C @ v + C.T @ v)


def platform_pose(robot: RobotStructure, q: np.ndarray) -> tuple[float, float, float, float]:
    """``(cos phi, sin phi, x0, y0)`` read from Pinocchio's ``q`` (unchecked)."""
    i = robot.root_q
    x, y, cphi, sphi = q[i : i + 4].tolist()
    ax, ay = robot.p0_offset
    return cphi, sphi, x + cphi * ax - sphi * ay, y + sphi * ax + cphi * ay


class Workspace:
    """The per-state terms of one robot, computed with Pinocchio (the reference backend).

    Args:
        robot: The robot (its model, ``S``, frames); read, never changed.

    Attributes:
        robot: The robot.
        data: Pinocchio's data, refreshed at ``(q, S zeta)`` by :meth:`terms`, :meth:`evaluate`,
            :meth:`dynamics`, :meth:`outputs` and :meth:`refresh`.
        q: The configuration of the last :meth:`terms` call.
    """

    #: The backend's name, as result metadata records it.
    backend = "reference"

    def __init__(self, robot: RobotStructure) -> None:
        model = robot.model
        self.robot = robot
        self.model = model
        self.data = model.createData()
        self.q = pin.neutral(model)
        # nonlinear effects, then the world-aligned rows of the Jacobians of P0 (x, y), the end
        # point (x, y[, z]) and P_r (x, y) (and the end frame's angular rows), projected on S in one product
        self._rows = np.zeros((5 + robot.n_end + (3 if robot.orientation else 0), model.nv))
        self._data_arm = model.createData()  # the arm-only motion, the potential energy, Coriolis
        self._v_arm = np.zeros(model.nv)
        self._arm_v = np.array(robot.idx_v[2:])
        self._arm_signs = robot.signs[2:].copy()
        self._zero_v = np.zeros(model.nv)
        self._fresh_q = np.full(model.nq, math.nan)  # the state ``data`` was last refreshed at
        self._fresh_zeta = np.full(robot.nzeta, math.nan)

    def __repr__(self) -> str:
        return f"Workspace({self.robot.preset or self.robot.end_frame!r}, backend={self.backend!r})"

    # ------------------------------------------------------------------ what the layers above read
    def terms(self, coords: np.ndarray, zeta: np.ndarray) -> tuple[ReducedDynamics, Outputs]:
        """The reduced dynamics and the outputs at ``(coordinates, zeta)`` (unchecked arguments),
        from one refresh of :attr:`data` (its configuration is left in :attr:`q`)."""
        return self.evaluate(configuration(self.robot, coords, self.q), zeta)

    def dynamics_at(self, coords: np.ndarray, zeta: np.ndarray) -> ReducedDynamics:
        """The reduced dynamics alone at ``(coordinates, zeta)`` (a plant's rate needs no outputs)."""
        return self.dynamics(configuration(self.robot, coords, self.q), zeta)

    def frames(self, q: np.ndarray, zeta: np.ndarray) -> pin.Data:
        """Pinocchio's data refreshed at ``(q, S zeta)`` for the tasks that read other frames: the
        last evaluation's when it was at this state, else refreshed now. The joints' quantities are
        refreshed (``computeAllTerms``); a frame's are read with Pinocchio's frame functions
        (``updateFramePlacement``, ``getFrameJacobian``, ``getFrameClassicalAcceleration``), which
        compute them from the joints', as the tasks do."""
        if not (np.array_equal(q, self._fresh_q) and np.array_equal(zeta, self._fresh_zeta)):
            self._refresh_at(q, zeta)
        return self.data

    # ------------------------------------------------------------------ Pinocchio
    def refresh(self, q: np.ndarray, v: np.ndarray) -> None:
        """Refresh :attr:`data` at ``(q, v)``: one call of ``pinocchio.computeAllTerms``.

        It runs CRBA (``data.M``), the nonlinear effects with gravity (``data.nle``), the
        joint Jacobians (``data.J``) and forward kinematics with zero joint acceleration
        (``data.oMi``, ``data.v``, ``data.a``), which is all that the reduced dynamics and
        the outputs read. Only the upper triangle of ``data.M`` is trusted.
        """
        pin.computeAllTerms(self.model, self.data, q, v)
        self._fresh_q[0] = math.nan  # a refresh at a velocity that is not S zeta: frames() refreshes again

    def _refresh_at(self, q: np.ndarray, zeta: np.ndarray) -> None:
        """:meth:`refresh` at ``(q, S zeta)``, remembering that state for :meth:`frames`."""
        pin.computeAllTerms(self.model, self.data, q, self.robot.S @ zeta)
        self._fresh_q[:], self._fresh_zeta[:] = q, zeta

    def project(self, q: np.ndarray, zeta: np.ndarray, with_reference: bool = True) -> np.ndarray:
        """Refresh at ``(q, S zeta)``; return ``S^T [h, J_P0^T, J_e^T (, J_Pr^T)]`` in one product.

        Columns: ``0`` the nonlinear effects ``S^T h``; ``1:3`` P0's world (x, y) rows;
        ``3:3+k`` the end point's (x, y[, z]); then, if ``with_reference``, P_r's (x, y) and,
        with orientation outputs, the end frame's angular rows.
        """
        robot, model, data = self.robot, self.model, self.data
        self._refresh_at(q, zeta)
        rows, k = self._rows, robot.n_end
        rows[0] = data.nle
        rows[1:3] = pin.getFrameJacobian(model, data, robot.frame_p0, _LWA)[:2]
        J_end = pin.getFrameJacobian(model, data, robot.frame_end, _LWA)
        rows[3 : 3 + k] = J_end[:k]
        if not with_reference:
            return robot.S_T @ rows[: 3 + k].T
        rows[3 + k : 5 + k] = pin.getFrameJacobian(model, data, robot.frame_ref, _LWA)[:2]
        if robot.orientation:
            rows[5 + k : 8 + k] = J_end[3:]
        return robot.S_T @ rows.T

    def reduced_mass(self) -> np.ndarray:
        """``P = S^T M S`` from ``data.M`` as :meth:`refresh` left it (upper triangle only)."""
        n = self.robot.nzeta
        return (self.robot.mass_projector @ self.data.M.ravel(order="K")).reshape(n, n)

    def arm_relative_acceleration(self, q: np.ndarray, zeta: np.ndarray) -> pin.Motion:
        """World-aligned classical acceleration of the end frame under the arm's own motion
        (platform at rest, zero joint accelerations): its drift relative to the platform
        (``.linear`` [m/s^2], ``.angular`` [rad/s^2])."""
        v_arm = self._v_arm
        v_arm[self._arm_v] = self._arm_signs * zeta[2:]
        pin.forwardKinematics(self.model, self._data_arm, q, v_arm, self._zero_v)
        return pin.getFrameClassicalAcceleration(self.model, self._data_arm, self.robot.frame_end, _LWA)

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravity's potential energy at ``q`` [J] (Pinocchio's ``computePotentialEnergy``)."""
        return float(pin.computePotentialEnergy(self.model, self._data_arm, q))

    def pdot_zeta(self, q: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """``Pdot zeta`` [N m] (:func:`pdot_zeta`), the momentum observer's known rate."""
        return pdot_zeta(self.robot, q, zeta, self._data_arm)

    # ------------------------------------------------------------------ the terms
    def dynamics(self, q: np.ndarray, zeta: np.ndarray) -> ReducedDynamics:
        """``P, xi, Q, D`` at ``(q, zeta)`` from CRBA, nonlinear effects and frame Jacobians
        (refreshes :attr:`data` at ``(q, S zeta)``; unchecked arguments)."""
        return self.project_dynamics(self.project(q, zeta, with_reference=False))

    def project_dynamics(self, G: np.ndarray) -> ReducedDynamics:
        """The reduced terms from :attr:`data` as :meth:`project` left it, with its product ``G``:
        ``xi = -G[:, 0]``, ``D = G[:, 1 : 1 + n_disturbance]``."""
        robot = self.robot
        return ReducedDynamics(self.reduced_mass(), -G[:, 0], robot.Q, G[:, 1 : 1 + robot.n_disturbance])

    def outputs(self, q: np.ndarray, zeta: np.ndarray, refreshed: bool = False) -> Outputs:
        """``y``, ``Phi`` and ``Phidot zeta`` at ``(q, zeta)`` (unchecked arguments); ``refreshed``:
        :attr:`data` is already refreshed at ``(q, S zeta)``."""
        robot, model = self.robot, self.model
        if not refreshed:
            self._refresh_at(q, zeta)
        data, S = self.data, robot.S
        J_ref = pin.getFrameJacobian(model, data, robot.frame_ref, _LWA)[:2] @ S
        J_e = pin.getFrameJacobian(model, data, robot.frame_end, _LWA)
        J_ang = J_e[3:] @ S if robot.orientation else None
        return self.outputs_from(q, zeta, J_ref, J_e[: robot.n_end] @ S, J_ang)

    def evaluate(self, q: np.ndarray, zeta: np.ndarray) -> tuple[ReducedDynamics, Outputs]:
        """Reduced dynamics and outputs at ``(q, zeta)`` from one refresh of :attr:`data` (the frame
        Jacobian of the end point serves ``D`` and ``Phi``). Unchecked arguments."""
        robot = self.robot
        G = self.project(q, zeta, with_reference=True)
        k = robot.n_end
        J_ang = G[:, 5 + k : 8 + k].T if robot.orientation else None
        return self.project_dynamics(G), self.outputs_from(q, zeta, G[:, 3 + k : 5 + k].T, G[:, 3 : 3 + k].T, J_ang)

    def outputs_from(self, q: np.ndarray, zeta: np.ndarray, J_ref: np.ndarray, J_end: np.ndarray,
                     J_ang: np.ndarray | None = None) -> Outputs:
        """The outputs from :attr:`data` refreshed at ``(q, S zeta)`` and the frames' reduced Jacobians.

        Args:
            q: Pinocchio configuration.
            zeta: Reduced velocity.
            J_ref: ``J_{P_r}[0:2] S`` (2 x nzeta), world-aligned.
            J_end: ``J_e[0:k] S`` (k x nzeta), world-aligned, ``k = 2`` (planar arm) or 3.
            J_ang: ``J_e[3:6] S``, the end frame's world-aligned angular rows (orientation outputs only).
        """
        robot, model, data = self.robot, self.model, self.data
        c, s, p0x, p0y = platform_pose(robot, q)  # R(phi) = [[c, -s], [s, c]]: platform -> world

        # Reference point P_r in the world frame: position, Jacobian, drift acceleration.
        rx, ry, _ = pin.updateFramePlacement(model, data, robot.frame_ref).translation.tolist()
        ax, ay, _ = pin.getFrameClassicalAcceleration(model, data, robot.frame_ref, _LWA).linear.tolist()

        # End point in the platform frame: rotate world quantities by R^T. Only the arm's
        # columns move it relative to P0; its drift is that of the arm's motion alone.
        ex, ey, ez = pin.updateFramePlacement(model, data, robot.frame_end).translation.tolist()
        arm_acc = self.arm_relative_acceleration(q, zeta)
        bx, by, bz = arm_acc.linear.tolist()
        dx, dy = ex - p0x, ey - p0y
        if robot.n_end == 2 and robot.nzeta == 4:  # the paper's robot: scalar arithmetic is faster
            (r00, r01, _, _), (r10, r11, _, _) = J_ref.tolist()
            (_, _, j02, j03), (_, _, j12, j13) = J_end.tolist()
            y = np.array((rx, ry, c * dx + s * dy, c * dy - s * dx))
            Phi = np.array(
                (
                    (r00, r01, 0.0, 0.0),
                    (r10, r11, 0.0, 0.0),
                    (0.0, 0.0, c * j02 + s * j12, c * j03 + s * j13),
                    (0.0, 0.0, c * j12 - s * j02, c * j13 - s * j03),
                )
            )
            drift = np.array((ax, ay, c * bx + s * by, c * by - s * bx))
            return Outputs(y, Phi, drift)
        k = robot.n_end
        Phi = np.zeros((robot.n_outputs, robot.nzeta))
        Phi[:2, :2] = J_ref[:, :2]
        Phi[2:4, 2:] = np.array(((c, s), (-s, c))) @ J_end[:2, 2:]
        if k == 3:
            Phi[4, 2:] = J_end[2, 2:]
            y = np.array((rx, ry, c * dx + s * dy, c * dy - s * dx, ez - robot.p0_height))
            drift = np.array((ax, ay, c * bx + s * by, c * by - s * bx, bz))
        else:
            y = np.array((rx, ry, c * dx + s * dy, c * dy - s * dx))
            drift = np.array((ax, ay, c * bx + s * by, c * by - s * bx))
        if not robot.orientation:
            return Outputs(y, Phi, drift)
        # Orientation rows: the end frame's angular velocity relative to the platform, in the
        # platform frame (R_v = Rz(phi)); its drift is the arm-only angular acceleration, rotated.
        assert J_ang is not None
        Rv_T = np.array(((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0)))
        Phi[5:8, 2:] = Rv_T @ J_ang[:, 2:]
        R_rel = Rv_T @ data.oMf[robot.frame_end].rotation
        y = np.concatenate((y, pin.log3(robot.orientation_reference.T @ R_rel)))
        drift = np.concatenate((drift, Rv_T @ arm_acc.angular))
        return Outputs(y, Phi, drift)
