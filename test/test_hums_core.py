"""HumsCore: averaging, baselines, message ingestion, statistics and report content."""
import numpy as np
import pytest

import hums_support as hs
from rotor_hums.averaging import PhasorWindow, average_phasors
from rotor_hums.baseline import Baseline
from rotor_hums.channels import DEFAULT_LAYOUT as L
from rotor_hums.channels import solution_phasors
from rotor_hums.core import ERROR, OK, STALE, WARN, HumsConfig, HumsCore, pooled_sigma
from rotor_hums.synthetic import TEST_NOISE, synthetic_stream

TIP = ["rotor/azimuth"] + [n for n in L.names if n.split("/")[-1] in
                           ("tip_flap", "tip_lag", "tip_twist")]
LOADS = [n for n in L.names if n.split("/")[-1] in ("pitch_link", "lag_damper",
                                                    "flap_moment_15")]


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


def test_message_ingestion_equals_the_batch_path_and_counts_nans():
    s = synthetic_stream(hs.baseline(), 6, psi0=0.2)
    a = HumsCore()
    a.feed(s.stamp_ns, s.azimuth, s.values, s.omega)
    b = HumsCore()
    _publish_messages(b, s, nan_every=17, lost_tach=(70, 71))
    b.process(final=False)
    assert b.revolutions == a.revolutions == 6
    assert b.joiner.stats.nan_values == len(range(0, len(s), 17))
    assert b.joiner.stats.interpolated == 2
    za, zb = a.window.contents(), b.window.contents()
    # equal up to the leakage of content above 8/rev where a sample is missing (NaN)
    assert np.max(np.abs(za - zb) / L.scale[:, None]) < 2e-3
    clean = L.index["hub_fz"]                  # no NaN and no lost sample in this channel
    assert np.max(np.abs(za[:, clean] - zb[:, clean])) / L.scale[clean] < 1e-9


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
        core.add_tip_state(t, TIP, [s.azimuth[j]] + list(s.values[j, ti]), [s.omega])
        core.add_hub(t, *s.values[j, L.hub_columns])
    core.process(active=(True, False, True))
    assert core.revolutions == 4
    z = core.window.contents()[-1]
    assert np.isnan(z[L.index["blade_1/pitch_link"]]).all()
    assert np.isfinite(z[L.index["hub_fz"]]).all()


def test_reports_carry_the_verdict_track_and_balance_blades_and_data():
    sol = hs.fault_solution("chordwise_imbalance", (3,), 1.0)
    core, v = hs.run_core(sol, noise=TEST_NOISE)
    reps = {r.name: r for r in core.reports(verdict=v)}
    assert set(reps) == {"rotor_hums: fault isolation", "rotor_hums: track and balance",
                         "rotor_hums: blade 1", "rotor_hums: blade 2", "rotor_hums: blade 3",
                         "rotor_hums: blade 4", "rotor_hums: data"}
    iso = reps["rotor_hums: fault isolation"]
    vals = dict(iso.values)
    assert iso.level in (WARN, ERROR)
    assert "chordwise imbalance on blade 3" in iso.message
    assert vals["fault_kind"] == "chordwise_imbalance" and vals["fault_blades"] == "3"
    assert float(vals["fault_confidence"]) > 0.9
    tb = reps["rotor_hums: track and balance"]
    assert tb.level in (WARN, ERROR) and "out of track or balance" in tb.message
    assert dict(tb.values)["hub_fz_1p_class"] in ("moderate", "significant")
    b3 = reps["rotor_hums: blade 3"]
    assert b3.level in (WARN, ERROR) and "tip response changed" in b3.message
    assert reps["rotor_hums: blade 1"].level == OK
    data = dict(reps["rotor_hums: data"].values)
    assert int(data["revolutions_processed"]) >= 24
    assert int(data["duplicates"]) == 0          # feed() drops repeated stamps silently
    assert float(data["samples_per_rev"]) == pytest.approx(64, rel=0.15)
    for r in reps.values():
        assert r.hardware_id == "main_rotor"
        assert all(isinstance(k, str) and isinstance(x, str) for k, x in r.values)
    stale = {r.name: r for r in core.reports(stale=True, stale_for_s=3.0)}
    assert stale["rotor_hums: data"].level == STALE


def test_healthy_reports_are_ok():
    core, v = hs.run_core(hs.baseline())
    for r in core.reports(verdict=v):
        assert r.level == OK, (r.name, r.message)
