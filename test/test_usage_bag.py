"""The usage of recorded flights: :mod:`rotor_hums.usage.bag_usage` and ``rotor_usage``.

* a bag's usage is the tracker's over the same samples (exact: the streaming count);
* the fleet roll-up sums the flights (Miner's rule is linear);
* ``rotor_usage`` (the installed console script) prints the per-flight report and the
  fleet, writes the JSON, the PNG and a bag of ``UsageReport`` records that reads back;
* a missing bag is refused with exit 2 and a one-line error.
"""
from __future__ import annotations

import json
import math
import subprocess

import graph_support as gs
import numpy as np
import pytest

from rotor_hums.usage.bag_usage import fleet_rollup, usage_of_bag
from rotor_hums.usage.rainflow_stream import batch_cycles
from rotor_hums.usage.tracker import UsageTracker
from rotor_sim import bag_io, wire
from rotor_sim.bags.types import USAGE_REPORT, USAGE_TOPIC

OMEGA = 27.0522
N = 32
NAMES = wire.load_joint_names(4)
T0_NS = 1_700_000_000 * 10 ** 9


def _flight(n_revs, mu, ct, amp, seed):
    rng = np.random.default_rng(seed)
    dt = 2 * math.pi / OMEGA / N
    k = np.arange(n_revs * N)
    psi = 2 * math.pi * k / N
    x = np.column_stack([a * np.sin(psi + b) + 0.03 * a * rng.standard_normal(k.size)
                         for b in range(4) for a in amp])
    st = T0_NS + np.round(k * dt * 1e9).astype(np.int64)
    fl = st[::N]
    return st, x, fl, np.full(fl.size, mu), np.full(fl.size, ct)


def _write_bag(path, st, x, fl, mu, ct):
    ts = bag_io.typestore()
    with bag_io.BagWriter(path) as w:
        w.add_topic(wire.BLADE_LOADS, wire.JOINT_STATE_TYPE)
        w.add_topic(wire.FLIGHT_CONDITION, wire.FLIGHT_CONDITION_TYPE)
        j = 0
        for i in range(st.size):
            if j < fl.size and fl[j] <= st[i]:
                hdr = bag_io.new_message("std_msgs/msg/Header", ts=ts,
                                         stamp=bag_io.time_msg(int(fl[j]), ts=ts))
                vec = bag_io.new_message("geometry_msgs/msg/Vector3", ts=ts, x=float(mu[j]),
                                         y=float(ct[j]), z=OMEGA)
                w.write(wire.FLIGHT_CONDITION, bag_io.new_message(
                    wire.FLIGHT_CONDITION_TYPE, ts=ts, header=hdr, vector=vec), int(fl[j]))
                j += 1
            hdr = bag_io.new_message("std_msgs/msg/Header", ts=ts,
                                     stamp=bag_io.time_msg(int(st[i]), ts=ts))
            w.write(wire.BLADE_LOADS, bag_io.new_message(
                wire.JOINT_STATE_TYPE, ts=ts, header=hdr, name=list(NAMES),
                effort=x[i]), int(st[i]))


@pytest.fixture(scope="module")
def two_bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("usage_bags")
    flights = {"hover": _flight(60, 0.0, 0.072, (800.0, 3000.0, 500.0), 1),
               "cruise": _flight(80, 0.25, 0.0726, (1000.0, 4800.0, 600.0), 2)}
    paths = {}
    for name, f in flights.items():
        paths[name] = d / name
        _write_bag(paths[name], *f)
    return paths, flights


def test_a_bags_usage_is_the_trackers_over_its_samples(two_bags):
    paths, flights = two_bags
    for name in paths:
        st, x, fl, mu, ct = flights[name]
        ref = UsageTracker()
        ref.add_flight_conditions(fl, mu, ct, np.full(fl.size, OMEGA))
        ref.add_loads(st, NAMES, x)
        got = usage_of_bag(paths[name], history=True)
        r, s = ref.summary(), got.summary
        assert s["regime"] == name.replace("cruise", "level_mid")
        assert s["revolutions"] == fl.size
        assert s["flight_time_s"] == pytest.approx(r["flight_time_s"], rel=1e-12)
        for j in NAMES:
            assert s["joints"][j]["damage"] == pytest.approx(r["joints"][j]["damage"],
                                                             rel=1e-9)
        # the plot's cycle histogram holds every cycle of the batch count (rainflow package)
        edges, counts = got.ranges[NAMES[0]]
        rng, _, cnt = batch_cycles(x[:, 0])
        assert counts.sum() == pytest.approx(cnt.sum(), rel=1e-12)
        want, _ = np.histogram(np.minimum(rng, edges[-1]), edges, weights=cnt)
        np.testing.assert_allclose(counts, want, rtol=1e-12)
        t, lo, hi = got.envelope[NAMES[0]]
        assert np.all(lo <= hi) and t[0] == 0.0


def test_the_fleet_sums_the_flights(two_bags):
    paths, _ = two_bags
    fs = [usage_of_bag(p) for p in paths.values()]
    fleet = fleet_rollup(fs)
    assert fleet["flights"] == 2
    assert fleet["flight_time_s"] == pytest.approx(sum(f.summary["flight_time_s"] for f in fs))
    for j in NAMES:
        d = sum(f.summary["joints"][j]["damage"] for f in fs)
        assert fleet["joints"][j]["damage"] == pytest.approx(d, rel=1e-12)
        assert fleet["joints"][j]["damage_per_hour"] == pytest.approx(
            d / fleet["flight_hours"], rel=1e-12)


def test_rotor_usage_writes_report_json_png_and_records(two_bags, tmp_path):
    paths, _ = two_bags
    out_json, out_png, out_bag = tmp_path / "u.json", tmp_path / "png", tmp_path / "rec"
    r = subprocess.run([gs.executable("rotor_usage"), *map(str, paths.values()),
                        "--json", str(out_json), "--png", str(out_png),
                        "--record", str(out_bag)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert "fleet: 2 flights" in r.stdout and "time in regime" in r.stdout
    doc = json.loads(out_json.read_text())
    fs = [usage_of_bag(p) for p in paths.values()]
    for f, d in zip(fs, doc["flights"]):
        for j in NAMES:
            assert d["joints"][j]["damage"] == pytest.approx(f.summary["joints"][j]["damage"],
                                                             rel=1e-12)
    for name in paths:
        png = out_png / f"{name}_usage.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    recs = [m.msg for m in bag_io.read_bag(out_bag, require_rotor_topics=False)
            if m.topic == USAGE_TOPIC]
    assert [m.__msgtype__ for m in recs] == [USAGE_REPORT] * 3
    assert [m.source for m in recs][-1] == "fleet"
    assert list(recs[-1].joints) == list(NAMES)
    np.testing.assert_allclose(recs[-1].damage,
                               [doc["fleet"]["joints"][j]["damage"] for j in NAMES],
                               rtol=1e-12)


def test_rotor_usage_refuses_a_missing_bag(tmp_path):
    r = subprocess.run([gs.executable("rotor_usage"), str(tmp_path / "nope")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "rotor_usage: error" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
