"""How closely the compiled backend agrees with the Pinocchio path (the numbers docs/speed.md quotes).

Run:  python benchmarks/kernel_agreement.py
Prints, for each preset, the largest relative difference of the kernel's terms from Pinocchio's at
random states; then, for whole runs on both backends, the largest difference of the states (and of
the observer's residual), Simulation I's decoupling residual on the kernel, and the clipped case's
distance of each backend from a run at rtol 1e-13; last, the limit-aware QP on the kernel's terms (its
loop in Python) beside Pinocchio's terms, at the default tolerances and at rtol 1e-13, with what a
one-ulp change of one start coordinate does to the Pinocchio run. The tests (tests/test_kernel.py,
tests/test_workspace.py) assert bounds on these; this prints the values.
"""

from __future__ import annotations

import numpy as np

from mm_pin import MobileManipulator, kernel
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.dynamics import evaluate
from mm_pin.imperfections import MeasurementNoise
from mm_pin.observer import MomentumObserver
from mm_pin.qp import LimitAwareController
from mm_pin.robots import preset_names
from mm_pin.scenario import SIMULATION_I, scenario_for
from mm_pin.simulate import simulate
from mm_pin.trajectory import Line

STATES = 20  # random states per preset for the terms


def terms_gap(robot: MobileManipulator, rng: np.random.Generator) -> float:
    k = kernel.kernel_for(robot)
    assert k is not None, kernel.why_not(robot)
    worst = 0.0
    for _ in range(STATES):
        coords = robot.home + rng.uniform(-3.0, 3.0, robot.n_coordinates)
        zeta = rng.uniform(-5.0, 5.0, robot.nzeta)
        rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
        rd_k, out_k, _ = k.terms(coords, zeta)
        for ref, got in ((rd.P, rd_k.P), (rd.xi, rd_k.xi), (rd.D, rd_k.D), (out.y, out_k.y), (out.Phi, out_k.Phi),
                         (out.Phidot_zeta, out_k.Phidot_zeta)):
            worst = max(worst, float(np.max(np.abs(got - ref))) / max(float(np.max(np.abs(ref))), 1e-300))
    return worst


def both(robot: MobileManipulator, make, **options) -> tuple:
    return tuple(simulate(robot, make(), backend=b, **options) for b in ("reference", "fast"))


def gap(a, b, key: str = "coords") -> float:
    return float(np.nanmax(np.abs(getattr(a, key) - getattr(b, key))))


def qp_run(robot: MobileManipulator, backend: str, start: np.ndarray, **tolerances: float):
    """The robot's scenario pushed for 3 s under the limit-aware QP with the URDF's limits."""
    sc = scenario_for(robot)
    return simulate(robot, LimitAwareController(robot, Line(sc.line_start, sc.line_velocity), limits="urdf"),
                    disturbance=Pulse(sc.force, *sc.window), initial_coordinates=start,
                    duration=min(sc.duration, 3.0), backend=backend, **tolerances)


def main() -> None:
    rng = np.random.default_rng(7)
    print("terms (P, xi, D, y, Phi, Phidot zeta) against Pinocchio, largest relative difference:")
    for name in preset_names():
        print(f"  {name:<22} {terms_gap(MobileManipulator.from_name(name), rng):.1e}")

    paper = MobileManipulator.paper()
    start = SIMULATION_I.initial_coordinates
    disturbed = both(paper, lambda: DecouplingController(paper), disturbance=Pulse(), initial_coordinates=start)
    calm = simulate(paper, DecouplingController(paper), initial_coordinates=start)
    print("whole runs, largest difference of the states between the backends:")
    print(f"  Simulation I, disturbed        {max(gap(*disturbed), gap(*disturbed, 'zeta')):.1e}; decoupling residual "
          f"on the kernel {disturbed[1].decoupling_residual(calm):.3e} m")
    for name in ("tiago", "panda-on-platform"):
        robot = MobileManipulator.from_name(name)
        sc = scenario_for(robot)
        a, b = both(robot, lambda: DecouplingController(robot, Line(sc.line_start, sc.line_velocity)),  # noqa: B023
                    disturbance=Pulse(sc.force, *sc.window), initial_coordinates=sc.initial_coordinates,
                    duration=2.5)
        print(f"  {name:<30} {max(gap(a, b), gap(a, b, 'zeta')):.1e}")
    a, b = both(paper, lambda: DecouplingController(paper), disturbance=Pulse(), duration=2.5, control_rate=1000.0,
                delay=2, torque_limit=60.0)
    print(f"  1 kHz, delay 2, torque limit   {max(gap(a, b), gap(a, b, 'zeta')):.1e}")
    runs = [simulate(paper, DecouplingController(paper), disturbance=Pulse(), duration=2.5, control_rate=1000.0,
                     noise=MeasurementNoise(1e-4, 1e-3, seed=5), backend=x) for x in ("reference", "fast")]
    print(f"  1 kHz with noise               {max(gap(*runs), gap(*runs, 'zeta')):.1e}")
    for name in ("paper", "tiago"):
        robot = MobileManipulator.from_name(name)
        sc = scenario_for(robot)
        for rate in (None, 1000.0):
            a, b = both(robot, lambda: DecouplingController(  # noqa: B023
                robot, Line(sc.line_start, sc.line_velocity),  # noqa: B023
                disturbance_estimate=MomentumObserver(robot, 100.0)),  # noqa: B023
                disturbance=Pulse(sc.force, *sc.window), initial_coordinates=sc.initial_coordinates, duration=2.5,
                control_rate=rate)
            label = f"{name}, observer, {'continuous' if rate is None else '1 kHz'}"
            print(f"  {label:<30} {max(gap(a, b), gap(a, b, 'zeta')):.1e}; residual r "
                  f"{float(np.nanmax(np.abs(a.observer['r'] - b.observer['r']))):.1e}")
    clipped = {x: simulate(paper, DecouplingController(paper), disturbance=Pulse(), duration=1.1, torque_limit=30.0,
                           backend=x) for x in ("reference", "fast")}
    tight = {x: simulate(paper, DecouplingController(paper), disturbance=Pulse(), duration=1.1, torque_limit=30.0,
                         backend=x, rtol=1e-13, atol=1e-14) for x in ("reference", "fast")}
    truth = tight["reference"]
    print("a 30 N m torque limit (its kinks void the error estimate), distance of zeta from an rtol 1e-13 run:")
    print(f"  rtol 1e-10: Pinocchio {gap(clipped['reference'], truth, 'zeta'):.1e}, kernel "
          f"{gap(clipped['fast'], truth, 'zeta'):.1e}; at rtol 1e-13 the backends differ by "
          f"{gap(tight['fast'], truth, 'zeta'):.1e}")
    print("the limit-aware QP with the URDF's limits, pushed, 3 s (kernel's terms against Pinocchio's; its active")
    print("bounds' kinks void the error estimate, so the run at rtol 1e-13 and a one-ulp start are the yardsticks):")
    for name in ("tiago", "panda-on-platform"):
        robot = MobileManipulator.from_name(name)
        sc = scenario_for(robot)
        start = np.array(sc.initial_coordinates, dtype=float)
        moved = start.copy()
        k = 5 + int(np.argmax(np.abs(start[5:])))  # the arm's joint furthest from zero: its ulp is a normal one
        moved[k] = np.nextafter(moved[k], np.inf)

        a, b = qp_run(robot, "reference", start), qp_run(robot, "fast", start)
        ulp = qp_run(robot, "reference", moved)
        a13, b13 = (qp_run(robot, x, start, rtol=1e-13, atol=1e-15) for x in ("reference", "fast"))
        assert b.metadata["compiled"] == "terms"
        print(f"  {name:<20} default tolerances {max(gap(a, b), gap(a, b, 'zeta')):.1e} (Pinocchio, start moved "
              f"one ulp: {max(gap(a, ulp), gap(a, ulp, 'zeta')):.1e}); at rtol 1e-13 "
              f"{max(gap(a13, b13), gap(a13, b13, 'zeta')):.1e}")


if __name__ == "__main__":
    main()
