"""The console-script entry points of ``hums_node`` and ``rtb_node``: a node stopped while
it is still importing exits cleanly (:func:`rotor_sim.ros.node_entry.run_node_main`)."""
from __future__ import annotations

from rotor_sim.ros.node_entry import run_node_main


def hums_node(args=None) -> int:
    """Console script ``hums_node`` (:func:`rotor_hums.ros.hums_node.main`)."""
    return run_node_main("rotor_hums.ros.hums_node", args)


def rtb_node(args=None) -> int:
    """Console script ``rtb_node`` (:func:`rotor_hums.ros.rtb_node.main`)."""
    return run_node_main("rotor_hums.ros.rtb_node", args)
