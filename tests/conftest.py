"""Shared factories: robots, parameter sets and random states; Simulation I's runs, computed once;
a hang guard for cases that could hang."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
from collections.abc import Iterator, Mapping

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from mm_pin import MobileManipulator, PaperParams

# Hypothesis with no wall-clock limit: no per-example deadline and no "too slow" health check (data
# generation timed against the clock), both of which a loaded machine trips. A test that sets its own
# suppress_health_check replaces this list, so it names too_slow again.
settings.register_profile("mm_pin", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("mm_pin")

#: A hang guard [s]: the longest a case, or a subprocess the tests start, may take before it counts
#: as hung. Minutes, not seconds: a loaded two-core machine runs the suite several times slower than
#: a quiet one, and a guard only has to tell a hang from a slow run. What a case may cost is bounded
#: by counts (solver steps, evaluations), not by wall time.
HANG_LIMIT_S = 600


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int | None:
    """Workers for ``-n auto`` (pyproject's addopts): one per core (pytest-xdist's own count) for a run
    of the whole suite (``make test``, a bare ``pytest``); none, so the tests run in this process, for a
    run that names files or tests (a developer's, mutmut's), where starting workers costs more than it
    saves, and on a single core."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if config.args_source != pytest.Config.ArgsSource.TESTPATHS or cores < 2:
        return 0
    return None


#: The functions whose code goes into a compiled kernel (mutmut's names): the symbolic terms, the
#: generation, the wrapper and the build, and the law that both backends share.
_GENERATOR = ("mm_pin.symbolic.", "mm_pin.kernel.xǁKernelǁ__init__", "mm_pin.kernel.xǁKernelǁ_generate",
              "mm_pin.kernel.x__condition_number", "mm_pin.kernel.x__dense", "mm_pin.kernel.x__cholesky_solve",
              "mm_pin.kernel.x__stepper", "mm_pin.kernel.x__wrapper", "mm_pin.kernel.x__prelude",
              "mm_pin.kernel.x__compile", "mm_pin.control.x_outer_loop", "mm_pin.control.x_symbolic_ops",
              "mm_pin.control.x__arm_targets")


@pytest.fixture(scope="session", autouse=True)
def _a_generator_mutant_builds_its_own_kernels() -> Iterator[None]:
    """Under mutation testing (``make mutate``), a mutant of the kernel's generator (:data:`_GENERATOR`)
    builds its kernels into a folder of its own and loads none that another process built:
    the cache is named by the robot's structure and the layout version, not by the generator's code, so
    a mutant's kernel would otherwise be loaded by the runs after it, and the others' by it."""
    mutant = os.environ.get("MUTANT_UNDER_TEST", "")
    if not mutant.startswith(_GENERATOR):
        yield
        return
    from mm_pin import kernel

    folder = tempfile.mkdtemp(prefix="mm_pin-mutant-kernels-")
    kernel._MODULES.clear()  # what this process loaded before the mutant was set
    kernel._KERNELS.clear()
    try:
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("MM_PIN_KERNEL_CACHE", folder)
            yield
    finally:
        shutil.rmtree(folder, ignore_errors=True)


#: Parameter sets beyond Table I that exercise every term (d > 0, l1 != l2, arm base off-centre), as
#: PaperParams' keyword arguments.
_OTHER_PARAMS = {
    "table1": {},
    "offset_com": dict(d=0.12, l1=0.5, l2=0.3, m1=3.0, m2=2.0, xb=0.08, yb=0.05),
    "small": dict(r=0.05, b=0.2, l1=0.25, l2=0.35, mc=30.0, Ic=1.5, mw=1.0, Im=0.02, Iw=0.004,
                  d=0.05, xb=-0.05, yb=0.02),
}


class _ParamSets(Mapping):
    """The parameter sets by name, each built when it is read, not when this file is imported: no
    package code runs at import (under ``make mutate``, mutmut's check that a failing package function
    fails the tests would otherwise fail the import, and a mutant of ``PaperParams`` every test file)."""

    def __getitem__(self, name: str) -> PaperParams:
        return PaperParams(**_OTHER_PARAMS[name])

    def __iter__(self) -> Iterator[str]:
        return iter(_OTHER_PARAMS)

    def __len__(self) -> int:
        return len(_OTHER_PARAMS)


OTHER_PARAMS = _ParamSets()


@pytest.fixture(scope="session")
def robot() -> MobileManipulator:
    """The paper's robot with Table I parameters."""
    return MobileManipulator.paper()


@pytest.fixture(scope="session")
def simulation_one_runs() -> dict:
    """Simulation I's four cases on the paper's robot (``simulation_one()``), run once for the session
    and shared by the tests that read them (they must not change the results)."""
    from mm_pin.scenario import simulation_one

    return simulation_one()


@pytest.fixture(scope="session", params=sorted(OTHER_PARAMS))
def any_robot(request: pytest.FixtureRequest) -> MobileManipulator:
    """The paper's robot for each parameter set of ``OTHER_PARAMS``."""
    return MobileManipulator.paper(OTHER_PARAMS[request.param])


def lifted_tiago(folder) -> MobileManipulator:
    """TIAGo with a new root link 0.25 m above the floor (its P0 height -0.25 m in the root frame),
    written into ``folder``: the same robot as the preset, described from another root."""
    from mm_pin.description import example_robot_data_dirs
    from mm_pin.robots import PRESETS

    shipped = MobileManipulator.from_name("tiago")
    text = open(shipped.urdf_path, encoding="utf-8").read()
    lifted_root = ('<link name="lifted_root"/>\n  <joint name="lifted_joint" type="fixed">'
                   '<parent link="lifted_root"/><child link="base_footprint"/>'
                   '<origin xyz="0 0 -0.25" rpy="0 0 0"/></joint>\n  <link name="base_footprint">')
    assert text.count('<link name="base_footprint">') == 1
    path = folder / "tiago_lifted_root.urdf"
    path.write_text(text.replace('<link name="base_footprint">', lifted_root))
    p = PRESETS["tiago"]
    return MobileManipulator.from_urdf(path, wheel_joints=p.wheel_joints, arm_joints=p.arm_joints,
                                       end_frame=p.end_frame, reference_point=p.reference_point, locked=p.locked,
                                       package_dirs=example_robot_data_dirs(), home=p.home)


def random_coordinates(rng: np.random.Generator) -> np.ndarray:
    """Random paper coordinates ``[x0, y0, phi, theta_r, theta_l, theta1, theta2]``."""
    return np.concatenate((rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 5)))


def random_states(robot: MobileManipulator, n: int, seed: int = 0):
    """``n`` random ``(coords, q, zeta)`` triples."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        coords = random_coordinates(rng)
        yield coords, robot.configuration(*coords), rng.normal(scale=2.0, size=4)


@contextlib.contextmanager
def time_limit(seconds: int = HANG_LIMIT_S) -> Iterator[None]:
    """Raise ``TimeoutError`` in the block if it runs longer than ``seconds`` (a hang fails the test
    instead of blocking the suite). A hang guard only: keep ``seconds`` at minutes."""
    def fail(signum, frame):
        raise TimeoutError(f"took longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture()
def hang_guard() -> Iterator[None]:
    """Fail the test if it runs longer than :data:`HANG_LIMIT_S` seconds (a hang); the hostile suites
    apply it to every test (``pytestmark = pytest.mark.usefixtures("hang_guard")``)."""
    with time_limit(HANG_LIMIT_S):
        yield
