"""HumsCore: averaging, baselines, message ingestion, statistics and report content."""
import hums_support as hs
import numpy as np
import pytest

from rotor_hums.averaging import PhasorWindow, average_phasors
from rotor_hums.change_point import pooled_sigma
from rotor_hums.channels import DEFAULT_LAYOUT as L
from rotor_hums.channels import solution_phasors
from rotor_hums.core import HumsCore
from rotor_hums.hums_baseline import Baseline
from rotor_hums.hums_config import HumsConfig
from rotor_hums.reports import status_reports
from rotor_hums.synthetic import TEST_NOISE, synthetic_stream
from rotor_sim import wire
from rotor_sim.faults import FAULT_KINDS
from rotor_sim.status import ERROR, OK, STALE, WARN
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

TIP = wire.tip_joint_names(4)
LOADS = wire.load_joint_names(4)


def test_average_of_complex_phasors_and_its_standard_error():
    rng = np.random.default_rng(0)
    z0 = 3.0 * np.exp(-1j * 0.7)
    noise = (rng.normal(size=4000) + 1j * rng.normal(size=4000)) * 0.5
    Z = (z0 + noise).reshape(-1, 1, 1)
    mean, se, n = average_phasors(Z)
    assert abs(mean[0, 0] - z0) < 4 * 0.5 * np.sqrt(2 / 4000)
    assert se[0, 0] == pytest.approx(0.5 * np.sqrt(2 / 4000), rel=0.05)
    assert n[0, 0] == 4000
    # averaging magnitudes would be biased upwards by the noise; phasors are not
    Zs = (0.0 + noise).reshape(-1, 1, 1)
    assert abs(average_phasors(Zs)[0][0, 0]) < 0.05 < np.mean(np.abs(noise))
    # NaN entries are left out
    Zn = np.array([[[1.0 + 0j, np.nan]], [[3.0 + 0j, 2.0]]])
    mean, se, n = average_phasors(Zn)
    assert mean[0, 0] == 2.0 and mean[0, 1] == 2.0 and list(n[0]) == [2, 1]


def test_window_keeps_the_last_revolutions_in_order():
    w = PhasorWindow(3, 1, 1)
    w.push(np.arange(5, dtype=complex).reshape(5, 1, 1))
    w.push(np.array([[[10 + 0j]]]))
    assert w.full and list(w.contents()[:, 0, 0].real) == [3, 4, 10]
    assert w.mean()[0][0, 0] == pytest.approx(17 / 3)


def test_pooled_sigma_floors_each_entry():
    se = np.zeros((2, 9))
    se[0, 1:] = 1.0
    se[0, 3] = 0.01
    p = pooled_sigma(se)
    rms = np.sqrt(7.0001 / 8)
    assert p[0, 3] == pytest.approx(rms) and p[0, 0] == pytest.approx(rms / 2)
    assert p[0, 1] == 1.0 and p[1].max() == 0


def _learned_core(**kw):
    core = HumsCore(HumsConfig(**kw))
    s = synthetic_stream(hs.baseline(), 20, psi0=1.0)
    core.feed(s.stamp_ns, s.azimuth, s.values, s.omega)
    return core


def test_learned_baseline_save_load_and_model_baseline(tmp_path):
    path = tmp_path / "base.json"
    core = _learned_core(baseline_save_path=str(path))
    assert core.baseline is not None and core.baseline.n_revolutions == 16
    z = solution_phasors(hs.baseline())
    assert np.max(np.abs(core.baseline.phasors - z) / L.scale[:, None]) < 1e-9
    b2 = Baseline.load(path)
    np.testing.assert_allclose(b2.phasors, core.baseline.phasors)
    assert b2.source == f"file:{path}"
    # a file baseline and a model baseline are used from the first revolution
    c2 = HumsCore(HumsConfig(baseline=str(path)))
    assert c2.baseline is not None
    c3 = HumsCore(HumsConfig(baseline="model"), feature_map=hs.feature_map())
    assert c3.baseline.source == "model"
    assert np.max(np.abs(c3.baseline.phasors - z) / L.scale[:, None]) < 1e-9
    s = synthetic_stream(hs.baseline(), 10)
    c3.feed(s.stamp_ns, s.azimuth, s.values, s.omega)
    assert c3.evaluate().state == "healthy"


def test_states_before_a_verdict():
    core = HumsCore()
    assert core.evaluate().state == "waiting"
    s = synthetic_stream(hs.baseline(), 6)
    core.feed(s.stamp_ns, s.azimuth, s.values, s.omega)
    v = core.evaluate()
    assert v.state == "learning" and "5/16" in v.message
    core.feed(s.stamp_ns + 10**9, s.azimuth, s.values, s.omega)   # +1 s: continues
    assert core.evaluate().state in ("learning", "averaging")


def _publish_messages(core, s, nan_every=0, lost_tach=()):
    ti = [L.index[n] for n in TIP[1:]]
    li = [L.index[n] for n in LOADS]
    for j in range(len(s)):
        t = int(s.stamp_ns[j])
        pos = [s.azimuth[j]] + list(s.values[j, ti])
        if nan_every and j % nan_every == 0:
            pos[1] = float("nan")
        if j not in lost_tach:
            core.add_tip_state(t, TIP, pos, [s.omega] + [0.0] * 12)
        core.add_loads(t, LOADS, list(s.values[j, li]))
        core.add_hub(t, *s.values[j, L.hub_columns])


def test_message_ingestion_equals_the_batch_path_and_bad_values_exclude_revolutions():
    s = synthetic_stream(hs.baseline(), 6, psi0=0.2)
    a = HumsCore()
    a.feed(s.stamp_ns, s.azimuth, s.values, s.omega)
    b = HumsCore()
    _publish_messages(b, s, lost_tach=(70, 71))
    b.process(final=False)
    assert b.revolutions == a.revolutions == b.revolutions_used == 6
    assert b.joiner.stats.interpolated == 2
    za, zb = a.window.contents(), b.window.contents()
    # equal up to the leakage of content above 8/rev where a tach sample is missing
    assert np.max(np.abs(za - zb) / L.scale[:, None]) < 2e-3
    clean = L.index["hub_fz"]                  # no lost sample in this channel
    assert np.max(np.abs(za[:, clean] - zb[:, clean])) / L.scale[clean] < 1e-9
    # NaN inside received messages: counted, and every revolution holding one is left out
    c = HumsCore()
    _publish_messages(c, s, nan_every=17)
    c.process(final=False)
    assert c.joiner.stats.nan_values == c.quality["nonfinite_values"] == len(range(0, len(s), 17))
    assert c.revolutions == 6 and c.revolutions_used == 0
    assert c.quality["excluded_bad_input"] == 6 and c.window.count == 0


def test_messages_with_other_joint_order_and_extra_joints():
    s = synthetic_stream(hs.baseline(), 4)
    core = HumsCore()
    names = ["extra/joint"] + TIP[::-1]
    ti = [L.index[n] for n in TIP[1:]]
    for j in range(len(s)):
        t = int(s.stamp_ns[j])
        pos = [s.azimuth[j]] + list(s.values[j, ti])
        core.add_tip_state(t, names, [9.9] + pos[::-1], [0.0] + [0.0] * 12 + [s.omega])
        core.add_loads(t, LOADS, list(s.values[j, [L.index[n] for n in LOADS]]))
        core.add_hub(t, *s.values[j, L.hub_columns])
    core.process()
    assert core.revolutions == 3 and core.rotor_speed_rad_s == pytest.approx(s.omega)
    z = core.window.contents()[-1]
    assert np.max(np.abs(z - solution_phasors(hs.baseline())) / L.scale[:, None]) < 1e-9


def test_a_silent_stream_does_not_block_the_others():
    s = synthetic_stream(hs.baseline(), 5)
    core = HumsCore()
    ti = [L.index[n] for n in TIP[1:]]
    for j in range(len(s)):
        t = int(s.stamp_ns[j])
        core.add_tip_state(t, TIP, [s.azimuth[j]] + list(s.values[j, ti]),
                           [s.omega] + [0.0] * 12)
        core.add_hub(t, *s.values[j, L.hub_columns])
    core.process(active=(True, False, True))
    # fitted, but never judged without the loads: a partial channel set is a data problem
    assert core.revolutions == 4 and core.revolutions_used == 0
    assert core.quality["excluded_stream_missing"] == 4 and core.window.count == 0
    assert core.stream_missing_revs == [0, 4, 0]
    data = {task_of(r.name): r for r in status_reports(core)}[TASK_DATA]
    vals = dict(data.values)
    assert data.level == ERROR and wire.BLADE_LOADS in data.message, data.message
    assert vals["blade_loads_level"] == "STALE" and vals["hub_wrench_level"] == "OK"


def test_reports_carry_the_verdict_track_and_balance_blades_and_data():
    sol = hs.fault_solution("chordwise_imbalance", (3,), 1.0)
    core, v = hs.run_core(sol, noise=TEST_NOISE, node_name="hums_a")
    reps = {task_of(r.name): r for r in status_reports(core, verdict=v)}
    assert [r.name for r in status_reports(core, verdict=v)] == [
        status_name("hums_a", t)
        for t in (TASK_ISOLATION, TASK_TRACK, *map(task_blade, (1, 2, 3, 4)), TASK_DATA,
                  TASK_USAGE)]
    iso = reps[TASK_ISOLATION]
    vals = dict(iso.values)
    assert iso.level in (WARN, ERROR)
    assert "chordwise imbalance on blade 3" in iso.message
    assert vals["fault_kind"] == "chordwise_imbalance" and vals["fault_blades"] == "3"
    assert float(vals["fault_confidence"]) > 0.9
    assert vals["fault_magnitude_unit"] and float(vals["fault_magnitude"]) > 0
    tb = reps[TASK_TRACK]
    assert tb.level in (WARN, ERROR) and "out of track or balance" in tb.message
    tbv = dict(tb.values)
    assert tbv["hub_fz_1p_class"] in ("moderate", "significant")
    assert float(tbv["hub_fx_1p_N"]) > 0 and float(tbv["hub_mx_1p_N_m"]) >= 0
    assert float(tbv["hub_fx_1p_lb"]) == pytest.approx(float(tbv["hub_fx_1p_N"]) / 4.4482216,
                                                        rel=1e-4)
    b3 = reps[task_blade(3)]
    assert b3.level in (WARN, ERROR) and "tip response changed" in b3.message
    assert float(dict(b3.values)["tip_flap_largest_delta_m"]) >= 0
    assert reps[task_blade(1)].level == OK
    data = dict(reps[TASK_DATA].values)
    assert int(data["revolutions_processed"]) >= 24
    assert int(data["duplicates"]) == 0          # feed() drops repeated stamps silently
    assert float(data["samples_per_rev"]) == pytest.approx(64, rel=0.15)
    # hardware ids per device; every value a plain number or word, never 'nan'
    assert iso.hardware_id == tb.hardware_id == HW_ROTOR
    assert reps[TASK_DATA].hardware_id == HW_SENSORS
    assert [reps[task_blade(k)].hardware_id for k in range(1, 5)] == [hw_blade(k)
                                                                      for k in range(1, 5)]
    for r in reps.values():
        for k, x in r.values:
            assert isinstance(k, str) and isinstance(x, str)
            assert x.lower() not in ("nan", "inf", "-inf") and not x.endswith((" N", " N m"))
    stale = {task_of(r.name): r for r in status_reports(core, stale=True, stale_for_s=3.0)}
    assert stale[TASK_DATA].level == STALE


def test_healthy_reports_are_ok():
    core, v = hs.run_core(hs.baseline())
    for r in status_reports(core, verdict=v):
        assert r.level == OK, (r.name, r.message)


def _feed_both(chunks, omega):
    """Feed the same chunks ``[(stamp_ns, azimuth, values)]`` to a core with the fast path
    and one without; returns both and, per chunk, whether the fast path took it."""
    fast, general = HumsCore(), HumsCore()
    general.fast_path = False
    took = []
    for t, az, v in chunks:
        n0 = fast.fast_chunks
        ra = fast.feed(t, az, v, omega)
        rb = general.feed(t, az, v, omega)
        took.append(fast.fast_chunks > n0)
        assert (ra is None) == (rb is None)
        if ra is not None:
            np.testing.assert_array_equal(ra.rev, rb.rev)
            np.testing.assert_array_equal(ra.n_samples, rb.n_samples)
            np.testing.assert_array_equal(ra.stamp_ns, rb.stamp_ns)
            np.testing.assert_array_equal(ra.stamp_end_ns, rb.stamp_end_ns)
            np.testing.assert_allclose(ra.phasors, rb.phasors, rtol=0, atol=1e-12 * L.scale.max())
    assert general.fast_chunks == 0
    for a, b in ((fast.window.contents(), general.window.contents()),
                 (fast.baseline.phasors, general.baseline.phasors)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * L.scale.max())
    for attr in ("revolutions", "revolutions_used", "skipped", "quality", "averaging_restarts",
                 "restart_reason", "reference_samples", "excluded_since_used", "last_stamp_ns"):
        assert getattr(fast, attr) == getattr(general, attr), attr
    assert fast.segmenter.missing == general.segmenter.missing
    assert fast.joiner.front_ns == general.joiner.front_ns
    va, vb = fast.evaluate(), general.evaluate()
    assert (va.state, va.level, va.message) == (vb.state, vb.level, vb.message)
    return fast, general, took


def _chunks(s, sizes):
    edges = np.cumsum([0] + list(sizes))
    return [(s.stamp_ns[a:b], s.azimuth[a:b], s.values[a:b]) for a, b in zip(edges, edges[1:])
            if a < len(s)]


def test_fast_path_of_a_clean_stream_gives_the_same_features_as_the_general_path():
    s = synthetic_stream(hs.baseline(), 90, psi0=1.0, noise=TEST_NOISE, rng=3)
    sizes = [300, 1000, 320, 777, 64 * 10, 129, 2000] * 3
    fast, general, took = _feed_both(_chunks(s, sizes), s.omega)
    assert sum(took) >= len(took) - 3            # all but the first chunks: grid unknown yet
    assert fast.revolutions_used == general.revolutions_used > 80


def test_a_chunk_with_a_defect_takes_the_general_path():
    s = synthetic_stream(hs.baseline(), 100, noise=TEST_NOISE, rng=4)
    chunks = _chunks(s, [640] * 10)
    defects = {}

    def edit(i, why, t=None, az=None, v=None):
        t0, a0, v0 = chunks[i]
        chunks[i] = (t0 if t is None else t, a0 if az is None else az, v0 if v is None else v)
        defects[i] = why

    t, az, v = chunks[2]
    edit(2, "dropped sample", np.delete(t, 100), np.delete(az, 100), np.delete(v, 100, axis=0))
    t, az, v = chunks[3]
    edit(3, "duplicated sample", np.insert(t, 50, t[50]), np.insert(az, 50, az[50]),
         np.insert(v, 50, v[50], axis=0))
    t, az, v = chunks[4]
    az = az.copy()
    az[200] += 1e-4                               # uneven sampling
    edit(4, "sample off the azimuth grid", az=az)
    t, az, v = chunks[5]
    v = v.copy()
    v[10, 3] = np.nan
    edit(5, "non-finite value", v=v)
    for i in range(6, len(chunks)):               # a gap before chunk 6: restarts the
        t, az, v = chunks[i]                      # averaging
        chunks[i] = (t + 2 * 10**9, az, v)
    defects[6] = "gap"
    late = np.zeros(640, dtype=np.int64)
    late[300:] = 150 * 10**6                      # a stall of 150 ms: 4 rad of azimuth
    for i in range(8, len(chunks)):
        t, az, v = chunks[i]
        chunks[i] = (t + (late if i == 8 else late[-1]), az, v)
    defects[8] = "stamps off the rotor speed"
    fast, general, took = _feed_both(chunks, s.omega)
    for i, why in defects.items():
        if why == "non-finite value":
            continue                              # cut by the fast path, fitted generally
        assert not took[i], why
    assert took[7] and took[9]                    # clean again: fast again
    # the checks still worked (and counted the same as the general path, above)
    assert fast.averaging_restarts == 1 and "gap of 2 s" in fast.restart_reason
    assert fast.skipped["missing"] > 0 and fast.skipped["gap"] + fast.skipped["samples"] > 0


def _start_faulty(mode: str, kind: str = "chordwise_imbalance", blades=(2,)):
    sol = hs.fault_solution(kind, blades, FAULT_KINDS[kind].default_magnitude)
    core = HumsCore(HumsConfig(baseline=mode), feature_map=hs.feature_map())
    s = synthetic_stream(sol, 30, noise=TEST_NOISE, rng=np.random.default_rng(4))
    core.feed(s.stamp_ns, s.azimuth, s.values, s.omega)
    return core, core.evaluate()


def test_a_rotor_that_starts_faulty_is_named_by_model_and_model_learn_not_by_learn():
    # 'learn' takes what it sees for normal (documented); the default 'model+learn' checks
    # the learned rotor against the model's identical blades and refuses it; 'model' sees
    # the fault from the first full window
    core, v = _start_faulty("learn")
    assert v.state == "healthy", v.message
    for mode in ("model+learn", "model"):
        core, v = _start_faulty(mode)
        assert v.state == "fault", (mode, v.message)
        assert [(f.kind, f.blades) for f in v.findings] == [("chordwise_imbalance", (2,))]
    core, v = _start_faulty("model+learn")
    assert core.baseline.source == "model"
    assert "from the start" in core.baseline_note and "chordwise imbalance" in core.baseline_note


def test_model_learn_accepts_a_healthy_rotor_as_learned():
    core = HumsCore(HumsConfig(baseline="model+learn"), feature_map=hs.feature_map())
    s = synthetic_stream(hs.baseline(), 30, noise=TEST_NOISE, rng=np.random.default_rng(5))
    core.feed(s.stamp_ns, s.azimuth, s.values, s.omega)
    v = core.evaluate()
    assert core.baseline.source == "learned" and "no fault" in core.baseline_note
    assert v.state == "healthy", v.message


def test_flight_condition_messages_are_checked_and_the_newest_valid_one_is_used():
    core = HumsCore()
    assert core.flight == (0.3, 0.0726) and core.flight_source == "parameters"
    core.add_flight_conditions([1, 2, 3], [0.31, np.nan, 0.9], [0.08, 0.08, 0.08])
    assert core.flight == (0.31, 0.08) and core.flight_source == "topic"
    assert core.quality["flight_condition_invalid"] == 2          # NaN, mu 0.9
    core.add_flight_condition(4, 0.2, 0.2)                          # C_T/sigma out of range
    assert core.flight == (0.31, 0.08) and core.quality["flight_condition_invalid"] == 3
