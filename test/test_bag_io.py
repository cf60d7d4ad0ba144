"""rotor_sim.bag_io without ROS: types, writer/reader, errors, ground truth (fast)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rotor_sim import bag_io, wire
from rotor_sim.bag_io import BagError
from rotor_sim.wire import DATA_QOS_DEPTH

TS = bag_io.typestore()
HF = "sh60_rotor/msg/HarmonicFeatures"
HV = "sh60_rotor/msg/HumsVerdict"


def _time(ns):
    T = TS.types["builtin_interfaces/msg/Time"]
    return T(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns, frame=wire.HUB_FRAME):
    return TS.types["std_msgs/msg/Header"](stamp=_time(ns), frame_id=frame)


def features(ns, rev=3):
    C, H = 2, 9
    n = C * H
    return TS.types[HF](
        header=_header(ns), revolution=rev, revolutions_averaged=8, rotor_speed=27.05,
        samples=64, channels=["blade_1/tip_flap", "hub_fz"], units=["m", "N"],
        channel_blades=np.array([1, 0], dtype=np.uint8),
        harmonics=np.arange(H, dtype=np.uint8),
        magnitudes=np.linspace(0, 1, n), phases=np.linspace(-1, 1, n),
        magnitude_std=np.full(n, 1e-3), baseline_source="learned", baseline_ready=True,
        baseline_magnitudes=np.linspace(0, 1, n), baseline_phases=np.zeros(n),
        delta_magnitudes=np.zeros(n), delta_phases=np.zeros(n),
        magnitude_classes=np.zeros(n, dtype=np.int8),
        phase_classes=np.full(n, -1, dtype=np.int8))


def verdict(ns):
    return TS.types[HV](
        header=_header(ns), state="fault", level=1, kind="torsion_crack",
        blades=np.array([3], dtype=np.uint8), magnitude=0.24, unit="fraction of GJ lost",
        confidence=0.9, runner_up_kind="bending_crack",
        runner_up_blades=np.array([3], dtype=np.uint8), runner_up_confidence=0.05,
        match_residual=0.02, poor_match=False, changes_detected=12, revolution=40,
        revolutions_averaged=8, baseline_source="learned", message="torsion crack on blade 3")


def wrench(ns, fz=1.0):
    W = TS.types["geometry_msgs/msg/WrenchStamped"]
    Wr = TS.types["geometry_msgs/msg/Wrench"]
    V = TS.types["geometry_msgs/msg/Vector3"]
    return W(header=_header(ns), wrench=Wr(force=V(x=0.0, y=0.0, z=fz),
                                           torque=V(x=0.0, y=0.0, z=0.0)))


def test_typestore_has_jazzy_and_record_types():
    assert "sensor_msgs/msg/JointState" in TS.fielddefs
    assert HF in TS.fielddefs and HV in TS.fielddefs
    files = bag_io.custom_msg_files()
    assert set(files) == {HF, HV, "sh60_rotor/msg/RtbSolution", "sh60_rotor/msg/UsageReport"}
    consts = dict((c[0], c[2]) for c in TS.fielddefs[HF][0])
    assert consts["CLASS_SIGNIFICANT"] == 2 and consts["CLASS_NOT_APPLICABLE"] == -1
    vconsts = dict((c[0], c[2]) for c in TS.fielddefs[HV][0])
    assert vconsts["KIND_HEALTHY"] == "healthy"


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_write_read_record_types_and_data(tmp_path, storage):
    path = tmp_path / "b"
    t0 = 1_767_225_600_000_000_000
    with bag_io.BagWriter(path, storage=storage) as w:
        w.add_topic("/hums/features", HF)
        w.add_topic("/hums/verdict", HV)
        for k in range(5):
            w.write(bag_io.HUB_WRENCH, wrench(t0 + k * 1000, fz=k))  # stamp -> bag time
            w.write("/hums/features", features(t0 + k * 1000 + 1, rev=k))
        w.write("/hums/verdict", verdict(t0 + 10_000))
    info = bag_io.bag_info(path)
    assert info.storage == storage
    assert info.counts == {bag_io.HUB_WRENCH: 5, "/hums/features": 5, "/hums/verdict": 1}
    assert info.topics[bag_io.HUB_WRENCH].qos == f"reliable/volatile/keep_last({DATA_QOS_DEPTH})"
    msgs = list(bag_io.read_bag(path))
    ts = [m.t_ns for m in msgs]
    assert ts == sorted(ts) and ts[0] == t0
    feats = [m.msg for m in msgs if m.topic == "/hums/features"]
    assert [f.revolution for f in feats] == list(range(5))
    np.testing.assert_array_equal(feats[0].phase_classes, -1)
    assert feats[0].channels == ["blade_1/tip_flap", "hub_fz"]
    v = [m.msg for m in msgs if m.topic == "/hums/verdict"][0]
    assert v.kind == "torsion_crack" and list(v.blades) == [3] and v.confidence == 0.9
    fz = [m.msg.wrench.force.z for m in msgs if m.topic == bag_io.HUB_WRENCH]
    assert fz == [0, 1, 2, 3, 4]
    # raw + time window
    raw = list(bag_io.read_bag(path, [bag_io.HUB_WRENCH], raw=True, start_ns=t0 + 1000,
                               stop_ns=t0 + 3000))
    assert [m.t_ns for m in raw] == [t0 + 1000, t0 + 2000]
    assert bag_io.cdr_stamp_ns(raw[0].msg) == t0 + 1000


def test_writer_refuses_existing_path_and_unknown_type(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(BagError, match="exists already"):
        bag_io.BagWriter(tmp_path / "x")
    with bag_io.BagWriter(tmp_path / "y") as w:
        with pytest.raises(BagError, match="unknown message type"):
            w.add_topic("/a", "sh60_rotor/msg/Nope")
        w.write(bag_io.HUB_WRENCH, wrench(5))
    assert bag_io.bag_info(tmp_path / "y").message_count == 1


def test_lenient_decode_of_trailing_bytes():
    """Fast-CDR payloads may end with >3 bytes after the last field (an empty float64
    sequence aligned to 8): decoded, the tail ignored; canonical form zero-pads to 4."""
    msgtype = "sensor_msgs/msg/JointState"
    J = TS.types[msgtype]
    m = J(header=_header(7), name=["a", "bb"], position=np.array([1.0, 2.0]),
          velocity=np.array([3.0, 4.0]), effort=np.array([], dtype=float))
    data = bytes(TS.serialize_cdr(m, msgtype)) + b"\x01\x02\x03\x04\x05\x06\x07\x08"
    from rosbags.serde import SerdeError
    with pytest.raises(SerdeError):
        TS.deserialize_cdr(data, msgtype)           # rosbags' strict check
    d = bag_io.deserialize_cdr(data, msgtype)
    assert d.name == ["a", "bb"] and list(d.velocity) == [3.0, 4.0]
    c = bag_io.canonical_cdr(data, msgtype)
    assert len(c) % 4 == 0 and bag_io.cdr_stamp_ns(c) == 7
    with pytest.raises(ValueError):
        bag_io.deserialize_cdr(data[:20], msgtype)


# ------------------------------------------------------------------------------ bad input
def _good_bag(path):
    with bag_io.BagWriter(path) as w:
        for k in range(2000):
            w.write(bag_io.HUB_WRENCH, wrench(1_000_000 + k * 1000, fz=float(k) * 1.37))
    return path


def test_missing_path(tmp_path):
    with pytest.raises(BagError, match="does not exist"):
        list(bag_io.read_bag(tmp_path / "nope"))


def test_directory_without_metadata(tmp_path):
    with pytest.raises(BagError, match="no metadata.yaml"):
        bag_io.bag_info(tmp_path)


def test_truncated_bag(tmp_path):
    p = _good_bag(tmp_path / "b")
    f = next(p.glob("*.mcap"))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(BagError, match="truncated or corrupt") as e:
        bag_io.bag_info(p)
    assert "\n" not in str(e.value)


def test_corrupt_chunk(tmp_path):
    p = _good_bag(tmp_path / "b")
    f = next(p.glob("*.mcap"))
    b = bytearray(f.read_bytes())
    mid = len(b) // 3
    b[mid:mid + 64] = bytes(64)                  # zero a stretch inside the compressed chunk
    f.write_bytes(bytes(b))
    with pytest.raises(BagError, match="corrupt") as e:
        list(bag_io.read_bag(p))
    assert "\n" not in str(e.value)


def test_no_rotor_topics(tmp_path):
    with bag_io.BagWriter(tmp_path / "b") as w:
        w.add_topic("/hums/verdict", HV)
        w.write("/hums/verdict", verdict(5))
    with pytest.raises(BagError, match="no rotor topics"):
        list(bag_io.read_bag(tmp_path / "b"))
    assert bag_io.bag_info(tmp_path / "b").counts == {"/hums/verdict": 1}


def make_unknown_type_bag(path):
    """A bag whose topic has a sh60_rotor type we do not define, without a definition."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(bag_io.HUB_WRENCH, "geometry_msgs/msg/WrenchStamped", typestore=TS)
        w.write(c, 5, bytes(TS.serialize_cdr(wrench(5), "geometry_msgs/msg/WrenchStamped")))
        c2 = w.add_connection("/hums/mystery", "sh60_rotor/msg/Mystery", msgdef="",
                              rihs01="RIHS01_" + "0" * 64)
        w.write(c2, 6, b"\x00\x01\x00\x00\x01\x00\x00\x00")
    return path


def test_unknown_custom_type(tmp_path):
    p = make_unknown_type_bag(tmp_path / "b")
    with pytest.raises(BagError, match="unknown message type 'sh60_rotor/msg/Mystery'"):
        bag_io.bag_info(p)


# ------------------------------------------------------------------------------ ground truth
def _diag(ns, faults, since_ns, since_rev, config, extra=()):
    DA = TS.types["diagnostic_msgs/msg/DiagnosticArray"]
    DS = TS.types["diagnostic_msgs/msg/DiagnosticStatus"]
    KV = TS.types["diagnostic_msgs/msg/KeyValue"]
    vals = [("faults", ",".join(f[0] for f in faults) or "none"), ("advance_ratio", "0.3"),
            ("thrust_coefficient_over_solidity", "0.0726"), ("configuration", str(config)),
            ("active_since_revolution", str(since_rev)), ("active_since_stamp_ns", str(since_ns)),
            ("change_pending", "false")]
    for kind, blades, mag, unit, loc in faults:
        vals += [(f"{kind}.blades", blades), (f"{kind}.magnitude", mag), (f"{kind}.unit", unit)]
        if loc:
            vals.append((f"{kind}.location_x_over_r", loc))
    st = [DS(level=0, name=bag_io.TRUTH_STATUS, message="", hardware_id="main_rotor",
             values=[KV(key=k, value=v) for k, v in vals]),
          DS(level=0, name="rotor_hums: isolation", message="", hardware_id="main_rotor",
             values=[]), *extra]
    return DA(header=_header(ns, ""), status=st)


def test_ground_truth_timeline(tmp_path):
    tc = ("torsion_crack", "3", "0.25", "fraction of GJ lost", "0.5")
    ts = ("track_split", "1,3", "0.635", "deg", None)
    arrays = [_diag(10, [], 0, 0, 0), _diag(20, [], 0, 0, 0), _diag(35, [tc], 30, 16, 1),
              _diag(40, [tc], 30, 16, 1), _diag(60, [tc, ts], 55, 30, 2)]
    with bag_io.BagWriter(tmp_path / "b") as w:
        w.write(bag_io.HUB_WRENCH, wrench(1))
        for a in arrays:
            w.write(bag_io.DIAGNOSTICS, a)
    truth = bag_io.ground_truth(tmp_path / "b")
    assert [s.start_ns for s in truth.segments] == [0, 30, 55]
    assert truth.segments[0].healthy and truth.segments[0].label == ("healthy", ())
    s1 = truth.segments[1]
    assert s1.label == ("torsion_crack", (3,)) and s1.start_revolution == 16
    assert s1.faults[0].magnitude == 0.25 and s1.faults[0].location_x_over_r == 0.5
    assert s1.reported_ns == 35 and s1.advance_ratio == 0.3
    assert truth.onset_ns == 30 and truth.onset_revolution == 16
    assert truth.at(29).healthy and truth.at(30) is s1 and truth.at(-5) is None
    assert truth.final.label == (("torsion_crack", (3,)), ("track_split", (1, 3)))
    assert math.isnan(bag_io.FaultTruth("x", (), float("nan"), "").magnitude)
    # the same from message objects
    assert bag_io.ground_truth(arrays).segments == truth.segments
    d = truth.to_dict()
    assert d["onset_revolution"] == 16 and len(d["segments"]) == 3


def test_ground_truth_missing(tmp_path):
    p = _good_bag(tmp_path / "b")
    with pytest.raises(BagError, match="ground truth"):
        bag_io.ground_truth(p)


def test_record_types_decode_with_mcap_ros2(tmp_path):
    """Bags holding the record types are readable by other tools (schemas embedded)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with bag_io.BagWriter(tmp_path / "b") as w:
        w.write(bag_io.FEATURES_TOPIC, features(10, rev=7), msgtype=HF)
        w.write(bag_io.VERDICT_TOPIC, verdict(20), msgtype=HV)
    with next((tmp_path / "b").glob("*.mcap")).open("rb") as f:
        got = {c.topic: ros for _, c, _, ros in
               make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()}
    assert got[bag_io.FEATURES_TOPIC].revolution == 7
    assert list(got[bag_io.FEATURES_TOPIC].phase_classes) == [-1] * 18
    assert got[bag_io.VERDICT_TOPIC].kind == "torsion_crack"


def test_new_message_defaults_and_plain():
    v = bag_io.new_message(HV, kind="healthy", blades=[], confidence=0.97,
                           header=bag_io.new_message("std_msgs/msg/Header",
                                                     stamp=bag_io.time_msg(1_500_000_000)))
    assert v.blades.dtype == np.uint8 and v.header.stamp.sec == 1 and v.revolution == 0
    data = TS.serialize_cdr(v, HV)
    assert bag_io.cdr_stamp_ns(bytes(data)) == 1_500_000_000
    plain = bag_io.to_plain(v)
    assert plain["kind"] == "healthy" and "KIND_HEALTHY" not in plain
    with pytest.raises(BagError, match="no field"):
        bag_io.new_message(HV, bogus=1)


# ------------------------------------------------------------------------------ kill & reindex
def _killed_bag(path, n=3000, flush_every=500, unflushed=7):
    """A bag as a recorder killed with SIGKILL leaves it: flushed every ``flush_every``
    messages, ``unflushed`` more in memory, no metadata.yaml, no MCAP summary/footer.
    Returns (path, n): the first ``n`` messages were flushed."""
    live = path.parent / (path.name + "_live")
    w = bag_io.BagWriter(live).open()
    for k in range(n + unflushed):
        w.write(bag_io.HUB_WRENCH, wrench(1_000_000 + k * 1000, fz=float(k)))
        if (k + 1) % flush_every == 0 and k < n:
            w.flush()
    path.mkdir()
    (path / f"{path.name}.mcap").write_bytes((live / f"{live.name}.mcap").read_bytes())
    w.close()
    return path, n


def _fz(path):
    return [m.msg.wrench.force.z for m in bag_io.read_bag(path)]


def test_unclosed_bag_is_refused_with_a_reindex_hint(tmp_path):
    p, _ = _killed_bag(tmp_path / "k")
    with pytest.raises(BagError, match="no metadata.yaml") as e:
        list(bag_io.read_bag(p))
    assert "rotor_record --reindex" in str(e.value) and "\n" not in str(e.value)
    # metadata present (e.g. copied) but the MCAP has no footer: also the hint
    (p / "metadata.yaml").write_bytes((_good_bag(tmp_path / "g") / "metadata.yaml").read_bytes())
    with pytest.raises(BagError, match="truncated or corrupt.*rotor_record --reindex"):
        bag_io.bag_info(p)


def test_reindex_recovers_every_flushed_message(tmp_path):
    p, n = _killed_bag(tmp_path / "k")
    res = bag_io.reindex(p)
    assert res.counts == {bag_io.HUB_WRENCH: n} and res.rewritten and not res.was_complete
    assert _fz(p) == [float(k) for k in range(n)]
    info = bag_io.bag_info(p)
    assert info.message_count == n and info.custom_data["reindexed_by"]
    assert info.start_ns == 1_000_000 and info.end_ns == 1_000_000 + (n - 1) * 1000
    assert bag_io.reindex(p).counts == res.counts          # idempotent
    # an independent MCAP reader sees the same messages
    from mcap.reader import make_reader
    with next(p.glob("*.mcap")).open("rb") as f:
        r = make_reader(f)
        assert r.get_summary().statistics.message_count == n
        assert sum(1 for _ in r.iter_messages()) == n


@pytest.mark.parametrize("cut", [1, 9, 17, 100, 1000, 5000, 20000])
def test_reindex_tolerates_a_truncated_tail(tmp_path, cut):
    """Whatever the kill cut off (a record header, the middle of a chunk, a message
    index), reindex keeps every complete chunk: a prefix of the messages, no error."""
    p, n = _killed_bag(tmp_path / "k", flush_every=250)
    f = next(p.glob("*.mcap"))
    data = f.read_bytes()
    f.write_bytes(data[:max(8, len(data) - cut)])
    res = bag_io.reindex(p)
    got = _fz(p)
    assert got == [float(k) for k in range(len(got))]        # a prefix, in order
    assert res.message_count == len(got) and len(got) >= n - 250 * (1 + cut // 2000)
    if cut > 1:
        assert res.dropped_bytes > 0


def test_reindex_rebuilds_invalid_metadata_of_a_complete_bag(tmp_path):
    p = _good_bag(tmp_path / "b")
    before = list(bag_io.read_bag(p, raw=True))
    (p / "metadata.yaml").write_text("rosbag2_bagfile_information: [not, a, mapping\n")
    with pytest.raises(BagError, match="not a readable"):
        bag_io.bag_info(p)
    res = bag_io.reindex(p)
    assert res.was_complete and res.message_count == 2000
    assert list(bag_io.read_bag(p, raw=True)) == before


def test_reindex_sqlite_after_kill(tmp_path):
    """sqlite3: flush commits; reindex writes metadata.yaml for the committed rows."""
    import shutil
    live = tmp_path / "live"
    w = bag_io.BagWriter(live, storage="sqlite3").open()
    for k in range(300):
        w.write(bag_io.HUB_WRENCH, wrench(1_000_000 + k * 1000, fz=float(k)))
        if k == 199:
            w.flush()
    p = tmp_path / "k"
    p.mkdir()
    shutil.copy(live / "live.db3", p / "k.db3")            # uncommitted rows not in it
    w.close()
    res = bag_io.reindex(p)
    assert res.counts == {bag_io.HUB_WRENCH: 200} and not res.rewritten
    assert _fz(p) == [float(k) for k in range(200)]


def test_reindex_bad_input(tmp_path):
    with pytest.raises(BagError, match="does not exist"):
        bag_io.reindex(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="nothing to reindex"):
        bag_io.reindex(tmp_path / "empty")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match="not an MCAP file"):
        bag_io.reindex(tmp_path / "junk")


def test_wrong_rotor_topic_type_is_refused(tmp_path):
    p = tmp_path / "wrong"
    with bag_io.BagWriter(p) as w:
        w.add_topic(bag_io.TIP_STATE, "geometry_msgs/msg/WrenchStamped")
        w.write(bag_io.TIP_STATE, wrench(5))
    with pytest.raises(BagError, match="wrong message type on rotor topic") as e:
        list(bag_io.read_bag(p))
    assert "sensor_msgs/msg/JointState" in str(e.value) and "\n" not in str(e.value)
    # a reader that does not need the rotor topics still opens it
    assert bag_io.bag_info(p).counts == {bag_io.TIP_STATE: 1}
