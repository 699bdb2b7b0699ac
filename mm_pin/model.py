"""The mobile manipulator as a Pinocchio model with its nonholonomic constraints.

:class:`MobileManipulator` owns Pinocchio's ``model`` and ``data``, the constraint basis
``S`` and the frame ids: the robot, which does not change while it runs. The per-state terms
(the reduced dynamics and the outputs) are computed in a :class:`~mm_pin.workspace.Workspace`, as
Pinocchio's ``Data`` is to its ``Model``: :meth:`MobileManipulator.create_workspace` makes one, and
the robot keeps a default one (``robot.workspace``) for the validating methods here
(:meth:`~MobileManipulator.reduced_dynamics`, :meth:`~MobileManipulator.outputs`, ...) and the free
functions of :mod:`mm_pin.dynamics` and :mod:`mm_pin.outputs`.

Any differential-drive platform carrying a serial arm of ``n >= 2`` joints (revolute or
prismatic, a torso lift counts) is one of these; the seed paper's robot (``n = 2``, a
planar arm) is the instance built by :meth:`MobileManipulator.paper`. Coordinates (the
project's conventions, ``DESIGN.md`` sections 2 and 2b):

* coordinates ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]`` (P0's world position [m],
  heading [rad], wheel angles [rad], arm joints [rad or m]); the paper's robot names its
  arm joints ``theta1, theta2``;
* reduced velocity ``zeta = [dtheta_r, dtheta_l, dq_1 ... dq_n]``, length ``2 + n``;
* Pinocchio's ``q`` (``nq``) and ``v = S zeta`` (``nv``) with a planar root joint.

Geometry is derived from the description, not trusted: P0 is the midpoint of the wheel
centres (on the floor, ``r`` below them), the wheel axes must be collinear along the
platform's y axis, the right wheel is the one at ``-y``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from . import description
from . import robots as _robots
from .constraints import constraint_matrices
from .errors import InputError, NameNotFound, UrdfError
from .params import PARAMETER_RANGES as _PARAMETER_RANGES
from .params import SIMULATION_I_START, PaperParams
from .terms import Outputs, ReducedDynamics
from .urdf import FRAME_NAMES, JOINT_NAMES, build_urdf, load_description
from .vectors import (
    COORDINATE_NAMES,
    DISTURBANCE_NAMES,
    INPUT_NAMES,
    PAPER_NAMES,
    ZETA_NAMES,
    RobotNames,
    as_vector,
    flag,
    positive_number,
)
from .workspace import Workspace, configuration, platform_pose

__all__ = [
    "MobileManipulator",
    "RobotNames",
    "PAPER_NAMES",
    "COORDINATE_NAMES",
    "ZETA_NAMES",
    "INPUT_NAMES",
    "DISTURBANCE_NAMES",
    "as_vector",
]

#: The largest mass-matrix projector (``MobileManipulator.mass_projector``, nzeta^2 nv^2 entries)
#: kept as a dense array; a larger one is sparse.
DENSE_PROJECTOR_ENTRIES = 1_000_000

#: Tolerance of the geometric checks on the wheels (direction cosines, relative lengths).
GEOMETRY_TOLERANCE = 1e-6
#: Largest angle [rad] between a wheel's axis and the line through the wheel centres, and between
#: that line and the platform's y axis (horizontal, across the platform), that the model accepts;
#: within it the model takes the axes as exactly collinear along y. A file's ``rpy="-1.57 0 0"``
#: for -pi/2 is 0.8 mrad off and refused; ``-1.5708`` is 3.7e-6 rad off and accepted.
WHEEL_AXIS_TOLERANCE = 1e-4
#: Largest difference [m] between the left and right wheel radii read from a description.
WHEEL_RADIUS_TOLERANCE = 1e-5
#: Largest distance [m] between a given P0 frame and the midpoint of the wheel centres.
P0_TOLERANCE = 1e-6
#: Largest condition number of the reduced mass matrix ``P`` at the home posture that a robot
#: may have. Real robots are far below (the paper's 46, TIAGo's 5e6); beyond it the masses and
#: inertias are so far apart that solving with ``P`` loses most digits, and near 1e16 the
#: Cholesky factorisation fails ("P is not positive definite") although ``P`` is physical.
P_CONDITION_LIMIT = 1e12
#: The parameters of the paper's robot that enter each row of ``P``, named in diagnoses.
_WHEEL_ROW = ("r", "b", "mc", "mw", "Ic", "Im", "Iw")
_PAPER_ROWS = {"dtheta_r": _WHEEL_ROW, "dtheta_l": _WHEEL_ROW, "dtheta1": ("m1", "l1", "m2", "l2"),
               "dtheta2": ("m2", "l2")}


class MobileManipulator:
    """A differential-drive platform with a serial arm, in Pinocchio, with its constraints.

    Build one with :meth:`paper` (the seed paper's robot), :meth:`from_urdf` (your own
    description), :meth:`example` (a preset from example-robot-data, e.g. TIAGo) or
    :meth:`paper_platform_with_arm` (an example-robot-data arm on the paper's platform).

    Attributes:
        model: Pinocchio model (planar root joint ``root_joint``); joints that are neither
            wheels nor arm joints are locked out of it.
        workspace: The robot's default :class:`~mm_pin.workspace.Workspace`, where its own methods
            evaluate the per-state terms (controllers and simulations make their own with
            :meth:`create_workspace`).
        data: Pinocchio data of the default workspace, refreshed by :meth:`refresh`.
        r: Wheel radius [m].
        b: Half track [m].
        c: ``r / (2 b)``.
        n_arm: Number of arm joints ``n``.
        nzeta: ``2 + n``, the size of ``zeta`` and ``tau``.
        planar: ``True`` if every arm joint turns about the platform's z axis (eq. 8: the
            end point's output is 2-D); else the end point's output is 3-D.
        n_end: End-point position rows of ``y``: 2 (planar arm) or 3.
        orientation: ``True`` if ``y`` also has the end frame's orientation relative to the
            platform (3 rows; see :mod:`mm_pin.outputs`).
        n_outputs: Size of ``y``: ``2 + n_end`` (+ 3 with ``orientation``).
        n_disturbance: Size of ``w``: 2 + 2 (planar arm) or 2 + 3.
        names: The :class:`RobotNames` of the vectors.
        A: Constraint matrix (3 x nv), ``A v = 0`` on admissible velocities.
        S: Null-space basis (nv x nzeta), ``v = S zeta``; constant, so ``Sdot = 0``.
        B: Actuation matrix (nv x nzeta): generalised force ``B tau``.
        Q: ``S^T B`` (nzeta x nzeta), read-only.
        signs: ``+1``/``-1`` per ``zeta`` entry: the Pinocchio joint velocity is ``sign * zeta``.
        locked: ``{joint: value}`` of the joints locked out of the model.
        params: The :class:`PaperParams` the model was generated from, if any.
        urdf_xml: The URDF text the model was built from (``None`` for composed models).
        urdf_path: The file it was read from, if any.
        package_dirs: Folders where ``package://`` mesh paths are looked up.
        preset: The preset's name for :meth:`example` / :meth:`paper_platform_with_arm` robots.
        home: Coordinates of the robot's reference posture (default initial state); see :meth:`set_home`.
        orientation_reference: With orientation outputs, the end frame's orientation relative
            to the platform at ``home``: ``y[5:8]`` is the rotation vector from it.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        wheel_joints: Sequence[str],
        arm_joints: Sequence[str],
        end_frame: str,
        wheel_radius: float,
        p0_frame: str | None = None,
        reference_frame: str | None = None,
        reference_point: Sequence[float] | None = None,
        half_track: float | None = None,
        urdf_xml: str | None = None,
        urdf_path: Path | None = None,
        params: PaperParams | None = None,
        package_dirs: Sequence[str | Path] = (),
        locked: Mapping[str, float] | None = None,
        visual_factory: Callable[..., pin.GeometryModel] | None = None,
        home: Sequence[float] | None = None,
        preset: str | None = None,
        names: RobotNames | None = None,
        source: Mapping[str, Any] | None = None,
        orientation: bool = False,
        wheel_axis_tolerance: float = WHEEL_AXIS_TOLERANCE,
        notes: Sequence[str] = (),
    ) -> None:
        wheel_joints, arm_joints = tuple(wheel_joints), tuple(arm_joints)
        if len(wheel_joints) != 2:
            raise UrdfError(f"need exactly two wheel joints (right, left), got {list(wheel_joints)}")
        if len(arm_joints) < 2:
            raise UrdfError(f"need at least two arm joints, got {list(arm_joints)}")
        if len(set(wheel_joints + arm_joints)) != len(wheel_joints + arm_joints):
            raise UrdfError(f"a joint is named twice in wheel_joints={list(wheel_joints)}, "
                            f"arm_joints={list(arm_joints)}")
        self.model = model
        self.urdf_xml = urdf_xml
        self.urdf_path = urdf_path
        self.params = params
        self.package_dirs = tuple(str(p) for p in package_dirs)
        self.locked = dict(locked or {})
        self.preset = preset
        self.source = dict(source or {})
        self.notes = list(notes)
        self._visual_factory = visual_factory
        self.wheel_joints = wheel_joints
        self.arm_joints = arm_joints
        self.n_arm = len(arm_joints)
        self.nzeta = 2 + self.n_arm

        root = description.joint_id(model, "root_joint")
        if model.joints[root].shortname() != "JointModelPlanar":
            raise UrdfError("the root joint must be pinocchio.JointModelPlanar()")
        self.root_joint = root
        self.root_q = int(model.joints[root].idx_q)
        self.root_v = int(model.joints[root].idx_v)
        jids = [description.joint_id(model, n) for n in wheel_joints + arm_joints]
        expected = {root, *jids}
        extra = [model.names[j] for j in range(1, model.njoints) if j not in expected]
        if extra:
            raise UrdfError(f"joints {extra} are neither the wheels nor the arm; lock them (locked={{name: value}})")
        for name, jid in zip(wheel_joints + arm_joints, jids, strict=True):
            if model.joints[jid].nv != 1:
                raise UrdfError(f"joint {name!r} has {model.joints[jid].nv} degrees of freedom; "
                                "wheels and arm joints must have one (revolute, continuous or prismatic)")
        self.joint_ids = tuple(jids)

        # ---- wheels: derived geometry -------------------------------------------------
        probe = model.createData()  # one workspace for every joint probe (frames are not read)
        for name, jid in zip(wheel_joints, jids[:2], strict=True):
            if model.parents[jid] != root:
                raise UrdfError(f"wheel joint {name!r} must be attached to the platform (the root link) "
                                f"through fixed joints only; its parent joint is {model.names[model.parents[jid]]!r}")
            if description.is_prismatic(model, jid, probe):
                raise UrdfError(f"wheel joint {name!r} is prismatic; a wheel must turn")
        c_r = np.array(model.jointPlacements[jids[0]].translation)
        c_l = np.array(model.jointPlacements[jids[1]].translation)
        axle = c_l - c_r
        width = float(np.linalg.norm(axle))
        if width < 1e-9:
            raise UrdfError(f"wheel joints {list(wheel_joints)} have the same centre {c_r.tolist()}")
        a_r, a_l = (description.joint_axis(model, j, root, probe) for j in jids[:2])
        unit = axle / width
        tolerance = positive_number("wheel_axis_tolerance", wheel_axis_tolerance, "rad", error=UrdfError)
        hint = (f"fix the description's wheel joint origins (rpy) or axes, or accept it with wheel_axis_tolerance= "
                f"(--wheel-axis-tolerance) [rad], now {tolerance:g}; the model then takes the axes as collinear")
        worst = 0.0
        for name, axis in ((wheel_joints[0], a_r), (wheel_joints[1], a_l)):
            angle = math.atan2(float(np.linalg.norm(np.cross(axis, unit))), abs(float(axis @ unit)))
            worst = max(worst, angle)
            if angle > tolerance:
                raise UrdfError(
                    f"the wheel axes are not collinear: {name!r} turns about {np.round(axis, 6).tolist()} in the "
                    f"platform frame, {angle * 1e3:.3g} mrad off the line through the wheel centres "
                    f"({np.round(unit, 6).tolist()}); {hint}"
                )
        tilt = math.atan2(math.hypot(unit[0], unit[2]), abs(unit[1]))
        if tilt > tolerance:
            raise UrdfError(
                f"the wheel axle must lie along the platform link's y axis (x forward, z up); the line through "
                f"the wheel centres runs along {np.round(unit, 6).tolist()}, {tilt * 1e3:.3g} mrad off it; {hint}"
            )
        if max(worst, tilt) > 1e-9:
            self.notes.append(f"wheel axes within {max(worst, tilt):.2g} rad of collinear along y (tolerance "
                              f"{tolerance:g} rad): taken as exactly collinear")
        if unit[1] < 0:
            raise UrdfError(
                f"wheel_joints must be (right, left): {wheel_joints[0]!r} is at y={c_r[1]:+.6g} m and "
                f"{wheel_joints[1]!r} at y={c_l[1]:+.6g} m, so the right wheel (at -y) is {wheel_joints[1]!r}; "
                "swap them"
            )
        self.r = _positive_length("wheel_radius", wheel_radius)
        self.b = 0.5 * width
        if half_track is not None and abs(_positive_length("half_track", half_track) - self.b) > P0_TOLERANCE:
            raise UrdfError(f"half_track={half_track} m disagrees with the wheel joints, which are "
                            f"{2 * self.b:.6g} m apart (half track {self.b:.6g} m)")
        self.c = self.r / (2.0 * self.b)
        mid = 0.5 * (c_r + c_l)
        p0_point = np.array([mid[0], mid[1], mid[2] - self.r])

        if p0_frame is not None and model.existFrame(p0_frame):
            fid = model.getFrameId(p0_frame)
            frame = model.frames[fid]
            where = frame.placement.translation
            if frame.parentJoint != root:
                raise UrdfError(f"frame {p0_frame!r} must be fixed to the platform")
            if np.linalg.norm(where[:2] - mid[:2]) > P0_TOLERANCE:
                raise UrdfError(
                    f"frame {p0_frame!r} is at (x, y) = ({where[0]:.6g}, {where[1]:.6g}) m in the platform frame, "
                    f"but P0, the midpoint of the wheel centres, is at ({mid[0]:.6g}, {mid[1]:.6g}) m; "
                    f"remove it or pass p0_frame=None to use the derived P0"
                )
            if not np.allclose(frame.placement.rotation, np.eye(3), atol=1e-9):
                raise UrdfError(f"frame {p0_frame!r} must be aligned with the platform link")
            self.frame_p0 = int(fid)
        else:
            name = "P0" if not model.existFrame("P0") else "mm_pin_P0"
            self.frame_p0 = description.add_platform_frame(model, name, p0_point)
            p0_frame = name
        self.p0_frame = p0_frame
        p0 = model.frames[self.frame_p0].placement.translation
        self.p0_offset = (float(p0[0]), float(p0[1]))
        self.p0_height = float(p0[2])

        # ---- arm ------------------------------------------------------------------------
        self.frame_end = description.frame_id(model, end_frame)
        self.end_frame = end_frame
        end_joint = model.frames[self.frame_end].parentJoint
        chain = [j for j in model.supports[end_joint] if j not in (0, root)]
        if chain != list(jids[2:]):
            raise UrdfError(
                f"the arm joints {list(arm_joints)} must be the serial chain from the platform to {end_frame!r}, "
                f"base first; that chain is {[model.names[j] for j in chain]}"
            )
        axes = [description.joint_axis(model, j, root, probe) for j in jids[2:]]
        prismatic = [description.is_prismatic(model, j, probe) for j in jids[2:]]
        self.planar = all(not p and abs(abs(a[2]) - 1.0) < GEOMETRY_TOLERANCE for a, p in zip(axes, prismatic,
                                                                                               strict=True))
        self.prismatic = tuple(prismatic)
        wheel_signs = [1.0 if a[1] > 0 else -1.0 for a in (a_r, a_l)]
        arm_signs = [float(np.sign(a[2])) if self.planar else 1.0 for a in axes]
        self.signs = np.array(wheel_signs + arm_signs)
        self.nq_joint = tuple(int(model.joints[j].nq) for j in jids)
        self.idx_q = tuple(int(model.joints[j].idx_q) for j in jids)
        self.idx_v = tuple(int(model.joints[j].idx_v) for j in jids)
        self.n_end = 2 if self.planar else 3
        self.orientation = flag("orientation", orientation)
        if self.orientation and self.planar:
            raise UrdfError("orientation outputs need a spatial arm: a planar arm's end frame turns about z only, "
                            "and its 2 position rows already use its degrees of freedom")
        self.n_outputs = 2 + self.n_end + (3 if self.orientation else 0)
        self.n_disturbance = 2 + self.n_end
        if self.n_arm < self.n_outputs - 2:
            what = "x, y, z and the end frame's orientation" if self.orientation else "x, y, z in the platform frame"
            raise UrdfError(
                f"the arm's outputs have {self.n_outputs - 2} rows ({what}), "
                f"but the arm has only {self.n_arm} joints; add arm joints (e.g. a torso lift)"
                + (" or drop orientation=True" if self.orientation else "")
            )

        # ---- reference point P_r ---------------------------------------------------------
        if reference_point is not None:
            lx, ly = as_vector("reference_point", reference_point, 2).tolist()
            far = _PARAMETER_RANGES["length"][1]
            if max(abs(lx), abs(ly)) > far:
                raise InputError(f"reference_point=({lx:g}, {ly:g}) m lies more than {far:g} m from P0 "
                                 "(PARAMETER_RANGES['length'])")
            self.frame_ref = description.add_platform_frame(
                model, "P_r" if not model.existFrame("P_r") else "mm_pin_P_r",
                np.array([p0[0] + lx, p0[1] + ly, p0[2]]),
            )
        elif reference_frame is not None and model.existFrame(reference_frame):
            self.frame_ref = int(model.getFrameId(reference_frame))
            if model.frames[self.frame_ref].parentJoint != root:
                raise UrdfError(f"frame {reference_frame!r} must be fixed to the platform")
        else:
            raise UrdfError("give reference_point=(lx, ly), the reference point P_r in the platform frame [m]")
        self.reference_frame = model.frames[self.frame_ref].name
        pr = model.frames[self.frame_ref].placement.translation
        self.reference_point = (float(pr[0] - p0[0]), float(pr[1] - p0[1]))
        if abs(self.reference_point[0]) < 1e-6:
            raise UrdfError(f"the reference point P_r = {self.reference_point} lies on the wheel axle (l_x = 0): "
                            "the platform rows of Phi are then singular; put it ahead of the axle")
        if names is not None:
            self.names = names
        else:
            arm_names = ("theta1", "theta2") if self.planar and self.n_arm == 2 else arm_joints
            try:
                self.names = RobotNames.for_arm(arm_names, self.n_outputs, self.n_disturbance)
            except InputError as exc:  # an arm joint named like another column (x0, y1, tau_r, t, ...)
                raise UrdfError(f"the arm joints' names {list(arm_names)} give result columns of the same name: "
                                f"{exc}; rename the joint (or give names=)") from exc

        # ---- constraints and projections -------------------------------------------------
        self.A, self.S = constraint_matrices(model.nv, self.root_v, list(self.idx_v), self.signs, self.r, self.b,
                                             self.p0_offset)
        self.S_T = np.ascontiguousarray(self.S.T)
        self.B = np.zeros((model.nv, self.nzeta))
        for k, (iv, s) in enumerate(zip(self.idx_v, self.signs, strict=True)):
            self.B[iv, k] = s
        self.mass_projector = self._projector()
        self.Q = self.S_T @ self.B
        self.Q.flags.writeable = False
        self.Q_is_identity = bool(np.array_equal(self.Q, np.eye(self.nzeta)))
        self._q = pin.neutral(model)
        self.orientation_reference = np.eye(3)
        # the default workspace only now: frames were added above, and Data sizes its frame arrays at creation
        self.workspace = Workspace(self)
        self.set_home(np.zeros(5 + self.n_arm) if home is None else home)
        self.check_mass_matrix()

    # ------------------------------------------------------------------ construction
    @classmethod
    def paper(cls, params: PaperParams | None = None) -> MobileManipulator:
        """The seed paper's robot (Table I by default), from the generated URDF.

        The URDF text is generated by :func:`mm_pin.urdf.build_urdf` for ``params``; for
        Table I it equals the committed ``urdf/mobile_manipulator.urdf``.
        """
        if params is not None and not isinstance(params, PaperParams):
            raise InputError(f"params must be a PaperParams, got {params!r}")
        p = params if params is not None else PaperParams()
        xml = build_urdf(p)
        model = description.build_model(xml, "<generated>")
        return cls(
            model,
            urdf_xml=xml,
            wheel_joints=JOINT_NAMES[:2],
            arm_joints=JOINT_NAMES[2:],
            p0_frame=FRAME_NAMES[0],
            reference_frame=FRAME_NAMES[1],
            end_frame=FRAME_NAMES[2],
            wheel_radius=p.r,
            params=p,
            home=SIMULATION_I_START,
            names=PAPER_NAMES,
            source={"kind": "paper", "params": p.as_dict()},
        )

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        wheel_joints: Sequence[str] = JOINT_NAMES[:2],
        arm_joints: Sequence[str] = JOINT_NAMES[2:],
        end_frame: str = FRAME_NAMES[2],
        reference_point: Sequence[float] | None = None,
        locked: Mapping[str, float] | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        p0_frame: str | None = FRAME_NAMES[0],
        reference_frame: str | None = FRAME_NAMES[1],
        wheel_radius: float | None = None,
        half_track: float | None = None,
        home: Mapping[str, float] | None = None,
        xacro_args: Mapping[str, str] | None = None,
        orientation: bool = False,
        wheel_axis_tolerance: float = WHEEL_AXIS_TOLERANCE,
    ) -> MobileManipulator:
        """Any differential-drive mobile manipulator from a URDF (or ``.xacro``) file.

        Args:
            path: The URDF file, or a ``.xacro`` file (expanded with the ``xacro`` package).
                Its root link is the platform (x forward, z up); it is loaded with a planar
                root joint.
            wheel_joints: Names of the right and left wheel joints (in that order; the right
                wheel is the one at ``-y``).
            arm_joints: The controlled joints, base first: the serial chain from the
                platform to ``end_frame`` (at least two; revolute, continuous or prismatic).
            end_frame: The arm's end point (a link or frame on the last arm link).
            reference_point: ``(lx, ly)``, the reference point P_r in the platform frame
                relative to P0 [m]. Default: the ``P_r`` frame of the file if it has one; else
                for a planar two-joint arm ``(sqrt(l1^2 + l2^2) + xb, yb)`` (the paper's
                choice), and for any other arm the end point's (x, y) at the ``home`` posture.
            locked: ``{joint: value}`` [rad or m] for joints that are neither wheels nor arm
                joints; every other such joint is locked at its neutral position
                (``pin.buildReducedModel``).
            package_dirs: Folders where ROS packages are looked for: each is searched
                recursively for ``package.xml`` files (for xacro's ``$(find pkg)`` and
                ``package://pkg/...``), and ``package://pkg/x`` is also looked up as
                ``<dir>/pkg/x``. After them come ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH``
                (:class:`mm_pin.packages.PackageIndex`). Default: the folder above the package
                holding the file (or the file's folder), and example-robot-data's folders when
                installed.
            p0_frame: A frame at P0 to check and use; if absent, ``P0`` is added at the
                midpoint of the wheel centres, on the floor.
            reference_frame: The reference point's frame when ``reference_point`` is not given.
            wheel_radius: [m], used for both wheels. When not given, each wheel's radius is
                read from its cylinder or sphere collision (or visual) geometry, else from the
                bounding box of a mesh that is a disc about its axis; the two must agree within
                :data:`WHEEL_RADIUS_TOLERANCE`, and how they were found is in :attr:`notes`.
            half_track: [m]; checked against the wheel joints when given.
            home: ``{coordinate or joint name: value}`` of the reference posture (default
                initial state of the arm, and where the default P_r is taken).
            xacro_args: Arguments for a ``.xacro`` file.
            orientation: Add the end frame's orientation relative to the platform to the
                outputs (3 rows; a spatial arm of at least 6 joints).
            wheel_axis_tolerance: The largest angle [rad] accepted between the wheel axes and
                the line through the wheel centres, and between that line and the platform's y
                axis (:data:`WHEEL_AXIS_TOLERANCE`).

        Links whose joint is fixed or locked and whose inertia is not physical (dummy
        inertias of gripper fingers) are dropped when the body they are welded into carries
        a valid mass (:func:`mm_pin.description.drop_locked_inertials`); :attr:`notes` says so.

        Raises:
            UrdfError: the file is missing, unreadable, or not of the expected kind
                (swapped wheels, non-collinear axle, P0 frame off the axle, ...).
            InertiaError: a link's mass or inertia is not physical (and it is not a fixed or
                locked link welded into a body of valid mass).
            NameNotFound: a joint or frame name does not exist (the message lists those that do).
            PackageNotFound: a ROS package the file names is not found (the message says where
                it was looked for).
        """
        from .packages import PackageIndex
        from .urdf import default_search_dirs

        if not isinstance(path, (str, Path)):
            raise UrdfError(f"path must be the name of a URDF or .xacro file, got {path!r}")
        path = Path(path)
        # absolute, so that the result's metadata rebuilds the robot from any current folder
        given_dirs = [str(Path(p).resolve()) for p in package_dirs] if package_dirs is not None else None
        packages = PackageIndex([*(given_dirs or []), *default_search_dirs(path)])
        xml = load_description(path, mappings=dict(xacro_args) if xacro_args else None, packages=packages)
        dirs = given_dirs if given_dirs is not None else description.default_package_dirs(path)
        xml, notes = description.drop_locked_inertials(xml, [*wheel_joints, *arm_joints])
        full = description.build_model(xml, str(path))
        description.check_joint_names(full, xml, wheel_joints, arm_joints)
        model, locked_values, lock_ids, q_lock = description.lock_joints(full, wheel_joints, arm_joints, locked)
        if model.existFrame(end_frame) and model.frames[model.getFrameId(end_frame)].parentJoint == \
                model.getJointId("root_joint"):
            raise UrdfError(f"end frame {end_frame!r} is on the platform (fixed to the root link, not moved by "
                            f"the arm joints {list(arm_joints)}); name a link or frame on the arm's last link")
        if wheel_radius is None:
            radius, how = _wheel_radius(xml, full, wheel_joints, dirs, packages)
            notes.append(how)
        else:
            radius = _positive_length("wheel_radius", wheel_radius)
            notes.append(f"wheel radius {radius:g} m given, used for both wheels")
        description.check_controlled_joints(xml, wheel_joints, arm_joints)  # after the wheels' geometry is checked
        robot = cls(
            model,
            wheel_joints=wheel_joints,
            arm_joints=arm_joints,
            end_frame=end_frame,
            wheel_radius=radius,
            p0_frame=p0_frame,
            reference_frame=reference_frame if reference_point is None else None,
            reference_point=reference_point if reference_point is not None else
            _probe_reference_point(model, wheel_joints, arm_joints, end_frame, radius, p0_frame, reference_frame, home,
                                   wheel_axis_tolerance),
            half_track=half_track,
            urdf_xml=xml,
            urdf_path=path,
            package_dirs=dirs,
            locked=locked_values,
            visual_factory=description.urdf_visuals(xml, full, lock_ids, q_lock, dirs, packages),
            source={"kind": "urdf", "path": str(path.resolve()), "wheel_joints": list(wheel_joints),
                    "arm_joints": list(arm_joints), "end_frame": end_frame, "locked": locked_values,
                    "reference_point": list(reference_point) if reference_point is not None else None,
                    "package_dirs": given_dirs, "orientation": bool(orientation),
                    "xacro_args": {str(k): str(v) for k, v in (xacro_args or {}).items()},
                    "wheel_radius": float(wheel_radius) if wheel_radius is not None else None,
                    "home": {str(k): float(v) for k, v in (home or {}).items()},
                    "wheel_axis_tolerance": float(wheel_axis_tolerance)},
            orientation=orientation,
            wheel_axis_tolerance=wheel_axis_tolerance,
            notes=notes,
        )
        if home:
            robot.set_home(robot.coordinates_from_names(home))
        return robot

    @classmethod
    def example(cls, name: str = "tiago", *, orientation: bool = False) -> MobileManipulator:
        """A preset robot from example-robot-data (``mm-pin robots`` lists them).

        ``"tiago"``: TIAGo without hand: wheels, torso lift and 7 arm joints, head locked,
        end frame ``arm_tool_link``. ``orientation=True`` adds the end frame's orientation
        relative to the platform to the outputs.
        """
        return _robots.build_example(cls, name, orientation=orientation)

    @classmethod
    def paper_platform_with_arm(cls, arm: str = "panda", params: PaperParams | None = None, *,
                                orientation: bool = False) -> MobileManipulator:
        """A fixed-base arm from example-robot-data (``"panda"``, ``"ur5"``, ``"kinova"``)
        mounted on the paper's platform at ``(xb, yb)`` on its deck (``pin.appendModel``);
        ``orientation=True`` adds the end frame's orientation to the outputs."""
        return _robots.build_arm_on_platform(cls, arm, params, orientation=orientation)

    @classmethod
    def from_name(cls, name: str, params: PaperParams | None = None, *, orientation: bool = False
                  ) -> MobileManipulator:
        """``"paper"``, a preset (``"tiago"``) or ``"<arm>-on-platform"``: the names ``mm-pin robots`` lists.

        ``params`` changes the paper's robot or platform (Table I by default).

        Raises:
            NameNotFound: unknown name (the message lists every name).
        """
        if not isinstance(name, str):
            raise NameNotFound("robot", repr(name), _robots.preset_names())
        if name == "paper":
            if orientation:
                raise UrdfError("orientation outputs need a spatial arm; the paper's arm is planar")
            return cls.paper(params)
        if name in _robots.PRESETS:
            return cls.example(name, orientation=orientation)
        arm = _robots.arm_of(name)
        if arm is not None:
            return cls.paper_platform_with_arm(arm, params, orientation=orientation)
        raise NameNotFound("robot", name, _robots.preset_names())

    @classmethod
    def from_metadata(cls, metadata: Mapping[str, Any]) -> MobileManipulator:
        """The robot a result was computed with, from its metadata's ``"robot"`` entry
        (see :meth:`describe`); the paper's robot with the stored ``"params"`` when there is none.

        Raises:
            ResultFileError: the entry is malformed.
        """
        from .errors import ResultFileError

        source = metadata.get("robot")
        params = metadata.get("params")
        fields = set(PaperParams().as_dict())
        p = PaperParams(**params) if isinstance(params, dict) and params and set(params) <= fields else None
        if not isinstance(source, dict):
            return cls.paper(p)
        kind = source.get("kind")
        try:
            orientation = bool(source.get("orientation", False))
            if kind == "preset":
                return cls.example(str(source["name"]), orientation=orientation)
            if kind == "arm-on-platform":
                return cls.paper_platform_with_arm(str(source["arm"]), p, orientation=orientation)
            if kind == "urdf":
                return cls.from_urdf(
                    source["path"], wheel_joints=source["wheel_joints"], arm_joints=source["arm_joints"],
                    end_frame=source["end_frame"], locked=source.get("locked"),
                    reference_point=source.get("reference_point"), package_dirs=source.get("package_dirs"),
                    orientation=orientation, xacro_args=source.get("xacro_args") or None,
                    wheel_radius=source.get("wheel_radius"), home=source.get("home") or None,
                    wheel_axis_tolerance=source.get("wheel_axis_tolerance", WHEEL_AXIS_TOLERANCE),
                )
        except (KeyError, TypeError) as exc:
            raise ResultFileError(f"the result's metadata describes its robot badly: {source!r}") from exc
        if kind == "paper":
            return cls.paper(p)
        raise ResultFileError(f"the result's metadata names an unknown kind of robot: {kind!r}")

    def __copy__(self) -> MobileManipulator:
        """A shallow copy with a default workspace of its own (a workspace evaluates the robot it was made
        for: an attribute changed on the copy, e.g. ``Q``, must be the one its methods read)."""
        return self._copy_with()

    def _copy_with(self, **changes: Any) -> MobileManipulator:
        """A shallow copy with ``changes`` to its attributes, then a default workspace of its own, made once
        on the changed robot."""
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__, **changes)
        other.workspace = Workspace(other)
        return other

    def with_model(self, model: pin.Model, change: Mapping[str, Any]) -> MobileManipulator:
        """A copy of this robot on ``model``, the same kinematic tree with other inertias (a plant
        that differs from the controller's model); ``change`` is recorded in :meth:`describe`."""
        if model.nq != self.model.nq or model.nv != self.model.nv or len(model.frames) != len(self.model.frames):
            raise UrdfError("with_model needs the same joints and frames, only other inertias")
        # its own workspace: the plant and the controller's model are evaluated in turn
        other = self._copy_with(model=model, source={**self.source, "modified": [*self.source.get("modified", []),
                                                                                 dict(change)]})
        other.check_mass_matrix(change)
        return other

    def check_mass_matrix(self, change: Mapping[str, Any] | None = None) -> None:
        """Check that ``P`` at the home posture can be solved with: every body's mass at most
        ``PARAMETER_RANGES["mass"]``'s bound, and a condition number of at most :data:`P_CONDITION_LIMIT`.

        Raises:
            UrdfError: naming the rows of ``P`` (and for the paper's robot the parameters, for a
                modified plant the ``change``) to blame.
        """
        low, high, _ = _PARAMETER_RANGES["mass"]
        because = f" (after {', '.join(f'{k}={v!r}' for k, v in change.items())})" if change else ""
        masses = np.array([inertia.mass for inertia in self.model.inertias[1:]])
        heavy = int(np.argmax(masses)) if masses.size else 0
        if masses.size and not (masses[heavy] <= high and low <= masses.sum()):
            culprit = (f"the body of joint {self.model.names[heavy + 1]!r} has a mass of {masses[heavy]:.3g} kg" if
                       not masses[heavy] <= high else f"the total mass is {masses.sum():.3g} kg")
            raise UrdfError(f"{culprit}{because}; masses must lie within {low:g} to {high:g} kg "
                            "(PARAMETER_RANGES['mass'])")
        q = self.configuration_from_coordinates(self.home)
        P = self.workspace.dynamics(q, np.zeros(self.nzeta)).P
        problem = self.mass_matrix_problem(P, where=" at the home posture")
        if problem:
            raise UrdfError(f"{problem}{because}")

    def mass_matrix_problem(self, P: np.ndarray, limit: float = P_CONDITION_LIMIT, where: str = "") -> str:
        """Why ``P`` cannot be solved with (non-finite, not positive definite, or a condition number
        above ``limit``), naming the rows (and the paper's parameters) to blame; ``""`` if it can.
        ``where`` (e.g. ``" at t=1 s"``) follows "the reduced mass matrix P" in the text."""
        names = self.names.zeta
        if not np.all(np.isfinite(P)):
            bad = sorted({names[i] for i in np.argwhere(~np.isfinite(P))[:, 0]})
            return f"the reduced mass matrix P{where} has non-finite entries in the rows of {', '.join(bad)}"
        upper = np.triu(P)
        eig = np.linalg.eigvalsh(upper + np.triu(upper, 1).T)
        cond = float(eig[-1] / eig[0]) if eig[0] > 0 else math.inf
        if eig[0] > 0 and cond <= limit:  # not positive definite: a problem whatever the limit
            return ""
        diag = np.abs(np.diag(P))
        lo, hi = int(np.argmin(diag)), int(np.argmax(diag))
        text = (f"the reduced mass matrix P{where} has condition number {cond:.3g} (more than {limit:.0e}, "
                "P_CONDITION_LIMIT): "
                f"its diagonal runs from {diag[lo]:.3g} ({names[lo]}) to {diag[hi]:.3g} ({names[hi]}), masses and "
                "inertias too far apart for floating point")
        blame = []
        for i in (lo, hi):
            if self.params is not None and names[i] in _PAPER_ROWS:
                blame.append(f"{names[i]} from " + ", ".join(f"{k}={getattr(self.params, k):g}"
                                                             for k in _PAPER_ROWS[names[i]]))
            else:
                blame.append(f"{names[i]} of joint {self.model.names[self.joint_ids[i]]!r}")
        return f"{text} ({'; '.join(blame)})"

    def with_payload(self, mass: float, offset: Sequence[float] = (0.0, 0.0, 0.0)) -> MobileManipulator:
        """This robot carrying a point mass [kg] at ``offset`` [m] from the end frame
        (:func:`mm_pin.imperfections.with_payload`)."""
        from .imperfections import with_payload

        return with_payload(self, mass, offset)

    def with_scaled_inertias(self, scale: float, links: Sequence[str] | None = None) -> MobileManipulator:
        """This robot with link masses and inertias scaled (:func:`mm_pin.imperfections.with_scaled_inertias`)."""
        from .imperfections import with_scaled_inertias

        return with_scaled_inertias(self, scale, links)

    def set_home(self, coords: Sequence[float] | np.ndarray) -> None:
        """Set the home posture (coordinates); with orientation outputs, the end frame's
        orientation there becomes the reference of the reported ``y[5:8]``."""
        home = as_vector("home", coords, self.n_coordinates).copy()
        home.flags.writeable = False
        self.home = home
        if self.orientation:
            self.orientation_reference = np.eye(3)
            q = self.configuration_from_coordinates(home)
            self.orientation_reference = pin.exp3(self.outputs(q, np.zeros(self.nzeta)).y[5:8])

    # ------------------------------------------------------------------ coordinates
    @property
    def nq(self) -> int:
        """Pinocchio's configuration dimension."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Pinocchio's velocity dimension."""
        return int(self.model.nv)

    @property
    def n_coordinates(self) -> int:
        """``5 + n``: the size of the coordinates ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]``."""
        return 5 + self.n_arm

    @property
    def n_state(self) -> int:
        """Size of the simulation state ``[coordinates, zeta]``."""
        return self.n_coordinates + self.nzeta

    def configuration(self, *values: float, **named: float) -> np.ndarray:
        """Pinocchio's ``q`` from coordinates given in order and/or by name; the rest are zero.

        For the paper's robot: ``configuration(x0, y0, phi, theta_r, theta_l, theta1, theta2)``
        (P0 at ``(x0, y0)`` [m], angles [rad]). Names are those of ``names.coordinates``.
        """
        if len(values) > self.n_coordinates:
            raise InputError(f"configuration takes at most {self.n_coordinates} coordinates "
                             f"{list(self.names.coordinates)}, got {len(values)}")
        coords = np.zeros(self.n_coordinates)
        coords[: len(values)] = as_vector("configuration", values, len(values)) if values else []
        if named:
            idx = self._coordinate_index(named)
            for key, value in named.items():
                if idx[key] < len(values):
                    raise InputError(f"coordinate {key!r} given twice (by position and by name)")
                coords[idx[key]] = value
        return self.configuration_from_coordinates(as_vector("configuration", coords, self.n_coordinates))

    def _coordinate_index(self, named: Mapping[str, float]) -> dict[str, int]:
        lookup = {n: k for k, n in enumerate(self.names.coordinates)}
        lookup.update({n: 5 + k for k, n in enumerate(self.arm_joints)})
        unknown = [k for k in named if k not in lookup]
        if unknown:
            raise NameNotFound("coordinate", unknown[0], list(self.names.coordinates))
        return {k: lookup[k] for k in named}

    def coordinates_from_names(self, named: Mapping[str, float],
                               base: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
        """Coordinates with the named entries set (coordinate or arm-joint names), the rest from ``base``."""
        coords = np.array(self.home if base is None else base, dtype=float)
        for key, k in self._coordinate_index(named).items():
            coords[k] = float(named[key])
        return as_vector("coordinates", coords, self.n_coordinates)

    def configuration_from_coordinates(self, coords: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio's ``q`` from ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]`` (unchecked)."""
        return configuration(self, coords, self._q.copy() if out is None else out)

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """The coordinates from Pinocchio's ``q`` (angles of 2-coordinate joints wrapped to (-pi, pi])."""
        q = as_vector("q", q, self.nq)
        i = self.root_q
        phi = math.atan2(q[i + 3], q[i + 2])
        cphi, sphi = math.cos(phi), math.sin(phi)
        ax, ay = self.p0_offset
        out = np.empty(self.n_coordinates)
        out[0] = q[i] + cphi * ax - sphi * ay
        out[1] = q[i + 1] + sphi * ax + cphi * ay
        out[2] = phi
        for k in range(self.nzeta):
            j = self.idx_q[k]
            angle = math.atan2(q[j + 1], q[j]) if self.nq_joint[k] == 2 else q[j]
            out[3 + k] = self.signs[k] * angle
        return out

    def platform_pose(self, q: np.ndarray) -> tuple[float, float, float, float]:
        """``(cos phi, sin phi, x0, y0)`` read from Pinocchio's ``q`` (unchecked)."""
        return platform_pose(self, q)

    def lift(self, zeta: np.ndarray) -> np.ndarray:
        """Pinocchio's velocity ``v = S zeta`` (eq. 5) from ``zeta``."""
        return self.S @ as_vector("zeta", zeta, self.nzeta)

    def coordinate_rates(self, coords: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """Time derivative of the coordinates under the constraints (unchecked).

        ``dx0/dt = (r/2)(dtheta_r + dtheta_l) cos(phi)``, ``dy0/dt = ... sin(phi)``,
        ``dphi/dt = c (dtheta_r - dtheta_l)``, and the joint coordinates' rates are ``zeta``.
        """
        phi = coords[2]
        forward = 0.5 * self.r * (zeta[0] + zeta[1])
        out = np.empty(self.n_coordinates)
        out[0] = forward * math.cos(phi)
        out[1] = forward * math.sin(phi)
        out[2] = self.c * (zeta[0] - zeta[1])
        out[3:] = zeta
        return out

    # ------------------------------------------------------------------ the default workspace
    def create_workspace(self) -> Workspace:
        """A new :class:`~mm_pin.workspace.Workspace` of this robot (as ``model.createData()``): each
        controller, observer and simulation evaluates its terms in its own."""
        return Workspace(self)

    @property
    def data(self) -> pin.Data:
        """Pinocchio's data of the default workspace (``robot.workspace.data``)."""
        return self.workspace.data

    def refresh(self, q: np.ndarray, v: np.ndarray) -> None:
        """Refresh ``data`` at ``(q, v)`` (:meth:`Workspace.refresh <mm_pin.workspace.Workspace.refresh>`)."""
        self.workspace.refresh(q, v)

    def refresh_projected(self, q: np.ndarray, zeta: np.ndarray, with_reference: bool = True) -> np.ndarray:
        """Refresh at ``(q, S zeta)``; ``S^T [h, J_P0^T, J_e^T (, J_Pr^T)]``
        (:meth:`Workspace.project <mm_pin.workspace.Workspace.project>`)."""
        return self.workspace.project(q, zeta, with_reference)

    def reduced_mass(self) -> np.ndarray:
        """``P = S^T M S`` from ``data.M`` as :meth:`refresh` left it (upper triangle only)."""
        return self.workspace.reduced_mass()

    def arm_relative_acceleration(self, q: np.ndarray, zeta: np.ndarray) -> pin.Motion:
        """World-aligned classical acceleration of the end frame under the arm's own motion
        (:meth:`Workspace.arm_relative_acceleration <mm_pin.workspace.Workspace.arm_relative_acceleration>`)."""
        return self.workspace.arm_relative_acceleration(q, zeta)

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravity's potential energy at ``q`` [J] (Pinocchio's ``computePotentialEnergy``)."""
        return self.workspace.potential_energy(q)

    def _projector(self) -> Any:
        """``K`` (nzeta^2 x nv^2) with ``vec(S^T M S) = K @ M.ravel(order="K")`` reading only the
        upper triangle of ``M``: CRBA's lower triangle is not relied upon.

        Built from the nonzeros of ``S`` (a few per row). ``K`` has nzeta^2 nv^2 entries, almost all
        zero: a dense array up to :data:`DENSE_PROJECTOR_ENTRIES` (the paper's robot, TIAGo; its
        products are those of the dense loop this replaced, so ``P`` is unchanged to the last bit),
        a sparse one above (a 100-joint arm's dense ``K`` would hold 1.3e8 numbers, 1 GB)."""
        import scipy.sparse

        nv, nz = self.model.nv, self.nzeta
        probe = self.model.createData()
        pin.crba(self.model, probe, pin.neutral(self.model))
        fortran = bool(probe.M.flags["F_CONTIGUOUS"]) and not bool(probe.M.flags["C_CONTIGUOUS"])
        nonzero = [np.flatnonzero(self.S[i]) for i in range(nv)]
        rows: list[int] = []
        cols: list[int] = []
        values: list[float] = []
        for i in range(nv):
            for j in range(i, nv):
                flat = i + j * nv if fortran else i * nv + j
                pairs = [(i, j)] if i == j else [(i, j), (j, i)]
                for a_row, b_row in pairs:  # the entries of outer(S[a_row], S[b_row])
                    for a in nonzero[a_row]:
                        for b in nonzero[b_row]:
                            rows.append(int(a) * nz + int(b))
                            cols.append(flat)
                            values.append(float(self.S[a_row, a] * self.S[b_row, b]))
        K = scipy.sparse.csr_matrix((values, (rows, cols)), shape=(nz * nz, nv * nv))  # duplicates summed
        return K.toarray() if nz * nz * nv * nv <= DENSE_PROJECTOR_ENTRIES else K

    def visual_model(self, placeholders: bool = False) -> pin.GeometryModel:
        """The robot's visual geometry (meshes resolved through ``package_dirs`` and the ROS
        packages found, :mod:`mm_pin.packages`), on this model.

        Args:
            placeholders: Draw a mesh file that does not exist as a primitive (the link's
                collision shape, or a box of its size) and name every missing file in one
                warning of the ``mm_pin`` logger, instead of raising (the replay does this).

        Raises:
            UrdfError: a mesh file cannot be found (without ``placeholders``) or read (the
                message names it and the folders searched).
        """
        if self._visual_factory is None:
            if self.urdf_xml is None:
                raise UrdfError("this robot has no visual description")
            self._visual_factory = description.urdf_visuals(self.urdf_xml, self.model, [], pin.neutral(self.model),
                                                 list(self.package_dirs))
        return self._visual_factory(self, placeholders=placeholders) if placeholders else self._visual_factory(self)

    # ------------------------------------------------------------------ dynamics
    def reduced_dynamics(self, q: np.ndarray, zeta: np.ndarray) -> ReducedDynamics:
        """``P, xi, Q, D`` of ``P zeta_dot = xi + Q tau + D w`` (section II.B) at ``(q, zeta)``."""
        return self.workspace.dynamics(self.check_configuration(q), as_vector("zeta", zeta, self.nzeta))

    def check_configuration(self, q: object) -> np.ndarray:
        """``q`` as a valid Pinocchio configuration of this robot: finite, of size ``nq``, and every
        ``(cos, sin)`` pair (the planar root, continuous joints) of unit norm to 1e-9.

        Raises:
            InputError: naming the joint whose pair is not on the unit circle.
        """
        q = as_vector("q", q, self.nq)
        pairs = [("root_joint", self.root_q + 2)]
        pairs += [(name, j) for name, j, n in zip(self.wheel_joints + self.arm_joints, self.idx_q, self.nq_joint,
                                                   strict=True) if n == 2]
        for name, j in pairs:
            norm = math.hypot(q[j], q[j + 1])
            if abs(norm - 1.0) > 1e-9:
                raise InputError(f"q is not a configuration: joint {name!r} has (cos, sin) = "
                                 f"({q[j]:.6g}, {q[j + 1]:.6g}) of norm {norm:.6g}, not 1 "
                                 "(build q with configuration())")
        return q

    def forward_dynamics(self, q: np.ndarray, zeta: np.ndarray, tau: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``zeta_dot = P^-1 (xi + Q tau + D w)`` at ``(q, zeta)``."""
        rd = self.workspace.dynamics(self.check_configuration(q), as_vector("zeta", zeta, self.nzeta))
        zeta_dot = rd.accelerations(as_vector("tau", tau, self.nzeta), as_vector("w", w, self.n_disturbance))
        if not np.all(np.isfinite(zeta_dot)):
            raise InputError(f"the accelerations are not finite at this state (zeta up to {np.abs(zeta).max():.3g}, "
                             "tau or w too large for floating point)")
        return zeta_dot

    def evaluate(self, q: np.ndarray, zeta: np.ndarray) -> tuple[ReducedDynamics, Outputs]:
        """Both :meth:`reduced_dynamics` and :meth:`outputs` from one refresh of ``data``."""
        return self.workspace.evaluate(self.check_configuration(q), as_vector("zeta", zeta, self.nzeta))

    def outputs(self, q: np.ndarray, zeta: np.ndarray) -> Outputs:
        """``y`` (eq. 8 and section 2b), ``Phi`` with ``ydot = Phi zeta``, and the drift ``Phidot zeta``."""
        return self.workspace.outputs(self.check_configuration(q), as_vector("zeta", zeta, self.nzeta))

    # ------------------------------------------------------------------ reports
    def total_mass(self) -> float:
        """Sum of the link masses [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def describe(self) -> dict[str, Any]:
        """How to rebuild this robot (stored in result metadata): its kind and arguments."""
        return dict(self.source)

    def summary(self, coords: Sequence[float] | None = None) -> str:
        """A readable description: parameters, dimensions, names, locked joints, mass, ``P`` at ``coords``."""
        c = np.asarray(coords if coords is not None else self.home, dtype=float)
        q = self.configuration_from_coordinates(as_vector("coords", c, self.n_coordinates))
        rd = self.reduced_dynamics(q, np.zeros(self.nzeta))
        lines = ["mm_pin mobile manipulator" + (f" (preset {self.preset!r})" if self.preset else ""), ""]
        if self.params is not None:
            lines.append("Parameters (Table I and arm base):")
            lines += [f"  {k:>3} = {v:g}" for k, v in self.params.as_dict().items()]
        if self.urdf_path is not None:
            lines.append(f"URDF: {self.urdf_path}")
        lines += [
            f"  wheel radius r = {self.r:g} m, half track b = {self.b:g} m, c = r/(2b) = {self.c:.6g}",
            "",
            f"Pinocchio: nq = {self.nq}, nv = {self.nv}; zeta has {self.nzeta} entries, y has {self.n_outputs}, "
            f"w has {self.n_disturbance}",
            "Wheels (right, left): " + ", ".join(self.wheel_joints),
            "Arm joints: " + ", ".join(f"{n} ({'prismatic' if p else 'revolute'})"
                                       for n, p in zip(self.arm_joints, self.prismatic, strict=True)),
            f"Arm: {'planar (every joint about the platform z axis): eq. (8)' if self.planar else 'spatial'}; "
            f"end point output rows: {self.n_end}" + ("; end frame orientation: 3 rows" if self.orientation else ""),
            "Locked joints: " + (", ".join(f"{k} = {v:g}" for k, v in self.locked.items()) or "none"),
            f"Frames: P0 = {self.p0_frame!r}, P_r = {self.reference_frame!r} at (lx, ly) = "
            f"({self.reference_point[0]:.6g}, {self.reference_point[1]:.6g}) m, end point = {self.end_frame!r}",
            f"Total mass: {self.total_mass():.6g} kg",
            "",
            f"State ({', '.join(self.names.coordinates)}) = (" + ", ".join(f"{x:.6g}" for x in c) + ")",
            f"P = S^T M S at that state (rows/cols: {', '.join(self.names.coordinates[3:])}):",
        ]
        lines += ["  " + " ".join(f"{x:10.5f}" for x in row) for row in rd.P]
        if self.notes:
            lines += ["", "Notes:"] + [f"  - {note}" for note in self.notes]
        return "\n".join(lines)


def _check_wheels_turn_about_an_axle(model: pin.Model, wheel_joints: Sequence[str]) -> None:
    """When a wheel's radius cannot be read or the radii differ: each wheel joint is a revolute joint
    on the platform whose axis is roughly horizontal (within 0.1 rad; :class:`MobileManipulator` checks the axle to
    :data:`WHEEL_AXIS_TOLERANCE`), so that a joint that is no wheel is named as such. ``model`` is the
    description's full model, before any joint is locked.

    Raises:
        UrdfError: naming the joint and what it is instead.
    """
    root = model.getJointId("root_joint")
    for name in wheel_joints:
        jid = description.joint_id(model, name)
        if model.joints[jid].nv != 1 or description.is_prismatic(model, jid):
            raise UrdfError(f"wheel joint {name!r} is not a wheel: it is not a revolute or continuous joint")
        if model.parents[jid] != root:
            raise UrdfError(f"wheel joint {name!r} is not a wheel of the platform: in the description it hangs on "
                            f"joint {model.names[model.parents[jid]]!r} (a caster's swivel?), not on the root link "
                            "through fixed joints")
        axis = description.joint_axis(model, jid, root)
        if abs(float(axis[2])) > math.sin(0.1):
            raise UrdfError(f"wheel joint {name!r} is not a wheel: it turns about {np.round(axis, 6).tolist()} in the "
                            "platform frame, not about a horizontal axle; wheel_joints names the right and left "
                            "driven wheels")


def _wheel_radius(xml: str, full: pin.Model, wheel_joints: Sequence[str], package_dirs: Sequence[str],
                  packages: Any) -> tuple[float, str]:
    """The wheel radius [m] read from both wheels' geometry (:func:`mm_pin.description.wheel_radii`)
    and how it was found; both must be found and agree within :data:`WHEEL_RADIUS_TOLERANCE`.

    Raises:
        UrdfError: a radius cannot be read, or the two differ (the message gives both and what to pass),
            or, first, a wheel joint is no wheel at all (:func:`_check_wheels_turn_about_an_axle`).
    """
    (r_right, how_right), (r_left, how_left) = description.wheel_radii(xml, wheel_joints, package_dirs, packages)
    if r_right is None or r_left is None or abs(r_right - r_left) > WHEEL_RADIUS_TOLERANCE:
        _check_wheels_turn_about_an_axle(full, wheel_joints)  # a joint that is no wheel: say that instead
    if r_right is None or r_left is None:
        name, why = (wheel_joints[0], how_right) if r_right is None else (wheel_joints[1], how_left)
        raise UrdfError(f"cannot read the radius of wheel {name!r}: {why}; pass wheel_radius= (--wheel-radius) [m]")
    if abs(r_right - r_left) > WHEEL_RADIUS_TOLERANCE:
        raise UrdfError(
            f"the wheel radii differ: {wheel_joints[0]!r} {r_right:.6g} m, {wheel_joints[1]!r} {r_left:.6g} m "
            f"(by {abs(r_right - r_left) * 1e3:.3g} mm, more than WHEEL_RADIUS_TOLERANCE = "
            f"{WHEEL_RADIUS_TOLERANCE:g} m); "
            "the model has one radius: pass wheel_radius= (--wheel-radius) [m] to use one for both"
        )
    radius = _positive_length("wheel_radius", r_right)
    how = how_right if how_right == how_left else f"{how_right} (right), {how_left} (left)"
    return radius, f"wheel radius {radius:.6g} m, read from each wheel: {how}"


def _positive_length(name: str, value: object) -> float:
    """``value`` as a finite length > 0 [m], or :class:`UrdfError` naming it."""
    return positive_number(name, value, "m", error=UrdfError)


def _probe_reference_point(
    model: pin.Model,
    wheel_joints: Sequence[str],
    arm_joints: Sequence[str],
    end_frame: str,
    wheel_radius: float,
    p0_frame: str | None,
    reference_frame: str | None,
    home: Mapping[str, float] | None,
    wheel_axis_tolerance: float = WHEEL_AXIS_TOLERANCE,
) -> tuple[float, float] | None:
    """The default reference point: ``None`` when the file's frame is used, else computed (see from_urdf)."""
    if reference_frame is not None and model.existFrame(reference_frame):
        return None
    # A throw-away robot with a provisional P_r gives the derived P0, the arm's shape and the end point.
    probe = MobileManipulator(
        model.copy(), wheel_joints=wheel_joints, arm_joints=arm_joints, end_frame=end_frame,
        wheel_radius=wheel_radius, p0_frame=p0_frame, reference_point=(1.0, 0.0),
        wheel_axis_tolerance=wheel_axis_tolerance,
    )
    m = probe.model
    if probe.planar and probe.n_arm == 2:
        j1, j2 = probe.joint_ids[2:]
        base = m.jointPlacements[j1].translation
        l1 = float(np.linalg.norm(m.jointPlacements[j2].translation[:2]))
        l2 = float(np.linalg.norm(m.frames[probe.frame_end].placement.translation[:2]))
        ax, ay = probe.p0_offset
        return (math.hypot(l1, l2) + base[0] - ax, base[1] - ay)
    coords = probe.coordinates_from_names(home or {}, base=np.zeros(probe.n_coordinates))
    q = probe.configuration_from_coordinates(coords)
    data = m.createData()
    pin.framesForwardKinematics(m, data, q)
    rel = data.oMf[probe.frame_p0].actInv(data.oMf[probe.frame_end].translation)
    return (float(rel[0]), float(rel[1]))
