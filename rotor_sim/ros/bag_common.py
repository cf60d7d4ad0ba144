"""What the bag recorder and replayer share: rclpy message classes and QoS conversions.

* :func:`message_class` -- a bag's type name -> the rclpy message class;
* :func:`rosbags_qos` / :func:`rclpy_qos` -- QoS profiles between rclpy and ``rosbags``
  (what a bag stores as offered QoS);
* :func:`subscription_qos` -- a subscription QoS matching every publisher found (as
  rosbag2 adapts it).
"""
from __future__ import annotations

import importlib

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from ..bag_io import BagError

__all__ = ["message_class", "rclpy_qos", "rosbags_qos", "subscription_qos"]


def message_class(msgtype: str):
    """``'geometry_msgs/msg/WrenchStamped'`` -> the rclpy message class (BagError if the
    type has no Python type support here, e.g. the package's record types)."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError):
        raise BagError(f"no rclpy type support for {msgtype}") from None


def _nanos(d) -> int:
    return int(getattr(d, "nanoseconds", 0))


def rosbags_qos(profile):
    """rclpy QoSProfile -> rosbags Qos (the enum values coincide)."""

    def t(d):
        s, ns = divmod(_nanos(d), 1_000_000_000)
        return QosTime(int(s), int(ns))

    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               t(profile.deadline), t(profile.lifespan), QosLiveliness(int(profile.liveliness)),
               t(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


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
