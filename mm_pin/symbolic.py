"""The reduced model's terms as CasADi expressions: the input of the compiled backend.

PyPI's ``pin`` wheels have no ``pinocchio.casadi``, so the rigid-body terms are written here
once more, from the same :class:`pinocchio.Model` and with the same algorithms, on symbols:
forward kinematics, the recursive Newton-Euler algorithm (RNEA) and the composite-rigid-body
algorithm (CRBA) over the kinematic tree, in Pinocchio's conventions (spatial motions
``[linear; angular]`` in each joint's frame, inertias about the centre of mass). From them, at a
state ``(coords, zeta)`` with ``v = S zeta``:

.. math::

    \\xi = -S^T \\mathrm{RNEA}(q, S\\zeta, 0), \\qquad
    P = S^T \\mathrm{CRBA}(q)\\, S

(``M`` whole, both triangles: CRBA's columns filled symmetrically), ``D`` and ``Phi`` as the
derivatives of the points' world velocities with respect to ``zeta`` (``J S``), and the drifts as
the points' classical accelerations at ``zeta_dot = 0`` (section 2b of ``DESIGN.md``;
:mod:`mm_pin.outputs`). The masses, centres of mass and inertias are **inputs** (10 numbers a
body, :func:`inertial_parameters`), and so are the numbers of the geometry (joint and frame
placements, joint axes, ``S``, the wheel radius: :attr:`SymbolicTerms.geometry`), all but their
entries 0 and +-1. The code thus depends on the kinematic structure only (:attr:`SymbolicTerms.structure`):
one compiled kernel serves the paper's robot with any Table I parameters, its payloads, scaled
inertias and model mismatches alike.

Nothing here is trusted on its own: :mod:`mm_pin.kernel` compares every term with the Pinocchio
path at random states before a kernel is used. Joints covered: the planar root, revolute
(aligned, unaligned, unbounded) and prismatic ones, which is what
:class:`~mm_pin.model.MobileManipulator` accepts; :func:`unsupported` names what is not
(the end frame's orientation outputs).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = ["SymbolicTerms", "inertial_parameters", "unsupported", "PARAMETERS_PER_BODY", "MAX_KERNEL_JOINTS"]

#: The most wheel and arm joints (``nzeta``) a kernel is generated for: the generated code grows with
#: the cube of it, and TIAGo's (10) takes about 10 s to compile; a longer chain runs on the Pinocchio path.
MAX_KERNEL_JOINTS = 16
#: A rotation's or an axis' entry this close to 0 or +-1 is taken as exactly that in the code.
ROUNDING = 1e-15
#: Inertial parameters of one body: mass, centre of mass (3), rotational inertia about it
#: (xx, xy, yy, xz, yz, zz: Pinocchio's ``Symmetric3`` order).
PARAMETERS_PER_BODY = 10


def unsupported(robot: MobileManipulator) -> str | None:
    """Why the compiled backend cannot evaluate ``robot``, or ``None`` if it can."""
    if robot.orientation:
        return "the end frame's orientation outputs are not in the compiled kernel"
    if robot.nzeta > MAX_KERNEL_JOINTS:
        return (f"the robot has {robot.nzeta} wheel and arm joints, more than the {MAX_KERNEL_JOINTS} a kernel is "
                "generated for (MAX_KERNEL_JOINTS)")
    for j in range(2, robot.model.njoints):
        if robot.model.joints[j].nv != 1:
            return f"joint {robot.model.names[j]!r} ({robot.model.joints[j].shortname()}) is not a 1-DOF joint"
    return None


def inertial_parameters(model: pin.Model) -> np.ndarray:
    """The bodies' inertial parameters in the kernel's order (joint 1 to the last, 10 each)."""
    out = np.empty(PARAMETERS_PER_BODY * (model.njoints - 1))
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        k = PARAMETERS_PER_BODY * (j - 1)
        out[k] = inertia.mass
        out[k + 1 : k + 4] = inertia.lever
        out[k + 4 : k + 10] = _symmetric_entries(np.asarray(inertia.inertia))
    return out


def _symmetric_entries(inertia: np.ndarray) -> list[float]:
    a = inertia
    return [float(a[0, 0]), float(a[0, 1]), float(a[1, 1]), float(a[0, 2]), float(a[1, 2]), float(a[2, 2])]


class _Joint(NamedTuple):
    parent: int
    rotation: np.ndarray  # the joint placement in its parent's frame
    translation: np.ndarray
    kind: str  # "planar", "revolute" or "prismatic"
    axis: np.ndarray  # unit axis in the joint frame (revolute, prismatic)
    idx_v: int


class _Frame(NamedTuple):
    joint: int
    translation: np.ndarray  # the frame's origin in its joint's frame


class SymbolicTerms:
    """The reduced model and outputs of one robot structure as CasADi ``SX`` expressions.

    Args:
        robot: The robot. Its structure (joint kinds and tree, which geometry entries are zero,
            the signs of ``zeta``, ``Q``) enters the expressions; its geometry and inertias are
            inputs (:attr:`geometry`, :func:`inertial_parameters`).

    Attributes:
        geometry: The robot's geometry inputs: the nonzero entries of its placements, axes,
            ``S`` and lengths, in the expressions' order.
        structure: A text that names everything the expressions depend on besides their inputs:
            two robots with the same ``structure`` share one kernel.

    Raises:
        ValueError: the robot has something the kernel does not cover (:func:`unsupported`).
    """

    def __init__(self, robot: MobileManipulator) -> None:
        why = unsupported(robot)
        if why is not None:
            raise ValueError(why)
        model = robot.model
        self.robot = robot
        self.nv, self.nzeta, self.n_end, self.n_outputs = int(model.nv), robot.nzeta, robot.n_end, robot.n_outputs
        self.signs = tuple(float(x) for x in robot.signs)
        self.idx_v = tuple(robot.idx_v)
        self.q_identity = bool(robot.Q_is_identity)
        self.Q = np.array(robot.Q)
        self.joints: list[_Joint] = []
        arrays: list[tuple[str, np.ndarray]] = []
        for j in range(1, model.njoints):
            placement = model.jointPlacements[j]
            jm = model.joints[j]
            kind, axis = "planar", np.zeros(3)
            if j != robot.root_joint:
                jd = jm.createData()
                jm.calc(jd, pin.neutral(model))
                S = np.asarray(jd.S).reshape(6)
                if np.linalg.norm(S[3:]) > 0.5:
                    kind, axis = "revolute", S[3:].copy()
                else:
                    kind, axis = "prismatic", S[:3].copy()
            self.joints.append(_Joint(int(model.parents[j]), np.array(placement.rotation),
                                      np.array(placement.translation), kind, axis, int(jm.idx_v)))
            arrays += [(f"R{j}", np.array(placement.rotation)), (f"p{j}", np.array(placement.translation))]
            if kind != "planar":
                arrays.append((f"a{j}", axis))

        def frame(fid: int) -> _Frame:
            f = model.frames[fid]
            return _Frame(int(f.parentJoint), np.array(f.placement.translation))

        self.frame_p0, self.frame_ref, self.frame_end = (frame(robot.frame_p0), frame(robot.frame_ref),
                                                         frame(robot.frame_end))
        arrays += [("f_p0", self.frame_p0.translation), ("f_ref", self.frame_ref.translation),
                   ("f_end", self.frame_end.translation), ("S", np.array(robot.S)),
                   ("lengths", np.array([robot.r, robot.c, robot.p0_offset[0], robot.p0_offset[1],
                                         robot.p0_height])),
                   ("gravity", np.array(model.gravity.linear))]
        # Entries that are 0 or +-1 stay constants of the code (a rotation about a frame axis, a joint's
        # row of S); a rotation's or an axis' entry within ROUNDING of them is taken as exactly that
        # (cos(pi/2) = 6e-17 of a URDF's rpy). The others are the inputs ``geometry``.
        snapped = []
        for name, a in arrays:
            a = np.array(a, dtype=float)
            if name[0] in "Ra":
                for value in (0.0, 1.0, -1.0):
                    a[np.abs(a - value) <= ROUNDING] = value
            snapped.append((name, a))
        self._layout = [(name, a.shape, np.where((a == 0.0) | (np.abs(a) == 1.0), a, np.nan)) for name, a in snapped]
        self.geometry = np.concatenate([a[(a != 0.0) & (np.abs(a) != 1.0)] for _, a in snapped])
        pattern = "".join("x" if np.isnan(b) else "0" if b == 0 else "+" if b > 0 else "-"
                          for _, _, mask in self._layout for b in mask.ravel())
        tree = ";".join(f"{jt.parent}:{jt.kind}:{jt.idx_v}" for jt in self.joints)
        frames = f"{self.frame_p0.joint},{self.frame_ref.joint},{self.frame_end.joint}"
        self.structure = (f"tree={tree}|frames={frames}|pattern={pattern}|signs={self.signs}|idx_v={self.idx_v}|"
                          f"Q={self.Q.tolist()}|n_end={self.n_end}|outputs={self.n_outputs}")

    def _unpack(self, ca: Any, g: Any) -> dict[str, Any]:
        """The geometry arrays as ``SX`` matrices: the inputs ``g`` where they are neither 0 nor +-1."""
        out, k = {}, 0
        for name, shape, constants in self._layout:
            rows, cols = (shape[0], 1) if len(shape) == 1 else shape
            M = ca.SX.zeros(rows, cols)
            flat = constants.reshape(rows, cols)
            for i in range(rows):
                for j in range(cols):
                    if np.isnan(flat[i, j]):
                        M[i, j] = g[k]
                        k += 1
                    elif flat[i, j] != 0.0:
                        M[i, j] = float(flat[i, j])
            out[name] = M
        return out

    # ------------------------------------------------------------------ kinematics
    def _forward(self, ca: Any, G: dict[str, Any], q_root: Any, angles: list[Any], v: list[Any],
                 placements: dict[str, list] | None = None) -> dict[str, list]:
        """Placements, spatial velocities and accelerations (zero joint accelerations, no gravity) of
        every joint; ``placements``: another pass's, at the same configuration, reused.

        ``angles[k]`` and ``v[k]`` are per Pinocchio velocity index (root: 3 entries)."""
        oR, op, lR, lp, vl, va, al, aa = [None], [None], [None], [None], [None], [None], [None], [None]
        zero = ca.SX.zeros(3, 1)
        for j, jt in enumerate(self.joints, start=1):
            axis = G.get(f"a{j}")
            if placements is not None:
                Rj = pj = None
            if jt.kind == "planar":
                x, y, c, s = q_root
                if placements is None:
                    Rj = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
                    pj = ca.vertcat(x, y, 0)
                i = jt.idx_v
                sl, sa = ca.vertcat(v[i], v[i + 1], 0), ca.vertcat(0, 0, v[i + 2])
            elif jt.kind == "revolute":
                if placements is None:
                    Rj, pj = _rodrigues(ca, axis, angles[jt.idx_v]), zero
                sl, sa = zero, axis * v[jt.idx_v]
            else:
                if placements is None:
                    Rj, pj = ca.DM.eye(3), axis * angles[jt.idx_v]
                sl, sa = axis * v[jt.idx_v], zero
            if placements is None:
                R = ca.mtimes(G[f"R{j}"], Rj)
                p = G[f"p{j}"] + ca.mtimes(G[f"R{j}"], pj)
            else:
                R, p = placements["lR"][j], placements["lp"][j]
            lR.append(R)
            lp.append(p)
            parent = jt.parent
            if parent == 0:
                oR.append(R)
                op.append(p)
                vl_j, va_j, al_j, aa_j = sl, sa, zero, zero
            elif placements is not None:
                oR.append(placements["oR"][j])
                op.append(placements["op"][j])
            else:
                oR.append(ca.mtimes(oR[parent], R))
                op.append(op[parent] + ca.mtimes(oR[parent], p))
            if parent != 0:
                # M.actInv(m): angular R^T w, linear R^T (v - p x w)
                vl_j = ca.mtimes(R.T, vl[parent] - ca.cross(p, va[parent])) + sl
                va_j = ca.mtimes(R.T, va[parent]) + sa
                al_j = ca.mtimes(R.T, al[parent] - ca.cross(p, aa[parent]))
                aa_j = ca.mtimes(R.T, aa[parent])
            # the joint's velocity-product term: v_j x (S qdot)
            al_j = al_j + ca.cross(va_j, sl) + ca.cross(vl_j, sa)
            aa_j = aa_j + ca.cross(va_j, sa)
            vl.append(vl_j)
            va.append(va_j)
            al.append(al_j)
            aa.append(aa_j)
        return {"oR": oR, "op": op, "lR": lR, "lp": lp, "vl": vl, "va": va, "al": al, "aa": aa}

    def _rnea_tau(self, ca: Any, G: dict[str, Any], kin: dict[str, list], params: Any) -> list[Any]:
        """RNEA's generalised forces (Pinocchio's velocity order) from a forward pass."""
        n = len(self.joints)
        al, aa = list(kin["al"]), list(kin["aa"])
        for j in range(1, n + 1):  # gravity as the base's upward acceleration a_0 = -g, seen from each body
            al[j] = al[j] + ca.mtimes(kin["oR"][j].T, -G["gravity"])
        fl: list[Any] = [None] * (n + 1)
        fa: list[Any] = [None] * (n + 1)
        for j in range(1, n + 1):
            k = PARAMETERS_PER_BODY * (j - 1)
            m, c = params[k], params[k + 1 : k + 4]
            i = params[k + 4 : k + 10]
            Ic = ca.vertcat(ca.horzcat(i[0], i[1], i[3]), ca.horzcat(i[1], i[2], i[4]), ca.horzcat(i[3], i[4], i[5]))
            v, w = kin["vl"][j], kin["va"][j]
            # f = I a + v x* (I v); I m = (m (lin - c x ang), Ic ang + c x m (lin - c x ang))
            f_a = m * (al[j] - ca.cross(c, aa[j]))
            n_a = ca.mtimes(Ic, aa[j]) + ca.cross(c, f_a)
            f_v = m * (v - ca.cross(c, w))
            n_v = ca.mtimes(Ic, w) + ca.cross(c, f_v)
            fl[j] = f_a + ca.cross(w, f_v)
            fa[j] = n_a + ca.cross(w, n_v) + ca.cross(v, f_v)
        tau: list[Any] = [None] * self.nv
        for j in range(n, 0, -1):
            jt = self.joints[j - 1]
            if jt.kind == "planar":
                i = jt.idx_v
                tau[i], tau[i + 1], tau[i + 2] = fl[j][0], fl[j][1], fa[j][2]
            elif jt.kind == "revolute":
                tau[jt.idx_v] = ca.dot(G[f"a{j}"], fa[j])
            else:
                tau[jt.idx_v] = ca.dot(G[f"a{j}"], fl[j])
            if jt.parent != 0:
                R, p = self._local(ca, kin, j)
                f_p = ca.mtimes(R, fl[j])
                fl[jt.parent] = fl[jt.parent] + f_p
                fa[jt.parent] = fa[jt.parent] + ca.mtimes(R, fa[j]) + ca.cross(p, f_p)
        return tau

    @staticmethod
    def _motion_columns(ca: Any, jt: _Joint, axis: Any) -> list[tuple[int, Any, Any]]:
        """A joint's motion subspace: ``(velocity index, linear, angular)`` per degree of freedom."""
        zero = ca.SX.zeros(3, 1)
        if jt.kind == "planar":
            return [(jt.idx_v, ca.DM([1.0, 0.0, 0.0]), zero), (jt.idx_v + 1, ca.DM([0.0, 1.0, 0.0]), zero),
                    (jt.idx_v + 2, zero, ca.DM([0.0, 0.0, 1.0]))]
        if jt.kind == "revolute":
            return [(jt.idx_v, zero, axis)]
        return [(jt.idx_v, axis, zero)]

    def _crba(self, ca: Any, G: dict[str, Any], kin: dict[str, list], params: Any) -> Any:
        """The joint-space mass matrix ``M`` by the composite-rigid-body algorithm (Pinocchio's ``crba``).

        Composite inertias as (mass, first moment ``h = m c``, inertia about the joint origin), carried
        to the parent with ``I' = R I R^T - m [p][p] - [p][Rh] - [Rh][p]``; a unit motion's momentum
        ``(m v + w x h, I w + h x v)`` carried up the tree gives a column of ``M`` at each ancestor."""
        n, nv = len(self.joints), self.nv

        def skew(u: Any) -> Any:
            K = ca.SX.zeros(3, 3)
            K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -u[2], u[1], u[2], -u[0], -u[1], u[0]
            return K

        mass: list[Any] = [None] * (n + 1)
        first: list[Any] = [None] * (n + 1)
        inertia: list[Any] = [None] * (n + 1)
        for j in range(1, n + 1):
            k = PARAMETERS_PER_BODY * (j - 1)
            m, c, i = params[k], params[k + 1 : k + 4], params[k + 4 : k + 10]
            Ic = ca.vertcat(ca.horzcat(i[0], i[1], i[3]), ca.horzcat(i[1], i[2], i[4]), ca.horzcat(i[3], i[4], i[5]))
            C = skew(c)
            mass[j], first[j], inertia[j] = m, m * c, Ic - m * ca.mtimes(C, C)
        for j in range(n, 0, -1):  # composites, leaves first
            parent = self.joints[j - 1].parent
            if parent == 0:
                continue
            R, p = self._local(ca, kin, j)
            h = ca.mtimes(R, first[j])
            Pk, Hk = skew(p), skew(h)
            mass[parent] = mass[parent] + mass[j]
            first[parent] = first[parent] + h + mass[j] * p
            inertia[parent] = (inertia[parent] + ca.mtimes(R, ca.mtimes(inertia[j], R.T))
                               - mass[j] * ca.mtimes(Pk, Pk) - ca.mtimes(Pk, Hk) - ca.mtimes(Hk, Pk))
        M = ca.SX.zeros(nv, nv)
        for j in range(1, n + 1):
            jt = self.joints[j - 1]
            for col, lin, ang in self._motion_columns(ca, jt, G.get(f"a{j}")):
                f_lin = mass[j] * lin + ca.cross(ang, first[j])
                f_ang = ca.mtimes(inertia[j], ang) + ca.cross(first[j], lin)
                node = j
                while node != 0:
                    for row, s_lin, s_ang in self._motion_columns(ca, self.joints[node - 1], G.get(f"a{node}")):
                        if node == j and row > col:
                            continue
                        value = ca.dot(s_lin, f_lin) + ca.dot(s_ang, f_ang)
                        M[row, col] = value
                        M[col, row] = value
                    parent = self.joints[node - 1].parent
                    if parent == 0:
                        break
                    R, p = self._local(ca, kin, node)
                    f_lin = ca.mtimes(R, f_lin)
                    f_ang = ca.mtimes(R, f_ang) + ca.cross(p, f_lin)
                    node = parent
        return M

    @staticmethod
    def _local(ca: Any, kin: dict[str, list], j: int) -> tuple[Any, Any]:
        """The placement of joint ``j`` in its parent's frame."""
        return kin["lR"][j], kin["lp"][j]

    @staticmethod
    def _point(ca: Any, kin: dict[str, list], frame: _Frame, p: Any) -> tuple[Any, Any, Any]:
        """World position, world velocity and world classical acceleration of a frame's origin ``p``
        (in its joint's frame)."""
        j = frame.joint
        R = kin["oR"][j]
        v_local = kin["vl"][j] + ca.cross(kin["va"][j], p)
        a_local = kin["al"][j] + ca.cross(kin["aa"][j], p) + ca.cross(kin["va"][j], v_local)
        return kin["op"][j] + ca.mtimes(R, p), ca.mtimes(R, v_local), ca.mtimes(R, a_local)

    # ------------------------------------------------------------------ the terms
    def terms(self, ca: Any, coords: Any, zeta: Any, params: Any, geometry: Any) -> dict[str, Any]:
        """``P, xi, D, y, Phi, Phidot_zeta`` and the potential energy as expressions.

        Args:
            ca: The ``casadi`` module.
            coords: ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]`` (SX, ``n_coordinates``).
            zeta: The reduced velocity (SX, ``nzeta``).
            params: Inertial parameters (SX, :func:`inertial_parameters`' order).
            geometry: Geometry inputs (SX, :attr:`geometry`'s size).
        """
        G = self._unpack(ca, geometry)
        nv, nz, k = self.nv, self.nzeta, self.n_end
        r, c_, ax, ay, p0_height = (G["lengths"][i] for i in range(5))
        S = G["S"]
        phi = coords[2]
        c, s = ca.cos(phi), ca.sin(phi)
        q_root = (coords[0] - (c * ax - s * ay), coords[1] - (s * ax + c * ay), c, s)
        angles: list[Any] = [0.0] * nv
        for kk in range(nz):
            angles[self.idx_v[kk]] = self.signs[kk] * coords[3 + kk]
        v_expr = ca.mtimes(S, zeta)
        v = [v_expr[i] for i in range(nv)]
        kin = self._forward(ca, G, q_root, angles, v)
        xi = -ca.mtimes(S.T, ca.vertcat(*self._rnea_tau(ca, G, kin, params)))
        P = ca.mtimes(S.T, ca.mtimes(self._crba(ca, G, kin, params), S))

        _, p0_vel, _ = self._point(ca, kin, self.frame_p0, G["f_p0"])
        ref_pos, ref_vel, ref_acc = self._point(ca, kin, self.frame_ref, G["f_ref"])
        end_pos, end_vel, _ = self._point(ca, kin, self.frame_end, G["f_end"])
        D = ca.horzcat(ca.jacobian(p0_vel[:2], zeta).T, ca.jacobian(end_vel[:k], zeta).T)
        J_ref = ca.jacobian(ref_vel[:2], zeta)
        J_end = ca.jacobian(end_vel[:k], zeta)
        # the end point's drift under the arm's motion alone (platform and wheels at rest)
        v_arm: list[Any] = [0.0] * nv
        for kk in range(2, nz):
            v_arm[self.idx_v[kk]] = v[self.idx_v[kk]]
        kin_arm = self._forward(ca, G, q_root, angles, v_arm, placements=kin)
        _, _, arm_acc = self._point(ca, kin_arm, self.frame_end, G["f_end"])

        p0x = q_root[0] + c * ax - s * ay
        p0y = q_root[1] + s * ax + c * ay
        dx, dy = end_pos[0] - p0x, end_pos[1] - p0y
        m = self.n_outputs
        y = [ref_pos[0], ref_pos[1], c * dx + s * dy, c * dy - s * dx]
        drift = [ref_acc[0], ref_acc[1], c * arm_acc[0] + s * arm_acc[1], c * arm_acc[1] - s * arm_acc[0]]
        Phi = ca.SX.zeros(m, nz)
        Phi[0:2, 0:2] = J_ref[:, 0:2]
        Phi[2, 2:] = c * J_end[0, 2:] + s * J_end[1, 2:]
        Phi[3, 2:] = c * J_end[1, 2:] - s * J_end[0, 2:]
        if k == 3:
            y.append(end_pos[2] - p0_height)
            drift.append(arm_acc[2])
            Phi[4, 2:] = J_end[2, 2:]
        potential = 0.0
        for j in range(1, len(self.joints) + 1):
            kk = PARAMETERS_PER_BODY * (j - 1)
            com = kin["op"][j] + ca.mtimes(kin["oR"][j], params[kk + 1 : kk + 4])
            potential = potential - params[kk] * ca.dot(G["gravity"], com)
        return {"P": P, "xi": xi, "D": D, "y": ca.vertcat(*y), "Phi": Phi, "Phidot_zeta": ca.vertcat(*drift),
                "potential": potential, "r": r, "c": c_, "p0_height": p0_height}


def _rodrigues(ca: Any, axis: Any, angle: Any) -> Any:
    """``exp(angle [axis]_x)`` for a unit ``axis`` (3 x 1 ``SX``)."""
    x, y, z = axis[0], axis[1], axis[2]
    K = ca.SX.zeros(3, 3)
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -z, y, z, -x, -y, x
    return ca.SX.eye(3) + ca.sin(angle) * K + (1.0 - ca.cos(angle)) * ca.mtimes(K, K)
