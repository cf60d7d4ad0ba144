"""The graph's QoS written once: rclpy profiles and the rosbags profiles a bag stores."""
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rotor_sim import wire
from rotor_sim.bags.qos import qos, qos_summary, rosbags_profile, sim_offered_qos
from rotor_sim.ros.qos import DATA_QOS, STATUS_QOS, rclpy_qos, rosbags_qos


def _policies(q):
    # liveliness: rclpy's profiles leave it at "system default", which DDS resolves to
    # automatic -- what discovery reports and a sim bag stores
    return q.history, q.depth, q.reliability, q.durability


def test_the_node_profiles_are_the_profiles_a_sim_bag_offers():
    offered = sim_offered_qos()
    assert _policies(rosbags_qos(DATA_QOS)) == _policies(offered[next(iter(wire.DATA_TOPICS))][0])
    assert _policies(rosbags_qos(STATUS_QOS)) == _policies(offered[wire.DIAGNOSTICS][0])
    assert qos_summary(offered[next(iter(wire.DATA_TOPICS))]) == \
        f"reliable/volatile/keep_last({wire.DATA_QOS_DEPTH})"


def test_a_profile_with_durations_survives_the_round_trip_through_a_bag():
    p = QoSProfile(depth=7, history=HistoryPolicy.KEEP_LAST,
                   reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL,
                   deadline=Duration(seconds=1, nanoseconds=5))
    q = rosbags_qos(p)
    assert (q.deadline.sec, q.deadline.nsec) == (1, 5)
    assert q == rosbags_profile(HistoryPolicy.KEEP_LAST, 7, ReliabilityPolicy.BEST_EFFORT,
                                DurabilityPolicy.TRANSIENT_LOCAL, deadline_ns=1_000_000_005,
                                liveliness=p.liveliness)
    back = rclpy_qos(q)
    assert (back.depth, back.reliability, back.durability, back.history) == (
        7, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.TRANSIENT_LOCAL,
        HistoryPolicy.KEEP_LAST)


def test_policy_names_build_the_same_profile_as_their_values():
    assert qos("best_effort", "transient_local", depth=3) == rosbags_profile(
        HistoryPolicy.KEEP_LAST, 3, ReliabilityPolicy.BEST_EFFORT,
        DurabilityPolicy.TRANSIENT_LOCAL)
