"""The RTB measurement core of ``rtb_node`` and ``rotor_rtb`` (ROS-free).

:class:`RtbAcquisition` turns message batches (CDR bytes, as the node takes them and a bag
holds them) into complete revolutions on the tach azimuth, recognises the regime of each from
the flight condition, and measures each regime
(:func:`rotor_hums.rtb.sensors.regime_measurement`). A complete set is solved by
:func:`rotor_hums.rtb.result.solve_set` and reported by :mod:`rotor_hums.rtb.report`; the
settings come from :mod:`rotor_hums.rtb.parameters`.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from rotor_sim import wire
from rotor_sim.codec.decode import (
    decode_joint_states,
    decode_vector3_stampeds,
    decode_wrench_stampeds,
)

from ..harmonic_fit import max_azimuth_gap
from ..revolutions import RevolutionSegmenter, SampleBuffer, StreamJoiner
from .parameters import RtbSettings
from .regimes import Regime
from .sensors import regime_measurement

TWO_PI = 2.0 * np.pi

#: largest azimuth gap a measured revolution may have (rad): the HUMS fit's 40 deg
#: (rotor_hums.harmonic_fit.FitSettings.max_gap_deg); a larger gap is bad data
MAX_GAP_RAD = float(np.deg2rad(40.0))
#: most samples of complete revolutions waiting for their flight condition (memory bound,
#: 16 float64 per sample: 26 MB). A revolution is labelled only once a flight condition
#: stamped after its last sample has arrived (the sim sends one per revolution, stamped with
#: its first sample); beyond this the oldest waiting revolutions are dropped unlabelled and
#: counted (``unlabelled_revolutions_dropped``). 200 000: 3125 revolutions at the sim's 64
#: samples per revolution, 12 min of simulated time, a flight-condition lag of 73 s of wall
#: time at the demo's 10x real time
MAX_WAITING_SAMPLES = 200_000
#: most flight conditions held (memory bound): those no revolution can need any more are
#: forgotten as the data go by; beyond this (flight conditions far ahead of the data) the
#: oldest are dropped and counted (``flight_conditions_dropped``). 100 000: about 40 min of
#: simulated time at one per revolution, 3.2 MB
MAX_FLIGHT_CONDITIONS = 100_000


def nominal_rotor_speed_rad_s() -> float:
    """Rotor speed (rad/s) of the rotor the influence coefficients are computed for: the
    configured rotor's tip speed over radius (:func:`rotor_sim.baseline.baseline_rotor`)."""
    global _NOMINAL_OMEGA
    if _NOMINAL_OMEGA is None:
        from rotor_sim.baseline import baseline_rotor
        _NOMINAL_OMEGA = float(baseline_rotor().rotor_speed_rad_s)
    return _NOMINAL_OMEGA


_NOMINAL_OMEGA: float | None = None


# ------------------------------------------------------------------ acquisition
@dataclass(frozen=True)
class RegimeMeasurement:
    """One regime measured over ``revolutions`` complete clean revolutions.

    ``vibration_ips (V,)`` complex 1/rev phasors of
    :data:`rotor_hums.rtb.sensors.VIBRATION_CHANNELS` (in/s),
    ``track_in (B,)`` / ``lead_lag_in (B,)`` relative to the blade mean (in),
    ``first_stamp_ns`` / ``last_stamp_ns`` the span of the samples used.
    """

    regime: Regime
    vibration_ips: np.ndarray
    track_in: np.ndarray
    lead_lag_in: np.ndarray
    revolutions: int
    first_stamp_ns: int
    last_stamp_ns: int


#: data-quality counters of the acquisition (keys of the measurement status)
QUALITY_KEYS = ("malformed_messages", "missing_joint_messages", "nonfinite_values",
                "length_mismatch_messages", "gap_revolutions", "missing_revolutions",
                "bad_revolutions", "measurements_restarted", "unlabelled_revolutions_dropped",
                "flight_conditions_dropped")


@dataclass
class _Visit:
    regime: Regime | None
    settle: int
    revs: deque
    done: bool = False


@dataclass
class RtbAcquisition:
    """Message batches in, per-regime measurements and complete measurement sets out.

    Columns of the joined table: ``tip_flap`` of blades 1..B, ``tip_lag`` of blades 1..B
    (m, from ``/rotor/blade_tip_state``), then hub ``fx fy fz mx my mz`` (N, N m, from
    ``/rotor/hub_wrench``). Revolutions are cut at the wrap of the tach azimuth
    (:class:`rotor_hums.revolutions.RevolutionSegmenter`, blade-1 azimuth); each is labelled by
    the flight conditions that apply to its samples: the newest stamped at or before its
    first sample (the sim stamps one with each revolution's first sample) and any stamped
    up to its last; it is the regime they all match (mu, C_T/sigma and, when reported, the
    rotor speed), else no regime. A revolution waits, in arrival order, until a flight
    condition stamped after its last sample is in, however late that topic runs (at most
    :data:`MAX_WAITING_SAMPLES`, the oldest then dropped and counted); nothing is labelled
    by when it arrived, and a revolution before the first reported flight condition is
    never measured. A *visit* is a run of consecutive revolutions in one regime:
    ``settle_revolutions`` are left out, then ``revolutions_per_regime`` clean ones are
    averaged (one measurement: :func:`rotor_hums.rtb.sensors.regime_measurement` over their
    samples). A revolution whose non-finite rows are all stamped before the first sample of
    the stream that began last is a partial start: left out and counted as
    ``leading_partial_revolutions``, not as bad data. A bad revolution (a
    non-finite value, an azimuth gap over
    :data:`MAX_GAP_RAD`, or revolutions that never arrived) restarts the visit's
    collection and is counted; bad data never become a measurement.

    ``freeze``: True (live): a visit's measurement is taken once and the visit is then
    done (a regime is measured again on its next visit); False (a bag): the measurement
    follows the latest ``revolutions_per_regime`` clean revolutions of the visit.

    A *set* holds one measurement per schedule regime; :meth:`process` returns the set
    when its last regime is measured (live) and starts a new one.
    """

    settings: RtbSettings = field(default_factory=RtbSettings)
    freeze: bool = True

    def __post_init__(self) -> None:
        nb = self.settings.n_blades
        self.tip_names = ([f"blade_{k}/tip_flap" for k in range(1, nb + 1)]
                          + [f"blade_{k}/tip_lag" for k in range(1, nb + 1)])
        self.n_cols = 2 * nb + 6
        cols = (np.arange(2 * nb), np.empty(0, dtype=np.intp), 2 * nb + np.arange(6))
        self.tach = SampleBuffer(2 + 2 * nb)
        self.hub = SampleBuffer(6)
        self._no_loads = (np.empty(0, np.int64), np.empty((0, 0)))
        self.joiner = StreamJoiner(self.n_cols, cols)
        self.segmenter = RevolutionSegmenter(self.n_cols, MAX_GAP_RAD)
        self._fc_t = np.empty(0, np.int64)
        self._fc = np.empty((0, 3))                   # mu, C_T/sigma, Omega (nan: none)
        self.quality = dict.fromkeys(QUALITY_KEYS, 0)
        self.last_problem = ""
        self.measured: dict[str, RegimeMeasurement] = {}
        self.sets_completed = 0
        self.visit: _Visit | None = None
        self.revolutions = 0
        self.last_stamp_ns = 0
        self.flight: tuple[float, float] | None = None
        self._missing_seen = 0
        self._problem_since_measure = False
        self._restart_ns = 0
        self._waiting: deque = deque()                # complete revolutions, regime unknown
        self._waiting_samples = 0
        self._dropped_since = False                  # revolutions dropped before the next
        #: revolutions with no flight condition at or before their start (before the first
        #: report, or its report forgotten): never measured
        self.unreported_revolutions = 0
        #: revolutions at the start of the data in which a stream had not begun yet (its
        #: columns non-finite up to its first sample): the streams' start, left out, not bad
        self.leading_partial_revolutions = 0
        self._first_ns: list = [None, None]        # first stamp of the tip, hub stream

    # -- input ------------------------------------------------------------------------
    def add_flight_conditions(self, stamps_ns, advance_ratio, ct_sigma,
                              rotor_speed=None) -> None:
        """Flight conditions ``(M,)`` each: stamp (ns), mu (-), C_T/sigma (-) and, optional,
        the rotor speed (rad/s; 0 or None: not reported), in any order and at any lead or
        lag on the data (each labels the revolutions from its stamp on)."""
        t = np.asarray(stamps_ns, dtype=np.int64).ravel()
        w = np.full(t.size, np.nan) if rotor_speed is None else \
            np.asarray(rotor_speed, float).ravel().copy()
        w[w == 0.0] = np.nan                          # a Vector3's z left unset
        v = np.stack([np.asarray(advance_ratio, float).ravel(),
                      np.asarray(ct_sigma, float).ravel(), w], axis=1)
        ok = np.all(np.isfinite(v[:, :2]), axis=1) & ~np.isinf(v[:, 2])
        if not ok.all():
            self._problem("nonfinite_values", int((~ok).sum()), "non-finite flight condition")
        if not ok.any():
            return
        t, v = t[ok], v[ok]
        order = np.argsort(np.r_[self._fc_t, t], kind="stable")
        self._fc_t = np.r_[self._fc_t, t][order]
        self._fc = np.concatenate([self._fc, v])[order]
        extra = self._fc_t.size - MAX_FLIGHT_CONDITIONS
        if extra > 0:
            self._fc_t, self._fc = self._fc_t[extra:], self._fc[extra:]
            self._problem("flight_conditions_dropped", extra, "flight conditions far ahead "
                          "of the data dropped (memory bound)")
        self.flight = (float(self._fc[-1, 0]), float(self._fc[-1, 1]))

    def add_tip_states(self, stamps_ns, names, position, velocity=None) -> None:
        """``/rotor/blade_tip_state`` messages with one name list: ``stamps_ns (n,)``,
        ``position (n, m)``, ``velocity (n, m)`` or None."""
        st = np.asarray(stamps_ns, dtype=np.int64).ravel()
        pos = np.asarray(position, dtype=float).reshape(st.size, -1)
        names = list(names)
        if pos.shape[1] != len(names):
            self._problem("length_mismatch_messages", st.size, "joint names and positions "
                          "of different lengths")
            return
        idx = {n: i for i, n in enumerate(names)}
        if wire.AZIMUTH_JOINT not in idx:
            self._problem("missing_joint_messages", st.size,
                          f"no {wire.AZIMUTH_JOINT} joint (tach)")
            return
        miss = [n for n in self.tip_names if n not in idx]
        if miss:
            self._problem("missing_joint_messages", st.size, f"missing joints {miss[:2]}")
        p = np.concatenate([pos, np.full((st.size, 1), np.nan)], axis=1)
        take = [idx.get(n, len(names)) for n in self.tip_names]
        rows = np.empty((st.size, 2 + len(self.tip_names)))
        az = p[:, idx[wire.AZIMUTH_JOINT]]
        rows[:, 0] = np.where(np.isfinite(az), np.mod(az, TWO_PI), np.nan)
        vel = None if velocity is None else np.asarray(velocity, dtype=float)
        j = idx[wire.AZIMUTH_JOINT]
        rows[:, 1] = vel.reshape(st.size, -1)[:, j] if vel is not None and vel.size \
            and vel.reshape(st.size, -1).shape[1] > j else np.nan
        rows[:, 2:] = p[:, take]
        bad = ~np.isfinite(rows[:, [0, *range(2, rows.shape[1])]])
        if bad.any():
            self._problem("nonfinite_values", int(bad.sum()), "non-finite tip state")
        if self._first_ns[0] is None and st.size:
            self._first_ns[0] = int(st.min())
        self.tach.extend(st, rows)
        self.last_stamp_ns = max(self.last_stamp_ns, int(st.max(initial=0)))

    def add_hub(self, stamps_ns, values) -> None:
        """``/rotor/hub_wrench`` messages: ``values (n, 6)`` fx fy fz (N) mx my mz (N m)."""
        st = np.asarray(stamps_ns, dtype=np.int64).ravel()
        v = np.asarray(values, dtype=float).reshape(st.size, 6)
        bad = ~np.isfinite(v)
        if bad.any():
            self._problem("nonfinite_values", int(bad.sum()), "non-finite hub wrench")
        if self._first_ns[1] is None and st.size:
            self._first_ns[1] = int(st.min())
        self.hub.extend(st, v)

    def add_serialized(self, tip=(), hub=(), flight=()) -> None:
        """CDR payloads of the three topics (raw subscriptions, ``read_bag(raw=True)``);
        undecodable ones are counted as malformed, never raised."""
        problems: dict = {}
        if flight:
            st, xyz = decode_vector3_stampeds(flight, problems)
            if st.size:
                self.add_flight_conditions(st, xyz[:, 0], xyz[:, 1], xyz[:, 2])
        if tip:
            for st, names, pos, vel in decode_joint_states(tip, "position", problems):
                self.add_tip_states(st, names, pos, vel)
        if hub:
            st, v = decode_wrench_stampeds(hub, problems)
            if st.size:
                self.add_hub(st, v)
        if problems.get("malformed"):
            self._problem("malformed_messages", problems["malformed"], "undecodable messages")

    def count_malformed(self, n: int = 1) -> None:
        self._problem("malformed_messages", n, "undecodable messages")

    def _problem(self, key: str, n: int, what: str) -> None:
        self.quality[key] += int(n)
        self.last_problem = what
        self._problem_since_measure = True

    # -- control ----------------------------------------------------------------------
    def restart(self, after_ns: int = 0) -> None:
        """Start a new measurement set: forget the measured regimes and restart the current
        visit's collection (after an adjustment, say). ``after_ns``: only revolutions that
        start at or after this stamp count from now on (the node passes its ROS time: data
        stamped before it may still be queued, and belong to the rotor before the change)."""
        self.measured = {}
        # the newest flight condition received too: its revolution has started (a node
        # clock that lags the data must not let older revolutions in)
        newest_fc = int(self._fc_t[-1]) if self._fc_t.size else 0
        self._restart_ns = max(int(after_ns), newest_fc) if after_ns else 0
        if self.visit is not None:
            self._restart_visit(self.visit, count=False)

    def _restart_visit(self, v: _Visit, count: bool = True) -> None:
        if count and v.revs:
            self.quality["measurements_restarted"] += 1
        v.revs.clear()
        v.settle = self.settings.settle_revolutions
        v.done = v.regime is None

    def regime_of(self, mu: float, ct: float, rotor_speed: float = math.nan) -> Regime | None:
        """The schedule regime within the tolerances of ``(mu, C_T/sigma)`` and, when given
        (finite), of the rotor speed (rad/s) against :func:`nominal_rotor_speed_rad_s`
        (None: none)."""
        s = self.settings
        if math.isfinite(rotor_speed) and abs(rotor_speed / nominal_rotor_speed_rad_s() - 1.0) \
                > s.regime_tolerance_rotor_speed:
            return None
        best, dist = None, math.inf
        for r in s.regimes:
            dm, dc = abs(mu - r.advance_ratio), abs(ct - r.ct_sigma)
            if dm <= s.regime_tolerance_mu and dc <= s.regime_tolerance_ct_sigma:
                d = dm / s.regime_tolerance_mu + dc / s.regime_tolerance_ct_sigma
                if d < dist:
                    best, dist = r, d
        return best

    def _regime_over(self, t0: int, t1: int) -> Regime | None:
        """The regime of a revolution from its first to its last sample stamp (ns): that of
        every flight condition that applies to it (the newest stamped at or before ``t0``
        and any stamped up to ``t1``), None when they disagree, match no schedule regime
        or none was reported at or before its start."""
        i = int(np.searchsorted(self._fc_t, t0, side="right")) - 1
        if i < 0:
            self.unreported_revolutions += 1
            return None
        j = int(np.searchsorted(self._fc_t, t1, side="right"))
        regs = {self.regime_of(*map(float, self._fc[k])) for k in range(i, j)}
        return regs.pop() if len(regs) == 1 else None

    def _labelled(self, t1: int) -> bool:
        """Whether every flight condition of a revolution ending at ``t1`` (ns) is in: one
        stamped after it has arrived (the flight condition comes in stamp order on its
        topic, whatever its lag on the data)."""
        return bool(self._fc_t.size) and int(self._fc_t[-1]) > t1

    def _forget_flight_conditions(self, t1: int) -> None:
        """Drop the flight conditions no revolution after ``t1`` (ns) can need: all before
        the newest stamped at or before ``t1``."""
        i = int(np.searchsorted(self._fc_t, t1, side="right")) - 1
        if i > 0:
            self._fc_t, self._fc = self._fc_t[i:], self._fc[i:]

    # -- processing -------------------------------------------------------------------
    def process(self, final: bool = False) -> dict[str, RegimeMeasurement] | None:
        """Join and segment what arrived; returns a complete measurement set (regime name ->
        measurement, schedule order) when one completed in this call (``freeze``), else
        None."""
        st, az, vals, psi = self.joiner.join(self.tach.drain(), self._no_loads,
                                             self.hub.drain(), (True, False, True), final,
                                             with_psi=True)
        if st.size == 0 and not final and not self._waiting:
            return None
        p, v, offsets, _revs, t = self.segmenter.push(st, az, vals, final, psi=psi)
        for i in range(len(offsets) - 1):
            a, b = int(offsets[i]), int(offsets[i + 1])
            self._waiting.append((p[a:b], v[a:b], t[a:b], self.segmenter.missing))
            self._waiting_samples += b - a
        while self._waiting_samples > MAX_WAITING_SAMPLES:   # memory bound: oldest out
            _p, _v, st_d, missing_total = self._waiting.popleft()
            self._waiting_samples -= st_d.size
            self.revolutions += 1
            self.quality["missing_revolutions"] += missing_total - self._missing_seen
            self._missing_seen = missing_total
            self._dropped_since = True
            self._problem("unlabelled_revolutions_dropped", 1, "revolutions dropped waiting "
                          "for their flight condition (memory bound)")
        completed = None
        # a revolution is labelled by its flight conditions (the regime the aircraft
        # reported for its samples), never by when it arrived: it waits until a flight
        # condition stamped after its last sample is in (the flight condition travels on
        # its own topic and may lag or lead the data by any number of revolutions)
        while self._waiting and (final or self._labelled(int(self._waiting[0][2][-1]))):
            psi, vals, st_r, missing_total = self._waiting.popleft()
            self._waiting_samples -= st_r.size
            t0, t1 = int(st_r[0]), int(st_r[-1])
            done = self._revolution(psi, vals, st_r, missing_total, self._regime_over(t0, t1))
            self._forget_flight_conditions(t1)
            completed = done or completed
        return completed

    @property
    def problem_since_measure(self) -> bool:
        """Whether bad data were left out since the last measurement."""
        return self._problem_since_measure

    @property
    def waiting_revolutions(self) -> int:
        """Complete revolutions waiting for their flight condition."""
        return len(self._waiting)

    def _before_every_stream(self, values, stamps) -> bool:
        """Whether every non-finite row of a revolution is stamped before the later of the
        two streams' first samples (that stream had not begun: a partial start)."""
        if None in self._first_ns:
            return False
        v = np.asarray(values)
        bad = ~np.isfinite(v.reshape(v.shape[0], -1)).all(axis=1)
        return bool(np.all(np.asarray(stamps)[bad] < max(self._first_ns)))

    def _revolution(self, psi, values, stamps, missing_total,
                    reg: Regime | None) -> dict | None:
        self.revolutions += 1
        missing = missing_total - self._missing_seen
        self._missing_seen = missing_total
        dropped, self._dropped_since = self._dropped_since, False
        if int(stamps[0]) < self._restart_ns:         # data from before a restart
            return None
        v = self.visit
        if v is None or v.regime != reg:
            v = self.visit = _Visit(reg, self.settings.settle_revolutions, deque(), reg is None)
        bad = ""
        if dropped:
            bad = "revolutions before it dropped unlabelled"
        elif missing > 0:
            self.quality["missing_revolutions"] += missing
            bad = f"{missing} revolution(s) never arrived"
        elif not np.all(np.isfinite(values)):
            if self._before_every_stream(values, stamps):
                # the subscriptions did not start together (DDS discovers each topic on
                # its own): rows before a stream's first sample are a partial start
                self.leading_partial_revolutions += 1
                return None
            bad = "non-finite samples"
        elif max_azimuth_gap(np.sort(psi)) > MAX_GAP_RAD:
            self.quality["gap_revolutions"] += 1
            bad = "azimuth gap over 40 deg"
        if bad:
            self.quality["bad_revolutions"] += 1
            self.last_problem = f"revolution left out: {bad}"
            self._problem_since_measure = True
            if not v.done:
                self._restart_visit(v)
            return None
        if v.done:
            return None
        if v.settle > 0:
            v.settle -= 1
            return None
        n = self.settings.revolutions_per_regime
        v.revs.append((psi, values, stamps))
        while len(v.revs) > n:
            v.revs.popleft()
        if len(v.revs) < n:
            return None
        assert v.regime is not None
        self.measured[v.regime.name] = self._measure(v.regime, list(v.revs))
        self._problem_since_measure = False
        if not self.freeze:
            return None
        v.done = True
        if all(r.name in self.measured for r in self.settings.regimes):
            out = {r.name: self.measured[r.name] for r in self.settings.regimes}
            self.measured = {}
            self.sets_completed += 1
            return out
        return None

    def _measure(self, regime: Regime, revs: list) -> RegimeMeasurement:
        nb = self.settings.n_blades
        psi = np.concatenate([r[0] for r in revs])
        x = np.concatenate([r[1] for r in revs])
        vib, track, ll = regime_measurement(psi, x[:, 2 * nb:2 * nb + 3],
                                            x[:, 2 * nb + 3:2 * nb + 6], x[:, :nb].T,
                                            x[:, nb:2 * nb].T)
        return RegimeMeasurement(regime, vib, track, ll, len(revs), int(revs[0][2][0]),
                                 int(revs[-1][2][-1]))

    def measured_set(self) -> dict[str, RegimeMeasurement]:
        """The regimes measured so far (schedule order), e.g. at the end of a bag."""
        return {r.name: self.measured[r.name] for r in self.settings.regimes
                if r.name in self.measured}

    @property
    def state(self) -> str:
        """``waiting`` (no data), ``no_flight_condition``, ``outside_schedule``,
        ``settling``, ``measuring`` or ``measured`` (the current visit is done)."""
        v = self.visit
        if v is None:
            return "waiting" if self.flight is None and self.revolutions == 0 else \
                ("no_flight_condition" if self.flight is None else "waiting")
        if v.regime is None:
            return "no_flight_condition" if self.flight is None else "outside_schedule"
        if v.done:
            return "measured"
        return "settling" if v.settle > 0 else "measuring"

