"""Message and batch intake of the HUMS: every message checked, bad input counted and marked.

**Bad input is a data problem, never a fault.** Every message is checked on ingestion
(joint names against the expected ones, name/value lengths, a zero stamp, non-finite
values, a tach azimuth outside [0, 2 pi) or running backwards, an undecodable message);
what fails is counted (:data:`INPUT_PROBLEMS`) and the stamps it touches are marked bad,
so the revolutions holding a mark are never used (:mod:`rotor_hums.ingest.assembly`). An
undecodable message touches no stamp (none of it can be read): it is counted and lost, and
its revolution is judged by its coverage like one with a dropped message.
Accepted rows go into one preallocated buffer per stream: tach and tip state, loads, hub.
"""
from __future__ import annotations

import array
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rotor_sim.codec.decode import (
    decode_joint_states,
    decode_vector3_stampeds,
    decode_wrench_stampeds,
)
from rotor_sim.flight import ADVANCE_RATIO_RANGE, CT_SIGMA_RANGE

from ..channels import AZIMUTH_JOINT, LOAD_CHANNELS, TIP_CHANNELS, ChannelLayout
from ..hums_config import HumsConfig
from ..revolutions import TWO_PI, SampleBuffer, StreamJoiner

if TYPE_CHECKING:
    from ..usage.tracker import UsageTracker

#: bad-input counters of the data status (key -> what its message calls them)
INPUT_PROBLEMS = {
    "malformed_messages": "undecodable messages",
    "length_mismatch_messages": "messages whose name and value arrays differ in length",
    "missing_joint_messages": "messages missing expected joints",
    "unknown_joint_messages": "messages with unknown joint names",
    "invalid_stamp_messages": "messages with a zero stamp",
    "nonfinite_values": "non-finite values",
    "tach_invalid_samples": "tach azimuths outside [0, 2 pi)",
    "tach_backwards_samples": "tach samples running backwards",
    "flight_condition_invalid": "flight conditions outside the envelope or not finite",
}


@dataclass
class _JointMap:
    """How one JointState name list maps onto a stream's rows."""

    take: np.ndarray          # index into the message array (len(names) = missing -> NaN)
    az_index: int             # index of the azimuth joint (-1: none)
    missing: int              # expected joints absent
    unknown: int              # joints that are not HUMS channels


class MessageIntake:
    """The intake of :class:`~rotor_hums.core.HumsCore` (the module docstring): messages
    checked into the stream buffers, the flight condition, the bad-input counts and marks."""

    config: HumsConfig
    layout: ChannelLayout
    joiner: StreamJoiner                  # the assembly's: whether the data is under way
    usage: UsageTracker                   # the core's: fed the accepted loads and conditions

    def _init_intake(self, config: HumsConfig) -> None:
        L = self.layout
        self.tip_cols = np.concatenate([L.columns(c) for c in TIP_CHANNELS])
        self.load_cols = np.concatenate([L.columns(c) for c in LOAD_CHANNELS])
        self.hub_cols = L.hub_columns
        self._stream_cols = (self.tip_cols, self.load_cols, self.hub_cols)
        self._tip_joint_names = [L.names[c] for c in self.tip_cols]
        self._load_joint_names = [L.names[c] for c in self.load_cols]
        cap = config.buffer_capacity
        self.tach = SampleBuffer(2 + self.tip_cols.size, cap)
        self.loads = SampleBuffer(self.load_cols.size, cap)
        self.hub = SampleBuffer(self.hub_cols.size, cap)
        #: the flight condition the HUMS believes (advance ratio, C_T/sigma): from the
        #: flight-condition topic once it arrives, else the node's parameters
        self.flight = (float(config.advance_ratio),
                       float(config.thrust_coefficient_over_solidity))
        self.flight_source = "parameters"
        self.flight_stamp_ns = 0
        self._maps: dict = {}                 # stream -> (names, _JointMap)
        self.quality = dict.fromkeys(INPUT_PROBLEMS, 0)
        self._bad_pts: list = []              # arrays of bad stamps (ns)
        self._bad_iv: list = []               # (lo_ns, hi_ns) bad stamp intervals
        self._ingest_front_ns = 0             # newest stamp of the latest accepted rows
        self._stream_front: dict = {}         # stream -> newest accepted stamp
        self._call_fronts: dict | None = None  # the same at the start of this batch

    # -- flight condition ---------------------------------------------------------------
    def add_flight_condition(self, stamp_ns: int, advance_ratio: float, ct_sigma: float,
                             omega_rad_s: float = math.nan) -> None:
        """One flight-condition message (``/rotor/flight_condition``)."""
        self.add_flight_conditions([stamp_ns], [advance_ratio], [ct_sigma], [omega_rad_s])

    def add_flight_conditions(self, stamps_ns, advance_ratio, ct_sigma,
                              omega_rad_s=None) -> None:
        """Flight-condition messages: ``stamps_ns (M,)``, ``advance_ratio (M,)``,
        ``ct_sigma (M,)``, ``omega_rad_s (M,)`` the rotor speed (the message's z; None:
        not known, the usage's regime time then skips them). Values outside the envelope
        (:mod:`rotor_sim.flight`) or not finite are counted as a data problem and ignored;
        the newest valid one is used. The valid ones go on to the usage
        (:class:`rotor_hums.usage.tracker.UsageTracker`, one per revolution)."""
        mu = np.asarray(advance_ratio, dtype=float).ravel()
        ct = np.asarray(ct_sigma, dtype=float).ravel()
        st = np.asarray(stamps_ns, dtype=np.int64).ravel()
        if not mu.size:
            return
        ok = (np.isfinite(mu) & np.isfinite(ct)
              & (mu >= ADVANCE_RATIO_RANGE[0]) & (mu <= ADVANCE_RATIO_RANGE[1])
              & (ct >= CT_SIGMA_RANGE[0]) & (ct <= CT_SIGMA_RANGE[1]))
        if not ok.all():
            self._count("flight_condition_invalid", int((~ok).sum()))
        if ok.any():
            w = (np.full(mu.size, np.nan) if omega_rad_s is None
                 else np.asarray(omega_rad_s, dtype=float).ravel())
            self.usage.add_flight_conditions(st[ok], mu[ok], ct[ok], w[ok])
            i = int(np.flatnonzero(ok)[-1])
            self.flight = (float(mu[i]), float(ct[i]))
            self.flight_source = "topic"
            self.flight_stamp_ns = int(st[i]) if st.size > i else 0

    # -- ingestion checks ---------------------------------------------------------------
    def _joint_map(self, stream: str, names, wanted, with_azimuth) -> _JointMap:
        cached = self._maps.get(stream)
        if cached is not None and cached[0] == names:
            return cached[1]
        names = list(names)
        idx = {n: i for i, n in enumerate(names)}
        miss = len(names)                      # index of the NaN appended to the data
        take = [idx.get(n, miss) for n in wanted]
        az = idx.get(AZIMUTH_JOINT, -1)
        if with_azimuth:
            take = [az if az >= 0 else miss] + take
        known = set(wanted) | ({AZIMUTH_JOINT} if with_azimuth else set())
        jm = _JointMap(np.array(take, dtype=np.intp), az if with_azimuth else -1,
                       sum(1 for n in known if n not in idx),
                       sum(1 for n in names if n not in known))
        self._maps[stream] = (names, jm)
        return jm

    def _mark_bad(self, stamps) -> None:
        st = np.asarray(stamps, dtype=np.int64).ravel()
        if st.size:
            self._bad_pts.append(st)

    def _mark_bad_now(self, lo_ns: int | None = None) -> None:
        """A bad message without a usable stamp: mark from ``lo_ns`` (default: the newest
        accepted stamp) up to whatever arrives next in the same batch."""
        lo = self._ingest_front_ns if lo_ns is None else lo_ns
        self._bad_iv.append([int(lo), None])              # closed by _close_bad_now

    def _close_bad_now(self) -> None:
        for iv in self._bad_iv:
            if iv[1] is None:
                iv[1] = max(int(self._ingest_front_ns), iv[0])

    def _count(self, key: str, n: int = 1) -> None:
        self.quality[key] += int(n)

    def _flag_joints(self, stamps, jm: _JointMap) -> None:
        """Count messages with unknown joint names; count and mark those missing one."""
        if jm.unknown:
            self._count("unknown_joint_messages", stamps.size)
        if jm.missing:
            self._count("missing_joint_messages", stamps.size)
            self._mark_bad(stamps)

    def _flag_nonfinite(self, stamps, values) -> None:
        """Count the non-finite values of ``values (n, k)``; mark their instants."""
        nonfinite = ~np.isfinite(values)
        if nonfinite.any():
            self._count("nonfinite_values", int(nonfinite.sum()))
            self._mark_bad(stamps[nonfinite.any(axis=1)])

    def _check_stamps(self, stream: str, stamps):
        """Valid-stamp mask. A zero (or negative) stamp is an unset one once the stream, or
        the data as a whole, is under way (the sim's first sample is stamped 0 in sim
        time); those are counted and marked."""
        st = np.asarray(stamps, dtype=np.int64).ravel()
        ok = st > 0
        if not ok.all():
            fronts = self._stream_front if self._call_fronts is None else self._call_fronts
            under_way = (fronts.get(stream, 0) > 0
                         or max(fronts.values(), default=0) > self.joiner.restart_after_ns)
            if under_way:
                self._count("invalid_stamp_messages", int((~ok).sum()))
                self._mark_bad_now()
            else:
                ok[:] = True
        if ok.any():
            self._stream_front[stream] = max(self._stream_front.get(stream, 0),
                                             int(st[ok].max()))
        return st, ok

    def _ingest_tip(self, stamps, names, position, velocity) -> None:
        st, ok = self._check_stamps("tip", stamps)
        pos = np.asarray(position, dtype=float)
        if pos.ndim != 2:
            pos = pos.reshape(st.size, -1)
        n_names = len(names)
        vel = None if velocity is None else np.asarray(velocity, dtype=float)
        if vel is not None and vel.ndim != 2:
            vel = vel.reshape(st.size, -1)
        if pos.shape[1] != n_names:
            self._count("length_mismatch_messages", int(ok.sum()))
            self._mark_bad(st[ok])
            return
        if vel is not None and vel.shape[1] not in (0, n_names):
            self._count("length_mismatch_messages", int(ok.sum()))   # speed unknown: the
            vel = None                                               # azimuth still counts
        st, pos = st[ok], pos[ok]
        vel = None if vel is None else vel[ok]
        if st.size == 0:
            return
        jm = self._joint_map("tip", names, self._tip_joint_names, True)
        self._flag_joints(st, jm)
        n = st.size
        p = np.concatenate((pos, np.full((n, 1), np.nan)), axis=1)
        vals = p[:, jm.take]
        rows = np.empty((n, 2 + self.tip_cols.size))
        psi = vals[:, 0]
        bad_az = ~(np.isfinite(psi) & (psi >= 0.0) & (psi <= TWO_PI))
        if jm.az_index >= 0 and bad_az.any():
            self._count("tach_invalid_samples", int(bad_az.sum()))
            self._mark_bad(st[bad_az])
        rows[:, 0] = np.where(bad_az, np.nan, np.mod(psi, TWO_PI))
        j = jm.az_index
        rows[:, 1] = vel[:, j] if vel is not None and 0 <= j < vel.shape[1] else np.nan
        rows[:, 2:] = vals[:, 1:]
        self._flag_nonfinite(st, vals[:, 1:][:, jm.take[1:] < n_names])
        self._ingest_front_ns = int(st.max())
        self.tach.extend(st, rows)

    def _ingest_loads(self, stamps, names, effort) -> None:
        st, ok = self._check_stamps("loads", stamps)
        eff = np.asarray(effort, dtype=float)
        if eff.ndim != 2:
            eff = eff.reshape(st.size, -1)
        if eff.shape[1] != len(names):
            self._count("length_mismatch_messages", int(ok.sum()))
            self._mark_bad(st[ok])
            return
        st, eff = st[ok], eff[ok]
        if st.size == 0:
            return
        jm = self._joint_map("loads", names, self._load_joint_names, False)
        self._flag_joints(st, jm)
        e = np.concatenate((eff, np.full((st.size, 1), np.nan)), axis=1)[:, jm.take]
        self._flag_nonfinite(st, e[:, jm.take < len(names)])
        self._ingest_front_ns = int(st.max())
        self.loads.extend(st, e)
        self.usage.add_loads(st, self._load_joint_names, e)

    def _ingest_hub(self, stamps, values) -> None:
        st, ok = self._check_stamps("hub", stamps)
        v = np.asarray(values, dtype=float)
        if v.ndim != 2:                        # (a batch of none is already (0, 6))
            v = v.reshape(st.size, -1)
        st, v = st[ok], v[ok]
        if st.size == 0:
            return
        self._flag_nonfinite(st, v)
        self._ingest_front_ns = int(st.max())
        self.hub.extend(st, v)

    @staticmethod
    def _as_array(x):
        if isinstance(x, array.array):
            return np.frombuffer(x, dtype=float) if x.typecode == "d" else np.asarray(x, float)
        return np.asarray(x, dtype=float)

    # -- ingestion (message callbacks: minimal work) ------------------------------------
    def add_tip_state(self, stamp_ns: int, names, position, velocity=()) -> None:
        """A ``/rotor/blade_tip_state`` JointState: tach azimuth and tip channels."""
        v = self._as_array(velocity)
        self._ingest_tip([stamp_ns], names, self._as_array(position)[None, :],
                         v[None, :] if v.size else None)
        self._close_bad_now()

    def add_loads(self, stamp_ns: int, names, effort) -> None:
        """A ``/rotor/blade_loads`` JointState (efforts)."""
        self._ingest_loads([stamp_ns], names, self._as_array(effort)[None, :])
        self._close_bad_now()

    def add_hub(self, stamp_ns: int, fx, fy, fz, mx, my, mz) -> None:
        """A ``/rotor/hub_wrench`` WrenchStamped (N, N m)."""
        self._ingest_hub([stamp_ns], np.array([[fx, fy, fz, mx, my, mz]], dtype=float))
        self._close_bad_now()

    # -- batch ingestion (raw subscriptions decoded by rotor_sim.codec.decode) --------------------
    def add_tip_states(self, stamp_ns, names, position, velocity=None) -> None:
        """Many ``/rotor/blade_tip_state`` messages with the same ``names``:
        ``stamp_ns (n,)``, ``position (n, m)``, ``velocity (n, m)`` or None."""
        self._ingest_tip(stamp_ns, list(names), position, velocity)
        self._close_bad_now()

    def add_loads_batch(self, stamp_ns, names, effort) -> None:
        """Many ``/rotor/blade_loads`` messages with the same ``names``."""
        self._ingest_loads(stamp_ns, list(names), effort)
        self._close_bad_now()

    def add_hub_batch(self, stamp_ns, values) -> None:
        """Many ``/rotor/hub_wrench`` messages: ``values (n, 6)`` fx, fy, fz, mx, my, mz."""
        self._ingest_hub(stamp_ns, values)
        self._close_bad_now()

    def add_serialized(self, tip=(), loads=(), hub=(), flight=()) -> None:
        """Serialised (CDR) messages of the three data topics and of the flight-condition
        topic (``geometry_msgs/Vector3Stamped``), as raw subscriptions deliver. Never
        raises on bad bytes: undecodable messages are counted and lost."""
        self._call_fronts = dict(self._stream_front)
        problems: dict = {}
        if tip:
            for st, names, pos, vel in decode_joint_states(tip, "position", problems):
                self._ingest_tip(st, names, pos, vel)
        if loads:
            for st, names, eff, _ in decode_joint_states(loads, "effort", problems):
                self._ingest_loads(st, names, eff)
        if hub:
            self._ingest_hub(*decode_wrench_stampeds(hub, problems))
        if flight:
            st, xyz = decode_vector3_stampeds(flight, problems)
            if st.size:
                self.add_flight_conditions(st, xyz[:, 0], xyz[:, 1], xyz[:, 2])
        # An undecodable message is a lost one: the decoder takes a message whole or not at
        # all, so none of its bytes reach a revolution, and its stamp is unknown. It is
        # counted (the data status names it) and the revolution it belonged to is judged
        # by its coverage, as for a dropped message. Marking the batch's time span instead
        # left every revolution unused at 5 % garbage on one stream (each batch of a few
        # revolutions held one).
        bad = problems.get("malformed", 0)
        if bad:
            self._count("malformed_messages", bad)
        self._close_bad_now()
        self._call_fronts = None

    def count_malformed(self, n: int = 1) -> None:
        """Messages the caller could not decode at all: counted, and lost like a dropped
        message (see :meth:`add_serialized`)."""
        self._count("malformed_messages", n)
