"""HUMS ingest of rclpy-serialised messages, for :mod:`rotor_hums.benchmark`."""
from __future__ import annotations

import time

from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from rotor_sim.wire import HUB_FRAME

from ..core import HumsConfig, HumsCore


def serialized_ingest(s, tip_names, load_names, ti, li, hi, m, step):
    """Revolutions/s of :meth:`HumsCore.add_serialized` on rclpy-serialised messages of
    the samples ``s`` (``m`` instants, batches of ``step``)."""
    tip, loads, hub = [], [], []
    for j in range(m):
        sec, ns = divmod(int(s.stamp_ns[j]), 1_000_000_000)
        a = JointState()
        a.header.stamp.sec, a.header.stamp.nanosec = sec, ns
        a.name = tip_names
        a.position = [float(s.azimuth[j])] + [float(x) for x in s.values[j, ti]]
        a.velocity = [s.omega] + [0.0] * len(ti)
        b = JointState()
        b.header.stamp = a.header.stamp
        b.name = load_names
        b.effort = [float(x) for x in s.values[j, li]]
        w = WrenchStamped()
        w.header.stamp = a.header.stamp
        w.header.frame_id = HUB_FRAME
        f = [float(x) for x in s.values[j, hi]]
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = f[:3]
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = f[3:]
        tip.append(serialize_message(a))
        loads.append(serialize_message(b))
        hub.append(serialize_message(w))
    core = HumsCore(HumsConfig())
    t0 = time.perf_counter()
    for i in range(0, m, step):
        core.add_serialized(tip[i:i + step], loads[i:i + step], hub[i:i + step])
        core.process()
    return core.revolutions / (time.perf_counter() - t0)
