"""A late air-data computer: republishes the sim's flight condition a fixed wall time late.

``python flight_condition_relay.py DELAY_S OUT_TOPIC [--ros-args ...]`` subscribes to
:data:`rotor_sim.wire.FLIGHT_CONDITION` (raw CDR, the data QoS) and publishes every message
unchanged (same bytes, same stamp) on ``OUT_TOPIC`` ``DELAY_S`` wall seconds after it
arrived, in arrival order. A test process for the RTB's regime recognition: the data arrive
on time, the report of the regime they belong to many revolutions later. Exit 0 on SIGINT
or SIGTERM.
"""
from __future__ import annotations

import collections
import signal
import sys
import time

import rclpy
from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from rotor_sim import wire

#: how often due messages are sent (steady s): fine against the delay
PERIOD_S = 0.01


def main() -> int:
    delay_s, out_topic = float(sys.argv[1]), sys.argv[2]
    rclpy.init(args=sys.argv)
    node = rclpy.create_node("flight_condition_relay")
    qos = QoSProfile(depth=wire.DATA_QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
    held: collections.deque = collections.deque()
    pub = node.create_publisher(Vector3Stamped, out_topic, qos)
    node.create_subscription(Vector3Stamped, wire.FLIGHT_CONDITION,
                             lambda m: held.append((time.monotonic() + delay_s, m)), qos,
                             raw=True)

    def send():
        now = time.monotonic()
        while held and held[0][0] <= now:
            pub.publish(held.popleft()[1])
    node.create_timer(PERIOD_S, send, clock=Clock(clock_type=ClockType.STEADY_TIME))
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
