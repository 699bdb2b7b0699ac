"""The ``mm-pin`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import MmPinError

__all__ = ["main", "build_parser"]


def _cmd_model(args: argparse.Namespace) -> int:
    from .model import MobileManipulator

    if args.urdf:
        robot = MobileManipulator.from_urdf(args.urdf)
    else:
        robot = MobileManipulator.paper()
    print(robot.summary())
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mm-pin``."""
    parser = argparse.ArgumentParser(
        prog="mm-pin",
        description="Disturbance decoupling for a nonholonomic mobile manipulator (Pinocchio).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("model", help="print a summary of the robot model")
    p.add_argument("--urdf", help="a URDF of the same kind (default: the paper's robot)")
    p.set_defaults(func=_cmd_model)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code (2 for a user error)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except MmPinError as exc:
        print(f"mm-pin: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
