"""The mobile manipulator as a Pinocchio model with its nonholonomic constraints.

:class:`MobileManipulator` owns Pinocchio's ``model`` and ``data``, the constraint basis
``S`` and the frame ids, and refreshes Pinocchio's quantities in one place
(:meth:`MobileManipulator.refresh`). The dynamics and output maps are free functions in
:mod:`mm_pin.dynamics` and :mod:`mm_pin.outputs`; the methods here are thin, validating
wrappers around them.

Coordinates (fixed by the project's conventions):

* paper coordinates ``[x0, y0, phi, theta_r, theta_l, theta1, theta2]`` (P0's world
  position [m], heading [rad], wheel angles [rad], arm joint angles [rad]);
* reduced velocity ``zeta = [dtheta_r, dtheta_l, dtheta1, dtheta2]`` [rad/s];
* Pinocchio's ``q`` (``nq``) and ``v = S zeta`` (``nv``) with a planar root joint.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .constraints import constraint_matrices
from .errors import InputError, NameNotFound, UrdfError
from .params import PaperParams
from .urdf import FRAME_NAMES, JOINT_NAMES, build_urdf, check_inertials

if TYPE_CHECKING:
    from .dynamics import ReducedDynamics
    from .outputs import Outputs

__all__ = ["MobileManipulator", "COORDINATE_NAMES", "ZETA_NAMES", "INPUT_NAMES", "DISTURBANCE_NAMES"]

COORDINATE_NAMES = ("x0", "y0", "phi", "theta_r", "theta_l", "theta1", "theta2")
ZETA_NAMES = ("dtheta_r", "dtheta_l", "dtheta1", "dtheta2")
INPUT_NAMES = ("tau_r", "tau_l", "tau1", "tau2")
DISTURBANCE_NAMES = ("w1", "w2", "w3", "w4")


def as_vector(name: str, value: object, size: int) -> np.ndarray:
    """``value`` as a finite float vector of length ``size``, or :class:`InputError` naming it."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric vector of length {size}: {exc}") from exc
    if arr.shape != (size,):
        raise InputError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values: {arr}")
    return arr


def _joint_id(model: pin.Model, name: str) -> int:
    if not model.existJointName(name):
        raise NameNotFound("joint", name, [n for n in model.names[1:]])
    return int(model.getJointId(name))


def _frame_id(model: pin.Model, name: str) -> int:
    if not model.existFrame(name):
        raise NameNotFound("frame", name, [f.name for f in model.frames])
    return int(model.getFrameId(name))


class MobileManipulator:
    """A differential-drive platform with a planar arm, in Pinocchio, with its constraints.

    Build one with :meth:`paper` (the seed paper's robot) or :meth:`from_urdf` (your
    own description of the same kind). Attributes:

    Attributes:
        model: Pinocchio model (planar root joint ``root_joint``).
        data: Pinocchio data, refreshed by :meth:`refresh`.
        r: Wheel radius [m].
        b: Half track [m].
        c: ``r / (2 b)``.
        A: Constraint matrix (3 x nv), ``A v = 0`` on admissible velocities.
        S: Null-space basis (nv x nzeta), ``v = S zeta``; constant, so ``Sdot = 0``.
        B: Actuation matrix (nv x nzeta): generalised force ``B tau``.
        params: The :class:`PaperParams` the model was generated from, if any.
        urdf_xml: The URDF text the model was built from.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        urdf_xml: str,
        wheel_joints: Sequence[str],
        arm_joints: Sequence[str],
        p0_frame: str,
        reference_frame: str,
        end_frame: str,
        wheel_radius: float,
        half_track: float,
        params: PaperParams | None = None,
        urdf_path: Path | None = None,
    ) -> None:
        if len(wheel_joints) != 2:
            raise UrdfError(f"need exactly two wheel joints (right, left), got {list(wheel_joints)}")
        if len(arm_joints) != 2:
            raise UrdfError(f"the output map of eq. (8) needs a 2R arm: two arm joints, got {list(arm_joints)}")
        self.model = model
        self.data = model.createData()
        self.urdf_xml = urdf_xml
        self.urdf_path = urdf_path
        self.params = params
        self.r = float(wheel_radius)
        self.b = float(half_track)
        self.c = self.r / (2.0 * self.b)
        self.wheel_joints = tuple(wheel_joints)
        self.arm_joints = tuple(arm_joints)

        root = _joint_id(model, "root_joint")
        if model.joints[root].shortname() != "JointModelPlanar":
            raise UrdfError("the root joint must be pinocchio.JointModelPlanar()")
        self._root_q = model.joints[root].idx_q
        self._root_v = model.joints[root].idx_v
        names = self.wheel_joints + self.arm_joints
        jids = [_joint_id(model, n) for n in names]
        expected = {root, *jids}
        extra = [model.names[j] for j in range(1, model.njoints) if j not in expected]
        if extra:
            raise UrdfError(
                f"joints {extra} are neither the wheels nor the arm; lock them (make them fixed) first"
            )
        for name, jid in zip(self.wheel_joints, jids[:2], strict=True):
            if model.parents[jid] != root:
                raise UrdfError(f"wheel joint {name!r} must be attached to the platform (the root link)")
        if model.parents[jids[2]] != root:
            raise UrdfError(f"arm joint {self.arm_joints[0]!r} must be attached to the platform")
        if model.parents[jids[3]] != jids[2]:
            raise UrdfError(f"arm joint {self.arm_joints[1]!r} must follow {self.arm_joints[0]!r}")

        # Joint axes: wheels about the platform's +-y, arm joints about +-z.
        signs = []
        for name, jid, axis in zip(names, jids, (1, 1, 2, 2), strict=True):
            s = self._joint_axis_sign(jid, axis)
            if s == 0:
                raise UrdfError(f"joint {name!r} must turn about the platform's {'xyz'[axis]} axis")
            signs.append(s)
        self.signs = np.array(signs, dtype=float)
        self._nq_joint = [model.joints[j].nq for j in jids]
        self._q_idx = [model.joints[j].idx_q for j in jids]
        self._v_idx = [model.joints[j].idx_v for j in jids]

        self.p0_frame = p0_frame
        self.reference_frame = reference_frame
        self.end_frame = end_frame
        self.frame_p0 = _frame_id(model, p0_frame)
        self.frame_ref = _frame_id(model, reference_frame)
        self.frame_end = _frame_id(model, end_frame)
        if model.frames[self.frame_p0].parentJoint != root or model.frames[self.frame_ref].parentJoint != root:
            raise UrdfError(f"frames {p0_frame!r} and {reference_frame!r} must be fixed to the platform")
        if model.frames[self.frame_end].parentJoint != jids[3]:
            raise UrdfError(f"frame {end_frame!r} must be fixed to the last arm link")
        p0 = model.frames[self.frame_p0].placement
        if not np.allclose(p0.rotation, np.eye(3), atol=1e-12):
            raise UrdfError(f"frame {p0_frame!r} must be aligned with the platform link")
        self.p0_offset = (float(p0.translation[0]), float(p0.translation[1]))
        self.A, self.S = constraint_matrices(
            model.nv, self._root_v, self._v_idx, self.signs, self.r, self.b, self.p0_offset
        )
        self._ST = np.ascontiguousarray(self.S.T)
        self.B = np.zeros((model.nv, 4))
        for k, (iv, s) in enumerate(zip(self._v_idx, self.signs, strict=True)):
            self.B[iv, k] = s
        self._K = self._projector()
        # Rows projected on S in one product: nonlinear effects, then the x, y rows of the
        # world-aligned Jacobians of P0, the end point and P_r.
        self._rows = np.zeros((7, model.nv))
        self.Q = self._ST @ self.B
        self.Q.flags.writeable = False
        # Data and velocity buffer for the arm's own motion, platform at rest.
        self.data_arm = model.createData()
        self._v_arm = np.zeros(model.nv)
        self._zero_v = np.zeros(model.nv)
        self._q = pin.neutral(model)

    # ------------------------------------------------------------------ construction
    @classmethod
    def paper(cls, params: PaperParams | None = None) -> MobileManipulator:
        """The seed paper's robot (Table I by default), from the generated URDF.

        The URDF text is generated by :func:`mm_pin.urdf.build_urdf` for ``params``; for
        Table I it equals the committed ``urdf/mobile_manipulator.urdf``.
        """
        p = params if params is not None else PaperParams()
        xml = build_urdf(p)
        model = cls._build_model(xml, "<generated>")
        return cls(
            model,
            urdf_xml=xml,
            wheel_joints=JOINT_NAMES[:2],
            arm_joints=JOINT_NAMES[2:],
            p0_frame=FRAME_NAMES[0],
            reference_frame=FRAME_NAMES[1],
            end_frame=FRAME_NAMES[2],
            wheel_radius=p.r,
            half_track=p.b,
            params=p,
        )

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        wheel_joints: Sequence[str] = JOINT_NAMES[:2],
        arm_joints: Sequence[str] = JOINT_NAMES[2:],
        end_frame: str = FRAME_NAMES[2],
        p0_frame: str | None = FRAME_NAMES[0],
        reference_frame: str | None = FRAME_NAMES[1],
        wheel_radius: float | None = None,
        half_track: float | None = None,
    ) -> MobileManipulator:
        """A robot of the same kind from a URDF file, loaded with a planar root joint.

        Args:
            path: The URDF file. Its root link is the platform (x forward, z up).
            wheel_joints: Names of the right and left wheel joints (in that order).
            arm_joints: Names of the two arm joints, base first.
            end_frame: The arm's end point (a link or frame on the last arm link).
            p0_frame: The axle mid-point P0; if ``None`` or absent from the file, a frame
                ``P0`` is added at the mid-point of the two wheel joints.
            reference_frame: The reference point P_r; if ``None`` or absent, a frame
                ``P_r`` is added at ``(sqrt(l1^2 + l2^2) + xb, yb)`` with ``l1, l2, xb, yb``
                read from the arm's geometry.
            wheel_radius: [m]; read from the right wheel's collision (or visual) cylinder
                when not given.
            half_track: [m]; half the distance between the wheel joints when not given.

        Raises:
            UrdfError: the file is missing, unreadable, or not of the expected kind.
            InertiaError: a link's mass or inertia is not physical.
            NameNotFound: a joint or frame name does not exist (the message lists those that do).
        """
        path = Path(path)
        try:
            xml = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise UrdfError(f"cannot read URDF {path}: {exc.strerror}") from exc
        model = cls._build_model(xml, str(path))
        for name in (*wheel_joints, *arm_joints):
            _joint_id(model, name)
        wr, wl = (_joint_id(model, n) for n in wheel_joints)
        yr = model.jointPlacements[wr].translation
        yl = model.jointPlacements[wl].translation
        if half_track is None:
            half_track = 0.5 * float(np.linalg.norm((yl - yr)[:2]))
        if wheel_radius is None:
            wheel_radius = _wheel_radius_from_xml(xml, model, wr, wheel_joints[0])
        for label, value in (("wheel_radius", wheel_radius), ("half_track", half_track)):
            if not (math.isfinite(value) and value > 0):
                raise UrdfError(f"{label} must be finite and > 0, got {value}")
        _frame_id(model, end_frame)
        if p0_frame is None or not model.existFrame(p0_frame):
            mid = 0.5 * (yr + yl)
            p0_frame = _add_platform_frame(model, "P0", np.array([mid[0], mid[1], 0.0]))
        if reference_frame is None or not model.existFrame(reference_frame):
            j1, j2 = (_joint_id(model, n) for n in arm_joints)
            base = model.jointPlacements[j1].translation
            l1 = float(np.linalg.norm(model.jointPlacements[j2].translation[:2]))
            l2 = float(np.linalg.norm(model.frames[_frame_id(model, end_frame)].placement.translation[:2]))
            ref = np.array([math.hypot(l1, l2) + base[0], base[1], base[2]])
            reference_frame = _add_platform_frame(model, "P_r", ref)
        return cls(
            model,
            urdf_xml=xml,
            wheel_joints=wheel_joints,
            arm_joints=arm_joints,
            p0_frame=p0_frame,
            reference_frame=reference_frame,
            end_frame=end_frame,
            wheel_radius=float(wheel_radius),
            half_track=float(half_track),
            urdf_path=path,
        )

    @staticmethod
    def _build_model(xml: str, origin: str) -> pin.Model:
        check_inertials(xml)
        try:
            return pin.buildModelFromXML(xml, pin.JointModelPlanar(), "root_joint")
        except (RuntimeError, ValueError) as exc:
            raise UrdfError(f"Pinocchio cannot load the URDF {origin}: {exc}") from exc

    def _joint_axis_sign(self, jid: int, axis: int) -> int:
        """``+1``/``-1`` if joint ``jid`` turns about the platform's +-``axis``, else 0."""
        m, d = self.model, self.model.createData()
        q = pin.neutral(m)
        v = np.zeros(m.nv)
        v[m.joints[jid].idx_v] = 1.0
        pin.forwardKinematics(m, d, q, v)
        # Angular velocity of the joint's body, in the platform (root) frame.
        omega = d.oMi[1].rotation.T @ (d.oMi[jid].rotation @ d.v[jid].angular)
        unit = np.zeros(3)
        unit[axis] = 1.0
        dot = float(omega @ unit)
        if np.linalg.norm(omega - dot * unit) > 1e-9 or abs(abs(dot) - 1.0) > 1e-9:
            return 0
        return 1 if dot > 0 else -1

    # ------------------------------------------------------------------ coordinates
    @property
    def nq(self) -> int:
        """Pinocchio's configuration dimension."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Pinocchio's velocity dimension."""
        return int(self.model.nv)

    def configuration(
        self,
        x0: float = 0.0,
        y0: float = 0.0,
        phi: float = 0.0,
        theta_r: float = 0.0,
        theta_l: float = 0.0,
        theta1: float = 0.0,
        theta2: float = 0.0,
    ) -> np.ndarray:
        """Pinocchio's ``q`` from the paper's coordinates (P0 at ``(x0, y0)`` [m], angles [rad])."""
        coords = as_vector("configuration", [x0, y0, phi, theta_r, theta_l, theta1, theta2], 7)
        return self.configuration_from_coordinates(coords)

    def configuration_from_coordinates(self, coords: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio's ``q`` from ``[x0, y0, phi, theta_r, theta_l, theta1, theta2]`` (unchecked)."""
        q = self._q.copy() if out is None else out
        x0, y0, phi = coords[0], coords[1], coords[2]
        cphi, sphi = math.cos(phi), math.sin(phi)
        ax, ay = self.p0_offset
        i = self._root_q
        q[i] = x0 - (cphi * ax - sphi * ay)
        q[i + 1] = y0 - (sphi * ax + cphi * ay)
        q[i + 2] = cphi
        q[i + 3] = sphi
        for k in range(4):
            angle = self.signs[k] * coords[3 + k]
            j = self._q_idx[k]
            if self._nq_joint[k] == 2:
                q[j] = math.cos(angle)
                q[j + 1] = math.sin(angle)
            else:
                q[j] = angle
        return q

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """The paper's coordinates from Pinocchio's ``q`` (angles wrapped to (-pi, pi])."""
        q = as_vector("q", q, self.nq)
        i = self._root_q
        phi = math.atan2(q[i + 3], q[i + 2])
        cphi, sphi = math.cos(phi), math.sin(phi)
        ax, ay = self.p0_offset
        out = np.empty(7)
        out[0] = q[i] + cphi * ax - sphi * ay
        out[1] = q[i + 1] + sphi * ax + cphi * ay
        out[2] = phi
        for k in range(4):
            j = self._q_idx[k]
            angle = math.atan2(q[j + 1], q[j]) if self._nq_joint[k] == 2 else q[j]
            out[3 + k] = self.signs[k] * angle
        return out

    def platform_pose(self, q: np.ndarray) -> tuple[float, float, float, float]:
        """``(cos phi, sin phi, x0, y0)`` read from Pinocchio's ``q`` (unchecked)."""
        i = self._root_q
        x, y, cphi, sphi = q[i : i + 4].tolist()
        ax, ay = self.p0_offset
        return cphi, sphi, x + cphi * ax - sphi * ay, y + sphi * ax + cphi * ay

    def lift(self, zeta: np.ndarray) -> np.ndarray:
        """Pinocchio's velocity ``v = S zeta`` (eq. 5) from ``zeta`` [rad/s]."""
        return self.S @ as_vector("zeta", zeta, 4)

    def coordinate_rates(self, coords: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """Time derivative of the paper's coordinates under the constraints (unchecked).

        ``dx0/dt = (r/2)(dtheta_r + dtheta_l) cos(phi)``, ``dy0/dt = ... sin(phi)``,
        ``dphi/dt = c (dtheta_r - dtheta_l)``, and the joint angles' rates are ``zeta``.
        """
        phi = coords[2]
        forward = 0.5 * self.r * (zeta[0] + zeta[1])
        out = np.empty(7)
        out[0] = forward * math.cos(phi)
        out[1] = forward * math.sin(phi)
        out[2] = self.c * (zeta[0] - zeta[1])
        out[3:] = zeta
        return out

    # ------------------------------------------------------------------ Pinocchio
    def refresh(self, q: np.ndarray, v: np.ndarray) -> None:
        """Refresh ``data`` at ``(q, v)``: one call of ``pinocchio.computeAllTerms``.

        It runs CRBA (``data.M``), the nonlinear effects (``data.nle``), the joint
        Jacobians (``data.J``) and forward kinematics with zero joint acceleration
        (``data.oMi``, ``data.v``, ``data.a``), which is all that the reduced dynamics and
        the outputs read. Frame placements are updated by the frame functions that read
        them. Only the upper triangle of ``data.M`` is trusted (see ``_project_mass``).
        """
        pin.computeAllTerms(self.model, self.data, q, v)

    def _projector(self) -> np.ndarray:
        """``K`` (16 x nv^2) with ``vec(S^T M S) = K @ M.ravel(order="K")`` reading only the
        upper triangle of ``M``: CRBA's lower triangle is not relied upon."""
        nv = self.model.nv
        probe = self.model.createData()
        pin.crba(self.model, probe, pin.neutral(self.model))
        fortran = bool(probe.M.flags["F_CONTIGUOUS"]) and not bool(probe.M.flags["C_CONTIGUOUS"])
        K = np.zeros((16, nv * nv))
        for i in range(nv):
            for j in range(i, nv):
                flat = i + j * nv if fortran else i * nv + j
                # M_ij = M_ji = U_ij: both (i, j) and (j, i) terms of S^T M S come from U_ij
                term = np.outer(self.S[i], self.S[j])
                if i != j:
                    term = term + np.outer(self.S[j], self.S[i])
                K[:, flat] = term.reshape(-1)
        return K

    # ------------------------------------------------------------------ dynamics
    def reduced_dynamics(self, q: np.ndarray, zeta: np.ndarray) -> ReducedDynamics:
        """``P, xi, Q, D`` of ``P zeta_dot = xi + Q tau + D w`` (section II.B) at ``(q, zeta)``."""
        from .dynamics import reduced_dynamics

        return reduced_dynamics(self, as_vector("q", q, self.nq), as_vector("zeta", zeta, 4))

    def forward_dynamics(self, q: np.ndarray, zeta: np.ndarray, tau: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``zeta_dot = P^-1 (xi + Q tau + D w)`` at ``(q, zeta)`` [rad/s^2]."""
        from .dynamics import forward_dynamics

        return forward_dynamics(
            self,
            as_vector("q", q, self.nq),
            as_vector("zeta", zeta, 4),
            as_vector("tau", tau, 4),
            as_vector("w", w, 4),
        )

    def evaluate(self, q: np.ndarray, zeta: np.ndarray) -> tuple[ReducedDynamics, Outputs]:
        """Both :meth:`reduced_dynamics` and :meth:`outputs` from one refresh of ``data``."""
        from .dynamics import evaluate

        return evaluate(self, as_vector("q", q, self.nq), as_vector("zeta", zeta, 4))

    def outputs(self, q: np.ndarray, zeta: np.ndarray) -> Outputs:
        """``y`` (eq. 8), ``Phi`` with ``ydot = Phi zeta``, and the drift ``Phidot zeta``."""
        from .outputs import outputs

        return outputs(self, as_vector("q", q, self.nq), as_vector("zeta", zeta, 4))

    # ------------------------------------------------------------------ reports
    def total_mass(self) -> float:
        """Sum of the link masses [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def summary(self, coords: Sequence[float] | None = None) -> str:
        """A readable description: parameters, dimensions, names, mass, ``P`` at ``coords``."""
        from .scenario import SIMULATION_I

        c = np.asarray(coords if coords is not None else SIMULATION_I.initial_coordinates, dtype=float)
        q = self.configuration_from_coordinates(c)
        rd = self.reduced_dynamics(q, np.zeros(4))
        lines = ["mm_pin mobile manipulator", ""]
        if self.params is not None:
            lines.append("Parameters (Table I and arm base):")
            lines += [f"  {k:>3} = {v:g}" for k, v in self.params.as_dict().items()]
        else:
            lines.append(f"URDF: {self.urdf_path}")
        lines += [
            f"  wheel radius r = {self.r:g} m, half track b = {self.b:g} m, c = r/(2b) = {self.c:.6g}",
            "",
            f"Pinocchio: nq = {self.nq}, nv = {self.nv}",
            "Joints: " + ", ".join(f"{n} ({self.model.joints[i].shortname()})"
                                   for i, n in enumerate(self.model.names) if i > 0),
            f"Frames: P0 = {self.p0_frame!r}, P_r = {self.reference_frame!r}, end point = {self.end_frame!r}",
            "All frames: " + ", ".join(f.name for f in self.model.frames),
            f"Total mass: {self.total_mass():.6g} kg",
            "",
            "Initial state (x0, y0, phi, theta_r, theta_l, theta1, theta2) = "
            + "(" + ", ".join(f"{x:.6g}" for x in c) + ")",
            "P = S^T M S at that state (rows/cols: theta_r, theta_l, theta1, theta2):",
        ]
        lines += ["  " + " ".join(f"{x:10.5f}" for x in row) for row in rd.P]
        return "\n".join(lines)


def _add_platform_frame(model: pin.Model, name: str, translation: np.ndarray) -> str:
    frame = pin.Frame(name, 1, 0, pin.SE3(np.eye(3), translation), pin.FrameType.OP_FRAME)
    model.addFrame(frame)
    return name


def _wheel_radius_from_xml(xml: str, model: pin.Model, jid: int, joint_name: str) -> float:
    root = ET.fromstring(xml)
    for joint in root.iter("joint"):
        if joint.get("name") == joint_name:
            child = joint.find("child")
            link_name = child.get("link") if child is not None else None
            break
    else:
        raise NameNotFound("joint", joint_name, [j.get("name", "?") for j in root.iter("joint")])
    for link in root.iter("link"):
        if link.get("name") == link_name:
            for tag in ("collision", "visual"):
                for el in link.iter(tag):
                    cyl = el.find("geometry/cylinder")
                    radius = cyl.get("radius") if cyl is not None else None
                    if radius is not None:
                        return float(radius)
    raise UrdfError(
        f"cannot read the wheel radius: link {link_name!r} has no cylinder geometry; pass wheel_radius="
    )
