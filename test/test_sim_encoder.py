"""The sim's message encoder (rotor_sim.ros.encoder) without a node: what it hands to the
publishers, in which order, with which stamps and values (message packages only, no rclpy
context)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("rclpy")
from rotor_sim import wire  # noqa: E402
from rotor_sim.ros.encoder import (  # noqa: E402
    CLOCK_TICKS_PER_REV,
    MessageEncoder,
    SimPublishers,
)
from rotor_sim.stream import PeriodicStream, Realism  # noqa: E402

N = 64
START_NS = 1_767_225_600 * 1_000_000_000 + 123


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Recorder:
    """Publishers that copy out what each message holds when it is published."""

    def __init__(self):
        self.log = []

    def pubs(self, clock=True):
        return SimPublishers(
            wrench=lambda m: self.log.append(
                ("wrench", _ns(m.header.stamp), m.header.frame_id,
                 (m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                  m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z))),
            tip=lambda m: self.log.append(("tip", _ns(m.header.stamp), list(m.name),
                                           list(m.position), list(m.velocity))),
            loads=lambda m: self.log.append(("loads", _ns(m.header.stamp), list(m.name),
                                             list(m.effort))),
            diagnostics=lambda m: self.log.append(("diagnostics",)),
            clock=(lambda m: self.log.append(("clock", _ns(m.clock)))) if clock else None)


def _encoder(st, clock=True):
    return MessageEncoder(st.n_blades, st.sample_period_s, st.samples_per_rev, START_NS,
                          clock=clock)


def _run(st, enc, n, clock=True):
    rec = Recorder()
    k0 = st.next_index
    b = st.next_block(n)
    e = enc.encode(b, k0, n)
    assert e is not None
    enc.publish(e, rec.pubs(clock))
    return b, rec.log


def _stamp(st, k):
    return START_NS + int(round(k * st.sample_period_s * 1e9))


def test_three_messages_per_instant_with_one_stamp_and_the_block_values(baseline_solution):
    st = PeriodicStream(baseline_solution, N)
    enc = _encoder(st, clock=False)
    b, log = _run(st, enc, N, clock=False)
    assert [e[0] for e in log] == ["wrench", "tip", "loads"] * N
    nb = st.n_blades
    for i in range(N):
        w, t, ld = log[3 * i: 3 * i + 3]
        assert w[1] == t[1] == ld[1] == _stamp(st, i)
        assert w[2] == wire.HUB_FRAME
        assert w[3] == (*b.hub_force[i], *b.hub_moment[i])
        assert t[2] == wire.tip_joint_names(nb) and ld[2] == wire.load_joint_names(nb)
        # joint-name order: azimuth, then per blade flap, lag, twist
        assert t[3][0] == b.azimuth[i] and t[4][0] == b.omega[i]
        for k in range(nb):
            assert t[3][1 + 3 * k: 4 + 3 * k] == [b.tip_flap[i, k], b.tip_lag[i, k],
                                                  b.tip_twist[i, k]]
            assert t[4][1 + 3 * k: 4 + 3 * k] == [b.tip_flap_rate[i, k], b.tip_lag_rate[i, k],
                                                  b.tip_twist_rate[i, k]]
            assert ld[3][3 * k: 3 * k + 3] == [b.pitch_link[i, k], b.lag_damper[i, k],
                                               b.flap_moment_15[i, k]]


def test_wall_clock_mode_sends_no_clock_even_to_a_clock_publisher(baseline_solution):
    st = PeriodicStream(baseline_solution, N)
    _, log = _run(st, _encoder(st, clock=False), N, clock=True)
    assert not any(e[0] == "clock" for e in log)


@pytest.mark.parametrize("k0", [0, 5])
def test_clock_ticks_at_fixed_sample_numbers_ahead_of_their_samples(baseline_solution, k0):
    st = PeriodicStream(baseline_solution, N)
    enc = _encoder(st)
    tick = N // CLOCK_TICKS_PER_REV
    assert enc.tick == tick
    if k0:
        st.next_block(k0)
    n = 2 * N
    _, log = _run(st, enc, n)
    clocks = [i for i, e in enumerate(log) if e[0] == "clock"]
    # one tick at the block start, then at every multiple of N/4 inside the block
    starts = [k0] + [k for k in range(k0 + 1, k0 + n) if k % tick == 0]
    assert len(clocks) == len(starts)
    ends = starts[1:] + [k0 + n]
    for c, lo, hi in zip(clocks, starts, ends):
        # a tick's last stamp (an unaligned block start: one tick after it, as the node
        # has always done; its blocks start aligned)
        assert log[c][1] == _stamp(st, min(lo + tick, k0 + n) - 1)
        data = log[c + 1: c + 1 + 3 * (hi - lo)]
        assert [e[1] for e in data[::3]] == [_stamp(st, k) for k in range(lo, hi)]
        assert all(e[1] <= log[c][1] for e in data)         # never data from the future
    assert np.all(np.diff([log[c][1] for c in clocks]) > 0)


def test_drops_leave_the_ticks_where_they_were(baseline_solution):
    st = PeriodicStream(baseline_solution, N, Realism(drop_probability=0.3, seed=4))
    enc = _encoder(st)
    b, log = _run(st, enc, 2 * N)
    assert 0 < len(b) < 2 * N
    tick = N // CLOCK_TICKS_PER_REV
    clk = [e[1] for e in log if e[0] == "clock"]
    assert clk == [_stamp(st, k + tick - 1) for k in range(0, 2 * N, tick)]
    assert [e[1] for e in log if e[0] == "wrench"] == [_stamp(st, k) for k in b.index]


def test_non_finite_block_is_not_encoded(baseline_solution):
    st = PeriodicStream(baseline_solution, N)
    enc = _encoder(st)
    b = st.next_block(N)
    bad = dataclasses.replace(b, lag_damper=np.where(np.arange(N)[:, None] == 7, np.nan,
                                                     b.lag_damper))
    assert enc.encode(bad, 0, N) is None
    assert enc.encode(b, 0, N) is not None


def test_stamps_are_start_plus_k_dt_exactly(baseline_solution):
    st = PeriodicStream(baseline_solution, N)
    enc = _encoder(st, clock=False)
    far = 10 ** 9                                     # ~40 days at 276 Hz: still exact
    assert enc.stamp_ns(far) == START_NS + int(round(far * st.sample_period_s * 1e9))
    k = 10 ** 5                                       # a block well into the stream
    st.next_block(k)
    b = st.next_block(3)
    e = enc.encode(b, k, 3)
    assert e.stamp_ns.tolist() == [enc.stamp_ns(k + j) for j in range(3)]
