"""The compiled backend: the closed loop of one robot as generated C, built and cached on first use.

The rigid-body terms (:mod:`mm_pin.symbolic`), the decoupling law (the same
:func:`mm_pin.control.outer_loop` the Pinocchio path runs, here on CasADi symbols), the torque of
eqs. (11) and (13), a torque limit's clipping and the plant's forward dynamics become one CasADi
expression graph per robot structure; CasADi writes it as C, ``gcc`` compiles it with a small
CPython wrapper into an extension module, and the module is cached on disk, named by a hash of
its source (so a payload, scaled inertias or another robot of the same structure reuse it: the
inertial parameters are inputs). Why this design and what it gains: ``docs/speed.md``.

The Pinocchio path stays the reference. :func:`kernel_for` returns a kernel only after comparing
its terms with Pinocchio's at random states (relative :data:`TERMS_TOLERANCE`); a robot or
feature the kernel does not cover gets ``None`` and a reason (:func:`why_not`). Without CasADi,
a C compiler or a writable cache folder the reference path runs, silently.

Environment: ``MM_PIN_KERNEL_CACHE`` (the cache folder; default
``$XDG_CACHE_HOME/mm_pin/kernels``, else ``~/.cache/mm_pin/kernels``), ``MM_PIN_BACKEND``
(what ``backend="auto"`` means: ``reference`` turns the kernel off everywhere, ``fast`` makes
every run that it cannot cover an error), ``CC`` (the compiler, default ``gcc``).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.machinery
import importlib.util
import logging
import math
import os
import shutil
import subprocess
import sysconfig
import tempfile
import weakref
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .errors import InputError
from .terms import Outputs, ReducedDynamics
from .workspace import Workspace, configuration

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = ["Kernel", "ClosedLoop", "KernelWorkspace", "closed_loop", "workspaces", "kernel_for", "why_not",
           "available", "cache_folder", "BACKENDS", "TERMS_TOLERANCE", "KERNEL_VERSION"]

_log = logging.getLogger("mm_pin")

#: The values of ``backend=`` (``simulate``, the command line, sweeps): ``auto`` takes the compiled
#: kernel where it is available and covers the case, ``reference`` the Pinocchio path, ``fast``
#: the kernel or an error saying why not.
BACKENDS = ("auto", "fast", "reference")
#: Largest relative difference (to the largest entry of each term) between a kernel's terms and
#: Pinocchio's at the random states checked before the kernel is used.
TERMS_TOLERANCE = 1e-12
#: Changes whenever the generated code's layout changes, so that old cached modules are not loaded.
KERNEL_VERSION = 13
#: Random states compared with the Pinocchio path before a kernel is used.
CHECK_STATES = 8
#: The longest a compilation may take [s] before it is given up (and the reference path used).
COMPILE_TIMEOUT = 600.0

_MODULES: dict[str, Any] = {}  # loaded extension modules by hash
#: Per robot object: its kernel (or None), why it has none, and whether that reason is the environment's.
_KERNELS: weakref.WeakKeyDictionary[Any, tuple[Kernel | None, str | None, bool]] = weakref.WeakKeyDictionary()
_SAID: set[str] = set()


def cache_folder() -> Path:
    """Where compiled kernels are kept (``MM_PIN_KERNEL_CACHE``, else the user's cache folder)."""
    given = os.environ.get("MM_PIN_KERNEL_CACHE")
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mm_pin" / "kernels"


def available() -> str | None:
    """``None`` if kernels can be built here, else why not (no CasADi, no compiler, no headers)."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return "CasADi is not installed (pip install 'mm_pin[fast]')"
    if shutil.which(_compiler()) is None:
        return f"no C compiler ({_compiler()!r} is not on PATH; set CC)"
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").exists():
        return "Python's C headers (Python.h) are not installed"
    return None


def _compiler() -> str:
    return os.environ.get("CC") or "gcc"


def why_not(robot: MobileManipulator) -> str | None:
    """Why ``robot`` has no kernel (after :func:`kernel_for` tried), or ``None``."""
    return _KERNELS[robot][1] if robot in _KERNELS else None


def _quiet(robot: MobileManipulator) -> bool:
    """``robot`` has no kernel for a reason of the environment (nothing to report)."""
    return _KERNELS[robot][2] if robot in _KERNELS else False


def kernel_for(robot: MobileManipulator) -> Kernel | None:
    """The checked kernel of ``robot``, built (or loaded from the cache) on first use; ``None``
    when there is none (:func:`why_not` says why). Cached per robot object."""
    if robot in _KERNELS:
        return _KERNELS[robot][0]
    kernel: Kernel | None = None
    quiet = False
    reason = available()
    if reason is None:
        from .symbolic import unsupported

        reason = unsupported(robot)
    if reason is None:
        try:
            kernel = Kernel(robot)
            reason = kernel.check()
        except _BuildError as exc:
            reason, quiet = str(exc), exc.quiet
        if reason is not None:
            kernel = None
    _KERNELS[robot] = (kernel, reason, quiet)
    return kernel


def say_once(reason: str) -> None:
    """Log why the reference path runs, once per reason and process."""
    if reason not in _SAID:
        _SAID.add(reason)
        _log.warning("the compiled backend is not used: %s; the Pinocchio path runs", reason)


class _BuildError(RuntimeError):
    """A kernel could not be built or loaded; ``quiet`` for what the environment lacks (a writable
    cache folder), which falls back silently, not for a build that failed."""

    def __init__(self, message: str, quiet: bool = False) -> None:
        super().__init__(message)
        self.quiet = quiet


class _Spec(NamedTuple):
    """One generated function: its name, the sizes of its arrays and of CasADi's work arrays."""

    key: str
    sizes_in: list[int]
    sizes_out: list[int]
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int


class Kernel:
    """The compiled closed loop of one robot: its terms, the law and the plant, in C.

    :meth:`terms` gives the reduced model and outputs at a state; :class:`ClosedLoop` runs a case on
    the module's functions (each takes and fills contiguous float64 arrays, their sizes in
    :attr:`sizes`): ``terms``, ``rhs`` (the closed loop's rate at ``x = [coords, zeta, E]``, ``E`` the
    energy delivered), ``sample`` (the controller's outputs and the plant's energies at a state),
    ``law``, ``plant``, ``obs``, ``cond``, and the loops ``continuous``, ``sampled`` and ``record``.

    Args:
        robot: The robot; only its structure enters the code, its inertias are inputs.
    """

    def __init__(self, robot: MobileManipulator) -> None:
        import casadi

        from .symbolic import SymbolicTerms, inertial_parameters

        self.robot = robot
        self.symbolic = SymbolicTerms(robot)
        self.params = inertial_parameters(robot.model)
        self.geometry = self.symbolic.geometry
        self.n_params, self.n_geometry = len(self.params), len(self.geometry)
        nc, nz, m, nd = robot.n_coordinates, robot.nzeta, robot.n_outputs, robot.n_disturbance
        self.n_settings = 2 * m + 3 * robot.n_arm + 3 + nz
        ng, npar, nx, nref = self.n_geometry, self.n_params, nc + nz + 1, 3 * robot.n_end
        self.sizes = {
            "terms": ([nc, nz, npar, ng], [nz * nz, nz, nz * nd, m, m * nz, m, 1]),
            "rhs": ([nx, nref, nd, nd, self.n_settings, npar, npar, ng], [nx]),
            "sample": ([nx, nref, nd, self.n_settings, npar, npar, ng], [nz, nz, m, m, m, m, m, m * nz, 2, 1]),
            "cond": ([nx, ng], [1]),
            "plant": ([nx, nz, nd, npar, ng], [nx]),
            "law": ([nx, nref, nd, nz, self.n_settings, npar, ng], [nz, 1]),
            "obs": ([nx, npar, ng], [nz, nz]),
            "rhs_obs": ([nx + nz, nref, nd, nd, self.n_settings, npar, npar, ng, 2 * nz], [nx + nz]),
        }
        key = f"mm_pin kernel {KERNEL_VERSION}|casadi {getattr(casadi, '__version__', '?')}|{self.symbolic.structure}"
        self.name = f"mmk_{hashlib.sha256(key.encode()).hexdigest()[:20]}"
        self.module = _load(self.name, self._generate)
        self._t_out = [np.empty(n) for n in self.sizes["terms"][1]]

    # ------------------------------------------------------------------ generation
    def _generate(self) -> tuple[str, list[_Spec]]:
        import casadi as ca

        from .control import outer_loop, symbolic_ops

        robot = self.robot
        sym = self.symbolic
        nc, nz, m, nd, k, n = (robot.n_coordinates, robot.nzeta, robot.n_outputs, robot.n_disturbance,
                               robot.n_end, robot.n_arm)
        SX = ca.SX
        coords, zeta, params = SX.sym("coords", nc), SX.sym("zeta", nz), SX.sym("params", self.n_params)
        geometry = SX.sym("geometry", self.n_geometry)
        T = sym.terms(ca, coords, zeta, params, geometry)
        f_terms = ca.Function("mmk_terms", [coords, zeta, params, geometry],
                              _dense(ca, [ca.vec(T["P"]), T["xi"], ca.vec(T["D"]), T["y"], ca.vec(T["Phi"]),
                                          T["Phidot_zeta"], T["potential"]]))

        x, ref = SX.sym("x", nc + nz + 1), SX.sym("ref", 3 * k)
        w_meas, w_true = SX.sym("w_measured", nd), SX.sym("w_true", nd)
        settings = SX.sym("settings", self.n_settings)
        p_model, p_plant = SX.sym("params_model", self.n_params), SX.sym("params_plant", self.n_params)
        xc, xz = x[:nc], x[nc : nc + nz]
        Tm = sym.terms(ca, xc, xz, p_model, geometry)
        Tp = sym.terms(ca, xc, xz, p_plant, geometry)
        r, c_ = Tm["r"], Tm["c"]
        kp, kv = settings[:m], settings[m : 2 * m]
        post_kp, post_kv, posture = settings[2 * m : 2 * m + n], settings[2 * m + n : 2 * m + 2 * n], \
            settings[2 * m + 2 * n : 2 * m + 3 * n]
        compensate, paper_D, use_estimate = (settings[2 * m + 3 * n], settings[2 * m + 3 * n + 1],
                                             settings[2 * m + 3 * n + 2])
        limit = settings[2 * m + 3 * n + 3 :]

        CASADI_OPS = symbolic_ops(ca)
        Phi = Tm["Phi"]
        rows = [[Phi[i, j] for j in range(nz)] for i in range(m)]
        a0, a1, yd, e, ed, v = outer_loop(
            CASADI_OPS, rows, [Tm["y"][i] for i in range(m)], [Tm["Phidot_zeta"][i] for i in range(m)],
            [xz[i] for i in range(nz)], [xc[0], xc[1], xc[2]],
            [[ref[i] for i in range(k)], [ref[k + i] for i in range(k)], [ref[2 * k + i] for i in range(k)]],
            [kp[i] for i in range(m)], [kv[i] for i in range(m)], r, c_, Tm["p0_height"])
        v_vec = ca.vertcat(*v)
        target = v_vec - Tm["Phidot_zeta"]
        redundant = n > m - 2
        if not redundant:
            if k == 2 and n == 2:  # the paper's arm: the same 2 x 2 formula as the Pinocchio path
                a2, a3 = CASADI_OPS.solve2(Phi[2, 2], Phi[2, 3], Phi[3, 2], Phi[3, 3], target[2], target[3])
                acc = ca.vertcat(a0, a1, a2, a3)
            else:
                acc = ca.vertcat(a0, a1, ca.solve(Phi[2:, 2:], target[2:]))
        else:
            u_post = ca.vertcat(0, 0, post_kp * (posture - xc[5:]) - post_kv * xz[2:])
            Pinv_PhiT = _cholesky_solve(ca, Tm["P"], Phi.T)
            acc = u_post + ca.mtimes(Pinv_PhiT, _cholesky_solve(ca, ca.mtimes(Phi, Pinv_PhiT),
                                                                target - ca.mtimes(Phi, u_post)))
        D = Tm["D"]
        D_paper = SX.zeros(nz, nd)
        D_paper[:2, :2] = D[:2, :2]
        D_paper[2:, 2:] = D[2:, 2:]
        D_law = D - paper_D * (D - D_paper)
        force = ca.mtimes(Tm["P"], acc) - Tm["xi"] - compensate * ca.mtimes(D_law, w_meas)
        tau = force if robot.Q_is_identity else ca.mtimes(ca.DM(np.linalg.inv(robot.Q)), force)
        # with an observer, its residual r in place of D w (a sampled controller's: the C loop computes r)
        estimate = SX.sym("estimate", nz)
        force_r = (ca.mtimes(Tm["P"], acc) - Tm["xi"]
                   - compensate * ((1.0 - use_estimate) * ca.mtimes(D_law, w_meas) + use_estimate * estimate))
        tau_r = force_r if robot.Q_is_identity else ca.mtimes(ca.DM(np.linalg.inv(robot.Q)), force_r)
        applied = ca.if_else(tau > limit, limit, ca.if_else(tau < -limit, -limit, tau))

        generalised = ca.mtimes(ca.DM(robot.Q), applied) + ca.mtimes(Tp["D"], w_true)
        zeta_dot = _cholesky_solve(ca, Tp["P"], Tp["xi"] + generalised)
        phi = xc[2]
        forward = 0.5 * r * (xz[0] + xz[1])
        dx = ca.vertcat(forward * ca.cos(phi), forward * ca.sin(phi), c_ * (xz[0] - xz[1]), xz, zeta_dot,
                        ca.dot(xz, generalised))
        f_rhs = ca.Function("mmk_rhs", [x, ref, w_meas, w_true, settings, p_model, p_plant, geometry],
                            _dense(ca, [dx]))
        kinetic = 0.5 * ca.dot(xz, ca.mtimes(Tp["P"], xz))
        f_sample = ca.Function("mmk_sample", [x, ref, w_meas, settings, p_model, p_plant, geometry],
                               _dense(ca, [tau, acc, Tm["y"], ca.vertcat(*yd), ca.vertcat(*e), ca.vertcat(*ed),
                                           v_vec, ca.vec(Phi), ca.vertcat(kinetic, Tp["potential"]),
                                           _condition_number(ca, Phi, k, n)]))
        f_cond = ca.Function("mmk_cond", [x, geometry], _dense(ca, [_condition_number(ca, Phi, k, n)]))
        f_law = ca.Function("mmk_law", [x, ref, w_meas, estimate, settings, p_model, geometry],
                            _dense(ca, [tau_r, _condition_number(ca, Phi, k, n)]))
        # the momentum observer's terms at a measured state: p = P zeta and Pdot zeta + xi (observer.py),
        # Pdot zeta as the derivative of P zeta along the coordinates' rates
        rates = ca.vertcat(0.5 * r * (xz[0] + xz[1]) * ca.cos(xc[2]), 0.5 * r * (xz[0] + xz[1]) * ca.sin(xc[2]),
                           c_ * (xz[0] - xz[1]), xz)
        momentum = ca.mtimes(Tm["P"], xz)
        f_obs = ca.Function("mmk_obs", [x, p_model, geometry],
                            _dense(ca, [momentum, ca.jtimes(momentum, xc, rates) + Tm["xi"]]))
        # the plant alone under a held torque (sampled control): P zeta_dot = xi + Q tau + D w
        held = SX.sym("tau", nz)
        pushed = ca.mtimes(ca.DM(robot.Q), held) + ca.mtimes(Tp["D"], w_true)
        plant_dx = ca.vertcat(forward * ca.cos(phi), forward * ca.sin(phi), c_ * (xz[0] - xz[1]), xz,
                              _cholesky_solve(ca, Tp["P"], Tp["xi"] + pushed), ca.dot(xz, pushed))
        f_plant = ca.Function("mmk_plant", [x, held, w_true, p_plant, geometry], _dense(ca, [plant_dx]))
        # the continuous observer (observer.py): its integral I in the state, r = K (P zeta - p0 - I) in the law
        x_obs, observer = SX.sym("x_observed", nc + nz + 1 + nz), SX.sym("observer", 2 * nz)
        xb, integral = x_obs[: nc + nz + 1], x_obs[nc + nz + 1 :]
        momentum_b, known_b = f_obs(xb, p_model, geometry)
        r_est = observer[:nz] * (momentum_b - observer[nz:] - integral)
        tau_b = f_law(xb, ref, w_meas, r_est, settings, p_model, geometry)[0]
        applied_b = ca.if_else(tau_b > limit, limit, ca.if_else(tau_b < -limit, -limit, tau_b))
        dx_obs = ca.vertcat(f_plant(xb, applied_b, w_true, p_plant, geometry),
                            known_b + ca.mtimes(ca.DM(robot.Q), applied_b) + r_est)
        f_rhs_obs = ca.Function("mmk_rhs_obs", [x_obs, ref, w_meas, w_true, settings, p_model, p_plant, geometry,
                                                observer], _dense(ca, [dx_obs]))
        folder = Path(tempfile.mkdtemp(prefix="mmk_gen_"))
        try:
            cg = ca.CodeGenerator("kernel.c", {"with_header": False, "casadi_int": "long long int"})
            for f in (f_terms, f_rhs, f_sample, f_cond, f_plant, f_law, f_obs, f_rhs_obs):
                cg.add(f)
            cg.generate(str(folder) + os.sep)
            body = (folder / "kernel.c").read_text()
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        functions = []
        for key, f in (("terms", f_terms), ("rhs", f_rhs), ("sample", f_sample), ("cond", f_cond),
                       ("plant", f_plant), ("law", f_law), ("obs", f_obs), ("rhs_obs", f_rhs_obs)):
            sizes_in, sizes_out = self.sizes[key]
            assert [f.nnz_in(i) for i in range(f.n_in())] == sizes_in, key
            assert [f.nnz_out(i) for i in range(f.n_out())] == sizes_out, key
            functions.append(_Spec(key, sizes_in, sizes_out, int(f.sz_arg()), int(f.sz_res()), int(f.sz_iw()),
                                   int(f.sz_w())))
        header = f"/* mm_pin kernel, layout {KERNEL_VERSION}, robot structure of {nc} coordinates */\n"
        return header + body + _stepper(functions), functions

    # ------------------------------------------------------------------ evaluation
    def terms(self, coords: np.ndarray, zeta: np.ndarray, params: np.ndarray | None = None
              ) -> tuple[ReducedDynamics, Outputs, float]:
        """``(ReducedDynamics, Outputs, potential energy)`` at ``(coords, zeta)`` (unchecked)."""
        robot, out = self.robot, self._t_out
        nz, m, nd = robot.nzeta, robot.n_outputs, robot.n_disturbance
        self.module.terms(np.ascontiguousarray(coords, dtype=float), np.ascontiguousarray(zeta, dtype=float),
                          self.params if params is None else params, self.geometry, *out)
        P, xi, D, y, Phi, drift, potential = (a.copy() for a in out)
        return (ReducedDynamics(P.reshape(nz, nz, order="F"), xi, robot.Q, D.reshape(nz, nd, order="F")),
                Outputs(y, Phi.reshape(m, nz, order="F"), drift), float(potential[0]))

    def settings(self, controller: Any, limits: np.ndarray | None) -> np.ndarray:
        """The ``settings`` input of a :class:`~mm_pin.control.DecouplingController`: gains, posture,
        ``compensate``, ``paper_D``, whether an observer's residual replaces ``D w``, and the torque
        limits (infinite for none)."""
        nz = self.robot.nzeta
        lim = np.full(nz, math.inf) if limits is None else np.asarray(limits, dtype=float)
        observer = float(getattr(controller, "disturbance_estimate", None) is not None)
        return np.concatenate((controller.kp, controller.kv, controller.posture_kp, controller.posture_kv,
                               controller.posture, [float(controller.compensate), float(controller.paper_D), observer],
                               lim))

    # ------------------------------------------------------------------ the check
    def check(self, states: int = CHECK_STATES, seed: int = 0) -> str | None:
        """Compare the terms with Pinocchio's at random states; ``None`` if every one agrees within
        :data:`TERMS_TOLERANCE` (relative to its largest entry), else what differs and where."""
        robot = self.robot
        work = Workspace(robot)
        rng = np.random.default_rng(seed)
        for _ in range(states):
            coords = np.asarray(robot.home, dtype=float) + rng.uniform(-1.0, 1.0, robot.n_coordinates)
            zeta = rng.uniform(-2.0, 2.0, robot.nzeta)
            q = robot.configuration_from_coordinates(coords)
            rd, out = work.evaluate(q, zeta)
            rd_k, out_k, potential = self.terms(coords, zeta)
            pairs = {"P": (rd.P, rd_k.P), "xi": (rd.xi, rd_k.xi), "D": (rd.D, rd_k.D), "y": (out.y, out_k.y),
                     "Phi": (out.Phi, out_k.Phi), "Phidot_zeta": (out.Phidot_zeta, out_k.Phidot_zeta),
                     "potential": (np.array([work.potential_energy(q)]), np.array([potential]))}
            for name, (ref, got) in pairs.items():
                scale = max(float(np.max(np.abs(ref))), 1e-300)
                err = float(np.max(np.abs(got - ref))) / scale
                if not err <= TERMS_TOLERANCE:
                    return (f"its {name} differs from Pinocchio's by {err:.2g} (relative) at coordinates "
                            f"{np.round(coords, 6).tolist()}, more than {TERMS_TOLERANCE:g}")
        return None


def _condition_number(ca: Any, Phi: Any, k: int, n: int) -> Any:
    """The condition number of the block-diagonal ``Phi``, by the closed forms of
    :func:`mm_pin.control.condition_number_block_diagonal` (checked against it by the tests)."""

    def singular_values(a: Any, b: Any, c: Any, d: Any) -> tuple[Any, Any]:
        f = a * a + b * b + c * c + d * d
        det = a * d - b * c
        root = ca.sqrt(ca.fmax(f * f - 4.0 * det * det, 0.0))
        return ca.sqrt(0.5 * (f + root)), ca.sqrt(ca.fmax(0.5 * (f - root), 0.0))

    smax, smin = singular_values(Phi[0, 0], Phi[0, 1], Phi[1, 0], Phi[1, 1])
    if k == 2 and n == 2:
        smax2, smin2 = singular_values(Phi[2, 2], Phi[2, 3], Phi[3, 2], Phi[3, 3])
        return ca.fmax(smax, smax2) / ca.fmin(smin, smin2)
    arm = Phi[2 : 2 + k, 2:]
    gram = ca.mtimes(arm, arm.T)
    if k == 2:
        mean = 0.5 * (gram[0, 0] + gram[1, 1])
        half = ca.hypot(0.5 * (gram[0, 0] - gram[1, 1]), gram[0, 1])
        lo, hi = mean - half, mean + half
    else:
        a00, a01, a02, a11, a12, a22 = gram[0, 0], gram[0, 1], gram[0, 2], gram[1, 1], gram[1, 2], gram[2, 2]
        p1 = a01 * a01 + a02 * a02 + a12 * a12
        tr = (a00 + a11 + a22) / 3.0
        b00, b11, b22 = a00 - tr, a11 - tr, a22 - tr
        p = ca.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0)
        det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)
        r = ca.fmax(-1.0, ca.fmin(1.0, det / (2.0 * p**3)))
        angle = ca.acos(r) / 3.0
        diagonal = p1 == 0.0
        hi = ca.if_else(diagonal, ca.fmax(a00, ca.fmax(a11, a22)), tr + 2.0 * p * ca.cos(angle))
        lo = ca.if_else(diagonal, ca.fmin(a00, ca.fmin(a11, a22)), tr + 2.0 * p * ca.cos(angle + 2.0 * math.pi / 3.0))
    top = ca.fmax(smax, ca.sqrt(ca.fmax(hi, 0.0)))
    bottom = ca.fmin(smin, ca.sqrt(ca.fmax(lo, 0.0)))
    return top / bottom


def _dense(ca: Any, outputs: list[Any]) -> list[Any]:
    """Every output as a dense column: the wrapper's arrays hold every entry, structural zeros too."""
    return [ca.densify(ca.vec(ca.SX(o))) for o in outputs]


def _cholesky_solve(ca: Any, A: Any, B: Any) -> Any:
    """``A^-1 B`` for a symmetric positive definite ``A`` (Cholesky, on symbols)."""
    n = A.shape[0]
    L: list[list[Any]] = [[None] * n for _ in range(n)]
    for j in range(n):
        s = A[j, j]
        for p in range(j):
            s = s - L[j][p] * L[j][p]
        L[j][j] = ca.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for p in range(j):
                s = s - L[i][p] * L[j][p]
            L[i][j] = s / L[j][j]
    cols = []
    for c in range(B.shape[1]):
        z: list[Any] = [None] * n
        for i in range(n):
            s = B[i, c]
            for p in range(i):
                s = s - L[i][p] * z[p]
            z[i] = s / L[i][i]
        xs: list[Any] = [None] * n
        for i in reversed(range(n)):
            s = z[i]
            for p in range(i + 1, n):
                s = s - L[p][i] * xs[p]
            xs[i] = s / L[i][i]
        cols.append(ca.vertcat(*xs))
    return ca.horzcat(*cols)


# ---------------------------------------------------------------------- building and loading
_SAMPLED = r"""
/* The sampled closed loop, samples k_start .. k_end - 1: the law on the (delayed, noisy) measured state,
   the torque clipped and held, the plant integrated to the next sample by scipy's DOP853 rule started
   with the whole interval (one step wherever its error estimate accepts it), split where the true
   force jumps. */
static PyObject* py_sampled(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
    Py_buffer v[17];
    int ok = 1;
    if (!mmk_views("sampled", args, nargs, 17, (1ULL << 0) | (1ULL << 10) | (1ULL << 12) | (1ULL << 13)
                   | (1ULL << 15) | (1ULL << 16), NULL, v)) return NULL;
    Py_ssize_t n = 0, nb = 0;
    if (ok) {
        n = v[1].len / 8 - 1;
        nb = v[4].len / 8;
        Py_ssize_t expect[17] = {(n + 1) * %(nx)d, n + 1, n * %(nref)d, n * %(nd)d, nb, n * %(nm)d, %(nset)d,
                                 %(npar)d, %(npar)d, %(ng)d, n * %(nz)d, 11, 6, %(nz)d,
                                 2 + %(nz)d + %(nz)d * %(nz)d, 1 + 2 * %(nz)d, n * %(nz)d};
        Py_ssize_t pieces = v[5].len / 8;
        (void) pieces;
        for (int i = 0; i < 17 && ok; i++) {
            if (i == 4) continue;
            if (i == 5) continue;
            if (v[i].len != expect[i] * 8) {
                PyErr_Format(PyExc_ValueError, "sampled: array %%d must be %%zd float64 numbers", i, expect[i]);
                ok = 0;
            }
        }
        if (ok && v[5].len != (nb + 1) * %(nd)d * 8 + n * %(nm)d * 8) {
            PyErr_Format(PyExc_ValueError, "sampled: array 5 must hold the pieces' forces and the noise");
            ok = 0;
        }
    }
    if (ok) {
        double* states = (double*) v[0].buf;
        const double* times = (const double*) v[1].buf;
        const double* refs = (const double*) v[2].buf;
        const double* wm = (const double*) v[3].buf;
        const double* cuts = (const double*) v[4].buf;
        const double* wpieces = (const double*) v[5].buf;
        const double* noise = wpieces + (nb + 1) * %(nd)d;
        const double* settings = (const double*) v[6].buf;
        const double* pm = (const double*) v[7].buf;
        const double* pp = (const double*) v[8].buf;
        const double* geometry = (const double*) v[9].buf;
        double* taus = (double*) v[10].buf;
        const double* ctl = (const double*) v[11].buf;
        double* info = (double*) v[12].buf;
        double* clipped = (double*) v[13].buf;
        /* the discrete momentum observer (observer.py): enabled, dt, K, Q; its state p0 set, p0, I; r per sample */
        const double* ob = (const double*) v[14].buf;
        double* os = (double*) v[15].buf;
        double* rs = (double*) v[16].buf;
        int observe = ob[0] != 0.0;
        double dt_obs = ob[1];
        const double* K_obs = ob + 2;
        const double* Q_obs = ob + 2 + %(nz)d;
        double* p0 = os + 1;
        double* I_obs = os + 1 + %(nz)d;
        static double r_obs[%(nz)d], p_obs[%(nz)d], known[%(nz)d];
        Py_ssize_t k_start = (Py_ssize_t) ctl[0], k_end = (Py_ssize_t) ctl[1], delay = (Py_ssize_t) ctl[2];
        double rtol = ctl[3], atol = ctl[4], max_step = ctl[5], min_step = ctl[6], max_steps = ctl[7];
        double cond_limit = ctl[8], steps = ctl[9], collapsed = ctl[10], nfev = 0.0;
        int tiny = 0;
        const double* limit = settings + %(nset)d - %(nz)d;
        static double xm[%(nx)d], tau[%(nz)d], s_cond[1];
        static double x[%(nx)d], f0[%(nx)d], x_new[%(nx)d], f_new[%(nx)d];
        int status = 0;
        Py_ssize_t k = k_start, piece = 0;
        double t_reached = times[k_start];
        while (piece < nb && cuts[piece] <= times[k_start]) piece++;
        for (; k < k_end && status == 0; k++) {
            Py_ssize_t j = k - delay;
            const double* seen = states + (j > 0 ? j : 0) * %(nx)d;
            for (int i = 0; i < %(nm)d; i++) xm[i] = seen[i] + noise[k * %(nm)d + i];
            xm[%(nm)d] = 0.0;
            if (k == k_start) {  /* the residual in force now: that of the last sample measured */
                for (int i = 0; i < %(nz)d; i++) r_obs[i] = (k > 0 && observe) ? rs[(k - 1) * %(nz)d + i] : 0.0;
            }
            if (observe && j >= 0) {  /* r_j = K (p_j - p_0 - I_j) */
                mmk_arg[0] = xm; mmk_arg[1] = pm; mmk_arg[2] = geometry;
                mmk_res[0] = p_obs; mmk_res[1] = known;
                if (mmk_obs(mmk_arg, mmk_res, mmk_iw, mmk_w, 0) != 0) { status = 2; break; }
                if (os[0] == 0.0) { for (int i = 0; i < %(nz)d; i++) p0[i] = p_obs[i]; os[0] = 1.0; }
                for (int i = 0; i < %(nz)d; i++) r_obs[i] = K_obs[i] * (p_obs[i] - p0[i] - I_obs[i]);
            }
            mmk_arg[0] = xm; mmk_arg[1] = refs + k * %(nref)d; mmk_arg[2] = wm + k * %(nd)d; mmk_arg[3] = r_obs;
            mmk_arg[4] = settings; mmk_arg[5] = pm; mmk_arg[6] = geometry;
            mmk_res[0] = tau; mmk_res[1] = s_cond;
            if (mmk_law(mmk_arg, mmk_res, mmk_iw, mmk_w, 0) != 0) { status = 2; break; }
            info[5] = s_cond[0];
            if (!(s_cond[0] <= cond_limit)) { status = 1; break; }
            for (int i = 0; i < %(nz)d; i++) {
                double a = tau[i];
                if (a > limit[i]) { a = limit[i]; clipped[i] += 1.0; }
                else if (a < -limit[i]) { a = -limit[i]; clipped[i] += 1.0; }
                tau[i] = a;
                taus[k * %(nz)d + i] = a;
            }
            if (observe && j >= 0) {  /* I_{j+1} = I_j + dt (Pdot zeta + xi + Q tau_j + r_j) */
                for (int i = 0; i < %(nz)d; i++) {
                    double q_tau = 0.0;
                    for (int c = 0; c < %(nz)d; c++) q_tau += Q_obs[i * %(nz)d + c] * taus[j * %(nz)d + c];
                    I_obs[i] = I_obs[i] + dt_obs * (known[i] + q_tau + r_obs[i]);
                }
            }
            for (int i = 0; i < %(nz)d && observe; i++) rs[k * %(nz)d + i] = r_obs[i];
            for (int i = 0; i < %(nx)d; i++) x[i] = states[k * %(nx)d + i];
            double t = times[k], t_next = times[k + 1];
            while (t < t_next && status == 0) {
                while (piece < nb && cuts[piece] <= t) piece++;
                double hi = (piece < nb && cuts[piece] < t_next) ? cuts[piece] : t_next;
                const double* w = wpieces + piece * %(nd)d;
                mmk_arg[0] = x; mmk_arg[1] = tau; mmk_arg[2] = w; mmk_arg[3] = pp; mmk_arg[4] = geometry;
                mmk_res[0] = f0;
                if (mmk_plant(mmk_arg, mmk_res, mmk_iw, mmk_w, 0) != 0) { status = 2; break; }
                nfev += 1.0;
                /* scipy's DOP853 from t to hi, started with the whole interval: its step-size rule */
                double h_abs = hi - t;
                while (t < hi && status == 0) {
                    if (h_abs > max_step) h_abs = max_step;
                    double spacing = 10.0 * fabs(nextafter(t, INFINITY) - t);
                    int accepted = 0, rejected = 0;
                    while (!accepted) {
                        if (h_abs < spacing) { status = 5; break; }
                        double h = h_abs, t_new = t + h;
                        if (t_new > hi) t_new = hi;
                        h = t_new - t;
                        h_abs = fabs(h);
                        int failed = 0;
                        double err = mmk_dop853_step(x, h, tau, w, pp, geometry, rtol, atol, x_new, f0, f_new, &failed);
                        nfev += 12.0;
                        double sum = 0.0;
                        for (int i = 0; i < %(nx)d; i++) sum += x_new[i] + f_new[i];
                        if (failed || !isfinite(sum) || !isfinite(err)) { status = 2; break; }
                        if (err < 1.0) {
                            double factor = err == 0.0 ? 10.0 : fmin(10.0, 0.9 * pow(err, -1.0 / 8.0));
                            if (rejected) factor = fmin(1.0, factor);
                            h_abs *= factor;
                            accepted = 1;
                            steps += 1.0;
                            tiny = (t_new - t < min_step) ? tiny + 1 : 0;
                            t = t_new;
                            for (int i = 0; i < %(nx)d; i++) { x[i] = x_new[i]; f0[i] = f_new[i]; }
                        } else {
                            h_abs *= fmax(0.2, 0.9 * pow(err, -1.0 / 8.0));
                            rejected = 1;
                        }
                    }
                    if (status == 0 && steps > max_steps) status = 4;
                    if (status == 0 && tiny > collapsed) status = 3;
                }
                if (status != 0) { t_reached = t; break; }
                t = hi;
                t_reached = t;
            }
            if (status != 0) break;
            for (int i = 0; i < %(nx)d; i++) states[(k + 1) * %(nx)d + i] = x[i];
        }
        info[0] = status; info[1] = (double) k; info[2] = steps; info[3] = nfev; info[4] = t_reached;
        if (status != 0) for (int i = 0; i < %(nx)d; i++) states[(k + 1) * %(nx)d + i] = x[i];
    }
    mmk_release(v, 17);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}
"""

_CONTINUOUS = r"""
/* The continuous closed loop: scipy's DOP853 (initial step, step-size rule, dense output), stepped from
   segment to segment of a piecewise-constant force, sampled on the result's grid, with the simulator's
   guards (steps, collapsed steps, crawling) and its singularity test after every accepted step. */
static const double* mmk_traj;
static const double *mmk_wm, *mmk_wt, *mmk_set, *mmk_pm, *mmk_pp, *mmk_geo;
static double mmk_nfev;
static const double* mmk_obsp;  /* the continuous observer's K and p0 */

static void mmk_reference(double t, double* ref) {
    const double* tr = mmk_traj;
    int k = %(nref)d / 3;
    if (tr[0] == 0.0) {  /* a line: start + velocity t */
        for (int i = 0; i < k; i++) {
            ref[i] = tr[2 + i] + tr[5 + i] * t; ref[k + i] = tr[5 + i]; ref[2 * k + i] = 0.0;
        }
    } else {  /* a circle: centre, radius, angular velocity, phase */
        double rad = tr[8], w = tr[9], a = w * t + tr[10], c = cos(a), s = sin(a);
        ref[0] = tr[2] + rad * c; ref[1] = tr[3] + rad * s;
        ref[k] = -rad * w * s; ref[k + 1] = rad * w * c;
        ref[2 * k] = -rad * w * w * c; ref[2 * k + 1] = -rad * w * w * s;
        if (k == 3) { ref[2] = tr[4]; ref[5] = 0.0; ref[8] = 0.0; }
    }
}

"""

_CONTINUOUS_LOOP = r"""
static int mmk_f%(sfx)s(double t, const double* y, double* out) {
    static double ref[%(nref)d];
    mmk_reference(t, ref);
    mmk_arg[0] = y; mmk_arg[1] = ref; mmk_arg[2] = mmk_wm; mmk_arg[3] = mmk_wt; mmk_arg[4] = mmk_set;
    mmk_arg[5] = mmk_pm; mmk_arg[6] = mmk_pp; mmk_arg[7] = mmk_geo; mmk_arg[8] = mmk_obsp;
    mmk_res[0] = out;
    mmk_nfev += 1.0;
    if (%(rhs)s(mmk_arg, mmk_res, mmk_iw, mmk_w, 0) != 0) return 1;
    double sum = 0.0;
    for (int i = 0; i < %(nx)d; i++) sum += out[i];
    return isfinite(sum) ? 0 : 1;
}

/* Runge-Kutta stages from .. to - 1 of a DOP853 step of length h from (t0, x) (rows of K before them set) */
static int mmk_stages%(sfx)s(double (*K)[%(nx)d], double* y, int from, int to, double t0, const double* x, double h) {
    for (int s = from; s < to; s++) {
        for (int i = 0; i < %(nx)d; i++) {
            double dy = 0.0;
            for (int j = 0; j < s; j++) dy += K[j][i] * mmk_AX[s * 16 + j];
            y[i] = x[i] + dy * h;
        }
        if (mmk_f%(sfx)s(t0 + mmk_C[s] * h, y, K[s])) return 1;
    }
    return 0;
}

static double mmk_rms%(sfx)s(const double* v, const double* scale) {
    double s = 0.0;
    for (int i = 0; i < %(nx)d; i++) { double a = v[i] / scale[i]; s += a * a; }
    return sqrt(s / %(nx)d);
}

/* continuous(grid, states, edges, forces, traj, state, control, info, recent) */
static PyObject* py_continuous%(sfx)s(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
    Py_buffer v[14];
    int ok = 1;
    if (!mmk_views("continuous", args, nargs, 14, (1ULL << 1) | (1ULL << 9) | (1ULL << 11) | (1ULL << 12), NULL, v))
        return NULL;
    Py_ssize_t ng = 0, nseg = 0;
    if (ok) {
        ng = v[0].len / 8;
        nseg = v[2].len / 8 - 1;
        Py_ssize_t expect[13] = {ng, ng * %(nx)d, nseg + 1, nseg * 2 * %(nd)d, 16, %(nset)d, %(npar)d, %(npar)d,
                                 %(ng)d, 2 * %(nx)d + 4, 16, 8, -1};
        for (int i = 0; i < 12 && ok; i++) {
            if (v[i].len != expect[i] * 8 || nseg < 1) {
                PyErr_Format(PyExc_ValueError, "continuous: array %%d must be %%zd float64 numbers", i, expect[i]);
                ok = 0;
            }
        }
    }
    if (ok) {
        const double* grid = (const double*) v[0].buf;
        double* states = (double*) v[1].buf;
        const double* edges = (const double*) v[2].buf;
        const double* forces = (const double*) v[3].buf;
        mmk_traj = (const double*) v[4].buf;
        mmk_set = (const double*) v[5].buf; mmk_pm = (const double*) v[6].buf; mmk_pp = (const double*) v[7].buf;
        mmk_geo = (const double*) v[8].buf;
        double* st = (double*) v[9].buf;  /* x, f0, t, h_abs, segment, fresh */
        const double* ctl = (const double*) v[10].buf;
        double* info = (double*) v[11].buf;
        double* recent = (double*) v[12].buf;  /* head, count, then the times of the last steps */
        mmk_obsp = (const double*) v[13].buf;
        double rtol = ctl[0], atol = ctl[1], max_step = ctl[2], max_steps = ctl[3], collapsed_step = ctl[4];
        double collapsed = ctl[5], crawl = ctl[6], crawling_steps = ctl[7], cond_limit = ctl[8];
        double steps = ctl[9], budget = ctl[10], pause = ctl[11];
        Py_ssize_t ring = v[12].len / 8 - 2;
        double* x = st; double* f0 = st + %(nx)d;
        double t = st[2 * %(nx)d], h_abs = st[2 * %(nx)d + 1];
        Py_ssize_t seg = (Py_ssize_t) st[2 * %(nx)d + 2];
        int fresh = st[2 * %(nx)d + 3] != 0.0;
        Py_ssize_t n_done = (Py_ssize_t) info[4];
        double tiny = info[6];
        static double K[16][%(nx)d], y[%(nx)d], x_new[%(nx)d], scale[%(nx)d], F[7][%(nx)d], cond[1];
        int status = 0;
        mmk_nfev = 0.0;
        double used = 0.0;
        while (status == 0 && used < budget) {
            if (seg >= nseg) { status = 1; break; }
            double hi = edges[seg + 1];
            mmk_wm = forces + seg * 2 * %(nd)d;
            mmk_wt = mmk_wm + %(nd)d;
            if (fresh) {  /* a new solver: its first rate and initial step (scipy's select_initial_step) */
                t = edges[seg];
                if (mmk_f%(sfx)s(t, x, f0)) { status = 2; break; }
                double length = fabs(hi - t);
                for (int i = 0; i < %(nx)d; i++) scale[i] = atol + fabs(x[i]) * rtol;
                double d0 = mmk_rms%(sfx)s(x, scale), d1 = mmk_rms%(sfx)s(f0, scale), h0;
                h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
                if (h0 > length) h0 = length;
                for (int i = 0; i < %(nx)d; i++) y[i] = x[i] + h0 * f0[i];
                if (mmk_f%(sfx)s(t + h0, y, K[1])) { status = 2; break; }
                for (int i = 0; i < %(nx)d; i++) K[1][i] -= f0[i];
                double d2 = mmk_rms%(sfx)s(K[1], scale) / h0, h1;
                if (d1 <= 1e-15 && d2 <= 1e-15) h1 = fmax(1e-6, h0 * 1e-3);
                else h1 = pow(0.01 / fmax(d1, d2), 1.0 / 8.0);
                h_abs = fmin(fmin(100 * h0, h1), fmin(length, max_step));
                fresh = 0;
                tiny = 0.0;
                recent[0] = 0.0; recent[1] = 1.0; recent[2] = t;
            }
            if (t == hi) { seg++; fresh = 1; continue; }
            /* the simulator's guards, before each step */
            steps += 1.0;
            Py_ssize_t count = (Py_ssize_t) recent[1], head = (Py_ssize_t) recent[0];
            double oldest = recent[2 + (count == ring ? (head + 1) %% ring : 0)];
            int crawling = count > crawling_steps && t - oldest < crawling_steps * crawl;
            if (steps > max_steps) { status = 4; break; }
            if (tiny > collapsed) { status = 3; break; }
            if (crawling) { status = 7; break; }
            /* one scipy step (rk.py's _step_impl) */
            if (h_abs > max_step) h_abs = max_step;
            double spacing = 10.0 * fabs(nextafter(t, INFINITY) - t);
            int accepted = 0, rejected = 0;
            double t_old = t, h = 0.0, t_new = t;
            while (!accepted) {
                if (h_abs < spacing) { status = 5; break; }
                h = h_abs; t_new = t + h;
                if (t_new - hi > 0) t_new = hi;
                h = t_new - t; h_abs = fabs(h);
                for (int i = 0; i < %(nx)d; i++) K[0][i] = f0[i];
                int bad = mmk_stages%(sfx)s(K, y, 1, 12, t, x, h);
                if (!bad) {
                    for (int i = 0; i < %(nx)d; i++) {
                        double dy = 0.0;
                        for (int j = 0; j < 12; j++) dy += K[j][i] * mmk_B[j];
                        x_new[i] = x[i] + h * dy;
                    }
                    bad = mmk_f%(sfx)s(t + h, x_new, K[12]);
                }
                if (bad) { status = 2; break; }
                double e5 = 0.0, e3 = 0.0;
                for (int i = 0; i < %(nx)d; i++) {
                    double a = fabs(x[i]), b = fabs(x_new[i]);
                    double sc = atol + (a > b ? a : b) * rtol, s5 = 0.0, s3 = 0.0;
                    for (int j = 0; j <= 12; j++) { s5 += K[j][i] * mmk_E5[j]; s3 += K[j][i] * mmk_E3[j]; }
                    s5 /= sc; s3 /= sc; e5 += s5 * s5; e3 += s3 * s3;
                }
                double err = (e5 == 0.0 && e3 == 0.0) ? 0.0 : fabs(h) * e5 / sqrt((e5 + 0.01 * e3) * %(nx)d);
                if (err < 1.0) {
                    double factor = err == 0.0 ? 10.0 : fmin(10.0, 0.9 * pow(err, -1.0 / 8.0));
                    if (rejected) factor = fmin(1.0, factor);
                    h_abs *= factor;
                    accepted = 1;
                } else {
                    h_abs *= fmax(0.2, 0.9 * pow(err, -1.0 / 8.0));
                    rejected = 1;
                }
            }
            if (status != 0) break;
            tiny = (t_new - t_old < collapsed_step) ? tiny + 1.0 : 0.0;
            head = (count == 0) ? 0 : (head + 1) %% ring;
            recent[2 + head] = t_new;
            if (count < ring) count++;
            recent[0] = (double) head; recent[1] = (double) count;
            /* the result's samples in (t_old, t_new]: the step's end, or scipy's dense output */
            Py_ssize_t k_end = n_done;
            while (k_end < ng && grid[k_end] <= t_new + 1e-12) k_end++;
            if (k_end > n_done) {
                if (fabs(grid[k_end - 1] - t_new) <= 1e-12 && k_end - n_done == 1) {
                    for (int i = 0; i < %(nx)d; i++) states[n_done * %(nx)d + i] = x_new[i];
                } else {
                    if (mmk_stages%(sfx)s(K, y, 13, 16, t_old, x, h)) { status = 2; break; }
                    for (int i = 0; i < %(nx)d; i++) {
                        double delta = x_new[i] - x[i];
                        F[0][i] = delta;
                        F[1][i] = h * K[0][i] - delta;
                        F[2][i] = 2.0 * delta - h * (K[12][i] + K[0][i]);
                        for (int r = 0; r < 4; r++) {
                            double d = 0.0;
                            for (int j = 0; j < 16; j++) d += mmk_D[r * 16 + j] * K[j][i];
                            F[3 + r][i] = h * d;
                        }
                    }
                    for (Py_ssize_t g = n_done; g < k_end; g++) {
                        double tg = grid[g] < t_old ? t_old : (grid[g] > t_new ? t_new : grid[g]);
                        double u = (tg - t_old) / h;
                        for (int i = 0; i < %(nx)d; i++) {
                            double acc = 0.0;
                            for (int r = 0; r < 7; r++) {
                                acc += F[6 - r][i];
                                acc *= (r %% 2 == 0) ? u : 1.0 - u;
                            }
                            states[g * %(nx)d + i] = acc + x[i];
                        }
                    }
                }
                n_done = k_end;
            }
            t = t_new;
            for (int i = 0; i < %(nx)d; i++) { x[i] = x_new[i]; f0[i] = K[12][i]; }
            used += 1.0;
            mmk_arg[0] = x; mmk_arg[1] = mmk_geo; mmk_res[0] = cond;
            if (mmk_cond(mmk_arg, mmk_res, mmk_iw, mmk_w, 0) != 0 || !(cond[0] <= cond_limit)) {
                info[5] = cond[0];
                status = 6;
                break;
            }
            if (t == hi) { seg++; fresh = 1; }
            if (t >= pause) break;  /* back to Python: progress, Ctrl-C */
        }
        st[2 * %(nx)d] = t; st[2 * %(nx)d + 1] = h_abs; st[2 * %(nx)d + 2] = (double) seg;
        st[2 * %(nx)d + 3] = fresh;
        info[0] = status; info[1] = t; info[2] = steps; info[3] = mmk_nfev; info[4] = (double) n_done; info[6] = tiny;
    }
    mmk_release(v, 14);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}
"""

_RECORD = r"""
/* record(states, refs, w_measured, tau, y, yd, e, energy, cond): the controller's outputs and the plant's
   energies at every sampled state (what the simulator's record does state by state). */
static PyObject* py_record(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
    Py_buffer v[13];
    int ok = 1;
    if (!mmk_views("record", args, nargs, 13, 0x1F80ULL, NULL, v)) return NULL;
    Py_ssize_t n = 0;
    if (ok) {
        n = v[0].len / 8 / %(nx)d;
        Py_ssize_t expect[13] = {n * %(nx)d, n * %(nref)d, n * %(nd)d, %(nset)d, %(npar)d, %(npar)d, %(ng)d,
                                 n * %(nz)d, n * %(m)d, n * %(m)d, n * %(m)d, n * 2, n};
        for (int i = 0; i < 13 && ok; i++) {
            if (v[i].len != expect[i] * 8) {
                PyErr_Format(PyExc_ValueError, "record: array %%d must be %%zd float64 numbers", i, expect[i]);
                ok = 0;
            }
        }
    }
    if (ok) {
        static double acc[%(nz)d], ed[%(m)d], vv[%(m)d], phi[%(mnz)d];
        const double *X = (const double*) v[0].buf, *R = (const double*) v[1].buf, *W = (const double*) v[2].buf;
        double *tau = (double*) v[7].buf, *y = (double*) v[8].buf, *yd = (double*) v[9].buf, *e = (double*) v[10].buf;
        double *energy = (double*) v[11].buf, *cond = (double*) v[12].buf;
        for (Py_ssize_t i = 0; i < n && ok; i++) {
            mmk_arg[0] = X + i * %(nx)d; mmk_arg[1] = R + i * %(nref)d; mmk_arg[2] = W + i * %(nd)d;
            mmk_arg[3] = (const double*) v[3].buf; mmk_arg[4] = (const double*) v[4].buf;
            mmk_arg[5] = (const double*) v[5].buf; mmk_arg[6] = (const double*) v[6].buf;
            mmk_res[0] = tau + i * %(nz)d; mmk_res[1] = acc; mmk_res[2] = y + i * %(m)d; mmk_res[3] = yd + i * %(m)d;
            mmk_res[4] = e + i * %(m)d; mmk_res[5] = ed; mmk_res[6] = vv; mmk_res[7] = phi;
            mmk_res[8] = energy + 2 * i; mmk_res[9] = cond + i;
            if (mmk_sample(mmk_arg, mmk_res, mmk_iw, mmk_w, 0) != 0) {
                PyErr_SetString(PyExc_RuntimeError, "record: the kernel failed");
                ok = 0;
            }
        }
    }
    mmk_release(v, 13);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}
"""

_PRELUDE = r"""
#include <Python.h>
#include <string.h>
#include <math.h>
#define casadi_real double
#define casadi_int long long int

static casadi_real mmk_w[%(w)d];
static casadi_int mmk_iw[%(iw)d];
static const casadi_real* mmk_arg[%(arg)d];
static casadi_real* mmk_res[%(res)d];

/* Take n arrays as contiguous float64 buffers (writable where bit i of `writable` is set) and, where
   `sizes` is given, of those sizes; on failure an exception naming the array, nothing held. */
static int mmk_views(const char* name, PyObject* const* args, Py_ssize_t nargs, int n,
                     unsigned long long writable, const Py_ssize_t* sizes, Py_buffer* v) {
    if (nargs != n) {
        PyErr_Format(PyExc_TypeError, "%%s takes %%d arrays, got %%zd", name, n, nargs);
        return 0;
    }
    for (int i = 0; i < n; i++) {
        int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (((writable >> i) & 1ULL) ? PyBUF_WRITABLE : 0);
        int bad = PyObject_GetBuffer(args[i], &v[i], flags) != 0;
        if (!bad && (v[i].itemsize != 8 || v[i].format == NULL || strcmp(v[i].format, "d") != 0
                     || (sizes != NULL && sizes[i] >= 0 && v[i].len != sizes[i] * 8))) {
            if (sizes != NULL && sizes[i] >= 0)
                PyErr_Format(PyExc_ValueError, "%%s: array %%d must be %%zd contiguous float64 numbers", name, i,
                             sizes[i]);
            else
                PyErr_Format(PyExc_ValueError, "%%s: array %%d must hold contiguous float64 numbers", name, i);
            PyBuffer_Release(&v[i]);
            bad = 1;
        }
        if (bad) {
            for (int j = 0; j < i; j++) PyBuffer_Release(&v[j]);
            return 0;
        }
    }
    return 1;
}

static void mmk_release(Py_buffer* v, int n) {
    for (int i = 0; i < n; i++) PyBuffer_Release(&v[i]);
}
"""

_WRAPPER = r"""

static int mmk_call(int (*f)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int),
                    const char* name, int n_in, const Py_ssize_t* sizes_in, int n_out,
                    const Py_ssize_t* sizes_out, PyObject* const* args, Py_ssize_t nargs) {
    Py_buffer views[32];
    Py_ssize_t sizes[32];
    int n = n_in + n_out, ok = 1;
    for (int i = 0; i < n && i < 32; i++) sizes[i] = i < n_in ? sizes_in[i] : sizes_out[i - n_in];
    if (!mmk_views(name, args, nargs, n, ((1ULL << n) - 1ULL) & ~((1ULL << n_in) - 1ULL), sizes, views)) return 0;
    for (int i = 0; i < n; i++) {
        if (i < n_in) mmk_arg[i] = (const casadi_real*) views[i].buf;
        else mmk_res[i - n_in] = (casadi_real*) views[i].buf;
    }
    if (f(mmk_arg, mmk_res, mmk_iw, mmk_w, 0) != 0) {
        PyErr_Format(PyExc_RuntimeError, "%%s failed", name);
        ok = 0;
    }
    mmk_release(views, n);
    return ok;
}
%(functions)s
/* dop853(x, tau, w, params, geometry, settings[3] = (h, rtol, atol), f0, x_new, f_new, info[2]) */
static PyObject* py_dop853(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
    static const Py_ssize_t sizes[] = {%(nx)d, %(nz)d, %(nd)d, %(npar)d, %(ng)d, 3, %(nx)d, %(nx)d, %(nx)d, 2};
    Py_buffer views[10];
    if (!mmk_views("dop853", args, nargs, 10, 0x380ULL, sizes, views)) return NULL;
    const double* st = (const double*) views[5].buf;
    double* info = (double*) views[9].buf;
    int failed = 0;
    info[0] = mmk_dop853_step((const double*) views[0].buf, st[0], (const double*) views[1].buf,
                              (const double*) views[2].buf, (const double*) views[3].buf,
                              (const double*) views[4].buf, st[1], st[2], (double*) views[7].buf,
                              (const double*) views[6].buf, (double*) views[8].buf, &failed);
    info[1] = failed;
    mmk_release(views, 10);
    Py_RETURN_NONE;
}

static PyMethodDef mmk_methods[] = {
%(table)s    {"dop853", (PyCFunction)(void(*)(void))py_dop853, METH_FASTCALL, NULL},
    {"sampled", (PyCFunction)(void(*)(void))py_sampled, METH_FASTCALL, NULL},
    {"continuous", (PyCFunction)(void(*)(void))py_continuous, METH_FASTCALL, NULL},
    {"continuous_obs", (PyCFunction)(void(*)(void))py_continuous_obs, METH_FASTCALL, NULL},
    {"record", (PyCFunction)(void(*)(void))py_record, METH_FASTCALL, NULL},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef mmk_module = {PyModuleDef_HEAD_INIT, "%(name)s", NULL, -1, mmk_methods};

PyMODINIT_FUNC PyInit_%(name)s(void) { return PyModule_Create(&mmk_module); }
"""

_FUNCTION = r"""
static const Py_ssize_t mmk_%(key)s_in[] = {%(sizes_in)s};
static const Py_ssize_t mmk_%(key)s_out[] = {%(sizes_out)s};
static PyObject* py_%(key)s(PyObject* self, PyObject* const* args, Py_ssize_t nargs) {
    if (!mmk_call(mmk_%(key)s, "%(key)s", %(n_in)d, mmk_%(key)s_in, %(n_out)d, mmk_%(key)s_out, args, nargs))
        return NULL;
    Py_RETURN_NONE;
}
"""


def _stepper(functions: list[_Spec]) -> str:
    """C for one Dormand-Prince 8(5,3) step of the plant under a held torque and force, with the error
    norm scipy's ``DOP853`` computes (the method's published coefficients, as scipy tabulates them),
    and the sampled closed loop built on it."""
    from scipy.integrate._ivp import dop853_coefficients as dop

    def table(name: str, values: np.ndarray) -> str:
        return f"static const double {name}[] = {{{', '.join(repr(float(v)) for v in np.ravel(values))}}};\n"

    spec = {f.key: f for f in functions}
    nx, nz, nd = spec["plant"].sizes_in[:3]
    nref, n_settings, npar, ng = (spec["sample"].sizes_in[i] for i in (1, 3, 4, 6))
    m, mnz = spec["sample"].sizes_out[2], spec["sample"].sizes_out[7]
    stages = dop.N_STAGES
    A = dop.A[:stages, :stages]
    sizes = {"nx": nx, "nz": nz, "nd": nd, "nref": nref, "nset": n_settings, "npar": npar, "ng": ng, "m": m,
             "mnz": mnz, "stages": stages, "nm": nx - 1}
    return (table("mmk_A", A) + table("mmk_B", dop.B) + table("mmk_E3", dop.E3) + table("mmk_E5", dop.E5)
            + table("mmk_AX", dop.A) + table("mmk_C", dop.C) + table("mmk_D", dop.D)
            + _STEPPER % sizes + _SAMPLED % sizes + _CONTINUOUS % sizes
            + _CONTINUOUS_LOOP % {**sizes, "sfx": "", "rhs": "mmk_rhs"}
            + _CONTINUOUS_LOOP % {**sizes, "nx": nx + nz, "sfx": "_obs", "rhs": "mmk_rhs_obs"}
            + _RECORD % sizes)


_STEPPER = r"""
/* x_new = one DOP853 step of length h from x (tau, w and the parameters held); returns the error norm */
static double mmk_dop853_step(const casadi_real* x, double h, const casadi_real* tau, const casadi_real* w,
                              const casadi_real* params, const casadi_real* geometry, double rtol, double atol,
                              casadi_real* x_new, const casadi_real* f0, casadi_real* f_new, int* failed) {
    static casadi_real K[%(stages)d + 1][%(nx)d];
    static casadi_real y[%(nx)d];
    const casadi_real** arg = mmk_arg;
    casadi_real** res = mmk_res;
    int n = %(nx)d;
    for (int i = 0; i < n; i++) K[0][i] = f0[i];
    for (int s = 1; s <= %(stages)d; s++) {
        const casadi_real* src;
        if (s < %(stages)d) {
            for (int i = 0; i < n; i++) {
                double dy = 0.0;
                for (int j = 0; j < s; j++) dy += K[j][i] * mmk_A[s * %(stages)d + j];
                y[i] = x[i] + h * dy;
            }
            src = y;
        } else {
            for (int i = 0; i < n; i++) {
                double dy = 0.0;
                for (int j = 0; j < %(stages)d; j++) dy += K[j][i] * mmk_B[j];
                x_new[i] = x[i] + h * dy;
            }
            src = x_new;
        }
        arg[0] = src; arg[1] = tau; arg[2] = w; arg[3] = params; arg[4] = geometry;
        res[0] = K[s];
        if (mmk_plant(arg, res, mmk_iw, mmk_w, 0) != 0) { *failed = 1; return INFINITY; }
    }
    for (int i = 0; i < n; i++) f_new[i] = K[%(stages)d][i];
    double e5 = 0.0, e3 = 0.0;
    for (int i = 0; i < n; i++) {
        double a = fabs(x[i]), b = fabs(x_new[i]);
        double scale = atol + (a > b ? a : b) * rtol;
        double s5 = 0.0, s3 = 0.0;
        for (int j = 0; j <= %(stages)d; j++) { s5 += K[j][i] * mmk_E5[j]; s3 += K[j][i] * mmk_E3[j]; }
        s5 /= scale; s3 /= scale;
        e5 += s5 * s5; e3 += s3 * s3;
    }
    if (e5 == 0.0 && e3 == 0.0) return 0.0;
    return fabs(h) * e5 / sqrt((e5 + 0.01 * e3) * n);
}
"""


def _wrapper(name: str, functions: list[_Spec]) -> str:
    plant = next(f for f in functions if f.key == "plant")
    dims = (plant.sizes_in[0], plant.sizes_in[1], plant.sizes_in[2], plant.sizes_in[3], plant.sizes_in[4])
    parts, table = [], []
    for spec in functions:
        parts.append(_FUNCTION % {"key": spec.key, "sizes_in": ", ".join(map(str, spec.sizes_in)),
                                  "sizes_out": ", ".join(map(str, spec.sizes_out)), "n_in": len(spec.sizes_in),
                                  "n_out": len(spec.sizes_out)})
        table.append(f'    {{"{spec.key}", (PyCFunction)(void(*)(void))py_{spec.key}, METH_FASTCALL, NULL}},\n')
    return _WRAPPER % {"functions": "".join(parts), "table": "".join(table), "name": name,
                       **dict(zip(("nx", "nz", "nd", "npar", "ng"), dims, strict=True))}


def _prelude(functions: list[_Spec]) -> str:
    """The includes and the work arrays every generated function shares (one call at a time: the GIL)."""
    return _PRELUDE % {
        "w": max(1, *(f.sz_w for f in functions)), "iw": max(1, *(f.sz_iw for f in functions)),
        "arg": max(8, *(max(f.sz_arg, len(f.sizes_in)) for f in functions)),
        "res": max(4, *(max(f.sz_res, len(f.sizes_out)) for f in functions)),
    }


def _load(name: str, generate: Callable[[], tuple[str, list[_Spec]]]) -> Any:
    """The extension module ``name``: already loaded, from the cache, or generated and compiled into it.

    A cached module is loaded only if its SHA-256 is the one written beside it when it was built: a
    damaged file (a full disk, a build killed halfway, an edit) would crash the process that maps it,
    so it is built again instead."""
    if name in _MODULES:
        return _MODULES[name]
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    folder = cache_folder()
    path = folder / f"{name}{suffix}"
    if not _intact(path):
        with _lock(folder, name):
            if not _intact(path):  # another process may have built it meanwhile
                _compile(name, *generate(), folder, path)
    try:
        module = _import(name, path)
    except ImportError as exc:
        raise _BuildError(f"the compiled kernel {path} cannot be loaded: {exc}") from exc
    _MODULES[name] = module
    return module


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _intact(path: Path) -> bool:
    """``path`` exists and has the checksum recorded when it was built."""
    try:
        return path.with_suffix(".sha256").read_text().strip() == _digest(path)
    except OSError:
        return False


def _import(name: str, path: Path) -> Any:
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
    if spec is None:
        raise ImportError(f"no module spec for {path}")
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


@contextlib.contextmanager
def _lock(folder: Path, name: str) -> Iterator[None]:
    """Hold ``folder/name.lock`` (one process compiles a kernel; the others wait, then load it)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle = open(folder / f"{name}.lock", "a")  # noqa: SIM115 - held for the block
    except OSError as exc:
        raise _BuildError(f"the kernel cache {folder} is not writable ({exc.strerror})", quiet=True) from exc
    try:
        import fcntl

        fcntl.flock(handle, fcntl.LOCK_EX)
    except (ImportError, OSError):
        pass  # no locks here: two processes may compile the same kernel, each atomically
    try:
        yield
    finally:
        handle.close()


def _compile(name: str, source: str, functions: list[_Spec], folder: Path, path: Path) -> None:
    """Compile into a private folder, then move the module into place in one step (atomic)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{name}_", dir=folder))
    except OSError as exc:
        raise _BuildError(f"the kernel cache {folder} is not writable ({exc.strerror})", quiet=True) from exc
    try:
        c_file = work / f"{name}.c"
        c_file.write_text(_prelude(functions) + source + _wrapper(name, functions))
        target = work / path.name
        command = [_compiler(), "-O1", "-shared", "-fPIC", "-fno-math-errno", "-o", str(target), str(c_file),
                   f"-I{sysconfig.get_paths()['include']}", "-lm"]
        try:
            done = subprocess.run(command, capture_output=True, text=True, timeout=COMPILE_TIMEOUT, check=False)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise _BuildError(f"the kernel could not be compiled ({exc})") from exc
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["no message"])[0]
            raise _BuildError(f"the kernel did not compile ({_compiler()} exit {done.returncode}: {first})")
        checksum = work / "checksum"
        checksum.write_text(_digest(target))
        os.replace(target, path)
        os.replace(checksum, path.with_suffix(".sha256"))
    except OSError as exc:
        raise _BuildError(f"the kernel could not be written to {folder} ({exc})", quiet=True) from exc
    finally:
        shutil.rmtree(work, ignore_errors=True)


def check_backend(backend: object) -> str:
    """``backend`` as one of :data:`BACKENDS`, or an :class:`InputError` naming the choices; ``"auto"``
    becomes what ``MM_PIN_BACKEND`` says, if it is set (how ``mm-pin sweep --backend`` reaches its
    workers)."""
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise InputError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if backend == "auto":
        env = os.environ.get("MM_PIN_BACKEND", "").strip()
        if env:
            if env not in BACKENDS:
                raise InputError(f"MM_PIN_BACKEND must be one of {list(BACKENDS)}, got {env!r}")
            return env
    return backend


class ClosedLoop:
    """One run's closed loop on a kernel: the controller's settings, the model's and the plant's
    inertial parameters, and the buffers the calls reuse.

    Args:
        kernel: The kernel of the controller's model (the plant has the same structure).
        controller: A :class:`~mm_pin.control.DecouplingController` (its observer, if any, is run by the
            loops in C: :meth:`continuous`, :meth:`sampled`).
        plant_params: The plant's inertial parameters (the model's for no mismatch).
        limits: The torque limits [N m] the applied torque is clipped to, or ``None``.
    """

    def __init__(self, kernel: Kernel, controller: Any, plant_params: np.ndarray, limits: np.ndarray | None) -> None:
        self.kernel = kernel
        self.controller = controller
        self.trajectory = controller.trajectory
        self.settings = kernel.settings(controller, limits)
        self.params_model, self.params_plant = kernel.params, np.ascontiguousarray(plant_params, dtype=float)
        self.ref = np.empty(3 * kernel.robot.n_end)
        module = kernel.module  # its functions, looked up once: the loops call some of them a million times
        self._rhs, self._sample, self._cond, self._plant = module.rhs, module.sample, module.cond, module.plant
        self._dop853, self._sampled, self._record, self._obs, self._law = (module.dop853, module.sampled,
                                                                          module.record, module.obs, module.law)
        self._continuous, self._continuous_obs = module.continuous, module.continuous_obs
        self._geometry = kernel.geometry
        self._nx = kernel.robot.n_state + 1
        sizes = kernel.sizes["sample"][1]
        self._scratch = [np.empty(sizes[i]) for i in (1, 5, 6, 7, 8, 9)]  # acc, edot, v, Phi, energy, cond
        self._c = np.empty(1)

    def reference(self, t: float) -> np.ndarray:
        """The task's ``(p_d, pdot_d, pddot_d)`` at ``t`` in the kernel's ``ref`` input."""
        p, v, a = self.trajectory.lists(t)
        self.ref[:] = p + v + a
        return self.ref

    def rhs(self, t: float, x: np.ndarray, w_measured: np.ndarray, w_true: np.ndarray) -> np.ndarray:
        """The closed loop's ``dx`` at ``(t, x)`` under the measured and the true force [N]."""
        dx = np.empty(len(x))
        self._rhs(np.ascontiguousarray(x, dtype=float), self.reference(t),
                  np.ascontiguousarray(w_measured, dtype=float), np.ascontiguousarray(w_true, dtype=float),
                  self.settings, self.params_model, self.params_plant, self._geometry, dx)
        return dx

    def sample_into(self, t: float, x: np.ndarray, w_measured: np.ndarray, tau: np.ndarray, y: np.ndarray,
                    yd: np.ndarray, e: np.ndarray, acc: np.ndarray | None = None, edot: np.ndarray | None = None,
                    v: np.ndarray | None = None) -> tuple[float, float, float]:
        """The controller's torque (before clipping), ``y``, ``y_d``, ``e`` (and, where given, the commanded
        accelerations, ``edot`` and ``v``) at ``(t, x)``, written into the given arrays; returns
        ``(cond(Phi), kinetic energy, potential energy)`` (the plant's)."""
        s = self._scratch
        self._sample(np.ascontiguousarray(x, dtype=float), self.reference(t),
                     np.ascontiguousarray(w_measured, dtype=float), self.settings, self.params_model,
                     self.params_plant, self._geometry, tau, s[0] if acc is None else acc, y, yd, e,
                     s[1] if edot is None else edot, s[2] if v is None else v, s[3], s[4], s[5])
        return float(s[5][0]), float(s[4][0]), float(s[4][1])

    def control(self, t: float, coords: np.ndarray, zeta: np.ndarray, w_measured: np.ndarray,
                check: bool = True) -> Any:
        """:meth:`DecouplingController.step <mm_pin.control.DecouplingController.step>` on the kernel: the
        :class:`~mm_pin.control.ControlOutput` at ``(t, coords, zeta)`` under the measured force.

        Raises:
            SingularityError: ``check`` and ``cond(Phi)`` beyond the controller's ``cond_limit``.
        """
        from .control import ControlOutput
        from .errors import SingularityError

        robot = self.kernel.robot
        nz, m = robot.nzeta, robot.n_outputs
        tau, y, yd, e, edot, v, acc = (np.empty(n) for n in (nz, m, m, m, m, m, nz))
        cond, _, _ = self.sample_into(t, np.concatenate((coords, zeta, (0.0,))), w_measured, tau, y, yd, e, acc, edot,
                                      v)
        if check and not cond <= self.controller.cond_limit:
            raise SingularityError(t, np.concatenate((coords, zeta)), cond, self.controller.cond_limit)
        return ControlOutput(tau, y, yd, e, edot, v, acc, cond)

    def plant(self, x: np.ndarray, tau: np.ndarray, w_true: np.ndarray) -> np.ndarray:
        """The plant's ``dx`` at ``x = [coords, zeta, E]`` under a held torque and the true force."""
        dx = np.empty(len(x))
        self._plant(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(tau, dtype=float),
                    np.ascontiguousarray(w_true, dtype=float), self.params_plant, self._geometry, dx)
        return dx

    def step(self, x: np.ndarray, f0: np.ndarray, h: float, tau: np.ndarray, w_true: np.ndarray, rtol: float,
             atol: float) -> tuple[np.ndarray, np.ndarray, float]:
        """One Dormand-Prince 8(5,3) step of the plant (scipy's ``DOP853`` step, in C) of length ``h`` [s]
        from ``x`` (``f0`` its rate) under a held torque and force: ``(x_new, f_new, error norm)``; the
        step is accepted by scipy's rule when the norm is at most 1."""
        x_new, f_new, info = np.empty(len(x)), np.empty(len(x)), np.empty(2)
        self._dop853(x, np.ascontiguousarray(tau, dtype=float), np.ascontiguousarray(w_true, dtype=float),
                     self.params_plant, self._geometry, np.array((h, rtol, atol)), f0, x_new, f_new, info)
        return x_new, f_new, (math.inf if info[1] else float(info[0]))

    def sampled(self, states: np.ndarray, times: np.ndarray, refs: np.ndarray, w_measured: np.ndarray,
                cuts: np.ndarray, pieces: np.ndarray, taus: np.ndarray, control: np.ndarray, info: np.ndarray,
                clipped: np.ndarray, observer: np.ndarray, observer_state: np.ndarray, rs: np.ndarray) -> None:
        """The sampled closed loop over samples ``control[0] .. control[1] - 1`` in C (see
        :meth:`mm_pin.simulate._Run.sampled_fast`, which prepares the arrays)."""
        self._sampled(states, times, refs, w_measured, cuts, pieces, self.settings, self.params_model,
                      self.params_plant, self._geometry, taus, control, info, clipped, observer, observer_state, rs)

    def continuous(self, grid: np.ndarray, states: np.ndarray, edges: np.ndarray, forces: np.ndarray,
                   spec: np.ndarray, state: np.ndarray, control: np.ndarray, info: np.ndarray,
                   recent: np.ndarray, observer: np.ndarray | None = None) -> None:
        """The continuous closed loop in C (see :meth:`mm_pin.simulate._Run.continuous_fast`); with
        ``observer = [K, p0]`` the continuous momentum observer's integral is in the state."""
        run = self._continuous if observer is None else self._continuous_obs
        run(grid, states, edges, forces, spec, self.settings, self.params_model, self.params_plant, self._geometry,
            state, control, info, recent, np.zeros(1) if observer is None else observer)

    def momentum(self, x: np.ndarray) -> np.ndarray:
        """The model's reduced momentum ``p = P zeta`` at the state ``x = [coords, zeta, E, ...]``."""
        nz = self.kernel.robot.nzeta
        momentum, known = np.empty(nz), np.empty(nz)
        self._obs(np.ascontiguousarray(x[: self._nx], dtype=float), self.params_model, self._geometry, momentum,
                  known)
        return momentum

    def law(self, t: float, x: np.ndarray, w_measured: np.ndarray, estimate: np.ndarray) -> np.ndarray:
        """The law's torque (before clipping) at ``(t, x)``, with the observer's residual ``estimate``
        [N m] in place of ``D w`` when the controller has an observer."""
        tau, cond = np.empty(self.kernel.robot.nzeta), np.empty(1)
        self._law(np.ascontiguousarray(x[: self._nx], dtype=float), self.reference(t),
                  np.ascontiguousarray(w_measured, dtype=float), np.ascontiguousarray(estimate, dtype=float),
                  self.settings, self.params_model, self._geometry, tau, cond)
        return tau

    def record(self, times: np.ndarray, states: np.ndarray, w_measured: np.ndarray) -> dict[str, np.ndarray]:
        """The controller's outputs (torque before clipping, ``y``, ``y_d``, ``e``), ``cond(Phi)`` and the
        plant's kinetic and potential energies at each of ``states`` (rows ``[coords, zeta, E]``)."""
        robot = self.kernel.robot
        n, nz, m = len(times), robot.nzeta, robot.n_outputs
        out = {"tau": np.empty((n, nz)), "y": np.empty((n, m)), "yd": np.empty((n, m)), "e": np.empty((n, m)),
               "energy": np.empty((n, 2)), "cond": np.empty(n)}
        refs = np.ascontiguousarray(self.trajectory.samples(times), dtype=float)
        self._record(np.ascontiguousarray(states, dtype=float), refs, np.ascontiguousarray(w_measured, dtype=float),
                     self.settings, self.params_model, self.params_plant, self._geometry, out["tau"], out["y"],
                     out["yd"], out["e"], out["energy"], out["cond"])
        return out

    def trajectory_spec(self) -> np.ndarray | None:
        """The task as the C loop's numbers: ``[kind (0 line, 1 circle), k, point (3), velocity (3), radius,
        angular velocity, phase]``, or ``None`` for a Python function."""
        from .trajectory import Circle, Line

        tr = self.trajectory
        spec = np.zeros(16)
        if isinstance(tr, Line):
            k = len(tr.start)
            spec[1], spec[2 : 2 + k], spec[5 : 5 + k] = k, tr.start, tr.velocity
        elif isinstance(tr, Circle):
            k = len(tr.centre)
            spec[0], spec[1], spec[2 : 2 + k] = 1.0, k, tr.centre
            spec[8:11] = (tr.radius, tr.angular_velocity, tr.phase)
        else:
            return None
        return spec

    def workspaces(self, plant: MobileManipulator, model: MobileManipulator) -> tuple[KernelWorkspace,
                                                                                      KernelWorkspace]:
        """The plant's and the model's :class:`KernelWorkspace` with this run's inertial parameters, for the
        parts of a run that leave the loops in C (the same object when the plant is the model)."""
        return _workspace_pair(self.kernel, plant, model, self.params_plant, self.params_model)

    def condition(self, x: np.ndarray) -> float:
        """Condition number of the model's ``Phi`` at the state ``x = [coords, zeta, E]``."""
        self._cond(np.ascontiguousarray(x, dtype=float), self._geometry, self._c)
        return float(self._c[0])


class KernelWorkspace:
    """A :class:`~mm_pin.workspace.Workspace` filled by the compiled kernel: the same :meth:`terms`,
    :meth:`dynamics_at`, :attr:`q`, :meth:`frames`, :meth:`potential_energy` and :meth:`pdot_zeta`, so that a
    controller that runs in Python (the limit-aware QP, whose solver stays proxsuite) and the simulator's
    loops read the kernel's ``P, xi, D, y, Phi, Phidot zeta`` where they would read Pinocchio's.

    What the kernel does not compute (another frame's data for a task, the potential energy of the record,
    the observer's ``Pdot zeta``) comes from a Pinocchio workspace of the same robot, made on first use.

    Args:
        kernel: The kernel of the robot's structure (checked against Pinocchio).
        robot: The robot whose terms these are (the kernel's, or a plant of the same structure).
        params: Its inertial parameters (:func:`mm_pin.symbolic.inertial_parameters`); the kernel's by default.
    """

    #: The backend's name, as result metadata records it.
    backend = "fast"

    def __init__(self, kernel: Kernel, robot: MobileManipulator | None = None,
                 params: np.ndarray | None = None) -> None:
        self.kernel = kernel
        self.robot = kernel.robot if robot is None else robot
        self.params = kernel.params if params is None else np.ascontiguousarray(params, dtype=float)
        self.q = self.robot.configuration_from_coordinates(np.zeros(self.robot.n_coordinates))
        self._pinocchio: Workspace | None = None

    def __repr__(self) -> str:
        return f"KernelWorkspace({self.kernel.name!r}, backend={self.backend!r})"

    def terms(self, coords: np.ndarray, zeta: np.ndarray) -> tuple[ReducedDynamics, Outputs]:
        """The reduced dynamics and the outputs at ``(coordinates, zeta)`` from the kernel (its configuration
        is left in :attr:`q`)."""
        configuration(self.robot, coords, self.q)
        rd, out, _ = self.kernel.terms(coords, zeta, self.params)
        return rd, out

    def dynamics_at(self, coords: np.ndarray, zeta: np.ndarray) -> ReducedDynamics:
        """The reduced dynamics alone at ``(coordinates, zeta)``."""
        return self.terms(coords, zeta)[0]

    def pinocchio(self) -> Workspace:
        """The Pinocchio workspace for what the kernel does not compute (made on first use)."""
        if self._pinocchio is None:
            self._pinocchio = Workspace(self.robot)
        return self._pinocchio

    def frames(self, q: np.ndarray, zeta: np.ndarray) -> Any:
        """Pinocchio's data refreshed at ``(q, S zeta)``, for a task on another frame."""
        return self.pinocchio().frames(q, zeta)

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravity's potential energy at ``q`` [J] (Pinocchio's)."""
        return self.pinocchio().potential_energy(q)

    def pdot_zeta(self, q: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """``Pdot zeta`` [N m] (Pinocchio's Coriolis matrix)."""
        return self.pinocchio().pdot_zeta(q, zeta)


def _kernels(plant: MobileManipulator, model: MobileManipulator
             ) -> tuple[Kernel | None, np.ndarray | None, str | None, bool]:
    """The kernel of the controller's ``model`` if ``plant`` shares its structure, and the plant's inertial
    parameters: ``(kernel, plant_params, None, _)``; else ``(None, None, why not, whether that reason is the
    environment's and so goes unsaid)``."""
    reason = available()
    if reason is not None:
        return None, None, reason, True
    kernel = kernel_for(model)
    if kernel is None:
        return None, None, why_not(model), _quiet(model)
    plant_kernel = kernel if plant is model else kernel_for(plant)
    if plant_kernel is None or plant_kernel.name != kernel.name:
        return None, None, "the plant's kinematic structure differs from the controller's model", False
    return kernel, plant_kernel.params, None, False


def _workspace_pair(kernel: Kernel, plant: MobileManipulator, model: MobileManipulator, plant_params: np.ndarray,
                    model_params: np.ndarray) -> tuple[KernelWorkspace, KernelWorkspace]:
    """The plant's and the model's :class:`KernelWorkspace` (the same object when the plant is the model)."""
    model_work = KernelWorkspace(kernel, model, model_params)
    return (model_work if plant is model else KernelWorkspace(kernel, plant, plant_params)), model_work


def _give_up(backend: str, reason: str, quiet: bool) -> None:
    """``backend="fast"`` cannot run the case: raise; ``"auto"``: say why the reference path runs (once)."""
    if backend == "fast":
        raise InputError(f"backend='fast' cannot run this case: {reason}; use backend='auto' or 'reference'")
    if not quiet:
        say_once(reason)


def closed_loop(plant: MobileManipulator, controller: Any, backend: str, limits: np.ndarray | None,
                sampled: bool = False, observer: bool = True) -> ClosedLoop | None:
    """The compiled closed loop of a run, or ``None`` for the Pinocchio path.

    ``backend="auto"`` falls back to the Pinocchio path where the kernel is unavailable (silently)
    or does not cover the case (with one line saying why); ``"fast"`` raises instead. ``observer``:
    the caller runs the controller's observer on the kernel (``simulate``'s loops do, the MuJoCo
    runner does not). A law the loops in C do not contain (the limit-aware QP; the observer where the
    caller runs it) gets ``None`` without a word: :func:`workspaces` gives its loop the kernel's terms.

    Raises:
        InputError: ``backend`` is not one of :data:`BACKENDS`, or ``"fast"`` cannot run the case.
    """
    from .control import DecouplingController

    backend = check_backend(backend)
    if backend == "reference" or type(controller) is not DecouplingController or (
            controller.disturbance_estimate is not None and not observer):
        return None
    kernel, plant_params, reason, quiet = _kernels(plant, controller.robot)
    if kernel is None or plant_params is None:
        _give_up(backend, str(reason), quiet)
        return None
    return ClosedLoop(kernel, controller, plant_params, limits)


def workspaces(plant: MobileManipulator, controller: Any, backend: str
               ) -> tuple[KernelWorkspace, KernelWorkspace] | None:
    """The plant's and the controller's model's :class:`KernelWorkspace` for a run whose loop stays in
    Python (a controller that the compiled closed loop does not contain, :func:`closed_loop`), or ``None``
    for Pinocchio's workspaces: under the rules of :func:`closed_loop`.

    Raises:
        InputError: ``backend`` is not one of :data:`BACKENDS`, or ``"fast"`` has no kernel for the robot.
    """
    backend = check_backend(backend)
    if backend == "reference":
        return None
    model = controller.robot
    kernel, plant_params, reason, quiet = _kernels(plant, model)
    if kernel is None or plant_params is None:
        _give_up(backend, str(reason), quiet)
        return None
    return _workspace_pair(kernel, plant, model, plant_params, kernel.params)


def run_backend(compiled_loop: str | None, work: Any) -> dict[str, str]:
    """A run's ``"backend"`` and ``"compiled"`` metadata: ``compiled_loop`` names what ran in C (``"closed
    loop"``, the MuJoCo runner's ``"law"``), else ``work``'s backend says whether the loop in Python read the
    kernel's terms (``"terms"``) or Pinocchio's (``"none"``)."""
    if compiled_loop is not None:
        return {"backend": "fast", "compiled": compiled_loop}
    return {"backend": work.backend, "compiled": "terms" if work.backend == "fast" else "none"}
