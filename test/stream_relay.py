"""A relay between ``rotor_sim_node`` and ``hums_node`` that damages the rotor streams on
the way, as a separate process (run: ``python stream_relay.py --ros-args ...``).

The sim is started with its data topics remapped under :data:`RAW_PREFIX`
(``-r /rotor/hub_wrench:=/raw/rotor/hub_wrench`` ...: :func:`sim_remaps`); the relay takes
every queued serialised message of those topics on a steady-clock timer and publishes it
on the real topic, unchanged unless its parameters (set at run time through the standard
parameter services) say otherwise:

* ``drop`` (string array): topics whose messages are dropped (an outage);
* ``delay_topic`` (string), ``delay_s`` (double, s): that topic's messages published
  ``delay_s`` of wall time after they arrived (stamps unchanged: a late stream);
* ``garbage_fraction`` (double, 0..1): each data message replaced, with that probability,
  by random bytes of random length (``seed`` int seeds the generator).

``/diagnostics`` and ``/clock`` are not relayed (the sim's own go straight to the graph).
Counters of what was done are published nowhere: the tests judge the HUMS's statuses.
"""
from __future__ import annotations

import collections
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from rotor_sim import wire
from rotor_sim.ros import runtime

#: the sim's data topics are remapped under this prefix; the relay republishes them
RAW_PREFIX = "/raw"
#: relayed topics and their types
TOPICS = ((wire.TIP_STATE, JointState), (wire.BLADE_LOADS, JointState),
          (wire.HUB_WRENCH, WrenchStamped), (wire.FLIGHT_CONDITION, Vector3Stamped))
#: the data topics garbage may replace (the flight condition is left intact)
DATA_TOPICS = (wire.TIP_STATE, wire.BLADE_LOADS, wire.HUB_WRENCH)
#: period of the relay's take-and-publish timer (s): well below a revolution (0.23 s)
TICK_S = 0.01
#: the longest random garbage message (bytes): the size of a tip-state message
GARBAGE_MAX_BYTES = 300


def sim_remaps() -> list:
    """``--ros-args`` remap arguments that move the sim's data topics under the prefix."""
    out = []
    for topic, _ in TOPICS:
        out += ["-r", f"{topic}:={RAW_PREFIX}{topic}"]
    return out


class StreamRelay(Node):
    """The relay node: parameters as the module docstring says. Its subscriptions live on a
    companion node no executor spins (as ``hums_node``'s do), so every message is taken by
    the timer and none is dispatched to a callback instead."""

    def __init__(self):
        super().__init__("stream_relay")
        self.declare_parameter("drop", [""])
        self.declare_parameter("delay_topic", "")
        self.declare_parameter("delay_s", 0.0)
        self.declare_parameter("garbage_fraction", 0.0)
        self.declare_parameter("seed", 0)
        self.rng = np.random.default_rng(int(self.get_parameter("seed").value))
        qos = QoSProfile(depth=wire.DATA_QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        self.subs, self.pubs, self.batches = [], {}, []
        self.intake = rclpy.create_node("stream_relay_intake", context=self.context,
                                        start_parameter_services=False, enable_rosout=False)
        for topic, typ in TOPICS:
            sub = self.intake.create_subscription(typ, RAW_PREFIX + topic, lambda _m: None,
                                                  qos, raw=True)
            self.subs.append((sub, typ))
            self.pubs[topic] = self.create_publisher(typ, topic, qos)
            self.batches.append([])
        self.held: collections.deque = collections.deque()     # (due monotonic, topic, bytes)
        self.create_timer(TICK_S, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _tick(self):
        runtime.take_raw_messages(self.subs, self.batches, 100_000)
        drop = set(self.get_parameter("drop").value) - {""}
        delay_topic = self.get_parameter("delay_topic").value
        delay = float(self.get_parameter("delay_s").value)
        garbage = float(self.get_parameter("garbage_fraction").value)
        now = time.monotonic()
        for (topic, _), lst in zip(TOPICS, self.batches):
            msgs, lst[:] = list(lst), []
            if topic in drop:
                continue
            for m in msgs:
                if garbage > 0 and topic in DATA_TOPICS and self.rng.random() < garbage:
                    n = int(self.rng.integers(1, GARBAGE_MAX_BYTES))
                    m = self.rng.integers(0, 256, n, dtype=np.uint8).tobytes()
                if topic == delay_topic and delay > 0:
                    self.held.append((now + delay, topic, m))
                else:
                    self.pubs[topic].publish(m)
        # held messages go out in arrival order once due (all of them when the delay ends)
        while self.held and (self.held[0][0] <= now or delay <= 0):
            _, topic, m = self.held.popleft()
            self.pubs[topic].publish(m)

    def destroy_node(self):
        self.intake.destroy_node()
        return super().destroy_node()


def main(args=None):
    return runtime.run(lambda stop: StreamRelay(), "stream_relay", args)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
