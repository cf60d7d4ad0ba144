"""rotor_sim_node over real rclpy, in-process (no mocks of rclpy).

One sim node in simulated time at ``RTF`` x real time and a probe node that records every
topic share a module-scoped graph on a private ROS domain (other sessions on the machine
may run graphs on the default one). Runtime changes go through ``node.set_parameters`` and
over the parameter services (``AsyncParameterClient``).
"""
from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
from pathlib import Path

import graph_support
import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from rotor_sim import api  # noqa: E402
from rotor_sim.faults import FAULT_KINDS, FaultSpec  # noqa: E402
from rotor_sim.harmonics import harmonics  # noqa: E402
from rotor_sim.ros.rotor_sim_node import (HARDWARE_ID, STATUS_SOLVER, STATUS_STREAM,  # noqa: E402
                                      STATUS_TRUTH, RotorSimNode, limit_blas_threads,
                                      to_parameters)
from rotor_sim.sim_params import validate_parameters  # noqa: E402

pytestmark = pytest.mark.node

RTF = 5.0
N = 64
NB = 4
DOMAIN = graph_support.reserve_domain("test_sim_node", env="SH60_TEST_ROS_DOMAIN")
CONFIG = Path(__file__).resolve().parents[1] / "config"
TIP_NAMES = ["rotor/azimuth"] + [f"blade_{k}/{c}" for k in range(1, NB + 1)
                                 for c in ("tip_flap", "tip_lag", "tip_twist")]
LOAD_NAMES = [f"blade_{k}/{c}" for k in range(1, NB + 1)
              for c in ("pitch_link", "lag_damper", "flap_moment_15")]


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def wait_for(cond, timeout=20.0, period=0.02):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(period)
    return bool(cond())


class Probe(Node):
    """Records every message of the sim's topics, keyed by stamp (ns)."""

    def __init__(self, context):
        super().__init__("sim_test_probe", context=context)
        qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.lock = threading.Lock()
        self.wrench, self.tip, self.loads = {}, {}, {}
        self.frames, self.tip_names, self.load_names = set(), [], []
        self.shapes = set()
        self.clock, self.diag = [], []
        self.nonfinite = 0
        self.create_subscription(WrenchStamped, "/rotor/hub_wrench", self.on_wrench, qos)
        self.create_subscription(JointState, "/rotor/blade_tip_state", self.on_tip, qos)
        self.create_subscription(JointState, "/rotor/blade_loads", self.on_loads, qos)
        self.create_subscription(Clock, "/clock", self.on_clock, qos)
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, 50)

    def _check(self, values):
        if not all(math.isfinite(v) for v in values):
            self.nonfinite += 1

    def on_wrench(self, m):
        f, t = m.wrench.force, m.wrench.torque
        v = (f.x, f.y, f.z, t.x, t.y, t.z)
        self._check(v)
        with self.lock:
            self.frames.add(m.header.frame_id)
            self.wrench[_ns(m.header.stamp)] = v

    def on_tip(self, m):
        self._check(m.position)
        self._check(m.velocity)
        with self.lock:
            self.tip_names = list(m.name)
            self.shapes.add(("tip", len(m.position), len(m.velocity), len(m.effort)))
            self.tip[_ns(m.header.stamp)] = (np.array(m.position), np.array(m.velocity))

    def on_loads(self, m):
        self._check(m.effort)
        with self.lock:
            self.load_names = list(m.name)
            self.shapes.add(("loads", len(m.position), len(m.velocity), len(m.effort)))
            self.loads[_ns(m.header.stamp)] = np.array(m.effort)

    def on_clock(self, m):
        with self.lock:
            self.clock.append(_ns(m.clock))

    def on_diag(self, m):
        with self.lock:
            self.diag.append(m)

    def latest_status(self, name):
        with self.lock:
            for arr in reversed(self.diag):
                for s in arr.status:
                    if s.name == name:
                        return s
        return None


@pytest.fixture(scope="module")
def context():
    limit_blas_threads(1)        # re-trims 3-7x faster on a small shared machine
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[], domain_id=DOMAIN)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope="module")
def graph(context):
    sim = RotorSimNode({"publish_clock": True, "real_time_factor": RTF}, context=context)
    probe = Probe(context)
    # the sim as deployed (a multi-threaded executor serving its parameter services); the
    # probe on its own single-threaded executor, which keeps up with the stream (rclpy's
    # multi-threaded executor dispatches only a few thousand callbacks per second here)
    ex = MultiThreadedExecutor(num_threads=2, context=context)
    ex.add_node(sim)
    ex_probe = SingleThreadedExecutor(context=context)
    ex_probe.add_node(probe)
    threads = [threading.Thread(target=e.spin, daemon=True) for e in (ex, ex_probe)]
    for th in threads:
        th.start()
    yield sim, probe
    ex.shutdown()
    ex_probe.shutdown()
    sim.destroy_node()
    probe.destroy_node()
    for th in threads:
        th.join(5)


def index_of(sim, stamp_ns):
    return int(round((stamp_ns - sim.start_ns) / (sim.stream.sample_period_s * 1e9)))


def revolution(sim, probe, first_index, timeout=20.0):
    """Arrays of the N samples from ``first_index`` (waits until all three topics have them)."""
    stamps = [sim.stamp_ns(first_index + j) for j in range(N)]
    ok = wait_for(lambda: all(s in probe.wrench and s in probe.tip and s in probe.loads
                              for s in stamps), timeout)
    assert ok, "revolution not received on all three topics"
    with probe.lock:
        pos = np.array([probe.tip[s][0] for s in stamps])
        vel = np.array([probe.tip[s][1] for s in stamps])
        eff = np.array([probe.loads[s] for s in stamps])
        hub = np.array([probe.wrench[s] for s in stamps])
    return pos, vel, eff, hub


def channels(pos, vel, eff, hub):
    tip = pos[:, 1:].reshape(N, NB, 3)
    rate = vel[:, 1:].reshape(N, NB, 3)
    ld = eff.reshape(N, NB, 3)
    return {"azimuth": pos[:, 0], "omega": vel[:, 0],
            "tip_flap": tip[..., 0].T, "tip_lag": tip[..., 1].T, "tip_twist": tip[..., 2].T,
            "tip_flap_rate": rate[..., 0].T, "pitch_link": ld[..., 0].T,
            "lag_damper": ld[..., 1].T, "flap_moment_15": ld[..., 2].T,
            **{f"hub_{a}": hub[:, i] for i, a in enumerate(("fx", "fy", "fz", "mx", "my", "mz"))}}


PHYS_CHANNELS = ("tip_flap", "tip_lag", "tip_twist", "pitch_link", "lag_damper",
                 "flap_moment_15", "hub_fx", "hub_fy", "hub_fz", "hub_mx", "hub_my", "hub_mz")


def assert_harmonics_equal(ch, sol, rel=1e-9):
    for name in PHYS_CHANNELS:
        m1, p1 = harmonics(ch[name], 8)
        m0, p0 = harmonics(sol.channel(name), 8)
        scale = max(np.max(m0), 1e-12)
        assert np.max(np.abs(m1 - m0)) <= rel * scale, name
        present = m0 > 1e-6 * scale
        assert np.max(np.abs(np.angle(np.exp(1j * (p1 - p0))))[present], initial=0) < 1e-6, name


def next_boundary(sim, ahead=2):
    return (sim.stream.next_index // N + ahead) * N


def set_and_wait(sim, params, timeout=30.0):
    """node.set_parameters atomically; wait until the change is streaming."""
    before = len(sim.stream.switches)
    res = sim.set_parameters_atomically(to_parameters(params))
    assert res.successful, res.reason
    assert wait_for(lambda: len(sim.stream.switches) > before and not sim.solving, timeout)
    return sim.stream.switches[-1]


# ---------------------------------------------------------------------------------- topics

def test_topics_names_types_frames(graph):
    sim, probe = graph
    assert wait_for(lambda: len(probe.loads) > 2 * N)
    topics = dict(probe.get_topic_names_and_types())
    assert topics["/rotor/hub_wrench"] == ["geometry_msgs/msg/WrenchStamped"]
    assert topics["/rotor/blade_tip_state"] == ["sensor_msgs/msg/JointState"]
    assert topics["/rotor/blade_loads"] == ["sensor_msgs/msg/JointState"]
    assert topics["/clock"] == ["rosgraph_msgs/msg/Clock"]
    assert topics["/diagnostics"] == ["diagnostic_msgs/msg/DiagnosticArray"]
    assert probe.frames == {"rotor_hub"}
    assert probe.tip_names == TIP_NAMES and probe.load_names == LOAD_NAMES
    assert probe.shapes == {("tip", 13, 13, 0), ("loads", 0, 0, 12)}


def test_same_stamp_for_the_three_topics_and_exact_spacing(graph):
    sim, probe = graph
    assert wait_for(lambda: len(probe.loads) > 4 * N)
    with probe.lock:
        w, t, lo = set(probe.wrench), set(probe.tip), set(probe.loads)
    lo_t = max(min(w), min(t), min(lo))
    hi_t = min(max(w), max(t), max(lo))
    win = lambda s: {x for x in s if lo_t <= x <= hi_t}  # noqa: E731
    assert win(w) == win(t) == win(lo) and len(win(w)) > 3 * N
    st = np.array(sorted(win(w)))
    steps = np.diff(st)
    dt_ns = sim.stream.sample_period_s * 1e9
    assert np.all(np.abs(steps - dt_ns) <= 1.0)       # no drops by default, exact stamps


def test_baseline_stream_harmonics_equal_physics(graph, baseline_solution):
    sim, probe = graph
    assert sim.active.faults == ()
    pos, vel, eff, hub = revolution(sim, probe, next_boundary(sim, 1))
    ch = channels(pos, vel, eff, hub)
    assert np.allclose(ch["azimuth"], 2 * np.pi * np.arange(N) / N, rtol=0, atol=1e-14)
    omega = baseline_solution.rotor.rotor_speed_rad_s
    assert np.allclose(ch["omega"], omega) and 27.0 < omega < 27.1       # rad/s (725 ft/s)
    assert_harmonics_equal(ch, baseline_solution)
    # SI units and the rotor_hub frame: thrust up ~ weight (N), drive torque reaction -z
    assert 7.0e4 < ch["hub_fz"].mean() < 8.0e4
    assert ch["hub_mz"].mean() < 0
    m0 = harmonics(baseline_solution.loads.tip_flap_rate_m_s, 8)[0]
    m1 = harmonics(ch["tip_flap_rate"], 8)[0]
    assert np.max(np.abs(m1 - m0)) < 1e-9 * np.max(m0)


def test_clock_in_simulated_time(graph):
    sim, probe = graph
    assert sim.sim_time
    assert wait_for(lambda: len(probe.clock) > 20)
    with probe.lock:
        clk = list(probe.clock)
        first = min(probe.tip)
    newest = sim.stamp_ns(sim.stream.next_index)
    assert np.all(np.diff(clk) > 0)
    assert first - 1e9 < clk[0] and clk[-1] <= newest     # the clock leads by <= 1/4 rev
    # one /clock tick per quarter revolution, set to the last stamp of its samples
    ticks = sorted(index_of(sim, c) + 1 for c in clk[-10:])
    assert all(t % (N // 4) == 0 for t in ticks)


def test_diagnostics(graph):
    sim, probe = graph
    assert wait_for(lambda: all(probe.latest_status(n) is not None
                                for n in (STATUS_TRUTH, STATUS_SOLVER, STATUS_STREAM)))
    truth = probe.latest_status(STATUS_TRUTH)
    solver = probe.latest_status(STATUS_SOLVER)
    stream = probe.latest_status(STATUS_STREAM)
    for s in (truth, solver, stream):
        assert s.hardware_id == HARDWARE_ID
    assert truth.level == DiagnosticStatus.OK and "healthy" in truth.message
    tv = {kv.key: kv.value for kv in truth.values}
    assert tv["faults"] == "none" and float(tv["advance_ratio"]) == 0.3
    sv = {kv.key: kv.value for kv in solver.values}
    assert solver.level == DiagnosticStatus.OK and sv["trim_converged"] == "true"
    assert abs(float(sv["collective_theta0_deg"]) - 8.25) < 0.05
    assert float(sv["solve_time_s"]) > 0 and sv["last_error"] == "none"
    xv = {kv.key: kv.value for kv in stream.values}
    assert xv["time_mode"] == "sim" and int(xv["samples_per_rev"]) == N
    # 1 Hz in stream (simulated) time
    assert wait_for(lambda: len(probe.diag) >= 5)
    with probe.lock:
        t = [_ns(a.header.stamp) for a in probe.diag]
    periodic = np.diff(sorted(set(t)))
    assert np.any(np.abs(periodic - 1e9) < 0.3e9)


# ---------------------------------------------------------------------------------- runtime

def test_fault_set_at_runtime_switches_at_revolution_boundary(graph, baseline_solution):
    sim, probe = graph
    k_request = sim.stream.next_index
    sw = set_and_wait(sim, {"faults": ["torsion_crack"], "torsion_crack.blade": 2})
    assert sw.index % N == 0 and sw.index > k_request
    assert sim.active.faults == (FaultSpec("torsion_crack", (2,), 0.25, 0.5),)
    expected = api.solve_with_faults([FaultSpec("torsion_crack", (2,))],
                                     baseline=baseline_solution)
    # the revolution before the switch is the baseline, the one from it the damaged rotor
    before = channels(*revolution(sim, probe, sw.index - N))
    after = channels(*revolution(sim, probe, sw.index))
    assert_harmonics_equal(before, baseline_solution)
    assert_harmonics_equal(after, expected, rel=1e-7)
    # continuous azimuth across the switch
    assert before["azimuth"][-1] == pytest.approx(2 * np.pi * (N - 1) / N)
    assert after["azimuth"][0] == 0.0
    # ground truth follows the stream
    assert wait_for(lambda: "torsion_crack" in (probe.latest_status(STATUS_TRUTH).message))
    truth = probe.latest_status(STATUS_TRUTH)
    tv = {kv.key: kv.value for kv in truth.values}
    assert tv["faults"] == "torsion_crack" and tv["torsion_crack.blades"] == "2"
    assert float(tv["torsion_crack.magnitude"]) == 0.25
    assert tv["torsion_crack.unit"] == FAULT_KINDS["torsion_crack"].unit
    assert float(tv["torsion_crack.location_x_over_r"]) == 0.5
    assert int(tv["active_since_stamp_ns"]) == sim.stamp_ns(sw.index)
    assert "blade 2" in truth.message


def test_fault_changed_over_parameter_service(graph):
    sim, probe = graph
    client = AsyncParameterClient(probe, "rotor_sim_node")
    assert client.wait_for_services(timeout_sec=10.0)
    before = len(sim.stream.switches)
    fut = client.set_parameters_atomically([
        Parameter("faults", Parameter.Type.STRING_ARRAY, ["track_split"]),
        Parameter("track_split.blades", Parameter.Type.INTEGER_ARRAY, [2, 4])])
    assert wait_for(fut.done, 10.0)
    assert fut.result().result.successful
    assert wait_for(lambda: len(sim.stream.switches) > before and not sim.solving, 30.0)
    assert sim.active.faults == (FaultSpec("track_split", (2, 4), 0.635, None),)
    assert sim.stream.switches[-1].index % N == 0
    # a refusal over the wire carries the reason
    fut = client.set_parameters([Parameter("faults", Parameter.Type.STRING_ARRAY, ["nope"])])
    assert wait_for(fut.done, 10.0)
    (res,) = fut.result().results
    assert not res.successful and "valid kinds" in res.reason and "torsion_crack" in res.reason
    # back to healthy
    set_and_wait(sim, {"faults": []})
    assert sim.active.faults == ()
    assert wait_for(lambda: "healthy" in probe.latest_status(STATUS_TRUTH).message)


BAD = [
    ({"faults": ["nope"]}, ["valid kinds", "torsion_crack", "friction_pitch_control"]),
    ({"faults": ["torsion_crack", "torsion_crack"]}, ["more than once"]),
    ({"torsion_crack.blade": 5}, ["Min: 1", "Max: 4"]),
    ({"torsion_crack.blade": 0}, ["Min: 1", "Max: 4"]),
    ({"torsion_crack.magnitude": 2.0}, ["Min: 0.0", "Max: 0.99"]),
    ({"torsion_crack.magnitude": float("nan")}, ["Min: 0.0", "Max: 0.99", "nan"]),
    ({"friction_lag_hinge.magnitude": -5.0}, ["Max: 5000"]),
    ({"bending_crack.location": 0.99}, ["Max: 0.95"]),
    ({"track_split.blades": [1, 2]}, ["[1, 3] or [2, 4]"]),
    ({"track_split.blades": [1, 7]}, ["1..4"]),
    ({"advance_ratio": 0.6}, ["Max: 0.4"]),
    ({"noise.tip_flap": float("nan")}, ["noise.tip_flap"]),
    ({"samples_per_rev": 128}, ["read-only"]),
    ({"seed": 3}, ["read-only"]),
]


@pytest.mark.parametrize("change,reason", BAD, ids=[str(c) for c, _ in BAD])
def test_bad_values_refused_stream_continues(graph, change, reason):
    sim, probe = graph
    before = {k: sim.get_parameter(k).value for k in change}
    active, switches = sim.active, len(sim.stream.switches)
    n0 = sim.samples_published
    res = sim.set_parameters_atomically(to_parameters(change))
    assert not res.successful
    for frag in reason:
        assert frag in res.reason, (frag, res.reason)
    after = {k: sim.get_parameter(k).value for k in change}
    assert [list(v) if isinstance(v, (list, tuple)) else v for v in after.values()] == \
        [list(v) if isinstance(v, (list, tuple)) else v for v in before.values()]
    assert wait_for(lambda: sim.samples_published > n0 + N)
    assert sim.active is active and len(sim.stream.switches) == switches and not sim.solving


def test_real_time_factor_change_in_sim_time(graph):
    sim, probe = graph
    assert sim.set_parameters([Parameter("real_time_factor", value=10.0)])[0].successful
    assert sim.set_parameters([Parameter("real_time_factor", value=RTF)])[0].successful
    res = sim.set_parameters([Parameter("real_time_factor", value=-1.0)])[0]
    assert not res.successful


def _fake_failures(baseline):
    nan = copy_with_nan(baseline)
    unconverged = dataclasses.replace(baseline)
    unconverged.trim = dataclasses.replace(baseline.trim, converged=False)

    def raises(*a, **k):
        raise RuntimeError("injected solver failure")
    return [(raises, "injected solver failure"),
            (lambda *a, **k: nan, "non-finite"),
            (lambda *a, **k: unconverged, "did not converge")]


def copy_with_nan(sol):
    out = dataclasses.replace(sol)
    L = sol.loads
    out.loads = dataclasses.replace(L, tip_flap_m=L.tip_flap_m * np.nan)
    return out


def test_failed_solve_keeps_last_good_and_reports_error(graph, baseline_solution, monkeypatch):
    sim, probe = graph
    assert sim.active.faults == ()
    for k, (fake, why) in enumerate(_fake_failures(baseline_solution)):
        monkeypatch.setattr(api, "solve_with_faults", fake)
        failed = sim._solves_failed
        n0 = sim.samples_published
        kind = ["bending_crack", "compound_crack", "stiffness_defect"][k]
        assert sim.set_parameters(to_parameters({"faults": [kind]}))[0].successful
        assert wait_for(lambda: sim._solves_failed > failed and not sim.solving)
        assert sim.active.faults == ()                    # last good state keeps streaming
        assert wait_for(lambda: sim.samples_published > n0 + 2 * N)
        assert wait_for(lambda: why in probe.latest_status(STATUS_SOLVER).message)
        st = probe.latest_status(STATUS_SOLVER)
        assert st.level == DiagnosticStatus.ERROR
        assert {kv.key: kv.value for kv in st.values}["requested_faults"] == kind
    monkeypatch.undo()
    set_and_wait(sim, {"faults": []})
    assert wait_for(lambda: probe.latest_status(STATUS_SOLVER).level == DiagnosticStatus.OK)
    assert probe.nonfinite == 0


def test_never_nan(graph):
    sim, probe = graph
    assert probe.nonfinite == 0 and sim.blocks_skipped == 0
    assert len(probe.tip) > 0


# ---------------------------------------------------------------------------------- start-up

def _context(args):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=args, domain_id=DOMAIN)
    return ctx


def test_faults_from_ros_args_at_start():
    ctx = _context(["rotor_sim_node", "--ros-args", "-p", "faults:=[torsion_crack]",
                    "-p", "torsion_crack.blade:=2", "-p", "torsion_crack.magnitude:=0.4"])
    try:
        node = RotorSimNode(context=ctx, node_name="rotor_sim_args", autostart=False)
        try:
            assert node.active.faults == (FaultSpec("torsion_crack", (2,), 0.4, 0.5),)
            assert node.get_parameter("faults").value == ["torsion_crack"]
            d = node.describe_parameter("torsion_crack.magnitude")
            assert d.type == ParameterType.PARAMETER_DOUBLE and "fraction of GJ lost" in d.description
            assert d.floating_point_range[0].to_value == 0.99
            assert node.describe_parameter("samples_per_rev").read_only
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _param_files():
    return sorted(p for p in CONFIG.glob("*.yaml") if p.name != "sh60_rotor.yaml")


@pytest.mark.parametrize("path", _param_files(), ids=lambda p: p.name)
def test_params_files_through_rclpy(path):
    """rclpy parses each file; the node's validation accepts what it parsed."""
    ctx = _context(["x", "--ros-args", "--params-file", str(path)])
    try:
        node = Node("rotor_sim_node", context=ctx)
        try:
            # what rcl parsed from the file for this node (an empty YAML list comes out
            # untyped; the sim node then keeps its empty default)
            parsed = node._parameter_overrides
            assert parsed, "the file sets nothing for rotor_sim_node"
            values = {n: p.value for n, p in parsed.items()
                      if p.type_ != Parameter.Type.NOT_SET}
            values = {k: list(v) if isinstance(v, (list, tuple)) else v for k, v in values.items()}
            cfg = validate_parameters(values)
            if path.name.startswith("fault_"):
                assert [s.kind for s in cfg.faults] == [path.stem[len("fault_"):]]
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize("files", [["fault_track_split.yaml"],
                                   ["params_noisy_sensors.yaml", "fault_torsion_crack.yaml"]])
def test_real_node_from_params_files(files):
    args = ["rotor_sim_node", "--ros-args"]
    for f in files:
        args += ["--params-file", str(CONFIG / f)]
    ctx = _context(args)
    try:
        node = RotorSimNode(context=ctx, autostart=False)
        try:
            kinds = [s.kind for s in node.active.faults]
            assert kinds == [files[-1][len("fault_"):-len(".yaml")]]
            if "params_noisy_sensors.yaml" in files:
                assert node.stream.realism.noise["tip_flap"] == 0.001
                assert node.stream.realism.drop_probability == 0.01
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_invalid_start_configuration_raises():
    ctx = _context([])
    try:
        with pytest.raises(ValueError, match="valid kinds"):
            RotorSimNode({"faults": ["bogus"]}, context=ctx, node_name="bad1", autostart=False)
        with pytest.raises(Exception, match="out of range"):
            RotorSimNode({"torsion_crack.blade": 5}, context=ctx, node_name="bad2",
                         autostart=False)
    finally:
        rclpy.try_shutdown(context=ctx)


def test_wall_clock_mode():
    ctx = _context([])
    try:
        node = RotorSimNode(context=ctx, node_name="rotor_sim_wall")
        try:
            assert not node.sim_time and node.pub_clock is None
            time.sleep(1.0)
            n = node.samples_published
            rate = node.stream.sample_rate_hz
            assert abs(n - rate * 1.0) < 0.25 * rate          # ~275 samples in ~1 s
            last = node.stamp_ns(node.stream.next_index - 1)
            assert abs(last - time.time_ns()) < 0.2e9          # stamps follow the wall clock
            res = node.set_parameters([Parameter("real_time_factor", value=2.0)])[0]
            assert not res.successful and "publish_clock" in res.reason
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
