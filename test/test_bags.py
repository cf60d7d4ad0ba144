"""The reference dataset and the bag tools.

* the committed bags in ``bags/`` decode with an independent reader (``mcap`` +
  ``mcap-ros2-support``) into the expected types and the manifest's counts;
* bad input to the CLI tools: one-line error, non-zero exit, no traceback;
* (node) record -> replay -> record over real rclpy on a private ROS domain: every
  message arrives, in order, with identical payloads and stamps;
* (node) an interrupted recorder keeps everything it received; the dataset is
  deterministic (regenerating a scenario gives the same bytes); replay timing.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import graph_support
import numpy as np
import pytest

from rotor_sim import bag_io, dataset, wire
from rotor_sim.faults import FAULT_KINDS

ROOT = Path(__file__).resolve().parents[1]
#: the dataset under test: the committed one (``$SH60_TEST_BAGS`` points at a regenerated
#: copy to check it before it replaces ``bags/``)
BAGS = Path(os.environ.get("SH60_TEST_BAGS") or ROOT / "bags")
MANIFEST = json.loads((BAGS / "manifest.json").read_text())
ENTRIES = MANIFEST["bags"]
DOMAIN = graph_support.reserve_domain("test_bags", env="SH60_TEST_ROS_DOMAIN_BAGS")
NB = 4
TIP_NAMES = ["rotor/azimuth"] + [f"blade_{k}/{c}" for k in range(1, NB + 1)
                                 for c in ("tip_flap", "tip_lag", "tip_twist")]
LOAD_NAMES = [f"blade_{k}/{c}" for k in range(1, NB + 1)
              for c in ("pitch_link", "lag_damper", "flap_moment_15")]


# ------------------------------------------------------------------------------ dataset
def _truth_label(e):
    faults = [(f["kind"], tuple(f["blades"])) for f in e["faults"]]
    if not faults:
        return ("healthy", ())
    return faults[0] if len(faults) == 1 else tuple(faults)


def test_manifest_covers_every_scenario():
    names = [e["bag"] for e in ENTRIES]
    assert names == [s.name for s in dataset.scenarios()]
    single = [e for e in ENTRIES if len(e["faults"]) == 1 and e["bag"] not in dataset.EXTENDED]
    assert sorted(e["fault"] for e in single) == sorted(FAULT_KINDS)
    assert [e["bag"] for e in ENTRIES if e["bag"] in dataset.EXTENDED] == list(dataset.EXTENDED)
    assert [e["bag"] for e in ENTRIES if not e["faults"]] == ["healthy", dataset.FLIGHT_RAMP]
    blades = [e["blades"] for e in single if e["fault"] != "track_split"]
    assert {b[0] for b in blades} == {1, 2, 3, 4} and all(len(b) == 1 for b in blades)
    ts = next(e for e in ENTRIES if e["fault"] == "track_split")
    assert ts["blades"] in ([1, 3], [2, 4])
    two = next(e for e in ENTRIES if e["bag"] == dataset.TWO_FAULTS)
    assert [(f["kind"], f["blades"]) for f in two["faults"]] == [
        ("chordwise_imbalance", [2]), ("friction_pitch_control", [4])]
    assert two["schedule"] == [{"revolution": 16, "parameters": {
        "faults": ["chordwise_imbalance", "friction_pitch_control"]}}]
    ramp = next(e for e in ENTRIES if e["bag"] == dataset.FLIGHT_RAMP)
    assert ramp["revolutions"] == 52 and len(ramp["schedule"]) == 11
    assert len({e["seed"] for e in ENTRIES}) == len(ENTRIES)
    # 17 bags of ~1.3 MB (the flight ramp 1.4 MB): small enough for the repository
    total = sum(p.stat().st_size for p in BAGS.rglob("*") if p.is_file())
    assert total < 25e6, f"dataset {total / 1e6:.1f} MB"
    readme = (BAGS / "README.md").read_text()
    for e in ENTRIES:
        assert f"`{e['bag']}`" in readme
    assert wire.FLIGHT_CONDITION in readme and "two_faults" in readme
    st = MANIFEST["settings"]
    assert st["sensors"] == dataset.sensor_parameters()
    assert (st["healthy_revolutions"], st["fault_revolutions"]) == (16, 32)


def _decode_independently(bag_dir: Path):
    """Every message via mcap + mcap_ros2 (not rosbags)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    files = list(bag_dir.glob("*.mcap"))
    assert len(files) == 1
    out = defaultdict(list)
    with files[0].open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, ros in reader.iter_decoded_messages(log_time_order=True):
            out[channel.topic].append((schema.name, message.log_time, ros))
    return out


@pytest.mark.parametrize("entry", ENTRIES, ids=[e["bag"] for e in ENTRIES])
def test_reference_bag_decodes_with_independent_reader(entry):
    bag = BAGS / entry["bag"]
    msgs = _decode_independently(bag)
    counts = {t: v["count"] for t, v in entry["topics"].items()}
    assert {t: len(v) for t, v in msgs.items()} == counts
    assert set(msgs) == set(bag_io.RECORD_TOPICS)
    total = 0
    for topic, items in msgs.items():
        assert {s for s, _, _ in items} == {entry["topics"][topic]["type"]}
        assert entry["topics"][topic]["type"] == bag_io.RECORD_TOPICS[topic]
        times = [t for _, t, _ in items]
        assert times == sorted(times)
        total += len(items)
        for _, t, ros in items:               # bag time = header.stamp (clock: its value)
            st = ros.clock if topic == bag_io.CLOCK else ros.header.stamp
            assert st.sec * 1_000_000_000 + st.nanosec == t
    assert total == entry["message_count"]
    tip = msgs[bag_io.TIP_STATE][0][2]
    assert list(tip.name) == TIP_NAMES and len(tip.position) == len(tip.velocity) == 13
    loads = msgs[bag_io.BLADE_LOADS][0][2]
    assert list(loads.name) == LOAD_NAMES and len(loads.effort) == 12
    assert msgs[bag_io.HUB_WRENCH][0][2].header.frame_id == wire.HUB_FRAME
    # the three data topics carry the same stamps (one instant, one stamp)
    stamps = [[t for _, t, _ in msgs[k]] for k in bag_io.ROTOR_TOPICS]
    assert stamps[0] == stamps[1] == stamps[2]
    # the flight condition: once per revolution, stamped with each revolution's first
    # sample, the streamed configuration's values (the manifest's flight_conditions)
    fl = msgs[wire.FLIGHT_CONDITION]
    assert len(fl) == entry["revolutions"]
    assert {ros.header.frame_id for _, _, ros in fl} == {wire.FLIGHT_CONDITION_FRAME}
    assert fl[0][1] == msgs[bag_io.TIP_STATE][0][1] == entry["start_ns"]
    changes = {c["revolution"]: (c["advance_ratio"], c["thrust_coefficient_over_solidity"])
               for c in entry["flight_conditions"]}
    cur = None
    for rev, (_, _, ros) in enumerate(fl):
        cur = changes.get(rev, cur)
        assert (ros.vector.x, ros.vector.y) == pytest.approx(cur, rel=1e-12), rev
    # truth: the sim's own status, as the manifest states it
    truth = bag_io.ground_truth(bag)
    assert json.loads(json.dumps(truth.to_dict())) == entry["ground_truth"]
    if not entry["faults"]:
        assert truth.onset is None and truth.label == ("healthy", ())
    else:
        assert truth.label == _truth_label(entry)
        assert truth.onset_revolution == 16
        for f, want in zip(truth.final.faults, entry["faults"]):
            assert f.magnitude == pytest.approx(want["magnitude"], rel=1e-5)
        # the fault switched in at the first sample of revolution 16 (azimuth wrap)
        az = [(t, ros.position[0]) for _, t, ros in msgs[bag_io.TIP_STATE]]
        i = next(k for k, (t, _) in enumerate(az) if t >= truth.onset_ns)
        assert az[i][1] < az[i - 1][1]          # azimuth wrapped between these samples
        assert truth.onset_ns == fl[16][1]      # ... where revolution 16's flight message is


def test_rosbags_reader_matches_independent_reader():
    """bag_io.read_bag (rosbags) gives the same values as mcap_ros2, same order."""
    bag = BAGS / "torsion_crack"
    ind = _decode_independently(bag)[bag_io.BLADE_LOADS]
    ours = list(bag_io.read_bag(bag, [bag_io.BLADE_LOADS]))
    assert [m.t_ns for m in ours] == [t for _, t, _ in ind]
    a = np.array([m.msg.effort for m in ours])
    b = np.array([list(r.effort) for _, _, r in ind])
    np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------------------ bad input
def _cli(module, *args, env=None, timeout=60):
    e = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), **(env or {}))
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, env=e)


def _bad_bags(tmp: Path) -> dict:
    from test_bag_io import make_unknown_type_bag, verdict, wrench
    out = {"missing path": tmp / "does_not_exist"}
    src = BAGS / "healthy"
    t = tmp / "truncated"
    t.mkdir()
    (t / "metadata.yaml").write_bytes((src / "metadata.yaml").read_bytes())
    data = (src / "healthy.mcap").read_bytes()
    (t / "healthy.mcap").write_bytes(data[: len(data) // 2])
    out["truncated bag"] = t
    c = tmp / "corrupt"
    c.mkdir()
    (c / "metadata.yaml").write_bytes((src / "metadata.yaml").read_bytes())
    b = bytearray(data)
    mid = len(b) // 2
    b[mid:mid + 256] = bytes(256)
    (c / "healthy.mcap").write_bytes(bytes(b))
    out["corrupt bag"] = c
    n = tmp / "no_rotor"
    with bag_io.BagWriter(n) as w:
        w.add_topic("/hums/verdict", "sh60_rotor/msg/HumsVerdict")
        w.write("/hums/verdict", verdict(5))
    out["no rotor topics"] = n
    out["unknown custom type"] = make_unknown_type_bag(tmp / "unknown")
    g = tmp / "garbage"
    g.mkdir()
    (g / "metadata.yaml").write_text("rosbag2_bagfile_information: [not, a, mapping\n")
    out["garbage metadata"] = g
    e = tmp / "empty_dir"
    e.mkdir()
    out["not a bag"] = e
    out["wrong message types"] = _wrong_type_bag(tmp / "wrong_types")
    k = tmp / "killed"                       # a recorder killed: no metadata, no footer
    k.mkdir()
    (k / "killed.mcap").write_bytes(data[: len(data) // 2])
    out["killed recording"] = k
    del wrench
    return out


@pytest.fixture(scope="module")
def bad_bags(tmp_path_factory):
    return _bad_bags(tmp_path_factory.mktemp("bad"))


BAD_CASES = {"missing path": "does not exist", "truncated bag": "truncated or corrupt",
             "corrupt bag": "corrupt", "no rotor topics": "no rotor topics",
             "unknown custom type": "unknown message type", "garbage metadata": "not a readable",
             "not a bag": "no metadata.yaml", "wrong message types": "wrong message type",
             "killed recording": "rotor_record --reindex"}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_replay_bad_input_one_line_error(bad_bags, case):
    r = _cli("rotor_sim.cli.replay", bad_bags[case], "--rate", "0", "--delay", "0", "-q")
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("rotor_replay: error: ") and BAD_CASES[case] in lines[0], lines[0]
    assert "Traceback" not in r.stderr + r.stdout


@pytest.mark.parametrize("case", ["missing path", "truncated bag", "no rotor topics",
                                  "unknown custom type"])
def test_library_bad_input_is_bagerror(bad_bags, case):
    with pytest.raises(bag_io.BagError, match=BAD_CASES[case]) as e:
        for _ in bag_io.read_bag(bad_bags[case]):
            pass
    assert "\n" not in str(e.value)


def test_record_refuses_existing_output(tmp_path):
    r = _cli("rotor_sim.cli.record", "-o", tmp_path, "--discovery-wait", "0", "-q")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "exists already" in lines[0], r.stderr
    r = _cli("rotor_sim.cli.record", "-o", tmp_path / "x", "--topics", "/nope")
    assert r.returncode == 2 and "cannot record /nope" in r.stderr and "Traceback" not in r.stderr


def test_make_dataset_bad_scenario(tmp_path):
    r = _cli("rotor_sim.cli.make_dataset", "--output", tmp_path, "--scenarios", "bogus")
    assert r.returncode == 2 and "unknown scenario" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------------------------ over rclpy
@pytest.fixture(scope="module")
def ros_context():
    rclpy = pytest.importorskip("rclpy")
    from rotor_sim.blas import limit_blas_threads
    limit_blas_threads(1)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[], domain_id=DOMAIN)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _spin(executor):
    th = threading.Thread(target=executor.spin, daemon=True)
    th.start()
    return th


def _wait(cond, timeout):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.02)
    return bool(cond())


def _by_topic(path):
    out = defaultdict(list)
    for m in bag_io.read_bag(path, raw=True):
        out[m.topic].append((m.t_ns, m.msg))
    return out


@pytest.mark.node
def test_record_replay_record_round_trip(ros_context, tmp_path):
    """Live sim -> rotor_record (A) -> rotor_replay (A, 2x) -> rotor_record (B): B holds
    every message of A, per topic in the same order, byte-identical, same stamps."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import ReliabilityPolicy

    from rotor_sim.ros.recorder import BagRecorder
    from rotor_sim.ros.replayer import BagReplayer
    from rotor_sim.ros.rotor_sim_node import RotorSimNode

    ctx = ros_context
    ex_a = SingleThreadedExecutor(context=ctx)
    rec_a = BagRecorder(tmp_path / "A", context=ctx, executor=ex_a, node_name="rec_a",
                        stop_after_bag_s=1.0)
    th_a = _spin(ex_a)
    sim = RotorSimNode({"publish_clock": True, "real_time_factor": 2.0,
                        "noise.hub_force": 50.0, "seed": 3}, context=ctx, autostart=False,
                       node_name="rotor_sim_bags")
    try:
        assert _wait(lambda: all(s.get_publisher_count() > 0
                                 for s in rec_a.subscriptions.values()), 10)
        time.sleep(0.3)
        sim.start()
        assert _wait(lambda: rec_a.done, 30), rec_a.received
    finally:
        sim.destroy_node()
    ex_a.shutdown()
    th_a.join(5)
    rec_a.destroy()
    a = _by_topic(tmp_path / "A")
    assert rec_a.received == rec_a.written
    assert set(a) == set(bag_io.RECORD_TOPICS) and len(a[bag_io.HUB_WRENCH]) > 200
    info_a = bag_io.bag_info(tmp_path / "A")
    q = info_a.topics[bag_io.HUB_WRENCH].offered_qos[0]
    assert q.reliability.value == int(ReliabilityPolicy.RELIABLE)   # stored from discovery

    ex_b = SingleThreadedExecutor(context=ctx)
    rec_b = BagRecorder(tmp_path / "B", context=ctx, executor=ex_b, node_name="rec_b")
    th_b = _spin(ex_b)
    rep = BagReplayer(tmp_path / "A", context=ctx, rate=2.0, node_name="replay_ab")
    try:
        assert rep.wait_for_subscribers(10)
        assert _wait(lambda: all(s.get_publisher_count() > 0
                                 for s in rec_b.subscriptions.values()), 10)
        time.sleep(0.3)
        stats = rep.run()
        rep.wait_acked(5)
        want = {t: len(v) for t, v in a.items()}
        assert _wait(lambda: rec_b.received == want, 10), (rec_b.received, want)
    finally:
        rep.destroy()
        ex_b.shutdown()
        th_b.join(5)
        rec_b.destroy()
    assert stats.per_topic == want and stats.clock_messages == want[bag_io.CLOCK]
    assert abs(stats.rate_error) < 0.05, stats.line()
    b = _by_topic(tmp_path / "B")
    for topic in a:
        assert b[topic] == a[topic], topic          # order, stamps and bytes
    order = [m.t_ns for m in bag_io.read_bag(tmp_path / "B", raw=True)]
    assert order == sorted(order)


@pytest.mark.node
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_recorder_keeps_what_it_wrote(ros_context, tmp_path, sig):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    out = tmp_path / "rec"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_sim.cli.record", "-o", str(out), "--topics",
         bag_io.HUB_WRENCH, "--discovery-wait", "0"], cwd=ROOT, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN)))
    node = Node("interrupt_pub", context=ros_context)
    try:
        pub = node.create_publisher(WrenchStamped, bag_io.HUB_WRENCH,
                                    QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        assert _wait(lambda: pub.get_subscription_count() > 0, 30), "recorder never subscribed"
        time.sleep(0.5)
        m = WrenchStamped()
        m.header.frame_id = wire.HUB_FRAME
        n = 600
        for k in range(n):
            m.header.stamp.sec, m.header.stamp.nanosec = 1000, k * 1000
            m.wrench.force.z = float(k)
            pub.publish(m)
            if k % 50 == 0:
                time.sleep(0.005)
        assert pub.wait_for_all_acked(Duration(seconds=10))
        proc.send_signal(sig)                     # the recorder is still running
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        node.destroy_node()
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr
    row = next(line for line in stdout.splitlines() if line.strip().startswith(bag_io.HUB_WRENCH))
    assert row.split()[-2:] == [str(n), str(n)], stdout        # received == written == n
    msgs = list(bag_io.read_bag(out))
    assert [x.msg.wrench.force.z for x in msgs] == [float(k) for k in range(n)]
    assert [x.t_ns for x in msgs] == [1000 * 10**9 + k * 1000 for k in range(n)]


@pytest.mark.node
def test_replay_loop_synthesised_clock_and_timing(ros_context, tmp_path):
    from test_bag_io import wrench

    from rotor_bench.ros.replay import measure_replay_timing
    from rotor_sim.ros.replayer import BagReplayer

    p = tmp_path / "small"
    t0 = 5 * 10**9
    with bag_io.BagWriter(p) as w:
        for k in range(101):                     # 1 s of bag time, no /clock topic
            w.write(bag_io.HUB_WRENCH, wrench(t0 + k * 10_000_000))
    rep = BagReplayer(p, context=ros_context, rate=0.0, loop=True, clock_hz=50.0,
                      node_name="replay_loop")
    try:
        assert rep.generate_clock
        stats = rep.run(max_loops=3)
    finally:
        rep.destroy()
    assert stats.loops == 3 and stats.per_topic == {bag_io.HUB_WRENCH: 303}
    assert stats.clock_messages == 3 * 51            # 0, 20, ..., 1000 ms of each loop
    # timing of a reference bag, 2 s of bag time at 4x: what is measured is all there (the
    # figures themselves are wall-clock quantities, reported by rotor_benchmark, not bounded
    # here: a loaded machine must not fail the suite)
    s = measure_replay_timing(BAGS / "healthy", rate=4.0, max_bag_s=2.0)
    assert s.messages > 0 and math.isfinite(s.rate_error) and math.isfinite(s.lateness_p95_ms), \
        s.line()


def _values(path):
    """Decoded content per topic: stamps and strings exact, numbers as float arrays."""
    out = defaultdict(list)
    for m in bag_io.read_bag(path):
        if m.topic == bag_io.DIAGNOSTICS:
            # the truth as parsed (old and new keys and status names read the same) and
            # the tasks reported
            (seg,) = [bag_io.parse_truth_status(s, m.t_ns).to_dict() for s in m.msg.status
                      if bag_io.is_truth_status(s.name)]
            out[m.topic].append((m.t_ns, seg, sorted(wire.task_of(s.name)
                                                     for s in m.msg.status)))
        elif m.topic == bag_io.HUB_WRENCH:
            f, q = m.msg.wrench.force, m.msg.wrench.torque
            out[m.topic].append((m.t_ns, m.msg.header.frame_id,
                                 np.array([f.x, f.y, f.z, q.x, q.y, q.z])))
        elif m.topic == bag_io.CLOCK:
            out[m.topic].append((m.t_ns,))
        elif m.topic == wire.FLIGHT_CONDITION:
            v = m.msg.vector
            out[m.topic].append((m.t_ns, m.msg.header.frame_id, np.array([v.x, v.y, v.z])))
        else:
            out[m.topic].append((m.t_ns, list(m.msg.name), np.concatenate(
                [m.msg.position, m.msg.velocity, m.msg.effort])))
    return out


@pytest.mark.node
def test_dataset_is_deterministic(tmp_path):
    """Regenerating a scenario twice gives byte-identical bags, and the same content as
    the committed one: the same messages, names and stamps, and values within the physics'
    own solution tolerance. The trim stops at 1e-6 of the normalised balance residual, so a
    change of the solver's iteration path (a faster trim) or another CPU's BLAS
    moves the values by up to ~1e-7 relative; 1e-6 of each column's largest value bounds
    that and still fails on any change of the model or the stream."""
    from rotor_sim.ros.dataset_capture import generate_dataset

    name = "track_split"
    docs = [generate_dataset(tmp_path / f"run{k}", [name], log=lambda s: None,
                             domain_id=DOMAIN, write_manifest=False) for k in (1, 2)]
    one, two, ref = tmp_path / "run1" / name, tmp_path / "run2" / name, BAGS / name
    for f in ("metadata.yaml", f"{name}.mcap"):
        assert (one / f).read_bytes() == (two / f).read_bytes(), f
    assert (one / "metadata.yaml").read_bytes() == (ref / "metadata.yaml").read_bytes()
    a, b = _values(one), _values(ref)
    assert {t: len(v) for t, v in a.items()} == {t: len(v) for t, v in b.items()}
    for topic in a:
        arrays = [y[-1] for y in b[topic] if isinstance(y[-1], np.ndarray)]
        scale = np.max(np.abs(arrays), axis=0) if arrays else None   # per column
        for x, y in zip(a[topic], b[topic]):
            assert x[:-1] == y[:-1] if isinstance(x[-1], np.ndarray) else x == y, topic
            if isinstance(x[-1], np.ndarray):
                excess = np.abs(x[-1] - y[-1]) / (1e-6 * scale + 1e-12)
                assert np.all(excess <= 1.0), (topic, x[0], float(np.max(excess)))
    ref_e = next(x for x in ENTRIES if x["bag"] == name)
    assert docs[0]["bags"][0] == docs[1]["bags"][0]
    drop = lambda e: {k: v for k, v in e.items() if k != "size_bytes"}  # noqa: E731
    assert drop(docs[0]["bags"][0]) == drop(ref_e)


# ------------------------------------------------------------------------------ tools as processes
# The installed console scripts run as separate OS processes on a private ROS domain
# (domain_coordinator, localhost only); a publisher in this process is the data source, so
# what a tool recorded is compared with what was published. No wall-clock bound is
# asserted (HANG_S only catches a hang); the measured times are printed (pytest -s) and
# written to $SH60_TOOL_TIMES (JSON lines) when set.
BIN = Path(sys.executable).parent
HANG_S = 15.0
SIGNALS = {"SIGINT": [signal.SIGINT], "SIGTERM": [signal.SIGTERM],
           "double SIGINT": [signal.SIGINT, signal.SIGINT]}


def _report(**row):
    print("measured:", json.dumps(row))
    if os.environ.get("SH60_TOOL_TIMES"):
        with open(os.environ["SH60_TOOL_TIMES"], "a") as f:
            f.write(json.dumps(row) + "\n")


@pytest.fixture(scope="module")
def tool_domain():
    dc = pytest.importorskip("domain_coordinator")
    with dc.domain_id() as d:
        yield int(d)


@pytest.fixture(scope="module")
def tool_context(tool_domain):
    rclpy = pytest.importorskip("rclpy")
    ctx = rclpy.Context()            # localhost discovery: conftest's environment
    rclpy.init(context=ctx, args=[], domain_id=tool_domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)


class _Tool:
    """A console script of the venv as a child process; stdout+stderr collected."""

    def __init__(self, exe, *args, domain):
        env = graph_support.graph_env(domain)
        self.proc = subprocess.Popen([str(BIN / exe), *map(str, args)], cwd=ROOT, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True)
        self.lines = []
        self._th = threading.Thread(target=self._read, daemon=True)
        self._th.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def wait_for_output(self, text, timeout):
        return _wait(lambda: text in self.output or self.proc.poll() is not None, timeout) \
            and text in self.output

    def signal(self, sigs) -> tuple:
        """Send ``sigs`` (50 ms apart); (exit status, s from the first signal to exit)."""
        t0 = time.monotonic()
        for k, s in enumerate(sigs):
            if k:
                time.sleep(0.05)
            self.proc.send_signal(s)
        try:
            rc = self.proc.wait(HANG_S)
        except subprocess.TimeoutExpired:
            self.kill()
            pytest.fail(f"{self.proc.args[0]} still running {HANG_S} s after {sigs}:\n"
                        + self.output)
        dt = time.monotonic() - t0
        self._th.join(5)
        return rc, dt

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self._th.join(5)


class _CountingPublisher:
    """Publishes WrenchStamped on /rotor/hub_wrench at ``rate_hz`` from a thread:
    message k has stamp 1000 s + k ms and force.z = k; the wall time of each publication
    is kept, so what a recorder lost can be counted."""

    def __init__(self, context, rate_hz=500.0, name="tool_test_pub"):
        from geometry_msgs.msg import WrenchStamped
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.node = Node(name, context=context)
        self.pub = self.node.create_publisher(
            WrenchStamped, bag_io.HUB_WRENCH,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.msg = WrenchStamped()
        self.msg.header.frame_id = wire.HUB_FRAME
        self.period = 1.0 / rate_hz
        self.rate_hz = rate_hz
        self.times = []
        self._stop = threading.Event()
        self._th = None

    def wait_subscribed(self, timeout=30.0):
        return _wait(lambda: self.pub.get_subscription_count() > 0, timeout)

    def start(self):
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()
        return self

    def _run(self):
        t_next = time.monotonic()
        k = 0
        while not self._stop.is_set():
            now = time.monotonic()
            while t_next <= now:                    # catch up in bursts when late
                self.msg.header.stamp.sec, self.msg.header.stamp.nanosec = \
                    1000 + k // 1000, (k % 1000) * 1_000_000
                self.msg.wrench.force.z = float(k)
                self.pub.publish(self.msg)
                self.times.append(time.monotonic())
                k += 1
                t_next += self.period
            time.sleep(max(0.0, min(t_next - time.monotonic(), 0.01)))

    def published_before(self, t) -> int:
        return sum(1 for x in self.times if x < t)

    def stop(self):
        self._stop.set()
        if self._th is not None:
            self._th.join(5)

    def destroy(self):
        self.stop()
        self.node.destroy_node()


def _recorded_k(path):
    return [int(m.msg.wrench.force.z) for m in bag_io.read_bag(path)]


@pytest.mark.node
def test_sigkilled_recorder_loses_at_most_the_last_second(tool_context, tool_domain, tmp_path):
    """SIGKILL mid-recording -> the bag is refused with the reindex hint -> `rotor_record
    --reindex` -> it holds a gap-free prefix of what was published, short of at most the
    last ~second (flush period 1 s)."""
    out = tmp_path / "killed"
    pub = _CountingPublisher(tool_context, rate_hz=500.0, name="kill_pub")
    rec = _Tool("rotor_record", "-o", out, "--topics", bag_io.HUB_WRENCH,
                "--discovery-wait", "0", "-q", domain=tool_domain)
    try:
        assert pub.wait_subscribed(30), "recorder never subscribed\n" + rec.output
        time.sleep(0.5)
        pub.start()
        time.sleep(4.3)                             # several flushes, then mid-period
        t_kill = time.monotonic()
        rec.proc.send_signal(signal.SIGKILL)
        rec.proc.wait(HANG_S)
        time.sleep(0.3)
    finally:
        pub.destroy()
        rec.kill()
    sent = pub.published_before(t_kill)
    with pytest.raises(bag_io.BagError, match="rotor_record --reindex"):
        bag_io.bag_info(out)
    r = subprocess.run([str(BIN / "rotor_record"), "--reindex", str(out)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "reindexed" in r.stdout, r.stdout + r.stderr
    got = _recorded_k(out)
    assert got == list(range(len(got))), "not a gap-free prefix"
    lost = sent - len(got)
    lost_s = lost / pub.rate_hz
    _report(case="SIGKILL rotor_record", published=sent, recovered=len(got), lost=lost,
            lost_s=round(lost_s, 3))
    assert len(got) > 0
    # flush period 1 s (+ a late timer on a loaded machine); measured 0.2-0.8 s
    assert lost_s <= 2.5, f"lost {lost} of {sent} messages ({lost_s:.2f} s)"


@pytest.mark.node
@pytest.mark.parametrize("case", list(SIGNALS))
def test_record_stops_on_signal(tool_context, tool_domain, tmp_path, case):
    """While data streams: exit 0, no traceback, the bag closed (readable without
    reindex), received == written, nothing recorded long after the signal."""
    out = tmp_path / "rec"
    pub = _CountingPublisher(tool_context, rate_hz=500.0, name="sig_rec_pub")
    rec = _Tool("rotor_record", "-o", out, "--topics", bag_io.HUB_WRENCH,
                "--discovery-wait", "0", domain=tool_domain)
    try:
        assert pub.wait_subscribed(30), "recorder never subscribed\n" + rec.output
        pub.start()
        time.sleep(2.0)
        t_sig = time.monotonic()
        rc, dt = rec.signal(SIGNALS[case])
    finally:
        pub.destroy()
        rec.kill()
    assert rc == 0, rec.output
    assert "Traceback" not in rec.output
    got = _recorded_k(out)                          # closed cleanly: no reindex needed
    assert got and got == list(range(got[0], got[0] + len(got)))
    row = next(x for x in rec.output.splitlines() if x.strip().startswith(bag_io.HUB_WRENCH))
    assert row.split()[-1] == row.split()[-2] == str(len(got)), row
    last_t = pub.times[got[-1]] - t_sig             # publication time of the last recorded
    _report(case=f"{case} rotor_record", exit=rc, exit_s=round(dt, 3),
            last_recorded_after_signal_s=round(last_t, 3))


@pytest.mark.node
@pytest.mark.parametrize("case", list(SIGNALS))
def test_replay_stops_on_signal(tool_domain, case):
    rep = _Tool("rotor_replay", BAGS / "healthy", "--loop", "--delay", "0", domain=tool_domain)
    try:
        assert rep.wait_for_output("replaying", 30), rep.output
        time.sleep(1.5)
        rc, dt = rep.signal(SIGNALS[case])
    finally:
        rep.kill()
    assert rc == 0, rep.output
    assert "Traceback" not in rep.output and "(interrupted)" in rep.output, rep.output
    _report(case=f"{case} rotor_replay", exit=rc, exit_s=round(dt, 3))


@pytest.fixture(scope="module")
def demo_feature_map(feature_map_cache_dir):
    """rotor_demo builds the HUMS feature map first (cached in $SH60_ROTOR_CACHE, the
    session's dir): build it here once."""
    from rotor_hums.maps.cache import load_or_build
    return load_or_build(cache_dir=feature_map_cache_dir)


@pytest.mark.node
@pytest.mark.parametrize("case", list(SIGNALS))
def test_demo_stops_on_signal(tool_domain, demo_feature_map, case):
    """With both nodes running: exit 0, no traceback, the pair stopped (nodes destroyed)."""
    demo = _Tool("rotor_demo", "--duration", "600", "--inject-at", "300", "--rate", "1",
                 domain=tool_domain)
    try:
        assert demo.wait_for_output("[t =", 90), demo.output      # a status arrived
        time.sleep(1.0)
        rc, dt = demo.signal(SIGNALS[case])
    finally:
        demo.kill()
    assert rc == 0, demo.output
    assert "Traceback" not in demo.output
    assert "interrupted" in demo.output and "nodes destroyed" in demo.output, demo.output
    _report(case=f"{case} rotor_demo", exit=rc, exit_s=round(dt, 3))


def _wrong_type_bag(path):
    from test_bag_io import wrench
    with bag_io.BagWriter(path) as w:            # the tip state recorded as a wrench
        w.add_topic(bag_io.TIP_STATE, "geometry_msgs/msg/WrenchStamped")
        for k in range(50):
            w.write(bag_io.TIP_STATE, wrench(10**9 + k * 10**7))
            w.write(bag_io.HUB_WRENCH, wrench(10**9 + k * 10**7))
    return path


def test_replay_refuses_wrong_message_types(tmp_path, tool_domain):
    bag = _wrong_type_bag(tmp_path / "wrong")
    r = subprocess.run([str(BIN / "rotor_replay"), str(bag), "--delay", "0"], capture_output=True,
                       text=True, timeout=60,
                       env=graph_support.graph_env(tool_domain))
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotor_replay: error: ")
    assert "wrong message type" in lines[0] and bag_io.TIP_STATE in lines[0], lines[0]
    assert "Traceback" not in r.stdout + r.stderr


def test_record_reindex_cli_bad_input(tmp_path):
    r = subprocess.run([str(BIN / "rotor_record"), "--reindex", str(tmp_path / "nope")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        f"rotor_record: error: no bag at {tmp_path / 'nope'}: the path does not exist"]
