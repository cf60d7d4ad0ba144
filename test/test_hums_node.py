"""hums_node over real rclpy, in process: a test node streams physics-synthesised
JointState/WrenchStamped messages (healthy, then faulted) and reads /diagnostics.

Runs in its own rclpy context on a private DDS domain so that other ROS tests on the
machine cannot cross-talk.
"""
import math
import os
import signal
import subprocess
import sys
import time

import graph_support
import hums_support as hs
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from rotor_hums.channels import DEFAULT_LAYOUT as L
from rotor_hums.ros.hums_node import HumsNode
from rotor_hums.synthetic import synthetic_stream
from rotor_sim import wire
from rotor_sim.codec.diagnostics import serialize_diagnostic_array
from rotor_sim.ros.diagnostics import to_diagnostic_array
from rotor_sim.status import STALE, WARN, StatusReport, value_pairs
from rotor_sim.wire import (
    HW_ROTOR,
    HW_SENSORS,
    TASK_DATA,
    TASK_ISOLATION,
    TASK_TRACK,
    TASK_USAGE,
    hw_blade,
    status_name,
    task_blade,
    task_of,
)

pytestmark = pytest.mark.node

TIP = wire.tip_joint_names(4)
LOADS = wire.load_joint_names(4)
TI = [L.index[n] for n in TIP[1:]]
LI = [L.index[n] for n in LOADS]


@pytest.fixture(scope="module")
def ctx():
    c = rclpy.Context()
    rclpy.init(context=c, domain_id=graph_support.reserve_domain("test_hums_node"))
    yield c
    rclpy.try_shutdown(context=c)


class Source(Node):
    """Publishes the three rotor streams and records /diagnostics."""

    def __init__(self, context):
        super().__init__("hums_test_source", context=context)
        qos = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
        self.tip = self.create_publisher(JointState, wire.TIP_STATE, qos)
        self.loads = self.create_publisher(JointState, wire.BLADE_LOADS, qos)
        self.hub = self.create_publisher(WrenchStamped, wire.HUB_WRENCH, qos)
        self.arrays = []
        self.create_subscription(DiagnosticArray, wire.DIAGNOSTICS, self.arrays.append, 50)

    def publish_instant(self, t_ns, psi, omega, v):
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        m.name = TIP
        m.position = [float(psi)] + [float(x) for x in v[TI]]
        m.velocity = [float(omega)] + [0.0] * 12
        self.tip.publish(m)
        m2 = JointState()
        m2.header.stamp = m.header.stamp
        m2.name = LOADS
        m2.effort = [float(x) for x in v[LI]]
        self.loads.publish(m2)
        w = WrenchStamped()
        w.header.stamp = m.header.stamp
        w.header.frame_id = wire.HUB_FRAME
        f = v[L.hub_columns]
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = map(float, f[:3])
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = map(float, f[3:])
        self.hub.publish(w)

    def status(self, task):
        """The last status of ``task`` (matched with ``wire.task_of``: any node name)."""
        for arr in reversed(self.arrays):
            for s in arr.status:
                if task_of(s.name) == task:
                    return s
        return None


def _spin_until(ex, pred, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
        if pred():
            return True
    return False


def _stream(ex, src, s, t_offset_ns, per_burst=64):
    for i in range(0, len(s), per_burst):
        for j in range(i, min(i + per_burst, len(s))):
            src.publish_instant(s.stamp_ns[j] + t_offset_ns, s.azimuth[j], s.omega, s.values[j])
        for _ in range(3 * per_burst + 10):
            ex.spin_once(timeout_sec=0.0)


def _values(st):
    return {kv.key: kv.value for kv in st.values}


def test_hums_node_learns_names_the_fault_and_reports_stale(ctx):
    hs.feature_map()                                   # make sure the cache holds it
    hums = HumsNode(context=ctx, parameter_overrides=[
        Parameter("feature_map_cache_dir", value=str(hs.CACHE_DIR)),
        Parameter("publish_rate", value=4.0)])
    src = Source(ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(hums)
    ex.add_node(src)
    try:
        assert hums.core.map_state == "ready"          # loaded from the cache at start
        assert _spin_until(ex, lambda: src.tip.get_subscription_count() >= 1
                           and src.hub.get_subscription_count() >= 1
                           and src.status(TASK_DATA) is not None, 10.0)
        # no data yet: the data status says so
        assert src.status(TASK_DATA).level == DiagnosticStatus.STALE

        t0 = hums.get_clock().now().nanoseconds
        healthy = synthetic_stream(hs.baseline(), 26, psi0=0.4)
        _stream(ex, src, healthy, t0)
        src.arrays.clear()
        assert _spin_until(ex, lambda: src.status(TASK_ISOLATION) is not None
                           and _values(src.status(TASK_ISOLATION))["state"]
                           == "healthy", 5.0), src.status(TASK_ISOLATION)
        iso = src.status(TASK_ISOLATION)
        assert iso.level == DiagnosticStatus.OK and "healthy" in iso.message
        assert iso.hardware_id == HW_ROTOR
        assert _values(iso)["baseline"] == "learned"

        sol = hs.fault_solution("friction_lag_hinge", (2,), 300.0)
        dt = 2 * math.pi / 64 / healthy.omega
        faulted = synthetic_stream(sol, 12, t0_ns=int(healthy.stamp_ns[-1] + dt * 1e9),
                                   psi0=float(healthy.azimuth[-1]) + 2 * math.pi / 64)
        _stream(ex, src, faulted, t0)
        src.arrays.clear()

        def settled():          # every complete revolution processed, verdict published
            d, i = src.status(TASK_DATA), src.status(TASK_ISOLATION)
            return (d is not None and int(_values(d)["revolutions_processed"]) >= 36
                    and _values(i)["state"] == "fault")
        assert _spin_until(ex, settled, 5.0), src.status(TASK_ISOLATION)
        arr = src.arrays[-1]
        tasks = (TASK_ISOLATION, TASK_TRACK, *map(task_blade, range(1, 5)), TASK_DATA,
                 TASK_USAGE)
        assert [s.name for s in arr.status] == [status_name(hums.get_name(), t) for t in tasks]
        by_name = {task_of(s.name): s for s in arr.status}
        iso = by_name[TASK_ISOLATION]
        v = _values(iso)
        assert iso.level in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR)
        assert "friction lag hinge on blade 2" in iso.message
        assert v["fault_kind"] == "friction_lag_hinge" and v["fault_blades"] == "2"
        assert float(v["fault_confidence"]) > 0.9
        assert 200 < float(v["fault_magnitude"]) < 400
        data = _values(by_name[TASK_DATA])
        assert int(data["revolutions_processed"]) >= 36
        assert int(data["revolutions_skipped"]) == 0
        assert float(data["rotor_speed_rad_s"]) == pytest.approx(healthy.omega)
        hw = {TASK_ISOLATION: HW_ROTOR, TASK_TRACK: HW_ROTOR, TASK_DATA: HW_SENSORS,
              TASK_USAGE: HW_ROTOR,
              **{task_blade(k): hw_blade(k) for k in range(1, 5)}}
        for s in arr.status:
            assert isinstance(s.level, bytes) and s.hardware_id == hw[task_of(s.name)]
            assert all(kv.value.lower() != "nan" for kv in s.values)
        b2 = by_name[task_blade(2)]
        assert "lag_damper_change" in _values(b2)

        # the stream stops: STALE (published at once when due; the latency is measured
        # by the multi-process test, no wall-clock bound here)
        src.arrays.clear()
        assert _spin_until(ex, lambda: src.status(TASK_DATA) is not None
                           and src.status(TASK_DATA).level == DiagnosticStatus.STALE,
                           30.0)
    finally:
        ex.shutdown()
        hums.destroy_node()
        src.destroy_node()


def test_parameters_are_described_and_checked(ctx):
    hums = HumsNode(context=ctx, parameter_overrides=[Parameter("feature_map", value="none")])
    try:
        d = hums.describe_parameter("average_revs")
        assert d.read_only and d.integer_range[0].from_value == 1 and d.description
        d = hums.describe_parameter("advance_ratio")
        assert d.floating_point_range[0].to_value == pytest.approx(0.4)
        r = hums.set_parameters([Parameter("detection_sigma", value=8.0)])[0]
        assert r.successful and hums.core.config.isolation.detection_sigma == 8.0
        r = hums.set_parameters([Parameter("detection_sigma", value=float("nan"))])[0]
        assert not r.successful and "nan" in r.reason.lower()
        r = hums.set_parameters([Parameter("average_revs", value=4)])[0]
        assert not r.successful                     # read-only
        assert hums.core.map_state == "none"
    finally:
        hums.destroy_node()


def test_main_runs_and_stops_cleanly_on_sigint():
    """The console-script entry point: starts, spins, exits 0 on Ctrl-C."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(graph_support.reserve_domain("test_hums_node:sigint")))
    proc = subprocess.Popen([sys.executable, "-m", "rotor_hums.ros.hums_node", "--ros-args",
                             "-p", "feature_map:=none", "-p", "average_revs:=4"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        deadline = time.monotonic() + 30
        line = ""
        while time.monotonic() < deadline and "average_revs=4" not in line:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
        assert "average_revs=4" in line, line
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
        assert proc.returncode == 0, out
        assert "Traceback" not in out, out
    finally:
        if proc.poll() is None:
            proc.kill()


def test_bad_start_up_configuration_is_one_clear_line(tmp_path):
    """An unreadable baseline file: exit status 2 and a one-line reason, no traceback."""
    env = dict(os.environ,
               ROS_DOMAIN_ID=str(graph_support.reserve_domain("test_hums_node:bad_config")))
    r = subprocess.run([sys.executable, "-m", "rotor_hums.ros.hums_node", "--ros-args", "-p",
                        f"baseline:={tmp_path / 'missing.json'}"],
                       capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "RTPS_TRANSPORT_SHM" not in ln]
    assert len(lines) == 1 and "invalid configuration" in lines[0] and "Traceback" not in r.stderr


def test_typed_subscriptions_count_undecodable_messages(ctx):
    """raw_subscriptions false: an undecodable message is counted, the node keeps going."""
    hums = HumsNode(context=ctx, parameter_overrides=[
        Parameter("feature_map", value="none"), Parameter("raw_subscriptions", value=False)])
    src = Source(ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(hums)
    ex.add_node(src)
    try:
        assert _spin_until(ex, lambda: src.tip.get_subscription_count() >= 1, 10.0)
        s = synthetic_stream(hs.baseline(), 3)
        _stream(ex, src, s, 10**9)
        src.tip.publish(b"\x00\x01\x00\x00 not a JointState")
        assert _spin_until(ex, lambda: hums.core.quality["malformed_messages"] >= 1, 30.0)
        assert hums.core.tach.total > 0
    finally:
        ex.shutdown()
        hums.destroy_node()
        src.destroy_node()


def test_diagnostic_array_bytes_are_the_typed_message():
    """The CDR bytes both nodes publish decode (rclpy) to exactly the typed array: strings
    of every length mod 4 (padding), non-ASCII text, statuses without values, an empty
    array, stamps past 2**31 ns, and a real HUMS publication (fault isolation, track and
    balance, four blades, data)."""
    from rclpy.serialization import deserialize_message

    from rotor_hums.core import HumsCore
    from rotor_hums.hums_config import HumsConfig
    from rotor_hums.reports import status_reports

    odd = [StatusReport("n" * k, k % 4, "m" * (2 * k + 1), [("k" * j, "v" * (k + j))
                                                           for j in range(k % 5)], "h" * k)
           for k in range(9)]
    core = HumsCore(HumsConfig())
    s = synthetic_stream(hs.baseline(), 60, 64, rng=0)
    s.values[30 * 64:, 5] *= 1.3                  # a change: moderate/significant cells
    core.feed(s.stamp_ns, s.azimuth, s.values, s.omega, final=True)
    hums = status_reports(core)
    assert any(r.values for r in hums[2:-1]), "blade statuses without values"
    for reps, stamp in (([], 0), (odd, 12_000_000_345), ([StatusReport("é: ß", WARN, "µ ● −",
                        [("ü", "—")], "hw")], 2_000_000_000_999_999_999), (hums, 5)):
        typed = to_diagnostic_array(reps, stamp)
        assert deserialize_message(serialize_diagnostic_array(reps, stamp),
                                   DiagnosticArray) == typed


def test_value_pairs_fast_paths_match_the_general_rules():
    """Exact-type shortcuts (str, float, int) give what the general rules give."""
    import numpy as np

    from rotor_sim.status import number_text

    vals = [("f", 1.5), ("nan", math.nan), ("inf", -math.inf), ("np", np.float64(2.25)),
            ("npnan", np.float64("nan")), ("t", True), ("npb", np.bool_(False)), ("i", 3),
            ("npi", np.int64(-7)), ("none", None), ("s", "x"), ("tiny", 1e-300),
            ("f32", np.float32(0.1)), ("big", 123456789.0)]
    assert value_pairs(vals) == [
        ("f", "1.5"), ("np", "2.25"), ("t", "true"), ("npb", "false"), ("i", "3"),
        ("npi", "-7"), ("s", "x"), ("tiny", "1e-300"), ("f32", number_text(np.float32(0.1))),
        ("big", "1.23457e+08")]


def test_status_reports_become_one_diagnostic_array():
    """The shared converter: order, names, the one-byte level rclpy wants, hardware ids,
    values as given (already text), the stamp split into sec/nanosec."""
    reps = [StatusReport("a: x", WARN, "m1", value_pairs([("f_N", 1.5), ("nan_N", math.nan),
                                                           ("n", 3), ("ok", True)]), "hw_a"),
            StatusReport("a: y", STALE, "m2")]
    arr = to_diagnostic_array(reps, 12_000_000_345)
    assert isinstance(arr, DiagnosticArray)
    assert (arr.header.stamp.sec, arr.header.stamp.nanosec) == (12, 345)
    assert [(s.name, s.level, s.message, s.hardware_id) for s in arr.status] == [
        ("a: x", bytes([WARN]), "m1", "hw_a"), ("a: y", bytes([STALE]), "m2", "")]
    assert [(kv.key, kv.value) for kv in arr.status[0].values] == [
        ("f_N", "1.5"), ("n", "3"), ("ok", "true")]                  # non-finite left out
    assert all(isinstance(s, DiagnosticStatus) for s in arr.status) and not arr.status[1].values
