"""The RTB acquisition (``rotor_hums.rtb.acquisition.RtbAcquisition``) in process: regimes
by the flight condition the aircraft reports, never by when the data arrived.

A synthetic rotor stream whose every regime has its own track and 1/rev vertical force
(noise-free, exactly periodic), with one flight condition per revolution stamped with its
first sample, as the sim sends it. The flight condition is then delivered with the data,
lagging them by many revolutions, in bursts, all before the data, never, or with a rotor
speed off the model's; each regime's measurement must be that regime's own (computed
directly with :func:`rotor_hums.rtb.sensors.regime_measurement` over one revolution of it),
and nothing from before a regime was reported may be measured as it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rotor_hums.rtb import acquisition as acq_mod
from rotor_hums.rtb.acquisition import RtbAcquisition, nominal_rotor_speed_rad_s
from rotor_hums.rtb.parameters import rtb_settings
from rotor_hums.rtb.regimes import REGIMES
from rotor_hums.rtb.sensors import regime_measurement
from rotor_sim import wire

NB = 4
#: samples per revolution of the synthetic stream (the sim's default)
N = 64
#: the model rotor's speed (rad/s): the sample clock of the stream
OMEGA = nominal_rotor_speed_rad_s()
DT_NS = 2 * math.pi / (N * OMEGA) * 1e9
T0_NS = 1_700_000_000_000_000_000
#: measured values are exact up to rounding: the stream is exactly periodic and noise-free
TOL = 1e-9
NAMES = [wire.AZIMUTH_JOINT] + [f"blade_{k}/tip_flap" for k in range(1, NB + 1)] \
    + [f"blade_{k}/tip_lag" for k in range(1, NB + 1)]
PSI = 2 * math.pi * np.arange(N) / N


def _signals(i: int):
    """Tip flap ``(B, N)``, tip lag ``(B, N)`` (m) and hub force/moment ``(N, 3)`` each (N,
    N m) of regime number ``i`` over one revolution: blade 1 flies ``(i + 1)`` cm high,
    blade 3 ``(i + 1)`` mm low, and a 1/rev vertical force of ``(i + 1)`` kN."""
    flap = np.tile(0.002 * np.cos(PSI), (NB, 1))
    flap[0] += 0.01 * (i + 1)
    flap[2] -= 0.001 * (i + 1)
    lag = np.tile(0.001 * np.sin(PSI), (NB, 1))
    force = np.zeros((N, 3))
    force[:, 2] = 8.0e4 + 1000.0 * (i + 1) * np.cos(PSI)
    moment = np.zeros((N, 3))
    moment[:, 0] = 500.0 * (i + 1) * np.sin(PSI)
    return flap, lag, force, moment


def _expected(i: int):
    flap, lag, force, moment = _signals(i)
    return regime_measurement(PSI, force, moment, flap, lag)


class _Stream:
    """Revolutions of given regimes: the data and the flight condition of each."""

    def __init__(self, plan):
        self.plan = list(plan)            # regime index of each revolution, in order

    def data(self, r: int):
        """(stamps (N,), tip positions (N, 1 + 2B), hub (N, 6)) of revolution ``r``."""
        flap, lag, force, moment = _signals(self.plan[r])
        k = r * N + np.arange(N)
        st = T0_NS + np.rint(k * DT_NS).astype(np.int64)
        pos = np.column_stack([PSI, flap.T, lag.T])
        return st, pos, np.column_stack([force, moment])

    def flight(self, r: int, rotor_speed: float = OMEGA):
        """(stamp, mu, C_T/sigma, Omega) of revolution ``r``, stamped with its first sample."""
        reg = REGIMES[self.plan[r]]
        return (T0_NS + int(round(r * N * DT_NS)), reg.advance_ratio, reg.ct_sigma,
                rotor_speed)


def _feed_data(acq, stream, r):
    st, pos, hub = stream.data(r)
    acq.add_tip_states(st, NAMES, pos)
    acq.add_hub(st, hub)


def _feed_flight(acq, conditions):
    if conditions:
        t, mu, ct, w = (np.array(x) for x in zip(*conditions))
        acq.add_flight_conditions(t, mu, ct, w)


def _check_own(measured: dict):
    """Every measured regime is that regime's own: track and vibration against the direct
    measurement of one revolution of it."""
    assert measured
    for name, m in measured.items():
        i = [r.name for r in REGIMES].index(name)
        vib, track, ll = _expected(i)
        np.testing.assert_allclose(m.track_in, track, atol=TOL, err_msg=name)
        np.testing.assert_allclose(m.vibration_ips, vib, atol=TOL, err_msg=name)
        np.testing.assert_allclose(m.lead_lag_in, ll, atol=TOL, err_msg=name)


def _schedule(revs_each=20):
    return [i for i in range(len(REGIMES)) for _ in range(revs_each)]


def _settings(**kw):
    return rtb_settings({"revolutions_per_regime": 8, "settle_revolutions": 1, **kw})


def test_regimes_differ_so_a_mix_up_would_show():
    tracks = [_expected(i)[1] for i in range(len(REGIMES))]
    for a in range(len(tracks)):
        for b in range(a):
            assert np.abs(tracks[a] - tracks[b]).max() > 0.1      # in


def _run(stream, deliver, final=True, settings=None):
    """Feed the data one revolution at a time; ``deliver(acq, r)`` adds flight conditions
    at step ``r``; returns the acquisition and the completed sets (freeze: live)."""
    acq = RtbAcquisition(settings or _settings(), freeze=True)
    sets = []
    for r in range(len(stream.plan)):
        _feed_data(acq, stream, r)
        deliver(acq, r)
        done = acq.process()
        if done is not None:
            sets.append(done)
    done = acq.process(final=final)
    if done is not None:
        sets.append(done)
    return acq, sets


def test_flight_condition_with_the_data_measures_each_regime_as_itself():
    s = _Stream(_schedule())
    acq, sets = _run(s, lambda a, r: _feed_flight(a, [s.flight(r)]))
    assert len(sets) == 1 and list(sets[0]) == [r.name for r in REGIMES]
    _check_own(sets[0])
    assert acq.quality["unlabelled_revolutions_dropped"] == 0


@pytest.mark.parametrize("lag", [1, 7, 50, 150])
def test_flight_condition_lagging_the_data_by_many_revolutions(lag):
    """The flight condition of revolution r arrives with the data of revolution r + lag:
    the revolutions wait (by what is reported, not by time) and each regime is its own."""
    s = _Stream(_schedule())
    n = len(s.plan)
    waited = []

    def deliver(a, r):
        if r >= lag:
            _feed_flight(a, [s.flight(r - lag)])
        waited.append(a.waiting_revolutions)
    acq = RtbAcquisition(_settings(), freeze=True)
    sets = []
    for r in range(n + lag):
        if r < n:
            _feed_data(acq, s, r)
        deliver(acq, r)
        done = acq.process()
        if done is not None:
            sets.append(done)
    assert len(sets) == 1, (acq.state, acq.measured_set().keys())
    _check_own(sets[0])
    # the revolutions waited for their flight condition: about `lag` of them at a time
    assert max(waited) >= min(lag, n) - 2
    # the ground regime's revolutions ran before any other regime's report arrived;
    # mu_0.30 is measured only after its own reports arrived
    assert sets[0]["mu_0.30"].first_stamp_ns >= s.flight(s.plan.index(3))[0]


def test_flight_condition_arriving_in_bursts():
    s = _Stream(_schedule())
    n = len(s.plan)
    pending: list = []

    def deliver(a, r):
        pending.append(s.flight(r))
        if len(pending) >= 23 or r == n - 1:       # every 23 revolutions, all at once
            _feed_flight(a, pending[::-1])         # and out of order within the burst
            pending.clear()
    acq, sets = _run(s, deliver, final=False)
    assert len(sets) == 1
    _check_own(sets[0])


def test_flight_condition_arriving_before_the_data():
    s = _Stream(_schedule())
    acq = RtbAcquisition(_settings(), freeze=True)
    _feed_flight(acq, [s.flight(r) for r in range(len(s.plan))])
    assert acq.process() is None and acq.revolutions == 0
    sets = []
    for r in range(len(s.plan)):
        _feed_data(acq, s, r)
        if (r + 1) % 9 == 0:                       # data in chunks of 9 revolutions
            done = acq.process()
            if done is not None:
                sets.append(done)
    done = acq.process(final=True)
    if done is not None:
        sets.append(done)
    assert len(sets) == 1
    _check_own(sets[0])
    # the flight conditions no revolution can need any more are forgotten
    assert acq._fc_t.size <= 2


def test_nothing_is_measured_from_before_the_regime_was_reported():
    """The rotor streams ``mu_0.30`` for 30 revolutions before its first report: those are
    never measured, however long they wait; from the report on (after the settling
    revolution) they are."""
    s = _Stream([3] * 60)
    first_report = 30

    def deliver(a, r):
        if r >= first_report:
            _feed_flight(a, [s.flight(r)])
    acq, sets = _run(s, deliver, final=False,
                     settings=_settings(regimes=["mu_0.30"]))
    assert len(sets) == 1
    m = sets[0]["mu_0.30"]
    st0, _, _ = s.data(first_report + 1)           # one settling revolution left out
    assert m.first_stamp_ns == int(st0[0])
    assert acq.unreported_revolutions >= first_report - 1


def test_a_regime_change_mid_revolution_is_no_regime():
    """A flight condition stamped inside a revolution that disagrees with the one at its
    start: that revolution belongs to neither regime."""
    s = _Stream([1] * 12 + [2] * 12)
    acq = RtbAcquisition(_settings(regimes=["hover", "mu_0.15"], revolutions_per_regime=10,
                                   settle_revolutions=0), freeze=True)
    fcs = [s.flight(r) for r in range(24)]
    # the change to mu_0.15 reported half a revolution early, inside revolution 11
    t, *_rest = fcs[12]
    fcs[12] = (t - int(N // 2 * DT_NS), *_rest)
    _feed_flight(acq, fcs)
    for r in range(24):
        _feed_data(acq, s, r)
    got = acq.process(final=True)
    assert got is not None
    # hover: revolutions 0-10 (11 is mixed) -> 10 measured; mu_0.15: 12-22 (23 incomplete)
    assert set(got) == {"hover", "mu_0.15"}
    _check_own(got)
    st11, _, _ = s.data(11)
    assert got["hover"].last_stamp_ns < int(st11[0])


@pytest.mark.parametrize("factor, measured", [(1.0, True), (0.0, True), (0.9, False),
                                              (1.02, True)])
def test_rotor_speed_is_part_of_the_regime_when_reported(factor, measured):
    """A reported rotor speed 10 % off the model rotor's is not the regime (2 % is, within
    the default 5 %); 0 means not reported."""
    s = _Stream([3] * 20)
    acq, sets = _run(s, lambda a, r: _feed_flight(a, [s.flight(r, OMEGA * factor)]),
                     settings=_settings(regimes=["mu_0.30"]))
    assert (len(sets) == 1) is measured, acq.state
    if measured:
        _check_own(sets[0])
    else:
        assert acq.state == "outside_schedule"


def test_memory_stays_bounded_without_flight_condition(monkeypatch):
    """No flight condition ever: the waiting revolutions stay within the bound, the ones
    dropped are counted as a data-quality problem, nothing is measured."""
    monkeypatch.setattr(acq_mod, "MAX_WAITING_SAMPLES", 10 * N)
    s = _Stream([3] * 40)
    acq = RtbAcquisition(_settings(regimes=["mu_0.30"]), freeze=True)
    most = 0
    for r in range(40):
        _feed_data(acq, s, r)
        assert acq.process() is None
        most = max(most, acq._waiting_samples)
    assert most <= 10 * N and acq.waiting_revolutions <= 10
    assert acq.quality["unlabelled_revolutions_dropped"] >= 40 - 10 - 2
    assert acq._problem_since_measure and acq.measured_set() == {}
    # reports arriving now label the revolutions still held, and the first after a
    # dropped one restarts the collection
    _feed_flight(acq, [s.flight(r) for r in range(40)])
    acq.process()
    assert acq.waiting_revolutions == 0


def test_flight_conditions_far_ahead_of_the_data_are_bounded(monkeypatch):
    monkeypatch.setattr(acq_mod, "MAX_FLIGHT_CONDITIONS", 50)
    s = _Stream([3] * 80)
    acq = RtbAcquisition(_settings(regimes=["mu_0.30"]), freeze=True)
    _feed_flight(acq, [s.flight(r) for r in range(80)])
    assert acq._fc_t.size == 50
    assert acq.quality["flight_conditions_dropped"] == 30
    for r in range(80):
        _feed_data(acq, s, r)
    got = acq.process(final=True)
    # the revolutions whose reports were dropped are not measured; the later ones are
    assert got is not None
    m = got["mu_0.30"]
    st, _, _ = s.data(30)
    assert m.first_stamp_ns >= int(st[0])
    _check_own({"mu_0.30": m})


def test_wall_time_between_batches_changes_nothing(monkeypatch):
    """A busy machine: many seconds of wall time pass between two batches while the flight
    condition lags the data by 40 revolutions. The labels come from the reports alone."""
    import time
    clock = [time.monotonic()]

    def slow():
        clock[0] += 10.0                           # 10 s of wall time per look at the clock
        return clock[0]
    monkeypatch.setattr(time, "monotonic", slow)
    s = _Stream(_schedule())
    lag = 40
    acq = RtbAcquisition(_settings(), freeze=True)
    sets = []
    for r in range(len(s.plan) + lag):
        if r < len(s.plan):
            _feed_data(acq, s, r)
        if r >= lag:
            _feed_flight(acq, [s.flight(r - lag)])
        done = acq.process()
        if done is not None:
            sets.append(done)
    monkeypatch.undo()
    assert len(sets) == 1
    _check_own(sets[0])


@pytest.mark.parametrize("hub_from", [20, 100])
def test_a_stream_starting_later_is_a_partial_start_not_bad_data(hub_from):
    """The hub wrench subscription delivers its first sample ``hub_from`` samples after the
    tip state's (DDS discovers each topic on its own): the revolutions before it are left
    out as the streams' start, no bad revolution is counted, and the regime is measured as
    itself. A non-finite value once both streams have begun is bad, from the first sample
    on too."""
    stream = _Stream([1] * 12)
    acq = RtbAcquisition(_settings(), freeze=True)
    sets = []
    for r in range(len(stream.plan)):
        st, pos, hub = stream.data(r)
        k = r * N + np.arange(N)
        acq.add_tip_states(st, NAMES, pos)
        acq.add_hub(st[k >= hub_from], hub[k >= hub_from])
        _feed_flight(acq, [stream.flight(r)])
        done = acq.process()
        if done is not None:
            sets.append(done)
    assert acq.quality["bad_revolutions"] == 0, acq.last_problem
    assert acq.leading_partial_revolutions == math.ceil(hub_from / N)
    assert REGIMES[1].name in acq.measured or sets
    _check_own(acq.measured or {REGIMES[1].name: sets[-1][REGIMES[1].name]})


def test_non_finite_values_after_the_start_are_bad_revolutions():
    stream = _Stream([1] * 6)
    acq = RtbAcquisition(_settings(), freeze=True)
    for r in range(len(stream.plan)):
        st, pos, hub = stream.data(r)
        if r == 0:
            hub = hub.copy()
            hub[:40, 2] = np.nan            # from the start, once both streams have begun
        if r == 3:
            hub = hub.copy()
            hub[:5, 2] = np.nan             # leading, but after clean revolutions
        acq.add_tip_states(st, NAMES, pos)
        acq.add_hub(st, hub)
        _feed_flight(acq, [stream.flight(r)])
        acq.process()
    assert acq.quality["bad_revolutions"] == 2
    assert acq.leading_partial_revolutions == 0
