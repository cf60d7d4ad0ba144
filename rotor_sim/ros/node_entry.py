"""The nodes' console-script entry points: a node stopped while it is still importing exits
cleanly.

A console script imports its node module before it calls ``main``; a SIGINT in that first
second (Ctrl-C, or ``ros2 launch`` stopping the launch because another node failed) would
end the import with a ``KeyboardInterrupt`` traceback and exit status -2, or, when it lands
in a C extension's import, an ``ImportError`` (numpy's "PyCapsule_Import could not import
module" and exit 1); a SIGTERM would kill it before its handler exists. Here the import runs
with SIGINT and SIGTERM blocked: a stop that arrived meanwhile is taken off the queue when
the import is done and the node exits 0 without having started (the import takes under a
second, so the exit stays within the nodes' 2 s). Once ``main`` runs, the node's own signal
handling takes over (:func:`rotor_sim.ros.runtime.run`).
"""
from __future__ import annotations

import importlib
import signal

#: the signals that stop a node
STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})


def run_node_main(module: str, args=None) -> int:
    """``module.main(args)``, imported here with :data:`STOP_SIGNALS` blocked; exit status 0
    without calling ``main`` when one of them arrived during the import."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        main = importlib.import_module(module).main
    finally:
        stopped = STOP_SIGNALS & signal.sigpending()
        for sig in stopped:
            signal.sigtimedwait([sig], 0)              # taken: not delivered on unblocking
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    if stopped:
        return 0
    return main(args)


def rotor_sim_node(args=None) -> int:
    """Console script ``rotor_sim_node`` (:func:`rotor_sim.ros.rotor_sim_node.main`)."""
    return run_node_main("rotor_sim.ros.rotor_sim_node", args)
