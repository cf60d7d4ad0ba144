"""ROS-free checks of the sample stream (rotor_sim.stream) against the physics solution."""
from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from rotor_sim.harmonics import harmonics
from rotor_sim.stream import NOISE_CHANNELS, TWO_PI, PeriodicStream, PeriodicSynthesis, Realism

N = 64
BLADE = ("tip_flap", "tip_lag", "tip_twist", "pitch_link", "lag_damper", "flap_moment_15")


def _scaled(sol, factor):
    """A stand-in second solution: every load channel of ``sol`` scaled by ``factor``."""
    other = copy.copy(sol)
    L = sol.loads
    other.loads = dataclasses.replace(L, **{
        f.name: getattr(L, f.name) * factor for f in dataclasses.fields(L)
        if isinstance(getattr(L, f.name), np.ndarray)})
    return other


def _physics(sol, name):
    L = sol.loads
    if name == "hub_force":
        return L.hub_force_n.T
    if name == "hub_moment":
        return L.hub_moment_n_m.T
    return sol.channel(name)


def _rel_err(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-30)


def test_synthesis_interpolates_grid_and_rates(baseline_solution):
    sol = baseline_solution
    syn = PeriodicSynthesis(sol)
    vals, dvals = syn.evaluate(sol.psi, derivative=True)
    assert _rel_err(vals.T, syn.grid_values) < 1e-12
    # analytic derivative of the synthesis == the solution's own (spectral) rates
    for c, rate in (("tip_flap", "tip_flap_rate_m_s"), ("tip_lag", "tip_lag_rate_m_s"),
                    ("tip_twist", "tip_twist_rate_rad_s")):
        d = dvals[:, syn.rows(c)].T * syn.omega
        assert _rel_err(d, getattr(sol.loads, rate)) < 1e-9, c


@pytest.mark.parametrize("spr", [64, 48, 100])
def test_harmonics_of_samples_equal_physics(baseline_solution, spr):
    sol = baseline_solution
    st = PeriodicStream(sol, samples_per_rev=spr)
    b = st.next_revolutions(1)
    assert len(b) == spr and np.all(b.revolution == 0)
    assert np.allclose(b.azimuth, TWO_PI * np.arange(spr) / spr, rtol=0, atol=1e-15)
    n_max = 23 if spr >= 48 else 8
    for name in BLADE + ("hub_force", "hub_moment"):
        got = getattr(b, name).T
        m1, p1 = harmonics(got, n_max)
        m0, p0 = harmonics(_physics(sol, name), n_max)
        scale = np.max(m0)
        assert np.max(np.abs(m1 - m0)) < 1e-9 * scale, name
        # phases where the harmonic is present
        present = m0 > 1e-6 * scale
        dphi = np.angle(np.exp(1j * (p1 - p0)))[present]
        assert np.max(np.abs(dphi)) < 1e-6, name


def test_rates_are_time_derivatives(baseline_solution):
    st = PeriodicStream(baseline_solution, samples_per_rev=1024)
    b = st.next_revolutions(2)
    dt = st.sample_period_s
    for c in ("tip_flap", "tip_lag", "tip_twist"):
        x, xd = getattr(b, c), getattr(b, c + "_rate")
        fd = (x[2:] - x[:-2]) / (2 * dt)
        assert _rel_err(fd, xd[1:-1]) < 2e-3, c
    assert np.allclose(b.omega, baseline_solution.rotor.rotor_speed_rad_s)


def test_wrap_and_long_run_exact(baseline_solution):
    st = PeriodicStream(baseline_solution, samples_per_rev=N)
    st.next_block(N * 10_000 + 5)           # far into the run, mid-revolution
    b = st.next_block(3 * N)
    assert np.all((b.azimuth >= 0) & (b.azimuth < TWO_PI))
    j = (b.index % N)
    assert np.array_equal(b.azimuth, TWO_PI * j / N)
    wraps = np.nonzero(np.diff(b.azimuth) < 0)[0] + 1
    assert np.array_equal(wraps, np.nonzero(np.diff(b.revolution))[0] + 1)
    assert np.array_equal(b.revolution, b.index // N)
    assert np.allclose(b.time_s, b.index * st.sample_period_s)


def test_switch_at_revolution_boundary_continuous(baseline_solution):
    sol = baseline_solution
    other = _scaled(sol, 2.0)
    st = PeriodicStream(sol, samples_per_rev=N, tag="base")
    first = st.next_block(N + 10)            # into revolution 1
    st.set_solution(other, tag="other")
    assert st.pending
    b = st.next_block(3 * N)
    assert not st.pending and st.active_tag == "other"
    sw = st.switches[-1]
    assert (sw.index, sw.revolution, sw.tag) == (2 * N, 2, "other")
    tags = np.array(b.solution_tag)
    assert np.all(tags[b.index < 2 * N] == "base") and np.all(tags[b.index >= 2 * N] == "other")
    # azimuth runs on continuously across the switch
    az = np.unwrap(np.concatenate([first.azimuth, b.azimuth]))
    assert np.allclose(np.diff(az), TWO_PI / N, rtol=0, atol=1e-12)
    # the revolution after the switch carries the new solution's harmonics exactly
    rev2 = b.index >= 2 * N
    got = b.tip_flap[rev2][:N].T
    assert np.max(np.abs(harmonics(got, 8)[0] - 2.0 * harmonics(sol.channel("tip_flap"), 8)[0])) \
        < 1e-9 * np.max(np.abs(sol.channel("tip_flap")))
    # before it, the old one
    old = b.tip_flap[~rev2]
    syn = PeriodicSynthesis(sol)
    assert _rel_err(old, syn.channel("tip_flap", b.azimuth[~rev2])) < 1e-12


def test_switch_queued_until_boundary_and_rejects_bad(baseline_solution):
    sol = baseline_solution
    st = PeriodicStream(sol, samples_per_rev=N, tag="base")
    st.next_block(3)
    st.set_solution(_scaled(sol, 3.0), tag="x")
    b = st.next_block(10)                   # no boundary inside: still pending
    assert st.pending and set(b.solution_tag) == {"base"}
    st.set_solution(_scaled(sol, 0.5), tag="y")  # the latest request wins
    st.next_block(N)
    assert st.active_tag == "y" and st.switches[-1].index == N
    bad = _scaled(sol, np.nan)
    with pytest.raises(ValueError):
        st.set_solution(bad)
    assert not st.pending and st.active_tag == "y"


def test_noise_statistics_and_seed(baseline_solution):
    sol = baseline_solution
    noise = {"tip_flap": 0.002, "tip_twist": 0.001, "hub_force": 40.0, "pitch_link": 15.0}
    clean = PeriodicStream(sol, N).next_block(400 * N)
    st = PeriodicStream(sol, N, Realism(noise=noise, seed=7))
    b = st.next_block(400 * N)
    for c in NOISE_CHANNELS:
        r = getattr(b, c) - getattr(clean, c)
        std = noise.get(c, 0.0)
        if std == 0:
            assert np.all(r == 0), c
            continue
        n = r.size
        assert abs(r.mean()) < 5 * std / np.sqrt(n), c
        assert abs(r.std() / std - 1) < 5 / np.sqrt(2 * n), c
    # rates and the tach stay clean; channels are independent
    assert np.array_equal(b.tip_flap_rate, clean.tip_flap_rate)
    assert np.array_equal(b.azimuth, clean.azimuth)
    rf = (b.tip_flap - clean.tip_flap)[:, 0]
    rt = (b.tip_twist - clean.tip_twist)[:, 0]
    assert abs(np.corrcoef(rf, rt)[0, 1]) < 0.03
    # reproducible from the seed; a different seed differs
    again = PeriodicStream(sol, N, Realism(noise=noise, seed=7)).next_block(400 * N)
    assert np.array_equal(again.tip_flap, b.tip_flap)
    other = PeriodicStream(sol, N, Realism(noise=noise, seed=8)).next_block(N)
    assert not np.array_equal(other.tip_flap, b.tip_flap[:N])


def test_drops(baseline_solution):
    sol = baseline_solution
    p, n = 0.05, 500 * N
    noise = {"tip_lag": 0.001}
    st = PeriodicStream(sol, N, Realism(noise=noise, drop_probability=p, seed=3))
    b = st.next_block(n)
    assert b.n_generated == n and b.n_dropped == st.samples_dropped == n - len(b)
    k = b.n_dropped
    assert abs(k - p * n) < 5 * np.sqrt(n * p * (1 - p))
    assert np.all(np.diff(b.index) >= 1) and np.any(np.diff(b.index) > 1)
    # kept samples are exact samples of the instants they claim (noise stream unchanged)
    full = PeriodicStream(sol, N, Realism(noise=noise, seed=3)).next_block(n)
    assert np.array_equal(full.tip_lag[b.index], b.tip_lag)
    assert np.array_equal(full.azimuth[b.index], b.azimuth)
    assert len(b.solution_tag) == len(b)


def test_drift_band_and_integral(baseline_solution):
    sol = baseline_solution
    d, T = 0.005, 5.0
    st = PeriodicStream(sol, N, Realism(rotor_speed_drift=d, drift_period_s=T, seed=11))
    O0 = st.omega_nominal
    n = int(3 * T / st.sample_period_s)
    b = st.next_block(n)
    ratio = b.omega / O0
    assert ratio.max() <= 1 + d + 1e-12 and ratio.min() >= 1 - d - 1e-12
    assert ratio.max() > 1 + 0.99 * d and ratio.min() < 1 - 0.99 * d     # spans the band
    # azimuth = integral of omega (trapezoid on the sample clock)
    psi = b.revolution * TWO_PI + b.azimuth
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (b.omega[1:] + b.omega[:-1])
                                                * st.sample_period_s)])
    assert np.max(np.abs(psi - psi[0] - integral)) < 1e-6
    assert np.all(np.diff(psi) > 0) and np.all((b.azimuth >= 0) & (b.azimuth < TWO_PI))
    # signals are still the solution at the azimuth; rates scale with omega
    syn = PeriodicSynthesis(sol)
    assert _rel_err(b.tip_flap, syn.channel("tip_flap", b.azimuth)) < 1e-12
    _, dv = syn.evaluate(b.azimuth, derivative=True)
    assert _rel_err(b.tip_flap_rate, dv[:, syn.rows("tip_flap")] * b.omega[:, None]) < 1e-12
    # whole revolutions under drift
    st2 = PeriodicStream(sol, N, Realism(rotor_speed_drift=d, drift_period_s=T, seed=11))
    st2.next_block(17)
    st2.next_revolutions(1)                 # to the boundary
    for _ in range(20):
        r = st2.next_revolutions(1)
        assert len(set(r.revolution.tolist())) == 1
        assert abs(len(r) - N) <= 1


def test_realism_validation():
    with pytest.raises(ValueError, match="valid"):
        Realism(noise={"tip_flapp": 0.1})
    with pytest.raises(ValueError, match="std"):
        Realism(noise={"tip_flap": -1.0})
    with pytest.raises(ValueError, match="std"):
        Realism(noise={"tip_flap": float("nan")})
    with pytest.raises(ValueError, match="0.05"):
        Realism(rotor_speed_drift=0.2)
    with pytest.raises(ValueError, match="drop_probability"):
        Realism(drop_probability=1.0)


def test_samples_per_rev_minimum(baseline_solution):
    with pytest.raises(ValueError, match="48"):
        PeriodicStream(baseline_solution, samples_per_rev=32)


def test_switch_log_keeps_the_newest_and_counts_all():
    """The stream's switch log: ``len`` counts every switch, indices and slices count from
    switch 0, only the newest ``maxlen`` are kept (a long-running sim does not grow)."""
    from rotor_sim.stream import Switch, SwitchLog
    log = SwitchLog(Switch("s0", 0, 0, 0.0), maxlen=3)
    before = len(log)
    for k in range(1, 6):
        log.append(Switch(f"s{k}", k * N, k, 0.0))
    assert len(log) == 6 and log[-1].tag == "s5" and log[3].tag == "s3"
    assert [sw.tag for sw in log[before:]] == ["s3", "s4", "s5"]      # s1, s2 dropped
    assert [sw.tag for sw in log[4:]] == ["s4", "s5"]
    assert [sw.tag for sw in log] == ["s3", "s4", "s5"]
    with pytest.raises(IndexError, match="not kept"):
        log[1]
