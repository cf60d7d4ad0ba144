"""One-line error reporting shared by the command-line tools (never a traceback)."""
from __future__ import annotations

import signal
import sys

from ..bag_io import BagError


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


def ignore_stop_signals():
    """Ignore SIGINT and SIGTERM from here on (call it when a tool's cleanup is done).

    CPython resets the handlers it installed to the default ones while the interpreter
    shuts down, so a second Ctrl-C arriving then (``ros2 launch`` sends one after the
    user's) would end a cleanly stopped process with -SIGINT instead of its exit status;
    an ignored signal is left ignored."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except ValueError:                  # not the main thread (in-process callers)
            pass
