"""The QoS of the rotor graph in rclpy terms, written once, and its conversions to and
from the profiles a bag stores (``rosbags``).

* :data:`DATA_QOS` / :func:`data_qos` -- the sim's data topics
  (:data:`rotor_sim.wire.DATA_TOPICS`): reliable, volatile, keep-last
  :data:`rotor_sim.wire.DATA_QOS_DEPTH`; publishers and subscribers of the sample streams
  use it;
* :data:`STATUS_QOS` -- ``/diagnostics`` and ``/clock``: reliable, volatile, keep-last
  :data:`rotor_sim.wire.STATUS_QOS_DEPTH`;
* :func:`rosbags_qos` / :func:`rclpy_qos` -- profiles between rclpy and ``rosbags`` (what a
  bag stores as offered QoS; the ROS-free side is :mod:`rotor_sim.bags.qos`);
* :func:`subscription_qos` -- a subscription QoS matching every publisher found (as
  rosbag2 adapts it).
"""
from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from .. import wire
from ..bags.qos import rosbags_profile

__all__ = ["DATA_QOS", "STATUS_QOS", "data_qos", "rclpy_qos", "rosbags_qos",
           "subscription_qos"]


def data_qos(depth: int = wire.DATA_QOS_DEPTH) -> QoSProfile:
    """The data topics' profile (reliable, volatile, keep-last ``depth``)."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


DATA_QOS = data_qos()
STATUS_QOS = QoSProfile(depth=wire.STATUS_QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)


def _nanos(d) -> int:
    return int(getattr(d, "nanoseconds", 0))


def rosbags_qos(profile):
    """rclpy QoSProfile -> rosbags Qos (the enum values coincide)."""
    return rosbags_profile(
        profile.history, profile.depth, profile.reliability, profile.durability,
        deadline_ns=_nanos(profile.deadline), lifespan_ns=_nanos(profile.lifespan),
        liveliness=profile.liveliness,
        liveliness_lease_ns=_nanos(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def rclpy_qos(q, depth: int | None = None) -> QoSProfile:
    """rosbags Qos -> rclpy QoSProfile (durations left at the default). A profile recorded
    from discovery has history 'unknown' and depth 0: keep-last 1000 then."""
    hist = HistoryPolicy(q.history.value) if q.history.value in (1, 2) else HistoryPolicy.KEEP_LAST
    rel = (ReliabilityPolicy(q.reliability.value) if q.reliability.value in (1, 2)
           else ReliabilityPolicy.RELIABLE)
    dur = (DurabilityPolicy(q.durability.value) if q.durability.value in (1, 2)
           else DurabilityPolicy.VOLATILE)
    if depth is None:                 # discovery does not convey the depth: be generous
        depth = q.depth if q.history.value in (1, 2) and q.depth > 0 else 1000
    return QoSProfile(history=hist, depth=max(int(depth), 1), reliability=rel, durability=dur)


def subscription_qos(publishers, depth: int = 1000) -> QoSProfile:
    """A subscription QoS that matches every publisher found (rosbag2's adaptation):
    best effort if any publisher is best effort, transient-local only if all are."""
    rel, dur = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    if publishers:
        profiles = [p.qos_profile for p in publishers]
        if any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in profiles):
            rel = ReliabilityPolicy.BEST_EFFORT
        if all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles):
            dur = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel,
                      durability=dur, liveliness=LivelinessPolicy.AUTOMATIC)
