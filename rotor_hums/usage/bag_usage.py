"""The usage of recorded flights, ROS-free: a bag's loads and flight conditions through a
:class:`~rotor_hums.usage.tracker.UsageTracker` (what ``rotor_usage`` reports).

:func:`usage_of_bag` reads a bag (``rotor_record`` output or the dataset) once, in bag-time
order: ``/rotor/blade_loads`` and ``/rotor/flight_condition`` decoded in batches as the
HUMS node takes them, fed to the same tracker the node runs, so a bag of a live flight
gives the live ``usage`` status's totals (the rainflow count is exact under any batching;
only the regime a batch of loads is booked to can shift by a batch). Also from the bag's
``/diagnostics``: the mission flown (the sim's ``mission`` status) and the last live
``usage`` status, when a ``hums_node`` was recorded with it.

For the plot, each joint keeps a decimated envelope (min and max per
:data:`ENVELOPE_SAMPLES` samples) and a histogram of the counted cycle ranges (a second
streaming counter; bins :data:`RANGE_BINS` up to twice the limit load): memory grows with
the flight's length over the decimation only.

:func:`fleet_rollup` sums flights; :func:`usage_record` is a ``UsageReport`` bag record.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rotor_sim import bag_io, wire
from rotor_sim.bags.types import USAGE_REPORT
from rotor_sim.codec.decode import decode_joint_states, decode_vector3_stampeds

from .fatigue import HOUR_S
from .rainflow_stream import StreamingRainflow
from .regimes import REGIME_NAMES
from .tracker import JOINT_QUANTITIES, UsageTracker, usage_from_status

__all__ = ["ENVELOPE_SAMPLES", "FlightUsage", "fleet_rollup", "usage_of_bag", "usage_record"]

#: messages decoded per batch (the HUMS node takes up to a few hundred per timer tick)
BATCH_MESSAGES = 256
#: samples per envelope point of the load-history plot (one revolution at 64/rev)
ENVELOPE_SAMPLES = 64
#: bins of the counted-cycle range histogram, from 0 to twice the limit load
RANGE_BINS = 40


@dataclass
class FlightUsage:
    """The usage of one recorded flight.

    ``summary``: :meth:`UsageTracker.summary`; ``live``: the last ``usage`` status in the
    bag read back (:func:`~rotor_hums.usage.tracker.usage_from_status`), None without one;
    ``envelope``: joint -> ``(t_s (P,), min (P,), max (P,))``, t from the first sample;
    ``ranges``: joint -> ``(bin edges (B + 1,), cycle counts (B,))``.
    """

    source: str
    mission: str
    summary: dict
    start_ns: int = 0
    end_ns: int = 0
    live: dict | None = None
    envelope: dict = field(default_factory=dict)
    ranges: dict = field(default_factory=dict)


class _History:
    """Envelope and counted-cycle histogram of every joint (for the plot)."""

    def __init__(self, tracker: UsageTracker):
        self.names = tracker.monitor.names
        limits = [ch.component.exceedance_limit for ch in tracker.monitor.channels]
        self.edges = [np.linspace(0.0, 2.0 * lim, RANGE_BINS + 1) for lim in limits]
        self.counts = [np.zeros(RANGE_BINS) for _ in limits]
        self.counters = [StreamingRainflow() for _ in limits]
        self.points: list = []          # (t_ns, min (J,), max (J,)) per envelope block
        self._carry = np.empty((0, len(self.names)))
        self._carry_t = np.empty(0, dtype=np.int64)

    def _book(self, j: int, cycles) -> None:
        rng, _, cnt = cycles
        if rng.size:
            h, _ = np.histogram(np.minimum(rng, self.edges[j][-1]), self.edges[j], weights=cnt)
            self.counts[j] += h

    def add(self, st: np.ndarray, x: np.ndarray) -> None:
        for j, c in enumerate(self.counters):
            self._book(j, c.update(x[:, j]))
        t = np.concatenate((self._carry_t, st))
        v = np.concatenate((self._carry, x))
        n = (t.size // ENVELOPE_SAMPLES) * ENVELOPE_SAMPLES
        if n:
            blocks = v[:n].reshape(-1, ENVELOPE_SAMPLES, v.shape[1])
            for tb, lo, hi in zip(t[:n:ENVELOPE_SAMPLES], blocks.min(axis=1),
                                  blocks.max(axis=1)):
                self.points.append((int(tb), lo, hi))
        self._carry_t, self._carry = t[n:], v[n:]

    def finish(self, t0_ns: int) -> tuple[dict, dict]:
        for j, c in enumerate(self.counters):
            self._book(j, c.residue_cycles())
        env: dict = {}
        if self.points:
            t = (np.array([p[0] for p in self.points]) - t0_ns) * 1e-9
            lo = np.array([p[1] for p in self.points])
            hi = np.array([p[2] for p in self.points])
            env = {n: (t, lo[:, j], hi[:, j]) for j, n in enumerate(self.names)}
        return env, {n: (self.edges[j], self.counts[j]) for j, n in enumerate(self.names)}


def _statuses(arrays):
    for arr in arrays:
        for s in arr.status:
            yield wire.task_of(s.name), [(kv.key, kv.value) for kv in s.values]


def usage_of_bag(path, history: bool = False, start_ns: int | None = None,
                 stop_ns: int | None = None) -> FlightUsage:
    """The usage of the flight recorded in the bag ``path`` (see the module docstring).

    Parameters
    ----------
    path : str or Path
        A rosbag2 bag (directory or file).
    history : bool
        Also keep the envelope and the cycle histogram of every joint (for the plot).
    start_ns, stop_ns : int, optional
        Only the messages of this bag-time window (ns; stop exclusive), e.g. the samples a
        live node counted (its flight time back from the bag's end).

    Raises
    ------
    rotor_sim.bag_io.BagError
        For a bag that cannot be read (one line, naming it).
    """
    tracker = UsageTracker()
    hist = _History(tracker) if history else None
    loads: list = []
    flight: list = []
    diag: list = []
    span = [0, 0]

    def flush():
        if loads:
            for st, names, eff, _ in decode_joint_states(loads, "effort"):
                tracker.add_loads(st, names, eff)
                if hist is not None and st.size:
                    idx = {n: i for i, n in enumerate(names)}
                    if all(n in idx for n in hist.names):
                        x = np.asarray(eff, dtype=float)[:, [idx[n] for n in hist.names]]
                        good = np.all(np.isfinite(x), axis=1)
                        hist.add(st[good], x[good])
                if st.size:
                    span[0] = int(st.min()) if not span[0] else min(span[0], int(st.min()))
                    span[1] = max(span[1], int(st.max()))
            loads.clear()
        if flight:
            st, xyz = decode_vector3_stampeds(flight)
            if st.size:
                tracker.add_flight_conditions(st, xyz[:, 0], xyz[:, 1], xyz[:, 2])
            flight.clear()

    with bag_io.BagReader(path) as r:
        for m in r.messages(raw=True, start_ns=start_ns, stop_ns=stop_ns):
            if m.topic == wire.BLADE_LOADS:
                loads.append(m.msg)
            elif m.topic == wire.FLIGHT_CONDITION:
                flight.append(m.msg)
                flush()                  # the regime first, then the loads that follow
            elif m.topic == wire.DIAGNOSTICS:
                assert isinstance(m.msg, bytes)          # read raw
                diag.append(bag_io.deserialize_cdr(m.msg, m.msgtype))
            if len(loads) >= BATCH_MESSAGES:
                flush()
        flush()
        source = str(r.path)
    mission, live = "", None
    for task, values in _statuses(diag):
        if task == wire.TASK_MISSION:
            mission = dict(values).get("mission", mission)
        elif task == wire.TASK_USAGE:
            live = usage_from_status(values)
    out = FlightUsage(source, mission, tracker.summary(), span[0], span[1], live)
    if hist is not None:
        out.envelope, out.ranges = hist.finish(span[0])
    return out


def fleet_rollup(flights) -> dict:
    """The usage of several flights summed: flight time, revolutions, time per regime,
    damage and exceedances per joint (added: Miner's rule is linear), damage per flight
    hour over the fleet's hours, the flights' count."""
    flights = list(flights)
    t = sum(f.summary["flight_time_s"] for f in flights)
    joints: dict = {}
    for f in flights:
        for name, j in f.summary["joints"].items():
            acc = joints.setdefault(name, {"damage": 0.0, "exceedances": 0})
            acc["damage"] += j["damage"]
            acc["exceedances"] += int(j["exceedances"])
    for acc in joints.values():
        acc["damage_per_hour"] = acc["damage"] / (t / HOUR_S) if t > 0 else math.nan
    return {
        "flights": len(flights), "flight_time_s": t, "flight_hours": t / HOUR_S,
        "revolutions": sum(f.summary["revolutions"] for f in flights),
        "time_s": {r: sum(f.summary["time_s"].get(r, 0.0) for f in flights)
                   for r in REGIME_NAMES},
        "damage_max": max((j["damage"] for j in joints.values()), default=0.0),
        "exceedances_total": sum(j["exceedances"] for j in joints.values()),
        "joints": joints,
    }


def usage_record(summary: dict, stamp_ns: int, source: str, mission: str = ""):
    """A ``sh60_rotor/msg/UsageReport`` (rosbags message) of a flight's ``summary``
    (:meth:`UsageTracker.summary`) or of a :func:`fleet_rollup`."""
    ts = bag_io.typestore()
    names = list(summary["joints"])
    header = bag_io.new_message("std_msgs/msg/Header", ts=ts,
                                stamp=bag_io.time_msg(int(stamp_ns), ts=ts), frame_id="")
    q = {k: [summary["joints"][n].get(k, math.nan) for n in names] for k in JOINT_QUANTITIES}
    return bag_io.new_message(
        USAGE_REPORT, ts=ts, header=header, source=source, mission=mission,
        regime=summary.get("regime", ""), flight_time_s=float(summary["flight_time_s"]),
        revolutions=int(summary["revolutions"]), regimes=list(REGIME_NAMES),
        regime_time_s=np.array([summary["time_s"].get(r, 0.0) for r in REGIME_NAMES]),
        regime_revolutions=np.array([summary.get("regime_revolutions", {}).get(r, 0)
                                     for r in REGIME_NAMES], dtype=np.uint32),
        joints=names, damage=np.array(q["damage"], dtype=float),
        damage_per_hour=np.array(q["damage_per_hour"], dtype=float),
        exceedances=np.array(q["exceedances"], dtype=np.uint32),
        flight_messages_skipped=int(summary.get("flight_messages_skipped", 0)),
        load_samples_skipped=int(summary.get("load_samples_skipped", 0)))
