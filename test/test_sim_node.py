"""rotor_sim_node over real rclpy, in-process (no mocks of rclpy).

One sim node in simulated time at ``RTF`` x real time and a probe node that records every
topic share a module-scoped graph on a private ROS domain (other sessions on the machine
may run graphs on the default one). Runtime changes go through ``node.set_parameters`` and
over the parameter services (``AsyncParameterClient``).
"""
from __future__ import annotations

import dataclasses
import math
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
from std_srvs.srv import Trigger  # noqa: E402

from rotor_sim import api, bag_io, truth, wire  # noqa: E402
from rotor_sim.blas import limit_blas_threads  # noqa: E402
from rotor_sim.faults import FAULT_KINDS, FaultSpec  # noqa: E402
from rotor_sim.harmonics import harmonics  # noqa: E402
from rotor_sim.ros.encoder import SimPublishers  # noqa: E402
from rotor_sim.ros.params import to_parameters  # noqa: E402
from rotor_sim.ros.rotor_sim_node import RotorSimNode  # noqa: E402
from rotor_sim.sim_params import validate_parameters  # noqa: E402

pytestmark = pytest.mark.node

RTF = 2.0          # the probe keeps up on a loaded 2-core machine (rclpy ~3-5k callbacks/s)
N = 64
NB = 4
DOMAIN = graph_support.reserve_domain("test_sim_node", env="SH60_TEST_ROS_DOMAIN")
CONFIG = Path(__file__).resolve().parents[1] / "config"
TIP_NAMES = ["rotor/azimuth"] + [f"blade_{k}/{c}" for k in range(1, NB + 1)
                                 for c in ("tip_flap", "tip_lag", "tip_twist")]
LOAD_NAMES = [f"blade_{k}/{c}" for k in range(1, NB + 1)
              for c in ("pitch_link", "lag_damper", "flap_moment_15")]
#: the statuses of a sim node with the default name (diagnostic_updater form)
STATUS_TRUTH = "rotor_sim_node: ground truth"
STATUS_SOLVER = "rotor_sim_node: solver"
STATUS_STREAM = "rotor_sim_node: stream"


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
        self.create_subscription(DiagnosticArray, wire.DIAGNOSTICS, self.on_diag, 50)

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
    assert topics[wire.DIAGNOSTICS] == [wire.DIAGNOSTIC_ARRAY_TYPE]
    assert probe.frames == {wire.HUB_FRAME}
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
    assert (truth.hardware_id, solver.hardware_id, stream.hardware_id) == \
        (wire.HW_ROTOR, wire.HW_ROTOR, wire.HW_SENSORS)
    assert truth.level == DiagnosticStatus.OK and "healthy" in truth.message
    tv = {kv.key: kv.value for kv in truth.values}
    assert tv["faults"] == "none" and float(tv["advance_ratio"]) == 0.3
    assert tv["change_pending"] == "false" and tv["request_failed"] == "false"
    sv = {kv.key: kv.value for kv in solver.values}
    assert solver.level == DiagnosticStatus.OK and sv["trim_converged"] == "true"
    assert abs(float(sv["collective_theta0_deg"]) - 8.25) < 0.05
    assert float(sv["solve_time_s"]) > 0 and sv["last_error"] == "none"
    xv = {kv.key: kv.value for kv in stream.values}
    assert xv["time_mode"] == "sim" and int(xv["samples_per_rev"]) == N
    # numbers as plain numbers, the unit in the key; nothing unknown spelled as nan
    assert float(xv["noise.tip_flap_m"]) == 0.0 and float(xv["noise.hub_moment_n_m"]) == 0.0
    assert float(xv["rotor_speed_drift_fraction"]) == 0.0
    assert float(xv["real_time_factor_achieved"]) > 0
    for s in (truth, solver, stream):
        for kv in s.values:
            assert kv.value.lower() not in ("nan", "inf", "-inf", ""), (s.name, kv.key)
            if kv.key.endswith(("_s", "_deg", "_hz", "_rad_s", "_m", "_n", "_n_m", "_ns")):
                assert math.isfinite(float(kv.value)), (s.name, kv.key)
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
    assert sw.index % N == 0 and sw.index >= k_request     # not streamed yet at the request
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
    # (the faults value, not the message: a "change pending" message names the request)
    assert wait_for(lambda: {kv.key: kv.value for kv in probe.latest_status(STATUS_TRUTH)
                             .values}.get("faults") == "torsion_crack")
    truth = probe.latest_status(STATUS_TRUTH)
    tv = {kv.key: kv.value for kv in truth.values}
    assert tv["faults"] == "torsion_crack" and tv["torsion_crack.blades"] == "2"
    assert float(tv["torsion_crack.magnitude_fraction"]) == 0.25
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
    ({"friction_lag_hinge.magnitude": -5.0},
     [f"Max: {FAULT_KINDS['friction_lag_hinge'].magnitude_range[1]}"]),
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
        assert wait_for(lambda failed=failed: sim._solves_failed > failed and not sim.solving)
        assert sim.active.faults == ()                    # last good state keeps streaming
        assert wait_for(lambda n0=n0: sim.samples_published > n0 + 2 * N)
        assert wait_for(lambda why=why: why in probe.latest_status(STATUS_SOLVER).message)
        st = probe.latest_status(STATUS_SOLVER)
        assert st.level == DiagnosticStatus.ERROR and kind in st.message
        sv = {kv.key: kv.value for kv in st.values}
        assert sv["requested_faults"] == kind and sv["request_failed"] == "true"
        # the ground truth says what streams (the last good, healthy rotor) and that the
        # request failed; nothing is pending
        assert wait_for(lambda: "failed to solve" in probe.latest_status(STATUS_TRUTH).message)
        tr = probe.latest_status(STATUS_TRUTH)
        tv = {kv.key: kv.value for kv in tr.values}
        assert tr.level == DiagnosticStatus.WARN and tr.message.startswith("healthy rotor")
        assert (tv["faults"], tv["requested_faults"], tv["request_failed"],
                tv["change_pending"]) == ("none", kind, "true", "false")
        with probe.lock:
            last = probe.diag[-1]
        assert bag_io.truth_from_diagnostics([last]).final.healthy
    monkeypatch.undo()
    set_and_wait(sim, {"faults": []})
    assert wait_for(lambda: probe.latest_status(STATUS_SOLVER).level == DiagnosticStatus.OK)
    assert probe.nonfinite == 0


# ---------------------------------------------------------------------------------- clearing

def _done(fut, timeout=30.0):
    assert wait_for(fut.done, timeout), "no answer from the sim's service"
    return fut.result()


def _set_over_service(client, params):
    return [r for r in _done(client.set_parameters(params)).results]


def _inject(sim, client, kind="torsion_crack"):
    before = len(sim.stream.switches)
    (res,) = _set_over_service(client, [Parameter("faults", Parameter.Type.STRING_ARRAY, [kind])])
    assert res.successful, res.reason
    assert wait_for(lambda: len(sim.stream.switches) > before and not sim.solving, 60.0)
    assert [f.kind for f in sim.active.faults] == [kind]


def _healthy_again(sim, probe, before):
    assert wait_for(lambda: len(sim.stream.switches) > before and not sim.solving, 60.0)
    assert sim.active.faults == () and list(sim.get_parameter("faults").value) == []
    assert wait_for(lambda: probe.latest_status(STATUS_TRUTH).message.startswith("healthy"))


CLEARING = {
    # what `ros2 param set /rotor_sim_node faults "[]"` and `ros2 param load` send
    "empty BOOL_ARRAY (CLI [])": Parameter("faults", Parameter.Type.BOOL_ARRAY, []),
    "empty INTEGER_ARRAY": Parameter("faults", Parameter.Type.INTEGER_ARRAY, []),
    "['']": Parameter("faults", Parameter.Type.STRING_ARRAY, [""]),
    "['none']": Parameter("faults", Parameter.Type.STRING_ARRAY, ["none"]),
    "STRING none (launch flattening)": Parameter("faults", Parameter.Type.STRING, "none"),
}


@pytest.mark.parametrize("way", list(CLEARING))
def test_clear_faults_over_the_parameter_service(graph, way):
    sim, probe = graph
    client = AsyncParameterClient(probe, "rotor_sim_node")
    assert client.wait_for_services(timeout_sec=10.0)
    _inject(sim, client)
    before = len(sim.stream.switches)
    (res,) = _set_over_service(client, [CLEARING[way]])
    assert res.successful, res.reason
    _healthy_again(sim, probe, before)
    # the parameter reads back the truth, over the wire too
    (v,) = _done(client.get_parameters(["faults"])).values
    assert v.type == ParameterType.PARAMETER_STRING_ARRAY and list(v.string_array_value) == []


def test_clear_faults_service(graph):
    sim, probe = graph
    client = AsyncParameterClient(probe, "rotor_sim_node")
    assert client.wait_for_services(timeout_sec=10.0)
    _inject(sim, client, "bending_crack")
    trig = probe.create_client(Trigger, "/rotor_sim_node/clear_faults")
    try:
        assert trig.wait_for_service(timeout_sec=10.0)
        before = len(sim.stream.switches)
        res = _done(trig.call_async(Trigger.Request()))
        assert res.success and "bending_crack" in res.message and "cleared" in res.message
        _healthy_again(sim, probe, before)
        res = _done(trig.call_async(Trigger.Request()))          # idempotent
        assert res.success and "no faults" in res.message
    finally:
        probe.destroy_client(trig)


def test_clear_faults_service_listed(graph):
    sim, probe = graph
    assert wait_for(lambda: ("/rotor_sim_node/clear_faults", ["std_srvs/srv/Trigger"]) in
                    probe.get_service_names_and_types())


# ---------------------------------------------------------------------------------- refusals

def test_undeclared_parameter_refused_with_its_name(graph):
    """rclpy 7.1.6 refuses it with "Invalid access to undeclared parameter(s): []" (names
    nothing); the node names it, suggests a near name and points at the list."""
    sim, probe = graph
    client = AsyncParameterClient(probe, "rotor_sim_node")
    assert client.wait_for_services(timeout_sec=10.0)
    (res,) = _set_over_service(client, [Parameter("foo", Parameter.Type.INTEGER, 1)])
    assert not res.successful
    assert "'foo'" in res.reason and "ros2 param list /rotor_sim_node" in res.reason
    res = _done(client.set_parameters_atomically(
        [Parameter("advance_ration", Parameter.Type.DOUBLE, 0.2)])).result
    assert not res.successful and "did you mean 'advance_ratio'" in res.reason
    assert not sim.has_parameter("foo") and not sim.has_parameter("advance_ration")


def test_wrong_types_converted_or_refused_by_name(graph):
    sim, probe = graph
    client = AsyncParameterClient(probe, "rotor_sim_node")
    assert client.wait_for_services(timeout_sec=10.0)
    # `ros2 param set /rotor_sim_node noise.tip_flap 0` sends an integer: taken as 0.0
    (res,) = _set_over_service(client, [Parameter("noise.tip_flap", Parameter.Type.INTEGER, 0)])
    assert res.successful, res.reason
    assert sim.get_parameter("noise.tip_flap").type_ == Parameter.Type.DOUBLE
    blade = sim.get_parameter("torsion_crack.blade").value
    for p, name in [(Parameter("torsion_crack.blade", Parameter.Type.STRING, "two"),
                     "torsion_crack.blade"),
                    (Parameter("faults", Parameter.Type.BOOL_ARRAY, [True]), "faults"),
                    (Parameter("advance_ratio", Parameter.Type.STRING, "fast"), "advance_ratio")]:
        (res,) = _set_over_service(client, [p])
        assert not res.successful and res.reason.startswith(name + " must be "), res.reason
    assert sim.get_parameter("torsion_crack.blade").value == blade
    assert not sim.solving


def test_long_faults_list_refused_and_services_answer(graph):
    """A 20 000-entry faults list is refused with a short reason and the parameter
    services keep answering (the checks are linear)."""
    sim, probe = graph
    client = AsyncParameterClient(probe, "rotor_sim_node")
    assert client.wait_for_services(timeout_sec=10.0)
    many = [list(FAULT_KINDS)[i % len(FAULT_KINDS)] for i in range(20_000)]
    (res,) = _set_over_service(client, [Parameter("faults", Parameter.Type.STRING_ARRAY, many)])
    assert not res.successful and "more than once" in res.reason and len(res.reason) < 600
    (v,) = _done(client.get_parameters(["faults"])).values
    assert list(v.string_array_value) == []


def test_status_names_follow_the_node_name(context):
    """Two instances are told apart: ``<node name>: <task>``."""
    node = RotorSimNode(context=context, node_name="rotor_sim_b", autostart=False)
    try:
        names = [s.name for s in node.diagnostics().status]
        assert names == ["rotor_sim_b: ground truth", "rotor_sim_b: solver",
                         "rotor_sim_b: stream"]
        assert [wire.task_of(n) for n in names] == [wire.TASK_TRUTH, wire.TASK_SOLVER,
                                                    wire.TASK_STREAM]
        assert truth.is_truth_status(names[0])
    finally:
        node.destroy_node()


def test_given_publishers_and_start_stamp_drive_the_stream_synchronously(context):
    """The seam the dataset capture uses: messages go to the given callables (no DDS
    publisher of the rotor topics), stamps start at ``start_ns``, one block per call."""
    got = []
    pubs = SimPublishers(
        wrench=lambda m: got.append((wire.HUB_WRENCH, _ns(m.header.stamp))),
        tip=lambda m: got.append((wire.TIP_STATE, _ns(m.header.stamp))),
        loads=lambda m: got.append((wire.BLADE_LOADS, _ns(m.header.stamp))),
        diagnostics=lambda m: got.append((wire.DIAGNOSTICS, _ns(m.header.stamp))),
        clock=lambda m: got.append((wire.CLOCK, _ns(m.clock))))
    start = 7 * 10**18
    node = RotorSimNode({"publish_clock": True, "real_time_factor": 0.0}, context=context,
                        node_name="rotor_sim_seam", autostart=False, publishers=pubs,
                        start_ns=start)
    try:
        assert not {p.topic_name for p in node.publishers} & set(wire.RECORD_TOPICS)
        assert node.start_ns == start
        tick = N // 4
        assert node.publish_block(tick) == tick
        stamps = [node.stamp_ns(k) for k in range(tick)]
        assert stamps[0] == start
        assert got[0] == (wire.CLOCK, stamps[-1])
        assert got[1:1 + 3 * tick] == [(t, s) for s in stamps
                                       for t in (wire.HUB_WRENCH, wire.TIP_STATE,
                                                 wire.BLADE_LOADS)]
        assert got[1 + 3 * tick:] == [(wire.DIAGNOSTICS, stamps[-1])]   # first: at once
        assert node.samples_published == tick and node.stream.next_index == tick
        node.wait_solved(5.0)                      # idle: nothing requested
    finally:
        node.destroy_node()


def test_start_from_the_cache_then_the_solved_baseline_checks_it(context, baseline_solution,
                                                                 monkeypatch, tmp_path):
    """A healthy start streams the cached baseline (no trim before the first block); the
    solver thread then solves the baseline and checks the cache against it: a cache that
    differs (written under the right key by someone else) is replaced and the solved
    baseline switches in at a revolution boundary, with the same configuration tag."""
    from rotor_sim import baseline_cache
    from rotor_sim import sim_baselines as sb

    monkeypatch.setenv("SH60_ROTOR_CACHE", str(tmp_path))
    monkeypatch.setattr(sb, "_BASELINES", {})          # this process has solved nothing
    good = baseline_cache.StreamBaseline.from_solution(baseline_solution)
    wrong = dataclasses.replace(good, loads=dataclasses.replace(
        good.loads, pitch_link_n=good.loads.pitch_link_n * 1.01))
    baseline_cache.save(wrong)
    pubs = SimPublishers(wrench=lambda m: None, tip=lambda m: None, loads=lambda m: None,
                         diagnostics=lambda m: None, clock=lambda m: None, serialized=True)
    node = RotorSimNode({"publish_clock": True, "real_time_factor": 0.0}, context=context,
                        node_name="rotor_sim_cached", autostart=False, publishers=pubs,
                        start_ns=0)
    try:
        cached = node.stream.active_solution
        assert isinstance(cached, baseline_cache.StreamBaseline) and cached.same_stream(wrong)
        assert sb._BASELINES == {}                      # not solved before the first block
        node.publish_block(N)
        assert wait_for(lambda: node.stream.pending, 60.0), "solved baseline not queued"
        node.publish_block(N)
        assert node.stream.active_solution is sb._BASELINES[good.flight]
        sw = node.stream.switches[-1]
        assert sw.index == N and sw.tag.generation == 0 and sw.tag.faults == ()
        reloaded = baseline_cache.load(good.flight)
        assert reloaded is not None and reloaded.same_stream(baseline_solution)
    finally:
        node.destroy_node()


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
            assert d.type == ParameterType.PARAMETER_DOUBLE
            assert "fraction of GJ lost" in d.description
            assert d.floating_point_range[0].to_value == 0.99
            assert node.describe_parameter("samples_per_rev").read_only
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize("arg,kinds", [
    ("faults:=torsion_crack", ["torsion_crack"]),     # a plain string, as launch flattens it
    ("faults:=['none']", []), ("faults:=['']", []), ("faults:=[]", [])])
def test_faults_at_start_string_and_no_fault_values(arg, kinds):
    ctx = _context(["rotor_sim_node", "--ros-args", "-p", arg])
    try:
        node = RotorSimNode(context=ctx, node_name="rotor_sim_start", autostart=False)
        try:
            assert [f.kind for f in node.active.faults] == kinds
            assert node.get_parameter("faults").type_ == Parameter.Type.STRING_ARRAY
            assert list(node.get_parameter("faults").value) == kinds
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _param_files():
    # the sim's parameter files: not the rotor data nor the aggregator's analyzers
    return sorted(p for p in CONFIG.glob("*.yaml")
                  if p.name not in ("sh60_rotor.yaml", "diagnostic_aggregator.yaml"))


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
            assert not node.sim_time and node.sim_publishers.clock is None
            t0 = node.start_ns
            # it keeps streaming what is due (event waits, no bound on the machine's speed)
            assert wait_for(lambda: node.samples_published > node.stream.sample_rate_hz)
            last = node.stamp_ns(node.stream.next_index - 1)
            assert last <= time.time_ns()                      # never ahead of the wall clock
            assert abs(t0 - time.time_ns()) < 600e9            # the stamps are wall time
            later = time.time_ns()
            assert wait_for(lambda: node.stamp_ns(node.stream.next_index - 1) >= later)
            res = node.set_parameters([Parameter("real_time_factor", value=2.0)])[0]
            assert not res.successful and "publish_clock" in res.reason
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


# ---------------------------------------------------------------------------------- own process

def test_clearing_faults_in_a_separate_process(tmp_path):
    """The installed ``rotor_sim_node`` as its own OS process, talked to only through the
    parameter services, ``~/clear_faults`` and ``/diagnostics`` from this (third) process:
    a start-up fault is cleared by the Trigger service, a fault set over SetParameters by
    the empty BOOL_ARRAY the CLI sends for ``[]``; an undeclared name is refused by name;
    SIGINT ends it with exit 0."""
    import signal

    import graph_support as gs
    dom = gs.reserve_domain("test_sim_node:process", env="SH60_TEST_ROS_DOMAIN_SIMPROC")
    sim_name = "/" + wire.SIM_NODE
    proc = gs.NodeProcess("rotor_sim_node", ["--ros-args", "-p", "publish_clock:=true",
                                             "-p", "real_time_factor:=2.0",
                                             "-p", "faults:=[torsion_crack]"],
                          env=gs.graph_env(dom), log_dir=tmp_path, label="rotor_sim_node")
    client = gs.GraphClient(dom, name="sim_process_test_client")
    try:
        def describe():
            return proc.tail() + "\n" + client.describe([wire.TASK_TRUTH, wire.TASK_SOLVER])

        def truth_says(pred):
            def check():
                s = client.latest(wire.TASK_TRUTH)
                return s is not None and pred(gs.status_values(s)) and s
            return check

        def streaming(kinds):
            return truth_says(lambda v: v["faults"] == kinds and v["change_pending"] == "false")

        st, _ = gs.wait_for(streaming("torsion_crack"), 120, "the start-up fault streaming",
                            describe=describe)
        assert st.name == wire.status_name(wire.SIM_NODE, wire.TASK_TRUTH)
        # 1. the Trigger service
        resp = client.call_trigger(sim_name + "/clear_faults")
        assert resp is not None and resp.success and "torsion_crack" in resp.message, describe()
        gs.wait_for(streaming("none"), 120, "healthy after ~/clear_faults", describe=describe)
        assert client.get_parameters(sim_name, ["faults"])["faults"] == []
        # 2. a fault over SetParameters, cleared by what `ros2 param set ... "[]"` sends
        (res,) = client.set_parameters(sim_name, {"faults": ["bending_crack"]})
        assert res.successful, res.reason
        gs.wait_for(streaming("bending_crack"), 120, "bending_crack streaming",
                    describe=describe)
        pc = AsyncParameterClient(client.node, sim_name)
        assert pc.wait_for_services(timeout_sec=30.0)
        fut = pc.set_parameters([Parameter("faults", Parameter.Type.BOOL_ARRAY, [])])
        (res,) = gs.GraphClient._result(fut, 30.0, "set faults to an empty BOOL_ARRAY").results
        assert res.successful, res.reason
        gs.wait_for(streaming("none"), 120, "healthy after faults: []", describe=describe)
        # 3. an undeclared parameter is refused with its name
        fut = pc.set_parameters([Parameter("foo", Parameter.Type.INTEGER, 1)])
        (res,) = gs.GraphClient._result(fut, 30.0, "set foo").results
        assert not res.successful and "'foo'" in res.reason and "ros2 param list" in res.reason
        # 4. SIGINT: exit 0 (the time is measured, not bounded, here)
        assert proc.send(signal.SIGINT)
        rc, dt = proc.wait_exit(timeout=30.0)
        gs.record("rotor_sim_node_sigint_exit_s[test_sim_node]", round(dt, 2))
        assert rc == 0, describe()
        assert "Traceback" not in proc.stderr(), proc.tail()
    finally:
        client.close()
        proc.stop()


def test_params_file_applies_under_a_namespace(tmp_path):
    """The installed profile ``params_noisy_sensors.yaml`` and a fault file, given to the
    installed ``rotor_sim_node`` running in a namespace (``-r __ns:=/bench``, what
    ``namespace:=`` of the launch files does): their ``/**/rotor_sim_node`` key applies,
    read back over the namespaced parameter service from this (third) process."""
    import graph_support as gs
    import yaml

    from rotor_sim.baseline import config_dir
    from rotor_sim.sim_params import params_file_parameters

    profile = config_dir() / "params_noisy_sensors.yaml"
    fault = config_dir() / "fault_torsion_crack.yaml"
    expected = params_file_parameters(yaml.safe_load(profile.read_text()))
    assert expected["noise.tip_flap"] > 0.0
    dom = gs.reserve_domain("test_sim_node:namespace")
    proc = gs.NodeProcess("rotor_sim_node", ["--ros-args", "-r", "__ns:=/bench",
                                             "--params-file", str(profile),
                                             "--params-file", str(fault)],
                          env=gs.graph_env(dom), log_dir=tmp_path, label="rotor_sim_node_ns")
    client = gs.GraphClient(dom, name="sim_namespace_test_client")
    try:
        name = "/bench/" + wire.SIM_NODE
        client.wait_for_parameter_services(name, timeout=120.0)
        got = client.get_parameters(name, ["noise.tip_flap", "drop_probability", "faults"])
        assert got["noise.tip_flap"] == pytest.approx(expected["noise.tip_flap"]), proc.tail()
        assert got["drop_probability"] == pytest.approx(expected["drop_probability"])
        assert list(got["faults"]) == ["torsion_crack"]
    finally:
        client.close()
        proc.stop()
        gs.release_domain("test_sim_node:namespace")


def test_stream_benchmark_figures_run():
    """The benchmark's floors and the start-up measurement run (numbers only, no bound)."""
    import rotor_sim.ros
    from rotor_bench.ros import stream as sb

    typed = sb.bare_publisher_rate(n_instants=600, domain_id=DOMAIN)
    raw = sb.bare_publisher_rate(n_instants=600, domain_id=DOMAIN, serialized=True)
    assert typed["instants_per_s"] > 0 and raw["instants_per_s"] > 0 and raw["serialized"]
    r = sb.startup_to_first_message_s(repeats=1, domain_id=DOMAIN)
    assert r["startup_s"] > 0 and r["cache"] == "warm"
    assert Path(r["module_file"]).resolve() == Path(rotor_sim.ros.__file__).resolve().with_name(
        "rotor_sim_node.py")
    graph_support.record("sim_start_to_first_message_s", round(r["startup_s"], 3))
