"""The nodes' console-script entry points: a node stopped while it is still importing exits
cleanly.

A console script imports its node module before it calls ``main``; a SIGINT in that first
second (Ctrl-C, or ``ros2 launch`` stopping the launch because another node failed) would
end the import with a ``KeyboardInterrupt`` traceback and exit status -2. Here the import
happens inside the entry point, so a stop before the node exists is what it is: nothing to
undo, exit 0. Once ``main`` runs, the node's own signal handling takes over
(:func:`rotor_sim.ros.runtime.run`).
"""
from __future__ import annotations

import importlib


def run_node_main(module: str, args=None) -> int:
    """``module.main(args)``, imported here; exit status 0 when interrupted while importing."""
    try:
        main = importlib.import_module(module).main
    except KeyboardInterrupt:
        return 0
    return main(args)


def rotor_sim_node(args=None) -> int:
    """Console script ``rotor_sim_node`` (:func:`rotor_sim.ros.rotor_sim_node.main`)."""
    return run_node_main("rotor_sim.ros.rotor_sim_node", args)
