"""One-line error reporting shared by the command-line tools and the ROS tools (never a
traceback)."""
from __future__ import annotations

import sys
from collections.abc import Callable

from .bag_io import BagError


def report_error(prog: str, exc: BaseException) -> int:
    """Print ``exc`` as one line on stderr and return the exit status: 2 for bad input
    (:class:`~rotor_sim.bag_io.BagError`), 130 for Ctrl-C, 1 for anything else."""
    if isinstance(exc, KeyboardInterrupt):
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    if isinstance(exc, BagError):
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    print(f"{prog}: error: {type(exc).__name__}: {' '.join(str(exc).split())}", file=sys.stderr)
    return 1


def run_tool(prog: str, build_parser: Callable, run: Callable, argv=None) -> int:
    """A console tool's ``main``: parse ``argv`` with ``build_parser()``, return
    ``run(args)``; any error (Ctrl-C included) becomes one line and an exit status
    (:func:`report_error`)."""
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except (KeyboardInterrupt, Exception) as e:  # noqa: BLE001 - one line, no traceback
        return report_error(prog, e)
