"""The usage of a rotor from its streams, ROS-free (:mod:`rotor_hums.usage.tracker`) and
through the HUMS core's intake.

* fed batch by batch, the tracker's damage equals a :class:`UsageMonitor` fed the whole
  history at once (the streaming count is exact), its regime time the recogniser's;
* bad input is a count, not a crash: non-finite flight conditions, non-finite load
  samples, load batches without the load joints;
* the status: the summary keys first, plain numbers, read back by ``usage_from_status``;
  WARN on an exceedance, ERROR at damage 1;
* the core feeds it from the messages it accepts (typed and batch paths).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rotor_hums.core import HumsCore
from rotor_hums.usage.fatigue import UsageMonitor
from rotor_hums.usage.regimes import REGIME_NAMES
from rotor_hums.usage.tracker import (
    USAGE_SUMMARY_KEYS,
    UsageTracker,
    usage_from_status,
    usage_key,
    usage_report,
)
from rotor_sim import wire
from rotor_sim.status import ERROR, OK, WARN

OMEGA = 27.0522                     # rad/s, the SH-60 rotor's nominal speed
N = 32                              # samples per revolution
NAMES = wire.load_joint_names(4)
T0_NS = 1_700_000_000 * 10 ** 9


def _history(n_revs: int, amp=(1000.0, 4000.0, 600.0), seed=0):
    """1/rev + 3/rev loads with noise on every joint: stamps (ns) and values (n, 12)."""
    rng = np.random.default_rng(seed)
    dt = 2 * math.pi / OMEGA / N
    k = np.arange(n_revs * N)
    psi = 2 * math.pi * k / N
    cols = []
    for b in range(4):
        for a in amp:
            ph = b * math.pi / 2
            cols.append(a * np.sin(psi + ph) + 0.2 * a * np.sin(3 * psi + ph)
                        + 0.02 * a * rng.standard_normal(k.size))
    return T0_NS + np.round(k * dt * 1e9).astype(np.int64), np.column_stack(cols)


def _flight(n_revs: int, mu=0.25, ct=0.0726):
    t = T0_NS + np.round(np.arange(n_revs) * 2 * math.pi / OMEGA * 1e9).astype(np.int64)
    return t, np.full(n_revs, mu), np.full(n_revs, ct), np.full(n_revs, OMEGA)


def test_batches_give_the_damage_of_the_whole_history():
    st, x = _history(200)
    tr = UsageTracker()
    tr.add_flight_conditions(*_flight(200))
    rng = np.random.default_rng(1)
    cuts = np.sort(rng.choice(np.arange(1, st.size), 40, replace=False))
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, st.size]):
        tr.add_loads(st[a:b], NAMES, x[a:b])
    ref = UsageMonitor()
    ref.update(x, (st[-1] - st[0]) * 1e-9, "level_mid")
    s, r = tr.summary(), ref.report()
    for name in NAMES:
        assert s["joints"][name]["damage"] == pytest.approx(r[name]["damage"], rel=1e-12)
        assert s["joints"][name]["damage"] > 0
    assert s["flight_time_s"] == pytest.approx((st[-1] - st[0]) * 1e-9, rel=1e-12)
    assert s["regime"] == "level_mid" and s["revolutions"] == 200
    assert s["time_s"]["level_mid"] == pytest.approx(200 * 2 * math.pi / OMEGA, rel=1e-12)


def test_bad_input_is_counted_not_raised():
    tr = UsageTracker()
    t, mu, ct, w = _flight(10)
    mu[3], w[4], w[5] = math.nan, 0.0, math.inf
    tr.add_flight_conditions(t, mu, ct, w)
    assert tr.flight_messages_skipped == 3 and tr.summary()["revolutions"] == 7
    st, x = _history(4)
    x[5, 2] = math.nan
    x[9, 7] = math.inf
    tr.add_loads(st, NAMES, x)
    assert tr.load_samples_skipped == 2
    tr.add_loads(st[:8] + 10 ** 12, ["blade_1/pitch_link"], x[:8, :1])   # joints missing
    assert tr.load_samples_skipped == 10
    tr.add_loads(st[:0], NAMES, x[:0])                                  # an empty batch
    assert np.isfinite(tr.summary()["damage_max"])


def test_the_status_is_plain_numbers_read_back_exactly():
    st, x = _history(50)
    tr = UsageTracker()
    tr.add_flight_conditions(*_flight(50))
    tr.add_loads(st, NAMES, x)
    rep = usage_report("hums_a", tr)
    assert rep.name == wire.status_name("hums_a", wire.TASK_USAGE) and rep.level == OK
    keys = [k for k, _ in rep.values]
    assert keys[:len(USAGE_SUMMARY_KEYS)] == list(USAGE_SUMMARY_KEYS)
    for r in REGIME_NAMES:
        assert usage_key("time_s", r) in keys
    for k, v in rep.values:
        if k != "regime":
            assert math.isfinite(float(v)), (k, v)
    back = usage_from_status(rep.values)
    s = tr.summary()
    assert back["regime"] == "level_mid"
    assert back["flight_hours"] == pytest.approx(s["flight_hours"], rel=1e-5)
    for name in NAMES:
        for q in ("damage", "damage_per_hour", "exceedances"):
            assert back["joints"][name][q] == pytest.approx(s["joints"][name][q], rel=1e-5)


def test_exceedance_warns_and_a_used_life_is_an_error():
    tr = UsageTracker()
    st, x = _history(5)
    big = x.copy()
    big[40, 0] = 2 * tr.monitor.components["pitch_link"].exceedance_limit
    tr.add_loads(st, NAMES, big)
    rep = usage_report("h", tr)
    assert rep.level == WARN and dict(rep.values)["exceedances_total"] == "1"
    tr.monitor.channels[0].damage = 1.0
    assert usage_report("h", tr).level == ERROR


def test_the_core_feeds_the_usage_from_the_messages_it_accepts():
    core = HumsCore()
    st, x = _history(40)
    t, mu, ct, w = _flight(40, mu=0.0, ct=0.072)
    for i in range(40):
        core.add_flight_condition(int(t[i]), float(mu[i]), float(ct[i]), float(w[i]))
        core.add_loads_batch(st[i * N:(i + 1) * N], NAMES, x[i * N:(i + 1) * N])
    s = core.usage.summary()
    assert s["regime"] == "hover" and s["revolutions"] == 40
    assert s["damage_max"] > 0 and s["flight_time_s"] > 0
    # out-of-envelope flight conditions are the intake's data problem, not usage
    core.add_flight_condition(int(t[-1]) + 10 ** 9, 0.9, 0.072, OMEGA)
    assert core.usage.summary()["revolutions"] == 40
