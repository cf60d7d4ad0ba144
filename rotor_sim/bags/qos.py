"""Offered QoS profiles (what ``metadata.yaml`` stores as ``offered_qos_profiles``)."""
from __future__ import annotations

from collections.abc import Sequence

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from .. import wire


def _time(ns: int) -> QosTime:
    s, rest = divmod(int(ns), 1_000_000_000)
    return QosTime(int(s), int(rest))


def _member(enum, value):
    """``value`` as a member of the rosbags ``enum`` (a plain Enum): a member, or its
    integer value (rclpy's policies are IntEnums with the same values)."""
    return value if isinstance(value, enum) else enum(int(value))


def rosbags_profile(history, depth: int, reliability, durability, *, deadline_ns: int = 0,
                    lifespan_ns: int = 0, liveliness=QosLiveliness.AUTOMATIC,
                    liveliness_lease_ns: int = 0,
                    avoid_ros_namespace_conventions: bool = False) -> Qos:
    """A rosbags ``Qos`` from its policies (enum members or their integer values, which
    are rclpy's too) and its durations in ns -- the one place the profile is built."""
    return Qos(_member(QosHistory, history), int(depth), _member(QosReliability, reliability),
               _member(QosDurability, durability), _time(deadline_ns), _time(lifespan_ns),
               _member(QosLiveliness, liveliness), _time(liveliness_lease_ns),
               bool(avoid_ros_namespace_conventions))


def qos(reliability: str = "reliable", durability: str = "volatile",
        history: str = "keep_last", depth: int = 10) -> Qos:
    """A rosbags ``Qos`` by policy names (what ``metadata.yaml`` stores as
    offered_qos_profiles)."""
    return rosbags_profile(QosHistory[history.upper()], depth,
                           QosReliability[reliability.upper()],
                           QosDurability[durability.upper()])


def sim_offered_qos() -> dict[str, list[Qos]]:
    """The rotor_sim_node publishers' QoS per topic (data and flight condition,
    :data:`rotor_sim.wire.DATA_TOPICS`: reliable keep-last
    :data:`rotor_sim.wire.DATA_QOS_DEPTH`; /diagnostics and /clock: reliable keep-last
    :data:`rotor_sim.wire.STATUS_QOS_DEPTH`; all volatile)."""
    data = [qos(depth=wire.DATA_QOS_DEPTH)]
    status = [qos(depth=wire.STATUS_QOS_DEPTH)]
    return {**{t: data for t in wire.DATA_TOPICS}, wire.DIAGNOSTICS: status,
            wire.CLOCK: status}


def qos_summary(profiles: Sequence[Qos]) -> str:
    """``reliable/volatile/keep_last(100)`` of the first profile ('' when none)."""
    if not profiles:
        return ""
    q = profiles[0]
    return (f"{q.reliability.name.lower()}/{q.durability.name.lower()}/"
            f"{q.history.name.lower()}({q.depth})")
