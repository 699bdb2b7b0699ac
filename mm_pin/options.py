"""Command-line options that several subcommands share (``mm-pin simulate``, ``sweep``, ``replay``), below
the modules that define those subcommands (:mod:`mm_pin.cli`, :mod:`mm_pin.sweep`, :mod:`mm_pin.replay`)."""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Iterator, Sequence

from .errors import MmPinError

__all__ = ["xacro_args", "backend_choice", "add_backend_option"]


def xacro_args(pairs: Sequence[str]) -> dict[str, str]:
    """``{name: value}`` from xacro's ``NAME:=VALUE`` strings (``--xacro-arg``)."""
    out = {}
    for pair in pairs or ():
        name, sep, value = pair.partition(":=")
        if not sep or not name.strip():
            raise MmPinError(f"--xacro-arg expects NAME:=VALUE (as on xacro's command line), got {pair!r}")
        out[name.strip()] = value
    return out


@contextlib.contextmanager
def backend_choice(backend: str) -> Iterator[None]:
    """Run the block with ``MM_PIN_BACKEND`` set to ``backend`` (``auto``: left as it is), restored after:
    every run the command makes, in this process and in the workers it starts, takes that backend."""
    if backend == "auto":
        yield
        return
    before = os.environ.get("MM_PIN_BACKEND")
    os.environ["MM_PIN_BACKEND"] = backend
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MM_PIN_BACKEND", None)
        else:
            os.environ["MM_PIN_BACKEND"] = before


def add_backend_option(parser: argparse.ArgumentParser, what: str) -> None:
    """``--backend`` (:data:`mm_pin.kernel.BACKENDS`), for a command that computes ``what``."""
    from .kernel import BACKENDS

    parser.add_argument("--backend", choices=BACKENDS, default="auto",
                        help=f"where {what} is computed: 'auto' (default) the compiled kernel where it covers the "
                        "case (built and cached on first use, docs/speed.md), 'reference' Pinocchio, 'fast' the "
                        "kernel or an error")
