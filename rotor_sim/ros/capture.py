"""Dataset capture: one scenario streamed by the real sim node into serialised records.

:func:`capture_scenario` builds a :class:`rotor_sim.ros.rotor_sim_node.RotorSimNode` whose
messages go to serialising sinks (its ``publishers`` argument; no DDS transport), with a
fixed ``start_ns``, and drives its stream synchronously block by block through the node's
own :meth:`~rotor_sim.ros.rotor_sim_node.RotorSimNode.publish_block` (the encoder, the
NaN guard and the diagnostics schedule of the publishing thread). Nothing of the node is
replaced: the fault goes in through ``set_parameters`` and is solved by the node's solver
thread. :mod:`rotor_sim.ros.dataset_capture` writes the records into a bag.
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass

import numpy as np
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from .. import bag_io, wire
from .encoder import SimPublishers
from .rotor_sim_node import RotorSimNode

__all__ = ["WALL_CLOCK_KEYS", "CaptureResult", "capture_scenario"]

#: wall-clock measurements in the sim's statuses, recorded as 'n/a' in the dataset
WALL_CLOCK_KEYS = ("solve_time_s", "last_solve_time_s", "real_time_factor_achieved")
_CONVERGED = re.compile(r"^trim converged \([^)]*\)$")


def _deterministic_diagnostics(arr):
    for s in arr.status:
        for kv in s.values:
            if kv.key in WALL_CLOCK_KEYS:
                kv.value = "n/a"
        if _CONVERGED.match(s.message):
            s.message = "trim converged"
    return arr


def _serialiser(topic: str, sink: list, transform=None):
    """A publish callable that appends ``(topic, canonical CDR bytes)`` to ``sink`` at once
    (the encoder reuses its message objects), with zeroed CDR padding
    (:func:`rotor_sim.bag_io.canonical_cdr`)."""
    msgtype = wire.RECORD_TOPICS[topic]

    def publish(msg):
        if transform is not None:
            msg = transform(msg)
        sink.append((topic, bag_io.canonical_cdr(serialize_message(msg), msgtype)))
    return publish


def _bytes_sink(topic: str, sink: list):
    """A publish callable for the encoder's pre-serialised payloads: they are canonical CDR
    already (:mod:`rotor_sim.cdr_encode`), so they are recorded as they are."""
    return lambda data: sink.append((topic, data))


@dataclass
class CaptureResult:
    """One captured scenario.

    Attributes
    ----------
    records : list of (int, str, bytes)
        ``(t_ns, topic, cdr bytes)`` in bag-time order (stable: publication order at ties).
    samples_per_rev : int
    sample_rate_hz : float
        Hz.
    rotor_speed_rad_s : float
        Nominal rotor speed, rad/s.
    switch_revolution, switch_stamp_ns : int or None
        Revolution and stamp (ns) at which the fault switched in (None: healthy).
    end_stamp_ns : int
        Stamp of the last sample recorded, ns.
    solve_s : float
        Wall time of the fault's solve, s.
    """

    records: list
    samples_per_rev: int
    sample_rate_hz: float
    rotor_speed_rad_s: float
    switch_revolution: int | None
    switch_stamp_ns: int | None
    end_stamp_ns: int
    solve_s: float = 0.0


def capture_scenario(parameters: dict, healthy_revs: int, fault_revs: int,
                     fault_kind: str | None, *, context, start_ns: int,
                     node_name: str = wire.SIM_NODE, solve_timeout_s: float = 300.0,
                     **node_kwargs) -> CaptureResult:
    """Stream one scenario through RotorSimNode in simulated time, block by block of a
    quarter revolution (one ``/clock`` tick each), capturing what it publishes.

    The node starts with ``parameters`` (healthy: ``faults`` empty). Before the block
    holding the first sample of revolution ``healthy_revs``, ``faults`` is set to
    ``[fault_kind]`` through ``set_parameters``; the node solves it in its solver thread
    (the capture waits) and switches it in at that revolution boundary. The stream stops
    after revolution ``healthy_revs + fault_revs - 1``; messages stamped later (the rest of
    the last block, its ``/clock`` tick) are dropped. ``node_kwargs`` go to the node (e.g.
    ``start_parameter_services=False``).

    Parameters
    ----------
    parameters : dict
        Node parameters (``publish_clock`` true for ``/clock``).
    healthy_revs, fault_revs : int
        Revolutions before and after the fault switches in.
    fault_kind : str or None
        Fault kind (:data:`rotor_sim.faults.FAULT_KINDS`); None = healthy throughout.
    context : rclpy.Context
    start_ns : int
        Stamp of sample 0, ns.

    Raises
    ------
    RuntimeError
        The fault was refused, its solve failed or took more than ``solve_timeout_s`` (s),
        or it switched in elsewhere than at revolution ``healthy_revs``.
    """
    sink: list = []
    pubs = SimPublishers(
        wrench=_bytes_sink(wire.HUB_WRENCH, sink), tip=_bytes_sink(wire.TIP_STATE, sink),
        loads=_bytes_sink(wire.BLADE_LOADS, sink),
        diagnostics=_serialiser(wire.DIAGNOSTICS, sink, _deterministic_diagnostics),
        clock=_bytes_sink(wire.CLOCK, sink), serialized=True)
    node = RotorSimNode(parameters, autostart=False, context=context, node_name=node_name,
                        publishers=pubs, start_ns=int(start_ns), **node_kwargs)
    try:
        st = node.stream
        N = st.samples_per_rev
        n = node.encoder.tick

        def first_index_of_rev(rev):
            revs = st.revolution_of(np.arange(0, (rev + 2) * N + 8))
            return int(np.nonzero(revs >= rev)[0][0])

        switch_index = first_index_of_rev(healthy_revs) if fault_kind else None
        end_index = first_index_of_rev(healthy_revs + fault_revs)   # first not recorded
        end_stamp = node.stamp_ns(end_index - 1)
        switched, solve_s = False, 0.0
        while True:
            k0 = st.next_index
            if fault_kind and not switched and k0 + n > switch_index:
                if k0 > switch_index:
                    raise RuntimeError("missed the switch revolution")
                t0 = time.perf_counter()
                res = node.set_parameters([Parameter("faults", Parameter.Type.STRING_ARRAY,
                                                     [fault_kind])])
                if not res[0].successful:
                    raise RuntimeError(f"fault {fault_kind} refused: {res[0].reason}")
                try:
                    node.wait_solved(solve_timeout_s)
                except RuntimeError as e:
                    raise RuntimeError(f"fault {fault_kind}: {e}") from None
                if not st.pending:
                    raise RuntimeError(f"fault {fault_kind}: solved but not queued")
                solve_s = time.perf_counter() - t0
                switched = True
            node.publish_block(n)
            if k0 + n >= end_index:
                break
        switch = None
        if fault_kind:
            switch = st.switches[-1]
            if switch.revolution != healthy_revs or switch.index != switch_index:
                raise RuntimeError(f"fault switched in at revolution {switch.revolution}, "
                                   f"expected {healthy_revs}")
        records = []
        for topic, data in sink:
            t = bag_io.cdr_stamp_ns(data)
            if t <= end_stamp:
                records.append((t, topic, data))
        records.sort(key=lambda r: r[0])             # stable: publication order at ties
        return CaptureResult(records, N, st.sample_rate_hz, st.omega_nominal,
                             switch.revolution if switch else None,
                             node.stamp_ns(switch.index) if switch else None, end_stamp,
                             solve_s)
    finally:
        node.destroy_node()
