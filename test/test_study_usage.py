"""The usage study: missions flown in-process as the sim flies them, through the usage
tracker, on the study runner.

* the schedule is the mission player's, revolution by revolution, faults at their times;
* the study's per-flight totals equal a direct ``UsageTracker`` run over the same stream
  (fed in one batch: the rainflow count is exact under any batching);
* a track split raises the flap-bending damage rate of its blades;
* a serial and a two-worker LocalCluster run give the same records; a re-run computes
  nothing;
* the tasks of the studies before the ``mission`` field keep their ids;
* ``rotor_study usage --scheduler serial --quick`` as a user runs it, ``report`` on its
  directory, bad arguments exit 2 naming the valid choices.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path

import graph_support as gs
import numpy as np
import pytest

from rotor_hums.study.designs import usage_spec
from rotor_hums.study.harness import healthy_solution
from rotor_hums.study.report import REPORT_NAME
from rotor_hums.study.runner import run_study
from rotor_hums.study.spec import MISSION_FAULTS, TASK_FIELDS, Task, expand
from rotor_hums.study.store import ResultStore
from rotor_hums.study.usage_report import USAGE_PNG, usage_report
from rotor_hums.study.usage_task import (
    _LOAD_COLUMNS,
    mission_pieces,
    mission_stream,
    task_faults,
    usage_columns,
)
from rotor_hums.synthetic import sensor_profile
from rotor_hums.usage.regimes import REGIME_NAMES, RegimeRecognizer
from rotor_hums.usage.tracker import UsageTracker, usage_key
from rotor_sim.mission import load_mission
from rotor_sim.mission_player import MissionPlayer
from rotor_sim.wire import load_joint_names

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
REFERENCE = Path(__file__).resolve().parents[1] / "studies" / "reference"
#: the sim's rotor speed (rad/s; rotor_sim's baseline rotor, as test_mission_player.py)
OMEGA_RAD_S = 27.0522
T_REV_S = 2 * math.pi / OMEGA_RAD_S
#: a short cruise mission (a few trims): mu 0.25, a ramp to 0.35, a track split at 10 s
SHORT = """
name: short_cruise
description: cruise, a short acceleration; a track split at 10 s
segments:
  - hold: {duration_s: 15, advance_ratio: 0.25, thrust_coefficient_over_solidity: 0.0726,
           regime: level_mid}
  - ramp: {duration_s: 6, to: {advance_ratio: 0.35}}
  - hold: {duration_s: 15, advance_ratio: 0.35, thrust_coefficient_over_solidity: 0.0726,
           regime: level_high}
faults:
  - {at_s: 10, fault: track_split, blades: [1, 3], magnitude: 0.635}
"""
FAULTS = ("none", MISSION_FAULTS, "track_split@1")
#: relative tolerance between the serial and the Dask records: the same arithmetic on the
#: same solutions and noise seeds; a trim solved in another process may differ in its last
#: bits (a different order of BLAS sums), far inside 1e-9
RTOL = 1e-9


@pytest.fixture(scope="module")
def short_mission(tmp_path_factory) -> str:
    p = tmp_path_factory.mktemp("missions") / "short_cruise.yaml"
    p.write_text(SHORT)
    return str(p)


@pytest.fixture(scope="module")
def serial(short_mission, tmp_path_factory):
    spec = usage_spec([short_mission], FAULTS, seeds=1)
    d = tmp_path_factory.mktemp("usage") / "serial"
    return spec, d, run_study(spec, d, scheduler="serial").table()


def _row(records, fault: str):
    return records[records.fault == fault].iloc[0]


def test_tasks_of_the_committed_studies_keep_their_ids():
    import pyarrow.parquet as pq
    parts = sorted(REFERENCE.glob("*/*/parts/part-*.parquet")) + \
        sorted(REFERENCE.glob("*/parts/part-*.parquet"))
    assert parts
    fields = [k for k in TASK_FIELDS if k != "mission"]
    n = 0
    for p in parts:
        for r in pq.read_table(p).to_pylist():
            t = Task(**{k: r[k] for k in fields})
            assert t.id == r["task_id"], r
            n += 1
    assert n > 1000
    assert Task(mission="cruise_check").id != Task().id


def test_the_schedule_is_the_players_revolution_by_revolution():
    m = load_mission("cruise_check")
    player = MissionPlayer(m, T_REV_S)
    pieces = mission_pieces(m, T_REV_S)
    per_rev = [(c, f) for c, f, n in pieces for _ in range(n)]
    assert len(per_rev) == math.ceil(m.duration_s / T_REV_S)
    event = m.faults[0]
    for r, (cond, faults) in enumerate(per_rev):
        t = r * T_REV_S
        assert cond == player.state_at(t).condition, r
        assert bool(faults) == (t >= event.at_s), r
    assert per_rev[-1][1] == ((event.spec.kind, event.spec.blades, event.spec.magnitude,
                               event.spec.location),)
    # a fault from the start replaces the mission's events
    own, _, _, _ = task_faults(Task(kind="freeplay_pitch_control", blade=2,
                                    mission="cruise_check"))
    assert own is not None
    steady = mission_pieces(m, T_REV_S, own)
    assert {f for _, f, _ in steady} == {own}
    assert [(c, n) for c, _, n in steady][:3] == [(c, n) for c, _, n in pieces][:3]


def test_the_record_equals_a_direct_tracker_run_over_the_same_stream(serial, short_mission):
    _, _, records = serial
    assert set(usage_columns()) <= set(records.columns)
    rec = _row(records, MISSION_FAULTS)
    m = load_mission(short_mission)
    # the stream runs at the trimmed rotor's speed, as the sim's
    omega = healthy_solution(*m.segments[0].start).rotor.rotor_speed_rad_s
    assert omega == pytest.approx(OMEGA_RAD_S, rel=1e-4)
    period = 2 * math.pi / omega
    pieces = mission_pieces(m, period)
    prof = sensor_profile(rec.noise)
    stream = list(mission_stream(pieces, omega, prof.noise, prof.drop,
                                 np.random.default_rng(int(rec.seed))))
    assert len(stream) == 1
    s = stream[0]
    tracker = UsageTracker(4)
    tracker.add_flight_conditions(s.flight_stamp_ns, s.flight_advance_ratio,
                                  s.flight_ct_sigma, np.full(s.flight_stamp_ns.size, s.omega))
    tracker.add_loads(s.stamp_ns, load_joint_names(4), s.values[:, _LOAD_COLUMNS])
    direct = tracker.summary()
    assert rec.revolutions == direct["revolutions"] == sum(n for _, _, n in pieces)
    assert rec.flight_time_s == pytest.approx(direct["flight_time_s"], rel=1e-12)
    for r in REGIME_NAMES:
        assert rec[usage_key("time_s", r)] == pytest.approx(direct["time_s"][r], rel=1e-12,
                                                            abs=1e-12)
    for j, v in direct["joints"].items():
        assert rec[usage_key("damage", j)] == pytest.approx(v["damage"], rel=1e-9), j
        assert rec[usage_key("exceedances", j)] == v["exceedances"], j
    # the accuracy against the segments' nominal regimes, recounted
    rr = RegimeRecognizer()
    hits = sum(rr.update(t * 1e-9, mu, ct, s.omega) == m.segment_at(r * period).regime
               for r, (t, mu, ct) in enumerate(zip(s.flight_stamp_ns, s.flight_advance_ratio,
                                                   s.flight_ct_sigma)))
    assert rec.regime_accuracy == pytest.approx(hits / rec.revolutions, rel=1e-12)
    assert rec.regime_accuracy > 0.8
    assert rec[usage_key("time_s", "level_mid")] > 10.0
    assert rec[usage_key("time_s", "level_high")] > 8.0


def test_a_track_split_raises_the_flap_bending_damage_rate_of_its_blades(serial):
    _, _, records = serial
    healthy, late, early = (_row(records, f) for f in ("none", MISSION_FAULTS,
                                                       "track_split@1+3"))
    print("\nflap moment 15 % damage per flight hour, healthy / from 10 s / from the start")
    for b in (1, 2, 3, 4):
        k = usage_key("damage_per_hour", f"blade_{b}/flap_moment_15")
        print(f"  blade {b}: {healthy[k]:.3e} / {late[k]:.3e} / {early[k]:.3e}")
    for b in (1, 3):
        k = usage_key("damage_per_hour", f"blade_{b}/flap_moment_15")
        assert early[k] > 1.5 * healthy[k], (b, early[k], healthy[k])
        assert healthy[k] < late[k] < early[k], b
    k = usage_key("damage_per_hour", "flap_moment_15")
    assert early[k] > 1.5 * healthy[k]
    assert early.fault == "track_split@1+3" and early.magnitude == pytest.approx(0.635)
    assert early.fault_events == "track_split@1+3 0.635 deg at 0 s"
    assert late.fault_events == "track_split@1+3 0.635 deg at 10 s"
    assert healthy.fault_events == "none"


def test_the_report_gives_the_rates_and_the_ratio(serial, tmp_path):
    _, _, records = serial
    path = usage_report(records, tmp_path, {"tasks": len(records)})
    text = path.read_text()
    assert path.name == REPORT_NAME
    for w in ("## short_cruise", "regime accuracy", "| flap_moment_15 |", "mission / none",
              "track_split@1+3 / none", "## Fleet roll-up", f"]({USAGE_PNG})"):
        assert w in text, w
    assert (tmp_path / USAGE_PNG).read_bytes()[:8] == PNG_MAGIC


@pytest.mark.slow
def test_a_local_cluster_of_two_workers_gives_the_serial_records(serial, tmp_path):
    spec, d, records = serial
    dask = run_study(spec, tmp_path / "dask", n_workers=2).table()
    assert list(dask.task_id) == list(records.task_id) and len(dask) == len(FAULTS)
    for c in usage_columns():
        if c in ("task_id", "mission_name", "fault", "fault_events", "unit", "cpu_s"):
            if c != "cpu_s":
                assert list(dask[c]) == list(records[c]), c
            continue
        np.testing.assert_allclose(dask[c].to_numpy(float), records[c].to_numpy(float),
                                   rtol=RTOL, atol=0.0, err_msg=c)
    # a re-run computes nothing
    store = ResultStore(d, spec)
    n_parts = len(list(store.parts.glob("part-*.parquet")))
    run_study(spec, d, scheduler="serial")
    assert len(list(store.parts.glob("part-*.parquet"))) == n_parts
    assert len(expand(spec)) == len(records)


def test_a_mission_fault_choice_without_a_mission_is_refused():
    from rotor_hums.study.spec import StudySpec
    with pytest.raises(ValueError, match="needs a mission"):
        expand(StudySpec("x", factors={"kind": [MISSION_FAULTS]}))


def _study(args, timeout=900):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run([gs.executable("rotor_study"), *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


@pytest.mark.slow
def test_rotor_study_usage_quick_serial_writes_the_report_and_report_rewrites_it(tmp_path):
    out = tmp_path / "u"
    r = _study(["usage", "--quick", "--scheduler", "serial", "--no-progress", "-o", str(out)])
    assert r.returncode == 0, r.stderr[-3000:]
    text = (out / REPORT_NAME).read_text()
    assert "## cruise_check" in text and "mission / none" in text
    assert (out / USAGE_PNG).read_bytes()[:8] == PNG_MAGIC
    meta = json.loads((out / "study.json").read_text())
    assert meta["study"] == "usage" and meta["tasks"] == 2 and meta["scheduler"] == "serial"
    spec = usage_spec(quick=True)
    recs = ResultStore(out / "records", spec).table()
    assert sorted(recs.fault) == ["mission", "none"]
    # cruise_check: 517 revolutions, regime accuracy of the flown schedule 94.2 %
    # (docs/usage.md), the track split from 90 s raising blades 1 and 3's flap bending
    assert (recs.revolutions == 517).all()
    assert (recs.regime_accuracy > 0.93).all()
    k = usage_key("damage", "blade_1/flap_moment_15")
    assert _row(recs, "mission")[k] > _row(recs, "none")[k]
    (out / REPORT_NAME).unlink()
    r = _study(["report", str(out)], timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (out / REPORT_NAME).read_text() == text


@pytest.mark.parametrize("args, words", [
    (["--missions", "no_such"], "unknown mission 'no_such'; valid: cruise_check, "
                                "shipboard_flight, training_flight"),
    (["--faults", "loud"], "unknown usage fault 'loud'; valid: none, mission, "
                           "<kind>[@<blade>] with kind one of"),
    (["--faults", "track_split@7"], "blade must be one of 1, 2, 3, 4"),
    (["--seeds", "0"], "--seeds must be >= 1"),
])
def test_bad_usage_arguments_exit_2_naming_the_valid_choices(args, words, tmp_path):
    r = _study(["usage", "--scheduler", "serial", "-o", str(tmp_path / "x"), *args],
               timeout=120)
    assert r.returncode == 2 and words in r.stderr, r.stderr
