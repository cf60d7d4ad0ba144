"""The ground-truth codec (rotor_sim.truth), ROS-free: encode -> parse round trip, the old
keys of the committed reference bags, names matched by task (fast)."""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from rotor_sim import bag_io, truth, wire
from rotor_sim.faults import FAULT_KINDS, FaultSpec
from rotor_sim.stream import NOISE_CHANNELS

BAGS = Path(__file__).resolve().parents[1] / "bags"


def _status(pairs, name=wire.status_name(wire.SIM_NODE, wire.TASK_TRUTH)):
    return SimpleNamespace(name=name, values=[SimpleNamespace(key=k, value=v) for k, v in pairs])


def _encode(faults, **kw):
    args = dict(advance_ratio=0.3, thrust_coefficient_over_solidity=0.0726, configuration=2,
                since_revolution=16, since_stamp_ns=123_456_789_000, change_pending=False)
    args.update(kw)
    return truth.encode_truth(faults, **args)


def test_every_unit_has_a_key_suffix():
    for k in FAULT_KINDS.values():
        assert truth.unit_key(k.unit).isidentifier()
    for u in NOISE_CHANNELS.values():
        assert truth.unit_key(u).isidentifier()
    assert truth.unit_key("N m") == "n_m" and truth.magnitude_key("friction_lag_hinge") == \
        "friction_lag_hinge.magnitude_n_m"
    with pytest.raises(KeyError, match="UNIT_KEYS"):
        truth.unit_key("furlongs")


@pytest.mark.parametrize("kind", list(FAULT_KINDS))
def test_round_trip_every_kind(kind):
    spec = FaultSpec(kind, (2, 4) if kind == "track_split" else (3,)).resolved()
    level, message, pairs = _encode([spec])
    assert level == truth.OK and kind in message
    keys = [k for k, _ in pairs]
    assert len(keys) == len(set(keys))
    assert truth.magnitude_key(kind) in keys and f"{kind}.magnitude" not in keys
    kv = dict(pairs)
    numeric = ["advance_ratio", "thrust_coefficient_over_solidity", "configuration",
               "active_since_revolution", "active_since_stamp_ns", truth.magnitude_key(kind)]
    numeric += [f"{kind}.location_x_over_r"] if spec.location is not None else []
    for k in numeric:                                # plain numbers, unit in the key
        assert math.isfinite(float(kv[k])), k
    assert all(v.lower() != "nan" for v in kv.values())
    seg = truth.parse_truth_status(_status(pairs), 999)
    assert seg.faults == (truth.FaultTruth.from_spec(spec),)
    assert (seg.start_ns, seg.start_revolution, seg.configuration) == (123_456_789_000, 16, 2)
    assert seg.advance_ratio == 0.3 and seg.thrust_coefficient_over_solidity == 0.0726
    assert seg.reported_ns == 999 and seg.label == (kind, spec.blades)


def test_healthy_and_several_faults():
    level, message, pairs = _encode([])
    assert message == "healthy rotor (no faults)" and dict(pairs)["faults"] == "none"
    assert truth.parse_truth_status(_status(pairs), 0).healthy
    specs = [FaultSpec("torsion_crack", (1,)).resolved(), FaultSpec("friction_lag_hinge", (2,),
                                                                    120.0).resolved()]
    seg = truth.parse_truth_status(_status(_encode(specs)[2]), 0)
    assert seg.label == (("torsion_crack", (1,)), ("friction_lag_hinge", (2,)))
    assert seg.faults[1].magnitude == 120.0 and seg.faults[1].unit == "N m"


def test_failed_request_is_said():
    specs = [FaultSpec("torsion_crack", (1,)).resolved()]
    level, message, pairs = _encode([], requested_faults=specs, request_failed=True)
    kv = dict(pairs)
    assert level == truth.WARN
    assert kv["faults"] == "none" and kv["requested_faults"] == "torsion_crack"
    assert kv["request_failed"] == "true" and kv["change_pending"] == "false"
    assert message.startswith("healthy rotor") and "failed to solve" in message
    assert "last good" in message
    _, message, pairs = _encode([], requested_faults=specs, change_pending=True)
    assert dict(pairs)["change_pending"] == "true" and "being solved" in message


def test_old_keys_still_parse():
    """Bags recorded before the codec: ``<kind>.magnitude`` and the ``rotor_sim:`` name."""
    old = [("faults", "torsion_crack"), ("advance_ratio", "0.3"),
           ("thrust_coefficient_over_solidity", "0.0726"), ("configuration", "1"),
           ("active_since_revolution", "16"), ("active_since_stamp_ns", "1000"),
           ("change_pending", "false"), ("torsion_crack.blades", "3"),
           ("torsion_crack.magnitude", "0.25"), ("torsion_crack.unit", "fraction of GJ lost"),
           ("torsion_crack.location_x_over_r", "0.5")]
    st = _status(old, name="rotor_sim: ground truth")
    assert truth.is_truth_status(st.name)
    seg = truth.parse_truth_status(st, 5)
    assert seg.faults == (truth.FaultTruth("torsion_crack", (3,), 0.25, "fraction of GJ lost",
                                           0.5),)


def test_names_matched_by_task():
    for name in ("rotor_sim: ground truth", "rotor_sim_node: ground truth",
                 "sim_b: ground truth", "/ns/rotor_sim_node: ground truth"):
        assert truth.is_truth_status(name)
    for name in ("rotor_sim_node: solver", "hums_node: fault isolation", "ground"):
        assert not truth.is_truth_status(name)


def test_new_and_old_names_in_one_timeline():
    specs = [FaultSpec("track_split", (1, 3)).resolved()]
    new = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=2, nanosec=0)),
                          status=[_status(_encode(specs, since_stamp_ns=2_000_000_000,
                                                  configuration=1)[2])])
    old = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=1, nanosec=0)),
                          status=[_status([("faults", "none"), ("active_since_stamp_ns", "0")],
                                          name="rotor_sim: ground truth")])
    t = bag_io.truth_from_diagnostics([old, new])
    assert [s.label for s in t.segments] == [("healthy", ()), ("track_split", (1, 3))]
    assert t.onset_ns == 2_000_000_000


def test_committed_reference_bags_parse():
    """The bags in bags/ (old status names and keys) give their scenario's truth."""
    for name in ("healthy", "torsion_crack", "friction_lag_hinge", "track_split"):
        t = bag_io.ground_truth(BAGS / name)
        if name == "healthy":
            assert t.label == ("healthy", ()) and t.onset_ns is None
        else:
            assert t.label[0] == name and t.onset_revolution == 16
            f = t.final.faults[0]
            assert f.magnitude == FAULT_KINDS[name].default_magnitude
            assert f.unit == FAULT_KINDS[name].unit and not math.isnan(f.magnitude)
