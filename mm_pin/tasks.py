"""Tasks as objects: each gives, at one state, its rows ``A zeta_dot = b`` (``DESIGN.md`` section 2c).

A task of dimension ``d`` has a value ``y`` (``d``), a desired value ``y_d``, an error
``e = y - y_d`` and its rate ``edot``, a Jacobian ``J`` with respect to ``zeta`` and a drift
``Jdot zeta``, so that ``ydd = J zeta_dot + Jdot zeta``. With the PD law
``ydd* = ydd_d - Kv edot - Kp e`` its rows are

.. math::

    J\\,\\dot\\zeta = \\ddot y^* - \\dot J\\zeta \\quad\\Longleftrightarrow\\quad A\\,\\dot\\zeta = b .

A task whose desired value depends on the platform's own acceleration (the paper's end point
in the platform frame: ``y_d[2:4] = R^T (p_d - p0)``, whose second derivative contains
``p0dd`` and ``phidd``) moves that dependence into ``A``'s wheel columns, so that ``A`` and
``b`` depend on the state only. The limit-aware controller (:mod:`mm_pin.qp`) stacks tasks
and solves for ``zeta_dot``; the paper's outputs of eq. (8) are the two tasks
:class:`PlatformPointTask` and :class:`EndPointInPlatformTask`.

Every task reads one :class:`TaskContext`: the outputs ``out`` at the state, the time, and
for the tasks on other frames Pinocchio's data refreshed at ``(q, S zeta)``, from the
controller's :class:`~mm_pin.workspace.Workspace` (which a compiled backend refreshes only when a
task asks for it).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pinocchio as pin

from .control import arm_targets_xy
from .errors import InputError
from .trajectory import Circle, FunctionTrajectory, Line, Lists, Trajectory
from .vectors import as_vector, flag, positive_gains, rotation_matrix

if TYPE_CHECKING:
    from .model import MobileManipulator
    from .outputs import Outputs

__all__ = [
    "TaskContext",
    "TaskRows",
    "Task",
    "PlatformPointTask",
    "EndPointInPlatformTask",
    "OrientationInPlatformTask",
    "EndPointWorldTask",
    "FrameOrientationTask",
    "HeadingTask",
    "PostureTask",
    "paper_tasks",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: A gain: one number for every row, or one per row.
Gains = float | Sequence[float] | np.ndarray


class TaskContext:
    """What every task reads at one instant.

    Attributes:
        robot: The controller's model of the robot.
        t: Time [s].
        coords: Coordinates ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]``.
        zeta: Reduced velocity.
        q: Pinocchio configuration of ``coords`` (given, or made from ``coords`` on first read:
            the paper's tasks do not need it).
        out: :class:`~mm_pin.outputs.Outputs` at the same state.
        workspace: Where the terms were evaluated (the robot's default workspace if not given);
            :attr:`data` comes from it.
    """

    __slots__ = ("robot", "t", "coords", "zeta", "_q", "out", "_reference", "workspace")

    def __init__(self, robot: MobileManipulator, t: float, coords: np.ndarray, zeta: np.ndarray,
                 q: np.ndarray | None, out: Outputs, workspace: Any = None) -> None:
        self.robot, self.t, self.coords, self.zeta, self._q, self.out = robot, t, coords, zeta, q, out
        self.workspace = robot.workspace if workspace is None else workspace
        self._reference: tuple[Trajectory, Lists] | None = None

    @property
    def q(self) -> np.ndarray:
        if self._q is None:
            self._q = self.robot.configuration_from_coordinates(self.coords)
        return self._q

    @property
    def data(self) -> pin.Data:
        """Pinocchio's data refreshed at ``(q, S zeta)`` (:meth:`Workspace.frames
        <mm_pin.workspace.Workspace.frames>`): for the tasks on frames other than the outputs'."""
        return self.workspace.frames(self.q, self.zeta)

    def reference(self, trajectory: Line | Circle | FunctionTrajectory) -> Lists:
        """``trajectory(t)`` as lists of floats ``(p_d, v_d, a_d)``, evaluated once per context for
        the tasks that share a trajectory (the paper's two tasks follow the same ``p_d``)."""
        last = self._reference
        if last is not None and last[0] is trajectory:
            return last[1]
        value = trajectory.lists(self.t)
        self._reference = (trajectory, value)
        return value

    def __repr__(self) -> str:
        return f"TaskContext(t={self.t!r}, coords={self.coords!r}, zeta={self.zeta!r})"


class TaskRows(NamedTuple):
    """One task's rows at one instant: ``A zeta_dot = b``, and its value and error.

    Attributes:
        A: (d, nzeta) rows on ``zeta_dot``.
        b: (d,) right-hand side.
        y, yd, e, edot: The task's value, desired value, error and error rate (d,).
    """

    A: np.ndarray
    b: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    e: np.ndarray
    edot: np.ndarray


def _trajectory(value: object) -> Line | Circle | FunctionTrajectory:
    if value is None:
        return Line()
    if isinstance(value, (Line, Circle, FunctionTrajectory)):
        return value
    if callable(value):
        return FunctionTrajectory(value)
    raise InputError(f"trajectory must be a Trajectory or a function t -> (p, v, a), got {value!r}")


class Task(ABC):
    """A task: ``dim`` rows, PD gains, and :meth:`compute` giving its rows at a state.

    Args:
        kp: Proportional gain(s) [1/s^2], one number or one per row.
        kv: Derivative gain(s) [1/s].
    """

    name = "task"

    def __init__(self, dim: int, kp: Gains, kv: Gains) -> None:
        self.dim = int(dim)
        self.kp = positive_gains(f"{self.name} kp", kp, self.dim)
        self.kv = positive_gains(f"{self.name} kv", kv, self.dim)

    @property
    def _gains(self) -> tuple[list[float], list[float]]:
        """``(kp, kv)`` as lists of floats, for the tasks computed in Python floats."""
        return self.kp.tolist(), self.kv.tolist()

    @abstractmethod
    def compute(self, ctx: TaskContext) -> TaskRows:
        """The task's rows at ``ctx``."""

    def _rows(self, J: np.ndarray, drift: np.ndarray, y: np.ndarray, yd: np.ndarray, yd_dot: np.ndarray,
              yd_dd: np.ndarray, zeta: np.ndarray) -> TaskRows:
        e = y - yd
        edot = J @ zeta - yd_dot
        target = yd_dd - self.kv * edot - self.kp * e
        return TaskRows(J, target - drift, y, yd, e, edot)

    def check(self, robot: MobileManipulator) -> None:  # noqa: B027 - optional hook
        """Raise :class:`InputError` if the task cannot be used with ``robot``."""

    def describe(self) -> dict[str, object]:
        return {"task": self.name, "kp": self.kp.tolist(), "kv": self.kv.tolist()}


class PlatformPointTask(Task):
    """The reference point P_r in the world frame follows ``p_d(t)`` (eq. 8, rows 1-2).

    ``y = P_r`` (world x, y), ``J = Phi[0:2]`` (the wheels' columns only), drift
    ``(Phidot zeta)[0:2]``.
    """

    name = "platform_point"

    def __init__(self, trajectory: Trajectory | None = None, kp: Gains = 25.0,
                 kv: Gains = 10.0) -> None:
        super().__init__(2, kp, kv)
        self.trajectory = _trajectory(trajectory)

    def compute(self, ctx: TaskContext) -> TaskRows:
        # Python floats: two rows, whose Jacobian has the wheels' columns only (Phi is block diagonal)
        pd, vd, ad = ctx.reference(self.trajectory)
        out = ctx.out
        J = out.Phi[:2]
        (p00, p01), (p10, p11) = J[:, :2].tolist()
        y0, y1 = out.y[:2].tolist()
        f0, f1 = out.Phidot_zeta[:2].tolist()
        z0, z1 = ctx.zeta[:2].tolist()
        (kp0, kp1), (kv0, kv1) = self._gains
        e0, e1 = y0 - pd[0], y1 - pd[1]
        ed0, ed1 = p00 * z0 + p01 * z1 - vd[0], p10 * z0 + p11 * z1 - vd[1]
        b = np.array((ad[0] - kv0 * ed0 - kp0 * e0 - f0, ad[1] - kv1 * ed1 - kp1 * e1 - f1))
        return TaskRows(J, b, out.y[:2], np.array(pd[:2]), np.array((e0, e1)), np.array((ed0, ed1)))


class EndPointInPlatformTask(Task):
    """The end point in the platform frame follows ``R^T (p_d - p0)`` (eq. 8, rows 3-4; and the
    height above P0 for a spatial arm, section 2b).

    The desired value's second derivative depends on the platform's acceleration
    (``DESIGN.md`` section 2): with the wheels' accelerations ``a = zeta_dot[0:2]``,
    ``ydd_d[2:4] = base + G a`` with
    ``G = [[-r/2 + c u_y, -r/2 - c u_y], [-c u_x, c u_x]]`` (``u = y_d[2:4]``, ``c = r / 2b``);
    the rows carry ``-G`` in the wheel columns. When the platform rows are met exactly, these
    rows are eq. (13)'s arm rows.
    """

    name = "end_point_in_platform"

    def __init__(self, trajectory: Trajectory | None = None, kp: Gains = 25.0,
                 kv: Gains = 10.0, dim: int = 2) -> None:
        super().__init__(dim, kp, kv)
        self.trajectory = _trajectory(trajectory)

    def compute(self, ctx: TaskContext) -> TaskRows:
        robot, out, k = ctx.robot, ctx.out, self.dim
        pd, vd, ad = ctx.reference(self.trajectory)
        x0, x1, phi = ctx.coords[:3].tolist()
        z0, z1 = ctx.zeta[:2].tolist()
        (ux, uy), (dx, dy), (ddx, ddy) = arm_targets_xy(robot.r, robot.c, phi, x0, x1, z0, z1, 0.0, 0.0,
                                                         pd[0], pd[1], vd[0], vd[1], ad[0], ad[1])
        yd = [ux, uy]
        yd_dot = [dx, dy]
        yd_dd = [ddx, ddy]
        if k == 3:
            yd.append(pd[2] - robot.p0_height)
            yd_dot.append(vd[2])
            yd_dd.append(ad[2])
        # Python floats per row (k is 2 or 3); the rate from the arm's columns (Phi is block diagonal)
        J = out.Phi[2 : 2 + k]
        y = out.y[2 : 2 + k]
        rate = (J[:, 2:] @ ctx.zeta[2:]).tolist()
        kp, kv = self._gains
        e = [yi - ydi for yi, ydi in zip(y.tolist(), yd, strict=True)]
        edot = [ri - vi for ri, vi in zip(rate, yd_dot, strict=True)]
        b = [a - kvi * edi - kpi * ei - fi
             for a, kvi, edi, kpi, ei, fi in zip(yd_dd, kv, edot, kp, e, out.Phidot_zeta[2 : 2 + k].tolist(),
                                                 strict=True)]
        c, half_r = robot.c, 0.5 * robot.r
        # -G in the wheel columns (Phi's are zero there: it is block diagonal),
        # G = [[-r/2 + c u_y, -r/2 - c u_y], [-c u_x, c u_x]]
        A = J.copy()
        A[0, 0], A[0, 1] = half_r - c * uy, half_r + c * uy
        A[1, 0], A[1, 1] = c * ux, -c * ux
        return TaskRows(A, np.array(b), y, np.array(yd), np.array(e), np.array(edot))

    def check(self, robot: MobileManipulator) -> None:
        if self.dim != robot.n_end:
            raise InputError(f"end_point_in_platform has {self.dim} rows; this robot's end point has {robot.n_end}")


class OrientationInPlatformTask(Task):
    """The end frame's orientation relative to the platform holds ``R_d`` (section 2b's rows
    ``y[5:8]``): velocity-level rows ``omega_rel``, error ``log3(R_rel R_d^T)``.

    Args:
        target: The desired relative orientation (3 x 3); ``None``: the robot's
            ``orientation_reference`` (its home orientation).
    """

    name = "orientation_in_platform"

    def __init__(self, target: np.ndarray | None = None, kp: Gains = 25.0,
                 kv: Gains = 10.0) -> None:
        super().__init__(3, kp, kv)
        self.target = None if target is None else rotation_matrix("target", target)

    def compute(self, ctx: TaskContext) -> TaskRows:
        robot, out = ctx.robot, ctx.out
        R_d = robot.orientation_reference if self.target is None else self.target
        R_rel = robot.orientation_reference @ pin.exp3(out.y[5:8])
        e = pin.log3(R_rel @ R_d.T)
        J = np.array(out.Phi[5:8])
        omega = J @ ctx.zeta
        target = -self.kv * omega - self.kp * e
        return TaskRows(J, target - out.Phidot_zeta[5:8], out.y[5:8], pin.log3(robot.orientation_reference.T @ R_d),
                        e, omega)

    def check(self, robot: MobileManipulator) -> None:
        if not robot.orientation:
            raise InputError("orientation_in_platform needs a robot with orientation outputs (orientation=True)")


class EndPointWorldTask(Task):
    """The end point's position **in the world frame** follows ``p_d(t)``: 2 rows (x, y) or 3 (x, y, z).

    ``J = J_e[0:d] S`` (world-aligned Jacobian of the end frame, all columns: the platform
    carries the end point), drift the frame's classical acceleration at ``zeta_dot = 0``. The
    height row is measured from the floor (the world's z = 0).

    Args:
        trajectory: ``p_d(t)`` in the world [m] (2-D or 3-D, ``dim`` numbers).
        frame: The frame to move (default: the robot's end frame).
    """

    name = "end_point_world"

    def __init__(self, trajectory: Trajectory | None = None, kp: Gains = 25.0,
                 kv: Gains = 10.0, dim: int = 2, frame: str | None = None) -> None:
        if dim not in (2, 3):
            raise InputError(f"end_point_world has 2 or 3 rows, got dim={dim!r}")
        super().__init__(dim, kp, kv)
        self.trajectory = _trajectory(trajectory)
        self.frame = frame
        self._fid: int | None = None

    def check(self, robot: MobileManipulator) -> None:
        from . import description

        self._fid = robot.frame_end if self.frame is None else description.frame_id(robot.model, self.frame)

    def compute(self, ctx: TaskContext) -> TaskRows:
        robot, k = ctx.robot, self.dim
        if self._fid is None:
            self.check(robot)
        assert self._fid is not None
        model, data = robot.model, ctx.data
        p = pin.updateFramePlacement(model, data, self._fid).translation[:k]
        J = pin.getFrameJacobian(model, data, self._fid, _LWA)[:k] @ robot.S
        drift = pin.getFrameClassicalAcceleration(model, data, self._fid, _LWA).linear[:k]
        pd, vd, ad = self.trajectory(ctx.t)
        if np.shape(pd) != (k,):
            raise InputError(f"end_point_world with {k} rows needs a {k}-D trajectory, got {np.shape(pd)}")
        return self._rows(J, drift, np.array(p), pd, vd, ad, ctx.zeta)


class FrameOrientationTask(Task):
    """A frame's orientation in the world (or relative to the platform) holds ``R_d``.

    Velocity-level rows: the frame's angular velocity ``omega`` (world-aligned, or relative to
    the platform in the platform frame), error ``log3(R R_d^T)``, drift its angular
    acceleration at ``zeta_dot = 0``.

    Args:
        frame: The frame (default: the robot's end frame).
        target: ``R_d`` (3 x 3); ``None``: the frame's orientation when the controller is reset.
        in_platform: Orientation relative to the platform instead of the world.
    """

    name = "frame_orientation"

    def __init__(self, frame: str | None = None, target: np.ndarray | None = None, kp: Gains = 25.0,
                 kv: Gains = 10.0, in_platform: bool = False) -> None:
        super().__init__(3, kp, kv)
        self.frame = frame
        self.in_platform = flag("in_platform", in_platform)
        self._given = target is not None
        self.target = np.eye(3) if target is None else rotation_matrix("target", target)
        self._fid: int | None = None

    def check(self, robot: MobileManipulator) -> None:
        from . import description

        self._fid = robot.frame_end if self.frame is None else description.frame_id(robot.model, self.frame)

    def reset(self, robot: MobileManipulator, coords: np.ndarray) -> None:
        """Hold the orientation of ``coords`` unless a target was given."""
        if self._given:
            return
        if self._fid is None:
            self.check(robot)
        data = robot.model.createData()
        q = robot.configuration_from_coordinates(np.asarray(coords, dtype=float))
        pin.framesForwardKinematics(robot.model, data, q)
        self.target = self._orientation(data.oMf[self._fid].rotation, float(coords[2]))

    def _orientation(self, R: np.ndarray, phi: float) -> np.ndarray:
        if not self.in_platform:
            return np.array(R)
        c, s = math.cos(phi), math.sin(phi)
        Rv = np.array(((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))
        return Rv.T @ R

    def compute(self, ctx: TaskContext) -> TaskRows:
        robot = ctx.robot
        if self._fid is None:
            self.check(robot)
        assert self._fid is not None
        model, data = robot.model, ctx.data
        R = pin.updateFramePlacement(model, data, self._fid).rotation
        J = pin.getFrameJacobian(model, data, self._fid, _LWA)[3:] @ robot.S
        drift = pin.getFrameClassicalAcceleration(model, data, self._fid, _LWA).angular
        phi = float(ctx.coords[2])
        if self.in_platform:
            # omega_rel = R_v^T (omega - phidot z); d/dt adds -phidot z x (R_v^T omega_rel)
            c, s = math.cos(phi), math.sin(phi)
            Rv_T = np.array(((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0)))
            Jphi = np.zeros(robot.nzeta)
            Jphi[0], Jphi[1] = robot.c, -robot.c
            J = J.copy()
            J[2] -= Jphi
            omega_rel_world = J @ ctx.zeta
            phid = float(Jphi @ ctx.zeta)
            drift = Rv_T @ (drift - phid * np.cross((0.0, 0.0, 1.0), omega_rel_world))
            J = Rv_T @ J
        Rc = self._orientation(R, phi)
        e = pin.log3(Rc @ self.target.T)
        omega = J @ ctx.zeta
        target = -self.kv * omega - self.kp * e
        return TaskRows(J, target - drift, pin.log3(Rc), pin.log3(self.target), e, omega)


class HeadingTask(Task):
    """The platform's heading follows ``phi_d(t)``: one row, ``phidot = c (zeta_r - zeta_l)``, no drift.

    Args:
        heading: ``phi_d`` [rad] (a number), or a function ``t -> (phi, phidot, phiddot)``.
    """

    name = "heading"

    def __init__(self, heading: float | Callable[[float], tuple[float, float, float]] = 0.0,
                 kp: Gains = 25.0, kv: Gains = 10.0) -> None:
        super().__init__(1, kp, kv)
        if callable(heading):
            self.heading = heading
        else:
            value = float(as_vector("heading", [heading], 1)[0])
            self.heading = lambda t: (value, 0.0, 0.0)

    def compute(self, ctx: TaskContext) -> TaskRows:
        robot = ctx.robot
        J = np.zeros((1, robot.nzeta))
        J[0, 0], J[0, 1] = robot.c, -robot.c
        phi, phid, phidd = (float(v) for v in self.heading(ctx.t))
        return self._rows(J, np.zeros(1), ctx.coords[2:3].copy(), np.array([phi]), np.array([phid]),
                          np.array([phidd]), ctx.zeta)


class PostureTask(Task):
    """The arm joints pull towards a posture: ``zeta_dot[2:] = Kp (q_post - q) - Kv zeta[2:]``.

    The limit-aware controller uses it in its second stage (``P``-weighted; the wheels' target
    acceleration is 0), as eq. (13)'s redundant form does.

    Args:
        posture: Arm joint coordinates [rad or m]; ``None``: the posture when the controller is reset.
    """

    name = "posture"

    def __init__(self, n_arm: int, posture: Sequence[float] | None = None, kp: Gains = 4.0,
                 kv: Gains = 4.0) -> None:
        super().__init__(n_arm, kp, kv)
        self.posture = None if posture is None else as_vector("posture", posture, n_arm)

    def target(self, coords: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """``u_posture``: 0 for the wheels, the PD law for the arm joints."""
        u = np.zeros(len(zeta))
        u[2:] = self.arm_target(coords, zeta)
        return u

    def arm_target(self, coords: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """``u_posture[2:]``, the arm joints' PD law ``Kp (q_post - q) - Kv zeta_arm``."""
        if self.posture is None:
            return -self.kv * zeta[2:]
        return self.kp * (self.posture - coords[5:]) - self.kv * zeta[2:]

    def compute(self, ctx: TaskContext) -> TaskRows:
        n = ctx.robot.nzeta
        J = np.zeros((self.dim, n))
        J[:, 2:] = np.eye(self.dim)
        u = self.target(ctx.coords, ctx.zeta)
        posture = ctx.coords[5:] if self.posture is None else self.posture
        q_arm = ctx.coords[5:]
        return TaskRows(J, u[2:], q_arm.copy(), np.array(posture), q_arm - posture, ctx.zeta[2:].copy())


def paper_tasks(robot: MobileManipulator, trajectory: Trajectory | None, kp: np.ndarray, kv: np.ndarray,
                orientation_target: np.ndarray | None = None) -> list[Task]:
    """The outputs of eq. (8) (and section 2b) as tasks: P_r in the world, the end point in the
    platform frame, and with orientation outputs the end frame's relative orientation; ``kp``
    and ``kv`` per output row."""
    k = robot.n_end
    tasks: list[Task] = [PlatformPointTask(trajectory, kp[:2], kv[:2]),
                         EndPointInPlatformTask(trajectory, kp[2 : 2 + k], kv[2 : 2 + k], dim=k)]
    if robot.orientation:
        tasks.append(OrientationInPlatformTask(orientation_target, kp[2 + k :], kv[2 + k :]))
    return tasks
