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


def qos(reliability: str = "reliable", durability: str = "volatile",
        history: str = "keep_last", depth: int = 10) -> Qos:
    """A rosbags ``Qos`` (what ``metadata.yaml`` stores as offered_qos_profiles)."""
    zero = QosTime(0, 0)
    return Qos(QosHistory[history.upper()], int(depth), QosReliability[reliability.upper()],
               QosDurability[durability.upper()], zero, zero, QosLiveliness.AUTOMATIC, zero,
               False)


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
