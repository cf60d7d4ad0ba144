"""``/rotor/flight_condition``: the sim tells the HUMS its flight condition.

* the encoder (no DDS): one ``Vector3Stamped`` per revolution, stamped with the
  revolution's first sample (kept or dropped), sent just before the first data instant at
  or after it and never ahead of ``/clock``; x, y the streamed configuration's advance
  ratio and C_T/sigma, z the rotor speed there (drift included); a new configuration shows
  from the revolution boundary where it switched in; the pre-serialised bytes are the
  typed message's canonical CDR and decode with the HUMS's batch decoder;
* the dataset capture (in-process node, no DDS): ``healthy_flight_ramp`` streams its
  schedule of parameter changes (the flight topic changes at the scheduled revolutions, as
  the ground truth does), ``two_faults``'s ground truth lists both faults;
* the product as used (separate processes): the installed ``rotor_sim_node`` publishes the
  configured values once per revolution, and after a ``SetParameters`` call of
  ``advance_ratio`` (``ros2 param set``) the published mu follows at a revolution boundary,
  the one the ground truth status names; a ``hums_node`` process takes it and reports the
  flight condition it believes on its fault-isolation status.
"""
from __future__ import annotations

import json
import math

import graph_support as gs
import numpy as np
import pytest

pytest.importorskip("rclpy")
from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from rotor_sim import bag_io, dataset, wire  # noqa: E402
from rotor_sim.codec.decode import decode_vector3_stampeds  # noqa: E402
from rotor_sim.flight import FlightCondition  # noqa: E402
from rotor_sim.ros.encoder import MessageEncoder, SimPublishers  # noqa: E402
from rotor_sim.sim_status import ActiveConfiguration  # noqa: E402
from rotor_sim.stream import PeriodicStream, Realism  # noqa: E402

N = 64
START_NS = 1_767_225_600 * 1_000_000_000 + 77


def _tag(mu=0.3, ct=0.0726, gen=0):
    return ActiveConfiguration(gen, FlightCondition(mu, ct), (), {}, True, 0.0, 0, 0)


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _stamp(st, k):
    return START_NS + int(round(k * st.sample_period_s * 1e9))


class Log:
    """Publishers that note what each message holds (typed or bytes) in stream order."""

    def __init__(self, serialized):
        self.items = []
        self.serialized = serialized

    def _flight(self, m):
        raw = m if self.serialized else serialize_message(m)
        msg = deserialize_message(raw, Vector3Stamped)
        self.items.append(("flight", _ns(msg.header.stamp), msg.header.frame_id,
                           (msg.vector.x, msg.vector.y, msg.vector.z), bytes(raw)))

    def _data(self, kind):
        def pub(m):
            self.items.append((kind, bag_io.cdr_stamp_ns(m) if self.serialized
                               else _ns(m.header.stamp)))
        return pub

    def _clock(self, m):
        self.items.append(("clock", bag_io.cdr_stamp_ns(m) if self.serialized
                           else _ns(m.clock)))

    def pubs(self):
        return SimPublishers(wrench=self._data("wrench"), tip=self._data("tip"),
                             loads=self._data("loads"), diagnostics=lambda m: None,
                             clock=self._clock, serialized=self.serialized,
                             flight=self._flight)


def _stream(sol, **realism):
    return PeriodicStream(sol, N, Realism(**realism), tag=_tag())


def _run(st, enc, sizes, serialized, switch=None):
    """Stream blocks of ``sizes``; ``switch``: (block number, tag) queued before it."""
    log = Log(serialized)
    for i, n in enumerate(sizes):
        if switch is not None and i == switch[0]:
            st.set_solution(st.active_solution, tag=switch[1])
        k0 = st.next_index
        e = enc.encode(st.next_block(n), k0, n)
        assert e is not None
        enc.publish(e, log.pubs())
    return log.items


def _rev_starts(st, n_total):
    rev = st.revolution_of(np.arange(n_total))
    return np.flatnonzero(np.diff(np.concatenate([[-1], rev])) > 0)


@pytest.mark.parametrize("serialized", [True, False], ids=["bytes", "typed"])
def test_one_flight_message_per_revolution_at_its_first_sample(baseline_solution, serialized):
    # drops (a revolution's first sample may be lost) and a fast drift (revolution
    # starts off the sample grid multiples)
    st = _stream(baseline_solution, drop_probability=0.3, rotor_speed_drift=0.04,
                 drift_period_s=0.7, seed=11)
    enc = MessageEncoder(st.n_blades, st.sample_period_s, N, START_NS, clock=True)
    sizes = [37, 64, 5, 200, 1, 90, 128, 3]
    items = _run(st, enc, sizes, serialized)
    starts = _rev_starts(st, sum(sizes))
    assert starts.size >= 7 and np.any(starts % N != 0)     # the drift moved some
    flights = [x for x in items if x[0] == "flight"]
    assert [f[1] for f in flights] == [_stamp(st, k) for k in starts]
    omega = st.omega_at(starts * st.sample_period_s)
    for f, w in zip(flights, omega):
        assert f[2] == wire.FLIGHT_CONDITION_FRAME
        assert f[3] == (0.3, 0.0726, pytest.approx(w, rel=1e-15))
    # placed just before the first data instant at or after it, never ahead of /clock
    clock = None
    for i, x in enumerate(items):
        if x[0] == "clock":
            clock = x[1]
        elif x[0] == "flight":
            assert clock is not None and x[1] <= clock
            nxt = next((y for y in items[i + 1:] if y[0] == "wrench"), None)
            prev = next((y for y in reversed(items[:i]) if y[0] == "wrench"), None)
            assert nxt is None or nxt[1] >= x[1]
            assert prev is None or prev[1] < x[1]
    # the bytes: canonical CDR (zeroed padding), decoded by the HUMS's batch decoder
    raw = [f[4] for f in flights]
    for r in raw:
        assert not serialized or bag_io.canonical_cdr(r, wire.FLIGHT_CONDITION_TYPE) == r
    t, xyz = decode_vector3_stampeds(raw)
    np.testing.assert_array_equal(t, [f[1] for f in flights])
    np.testing.assert_array_equal(xyz, [f[3] for f in flights])


def test_typed_and_serialised_publishing_send_the_same_stream(baseline_solution):
    out = []
    for serialized in (True, False):
        st = _stream(baseline_solution, drop_probability=0.2, seed=5)
        enc = MessageEncoder(st.n_blades, st.sample_period_s, N, START_NS, clock=True)
        out.append(_run(st, enc, [50, 100, 78], serialized))
    strip = [[x[:4] for x in items] for items in out]
    assert strip[0] == strip[1]
    # the pre-serialised payload is the typed message's canonical CDR
    ser, typed = ([x[4] for x in items if x[0] == "flight"] for items in out)
    assert ser == [bag_io.canonical_cdr(b, wire.FLIGHT_CONDITION_TYPE) for b in typed]
    assert sum(x[0] == "flight" for x in out[0]) == 4


def test_a_new_configuration_shows_from_the_revolution_where_it_switched_in(baseline_solution):
    st = _stream(baseline_solution)
    enc = MessageEncoder(st.n_blades, st.sample_period_s, N, START_NS, clock=False)
    # queued in the middle of revolution 2: streams from revolution 3 on
    items = _run(st, enc, [2 * N + 10, 30, 3 * N], False, switch=(1, _tag(0.35, 0.08, 1)))
    flights = [(f[1], f[3][:2]) for f in items if f[0] == "flight"]
    assert [v for _, v in flights] == [(0.3, 0.0726)] * 3 + [(0.35, 0.08)] * 3
    sw = st.switches[-1]
    assert sw.revolution == 3 and flights[3][0] == _stamp(st, sw.index)


def test_a_configuration_without_a_flight_condition_sends_none(baseline_solution):
    st = PeriodicStream(baseline_solution, N, tag=None)       # e.g. a benchmark stream
    enc = MessageEncoder(st.n_blades, st.sample_period_s, N, START_NS, clock=False)
    log = Log(True)
    e = enc.encode(st.next_block(3 * N), 0, 3 * N)
    enc.publish(e, log.pubs())
    assert not [x for x in log.items if x[0] == "flight"]
    assert sum(x[0] == "wrench" for x in log.items) == 3 * N


# ------------------------------------------------------------------------------ capture
@pytest.fixture(scope="module")
def extended_bags(tmp_path_factory, module_ros_domain_id):
    from rotor_sim.ros.dataset_capture import generate_dataset
    out = tmp_path_factory.mktemp("extended")
    doc = generate_dataset(out, [dataset.FLIGHT_RAMP, dataset.TWO_FAULTS], log=lambda s: None,
                           domain_id=module_ros_domain_id)
    return out, doc


def _flight_per_revolution(bag):
    """``[(stamp_ns, mu, ct, omega)]`` of a bag's flight topic and the tip-state stamps."""
    fl, tips = [], []
    for m in bag_io.read_bag(bag, [wire.FLIGHT_CONDITION, wire.TIP_STATE]):
        if m.topic == wire.FLIGHT_CONDITION:
            v = m.msg.vector
            assert m.msg.header.frame_id == wire.FLIGHT_CONDITION_FRAME
            fl.append((m.t_ns, v.x, v.y, v.z))
        else:
            tips.append((m.t_ns, float(m.msg.position[0])))
    return fl, tips


@pytest.mark.node
def test_flight_ramp_capture_follows_its_schedule(extended_bags):
    out, doc = extended_bags
    bag = out / dataset.FLIGHT_RAMP
    s = dataset.scenario(dataset.FLIGHT_RAMP)
    changes, total = s.timeline()
    assert total == 16 + 20 + 16 and len(changes) == 11
    fl, tips = _flight_per_revolution(bag)
    assert len(fl) == total                                  # once per revolution
    # the expected (mu, ct) of every revolution from the schedule
    want, cur = [], (0.3, 0.0726)
    sched = dict(changes)
    for rev in range(total):
        p = sched.get(rev, {})
        cur = (p.get("advance_ratio", cur[0]), p.get("thrust_coefficient_over_solidity", cur[1]))
        want.append(cur)
    assert [(mu, ct) for _, mu, ct, _ in fl] == want
    assert want[16] == (0.305, 0.07334) and want[34] == (0.35, 0.08) and want[36] == (0.25, 0.08)
    assert all(abs(w / 27.0522 - 1) < 0.0025 for *_, w in fl)        # Omega with 0.2 % drift
    # each flight stamp is the first sample of its revolution: the azimuth wraps there
    t_tip = [t for t, _ in tips]
    for t, *_ in fl[1:]:
        i = int(np.searchsorted(t_tip, t))
        assert tips[i][1] < tips[i - 1][1], t
    # the ground truth: one configuration per change, switched in at the same stamps
    truth = bag_io.ground_truth(bag)
    assert [(g.start_revolution, g.advance_ratio, g.thrust_coefficient_over_solidity)
            for g in truth.segments] == [(0, 0.3, 0.0726)] + [
                (r, want[r][0], want[r][1]) for r, _ in changes]
    assert [g.start_ns for g in truth.segments[1:]] == [fl[r][0] for r, _ in changes]
    assert truth.label == ("healthy", ()) and truth.onset is None
    entry = next(e for e in doc["bags"] if e["bag"] == dataset.FLIGHT_RAMP)
    assert entry["schedule"] == [{"revolution": r, "parameters": p} for r, p in changes]
    assert entry["revolutions"] == total and entry["fault_revolutions"] == 0
    assert entry["topics"][wire.FLIGHT_CONDITION]["count"] == total
    assert entry["topics"][wire.FLIGHT_CONDITION]["type"] == wire.FLIGHT_CONDITION_TYPE


@pytest.mark.node
def test_two_faults_capture_truth_lists_both(extended_bags):
    out, doc = extended_bags
    bag = out / dataset.TWO_FAULTS
    truth = bag_io.ground_truth(bag)
    assert truth.onset_revolution == 16 and len(truth.segments) == 2
    got = [(f.kind, f.blades, f.magnitude) for f in truth.final.faults]
    assert got == [("chordwise_imbalance", (2,), 1.0), ("friction_pitch_control", (4,), 300.0)]
    assert truth.label == (("chordwise_imbalance", (2,)), ("friction_pitch_control", (4,)))
    fl, _ = _flight_per_revolution(bag)
    assert len(fl) == 48 and {(mu, ct) for _, mu, ct, _ in fl} == {(0.3, 0.0726)}
    entry = next(e for e in doc["bags"] if e["bag"] == dataset.TWO_FAULTS)
    assert entry["faults"] == [
        {"kind": "chordwise_imbalance", "blades": [2], "magnitude": 1.0, "unit": "lb moved"},
        {"kind": "friction_pitch_control", "blades": [4], "magnitude": 300.0, "unit": "N m"}]
    assert entry["fault_onset_revolution"] == 16 and entry["fault_revolutions"] == 32
    readme = (out / "README.md").read_text()
    for name in (dataset.FLIGHT_RAMP, dataset.TWO_FAULTS):
        assert f"`{name}`" in readme
    assert json.loads((out / "manifest.json").read_text())["format"] == dataset.DATASET_FORMAT


@pytest.mark.node
def test_a_subset_into_a_dataset_keeps_its_other_bags(extended_bags, tmp_path,
                                                      module_ros_domain_id):
    """A scenario generated into an existing dataset joins its manifest (scenario order),
    streaming its start-up flight condition between the atlas's grid nodes; a subset made
    with other settings is refused before any bag is touched."""
    import shutil

    from rotor_sim.bag_io import BagError
    from rotor_sim.ros.dataset_capture import generate_dataset
    src, _ = extended_bags
    out = tmp_path / "dataset"
    shutil.copytree(src, out)
    doc = generate_dataset(out, [dataset.OFF_GRID], log=lambda s: None,
                           domain_id=module_ros_domain_id)
    names = [e["bag"] for e in doc["bags"]]
    assert names == [dataset.FLIGHT_RAMP, dataset.TWO_FAULTS, dataset.OFF_GRID]
    assert [e["bag"] for e in json.loads((out / "manifest.json").read_text())["bags"]] == names
    assert f"`{dataset.OFF_GRID}`" in (out / "README.md").read_text()
    fl, _ = _flight_per_revolution(out / dataset.OFF_GRID)
    assert len(fl) == 48 and {(mu, ct) for _, mu, ct, _ in fl} == {(0.22, 0.065)}
    truth = bag_io.ground_truth(out / dataset.OFF_GRID)
    assert truth.onset_revolution == 16 and truth.label == ("torsion_crack", (3,))
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    with pytest.raises(BagError, match="other settings.*healthy_revolutions"):
        generate_dataset(out, [dataset.OFF_GRID], healthy_revs=8, force=True,
                         log=lambda s: None, domain_id=module_ros_domain_id)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before


# ------------------------------------------------------------------------------ HUMS intake
@pytest.mark.node
@pytest.mark.parametrize("raw", [True, False], ids=["raw intake", "typed callbacks"])
def test_hums_node_takes_the_flight_condition_in_either_intake_mode(ros_domain_id, raw):
    """An in-process hums_node on a private domain: the flight messages of a publisher
    (bytes, as the sim sends them) reach its core, whatever the intake mode; without them
    it believes its parameters."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from rotor_hums.ros.hums_node import HumsNode
    from rotor_sim.codec.encode import payloads, vector3_stamped_layout

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    hums = src = ex = None
    try:
        hums = HumsNode(context=ctx, parameter_overrides=[
            Parameter("feature_map", value="none"), Parameter("raw_subscriptions", value=raw),
            Parameter("advance_ratio", value=0.3)])
        src = rclpy.create_node("flight_source", context=ctx)
        qos = QoSProfile(depth=wire.DATA_QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        pub = src.create_publisher(Vector3Stamped, wire.FLIGHT_CONDITION, qos)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(hums)
        ex.add_node(src)

        def spin_until(cond, timeout):
            for _ in range(int(timeout / 0.05)):
                if cond():
                    return True
                ex.spin_once(timeout_sec=0.05)
            return cond()
        assert spin_until(lambda: pub.get_subscription_count() >= 1, 30.0)
        assert hums.core.flight == (0.3, 0.0726)
        layout = vector3_stamped_layout(wire.FLIGHT_CONDITION_FRAME)
        t = START_NS + np.arange(3) * 232_000_000
        for b in payloads(layout.encode(t, vector=[[0.31, 0.075, 27.05],
                                                              [0.32, 0.076, 27.05],
                                                              [0.33, 0.077, 27.05]])):
            pub.publish(b)
        assert spin_until(lambda: hums.core.flight == (0.33, 0.077), 30.0), hums.core.flight
    finally:
        if ex is not None:
            ex.shutdown()
        for n in (hums, src):
            if n is not None:
                n.destroy_node()
        rclpy.try_shutdown(context=ctx)


# ------------------------------------------------------------------------------ processes
T_START = 120.0      # hang detectors (s), not performance bounds
T_SWITCH = 60.0


@pytest.fixture
def sim_process(ros_domain_id, tmp_path):
    env = gs.graph_env(ros_domain_id)
    client = gs.GraphClient(ros_domain_id, name="flight_test_client")
    listener = gs.FlightConditionListener(client)
    procs = []

    def start(exe, *args, label=None):
        p = gs.NodeProcess(exe, ["--ros-args", *args], env=env, log_dir=tmp_path,
                           label=label or exe)
        procs.append(p)
        return p
    yield client, listener, start, procs
    for p in procs:
        p.stop(timeout=10.0)
    client.close()


def _assert_once_per_revolution(stamps_ns, omega):
    """Consecutive revolution starts of the sample clock (``start + k N dt``, rounded to
    the ns): one revolution ``2 pi / omega`` apart, none missing."""
    d = np.diff(stamps_ns)
    assert d.max() - d.min() <= 2, d
    assert d.mean() == pytest.approx(2 * math.pi / omega * 1e9, rel=1e-9), d


def _describe(procs, client):
    return lambda: client.describe() + "\n" + "\n".join(p.tail() for p in procs)


@pytest.mark.node
def test_installed_sim_publishes_the_configured_flight_condition_once_per_revolution(
        sim_process):
    client, listener, start, procs = sim_process
    sim = start("rotor_sim_node", "-p", "advance_ratio:=0.2",
                "-p", "thrust_coefficient_over_solidity:=0.08")
    describe = _describe(procs, client)
    msgs, t_first = gs.wait_for(lambda: (listener.snapshot() if len(listener.snapshot()) >= 8
                                         else None), T_START,
                                "8 flight-condition messages", describe=describe)
    gs.record("flight_condition_first_8_s", round(t_first, 2))
    assert sim.running(), sim.tail()
    omega = msgs[0][4]
    for _, frame, mu, ct, w in msgs:
        assert (frame, mu, ct, w) == (wire.FLIGHT_CONDITION_FRAME, 0.2, 0.08, omega)
    assert omega == pytest.approx(27.0522, rel=1e-5)               # no drift configured
    _assert_once_per_revolution([m[0] for m in msgs], omega)
    truth = client.latest(wire.TASK_TRUTH)
    assert truth is not None, describe()
    v = gs.status_values(truth)
    assert (float(v["advance_ratio"]), float(v["thrust_coefficient_over_solidity"])) == \
        (0.2, 0.08)


@pytest.mark.node
def test_published_advance_ratio_follows_a_parameter_change_at_a_revolution_boundary(
        sim_process):
    client, listener, start, procs = sim_process
    start("rotor_sim_node")
    describe = _describe(procs, client)
    gs.wait_for(lambda: len(listener.snapshot()) >= 3, T_START, "the first flight messages",
                describe=describe)
    assert {m[2:4] for m in listener.snapshot()} == {(0.3, 0.0726)}
    res = client.set_parameters("/" + wire.SIM_NODE, {"advance_ratio": 0.35})
    assert res[0].successful, res[0].reason

    def switched():
        new = [m for m in listener.snapshot() if m[2] == 0.35]
        return len(new) >= 3
    _, t_switch = gs.wait_for(switched, T_SWITCH, "the published mu to follow the parameter",
                              describe=describe)
    gs.record("flight_condition_parameter_to_topic_s", round(t_switch, 2))
    msgs = listener.snapshot()
    mus = [m[2] for m in msgs]
    k = mus.index(0.35)
    assert set(mus[:k]) == {0.3} and set(mus[k:]) == {0.35}        # one switch, no mix
    assert {m[3] for m in msgs} == {0.0726}                         # C_T/sigma unchanged
    _assert_once_per_revolution([m[0] for m in msgs], msgs[0][4])   # none lost at the switch

    # the ground truth names the same boundary: the first revolution with the new mu
    def truth_switched():
        for _, s in reversed(client.statuses(wire.TASK_TRUTH)):
            v = gs.status_values(s)
            if float(v.get("advance_ratio", "nan")) == 0.35:
                return v
        return None
    v, _ = gs.wait_for(truth_switched, T_SWITCH, "the ground truth to show mu 0.35",
                       describe=describe)
    assert int(v["active_since_stamp_ns"]) == msgs[k][0]


@pytest.mark.node
def test_hums_process_takes_the_flight_condition_from_the_sim(sim_process):
    """The installed hums_node subscribes to the topic and believes the sim's condition
    (its own parameters say otherwise)."""
    client, listener, start, procs = sim_process
    start("rotor_sim_node", "-p", "advance_ratio:=0.25")
    start("hums_node", "-p", "feature_map:=none", "-p", "advance_ratio:=0.3")
    describe = _describe(procs, client)

    def believed():
        s = client.latest(wire.TASK_ISOLATION)
        if s is None:
            return None
        v = gs.status_values(s)
        return v if float(v.get("advance_ratio", "0.3")) != 0.3 else None
    v, t = gs.wait_for(believed, T_START, "the HUMS to report the sim's flight condition",
                       describe=describe)
    gs.record("hums_flight_condition_from_topic_s", round(t, 2))
    assert float(v["advance_ratio"]) == 0.25
    assert float(v["thrust_coefficient_over_solidity"]) == 0.0726
    assert v.get("flight_condition_source") != "parameters", v
