"""rclpy side of the bag tools: recorder and replayer nodes, and the dataset capture.

* :class:`BagRecorder` -- subscribes (raw, no deserialisation) to the sim topics and
  writes every message it receives to a bag with :class:`rotor_sim.bag_io.BagWriter`
  (bag time = the message's ``header.stamp``), storing the publishers' offered QoS.
* :class:`BagReplayer` -- publishes a bag's messages (raw CDR, byte-identical) on their
  topics with the original timing, ``rate`` times faster, optionally looped, and
  ``/clock`` so ``use_sim_time`` nodes follow the bag's time.
* :func:`capture_scenario` -- runs :class:`rotor_sim.ros.rotor_sim_node.RotorSimNode`'s own
  publishing loop in simulated time with capturing publishers (no DDS transport) to
  generate one reference-dataset bag deterministically.

The CLI tools (``rotor_record``, ``rotor_replay``, ``rotor_make_dataset``) import this
module inside their ``main``.
"""
from __future__ import annotations

import collections
import importlib
import re
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import serialize_message

from .. import bag_io
from ..bag_io import BagError
from .runtime import private_domain_id

# ------------------------------------------------------------------------------ types, QoS


def message_class(msgtype: str):
    """``'geometry_msgs/msg/WrenchStamped'`` -> the rclpy message class (BagError if the
    type has no Python type support here, e.g. the package's record types)."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError):
        raise BagError(f"no rclpy type support for {msgtype}") from None


def _nanos(d) -> int:
    return int(getattr(d, "nanoseconds", 0))


def rosbags_qos(profile):
    """rclpy QoSProfile -> rosbags Qos (the enum values coincide)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def t(d):
        s, ns = divmod(_nanos(d), 1_000_000_000)
        return QosTime(int(s), int(ns))

    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               t(profile.deadline), t(profile.lifespan), QosLiveliness(int(profile.liveliness)),
               t(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def rclpy_qos(q, depth: int | None = None) -> QoSProfile:
    """rosbags Qos -> rclpy QoSProfile (durations left at the default). A profile recorded
    from discovery has history 'unknown' and depth 0: keep-last 1000 then."""
    hist = HistoryPolicy(q.history.value) if q.history.value in (1, 2) else HistoryPolicy.KEEP_LAST
    rel = (ReliabilityPolicy(q.reliability.value) if q.reliability.value in (1, 2)
           else ReliabilityPolicy.RELIABLE)
    dur = (DurabilityPolicy(q.durability.value) if q.durability.value in (1, 2)
           else DurabilityPolicy.VOLATILE)
    if depth is None:                 # discovery does not convey the depth: be generous
        depth = q.depth if q.history.value in (1, 2) and q.depth > 0 else 1000
    return QoSProfile(history=hist, depth=max(int(depth), 1), reliability=rel, durability=dur)


def subscription_qos(publishers, depth: int = 1000) -> QoSProfile:
    """A subscription QoS that matches every publisher found (rosbag2's adaptation):
    best effort if any publisher is best effort, transient-local only if all are."""
    rel, dur = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    if publishers:
        profiles = [p.qos_profile for p in publishers]
        if any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in profiles):
            rel = ReliabilityPolicy.BEST_EFFORT
        if all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles):
            dur = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel,
                      durability=dur, liveliness=LivelinessPolicy.AUTOMATIC)


# ------------------------------------------------------------------------------ recorder
class BagRecorder:
    """Records ``topics`` ({topic: msgtype}) into a new bag at ``path``.

    Subscriptions are raw (the CDR bytes are written as received) with a QoS matching the
    publishers discovered within ``discovery_s`` (default reliable, the sim's). The
    connection of a topic is added at its first message, with the offered QoS of the
    publishers then known (the sim's profile when none is visible). ``stop_after_bag_s``:
    messages stamped at or after the first stamp + that are not recorded (a duration in
    bag time); :attr:`done` turns true when one arrives. The writer is flushed every
    ``flush_s`` of wall time (a timer, and on a message when the timer is late): the open
    MCAP chunk goes to the file, so a recorder killed with SIGKILL loses at most about
    ``flush_s`` of messages once the bag is rebuilt with :func:`rotor_sim.bag_io.reindex`.
    ``stop_event`` (anything with ``is_set()``) ends the discovery wait early. Call
    :meth:`close` (idempotent) to finish the bag.
    """

    def __init__(self, path, topics: dict | None = None, *, context=None,
                 storage: str = "mcap", compression: str | None = None,
                 node_name: str = "rotor_record", discovery_s: float = 0.0,
                 depth: int = 1000, stop_after_bag_s: float | None = None,
                 flush_s: float = 1.0, executor=None, stop_event=None):
        self.topics = dict(topics or bag_io.RECORD_TOPICS)
        self.writer = bag_io.BagWriter(path, storage=storage, compression=compression,
                                       custom_data={"recorded_by": "rotor_record"})
        self.node = Node(node_name, context=context)
        self.received = {t: 0 for t in self.topics}
        self.ignored = {t: 0 for t in self.topics}
        self.first_ns = None
        self.last_ns = None
        self.stop_after_ns = None if stop_after_bag_s is None else int(stop_after_bag_s * 1e9)
        self.done = False
        self.error: str | None = None
        self._lock = threading.Lock()
        self._closed = False
        classes = {t: message_class(m) for t, m in self.topics.items()}
        if discovery_s > 0:
            t_end = time.monotonic() + discovery_s
            while time.monotonic() < t_end and not all(
                    self.node.get_publishers_info_by_topic(t) for t in self.topics):
                if stop_event is not None and stop_event.is_set():
                    break
                time.sleep(0.05)
        self.writer.open()
        self.subscriptions = {}
        for t in self.topics:
            q = subscription_qos(self.node.get_publishers_info_by_topic(t), depth)
            self.subscriptions[t] = self.node.create_subscription(
                classes[t], t, self._callback(t), q, raw=True)
        self._next_flush = time.monotonic() + flush_s
        self._flush_s = flush_s
        self.flushes = 0
        self.flush_timer = self.node.create_timer(flush_s, self.flush) if flush_s > 0 else None
        if executor is not None:
            executor.add_node(self.node)

    def _offered(self, topic):
        try:
            pubs = self.node.get_publishers_info_by_topic(topic)
        except Exception:  # noqa: BLE001 - graph queries during shutdown
            pubs = []
        if pubs:
            return [rosbags_qos(p.qos_profile) for p in pubs]
        return bag_io.sim_offered_qos().get(topic, [bag_io.qos()])

    def _callback(self, topic):
        msgtype = self.topics[topic]

        def cb(data):
            with self._lock:
                if self._closed:
                    self.ignored[topic] += 1
                    return
                t_ns = bag_io.cdr_stamp_ns(data) if len(data) >= 12 else None
                if t_ns is None or t_ns <= 0:
                    t_ns = self.node.get_clock().now().nanoseconds
                if self.first_ns is None:
                    self.first_ns = t_ns
                if self.stop_after_ns is not None and t_ns >= self.first_ns + self.stop_after_ns:
                    self.ignored[topic] += 1
                    self.done = True
                    return
                self.received[topic] += 1
                try:
                    if topic not in self.writer.topics:
                        self.writer.add_topic(topic, msgtype, self._offered(topic))
                    self.writer.write(topic, data, t_ns)
                except Exception as e:  # noqa: BLE001 - keep recording other topics
                    self.error = f"{topic}: {e}"
                    return
                self.last_ns = t_ns if self.last_ns is None else max(self.last_ns, t_ns)
                if self._flush_s > 0 and time.monotonic() >= self._next_flush + 0.5 * self._flush_s:
                    self._flush_locked()          # the timer is late (a busy executor)
        return cb

    def _flush_locked(self):
        self._next_flush = time.monotonic() + self._flush_s
        try:
            self.writer.flush()
            self.flushes += 1
        except Exception as e:  # noqa: BLE001 - report it, keep recording
            self.error = f"flush: {e}"

    def flush(self):
        """Write what was recorded so far to the file (see :meth:`BagWriter.flush`)."""
        with self._lock:
            if not self._closed:
                self._flush_locked()

    @property
    def written(self) -> dict:
        return {t: self.writer.counts.get(t, 0) for t in self.topics}

    def close(self):
        """Finish the bag (index, summary, metadata.yaml); later messages are ignored."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self.writer.close()

    def destroy(self):
        self.close()
        self.node.destroy_node()

    def summary_lines(self) -> list:
        w = self.written
        span = ((self.last_ns - self.first_ns) * 1e-9
                if self.first_ns is not None and self.last_ns is not None else 0.0)
        lines = [f"{self.writer.path} ({self.writer.storage}, compression "
                 f"{self.writer.compression}): {sum(w.values())} messages, {span:.3f} s of "
                 "bag time",
                 f"  {'topic':<26} {'type':<36} {'received':>9} {'written':>9}"]
        for t, m in self.topics.items():
            lines.append(f"  {t:<26} {m:<36} {self.received[t]:>9} {w[t]:>9}")
        ign = sum(self.ignored.values())
        if ign:
            lines.append(f"  ({ign} message(s) after the end of the recording not recorded)")
        return lines


# ------------------------------------------------------------------------------ replayer
@dataclass
class ReplayStats:
    """Timing of a replay. ``achieved_rate`` = bag time span / wall time span between the
    first and last publication (of each loop, summed); ``lateness``: wall time a message
    went out after it was due (ms; not defined flat out)."""

    requested_rate: float
    achieved_rate: float = float("nan")
    messages: int = 0
    per_topic: dict = field(default_factory=dict)
    clock_messages: int = 0
    loops: int = 0
    bag_span_s: float = 0.0
    wall_span_s: float = 0.0
    lateness_mean_ms: float = float("nan")
    lateness_p95_ms: float = float("nan")
    lateness_max_ms: float = float("nan")
    skipped_topics: dict = field(default_factory=dict)   # topic -> reason
    interrupted: bool = False

    @property
    def rate_error(self) -> float:
        """Relative error of the achieved rate (``nan`` flat out)."""
        if not self.requested_rate or self.requested_rate <= 0:
            return float("nan")
        return self.achieved_rate / self.requested_rate - 1.0

    def line(self) -> str:
        req = "max" if not self.requested_rate else f"{self.requested_rate:g}x"
        return (f"{self.messages} messages ({self.clock_messages} /clock) in "
                f"{self.wall_span_s:.3f} s wall for {self.bag_span_s:.3f} s of bag time x "
                f"{max(self.loops, 1)} loop(s): rate requested {req}, achieved "
                f"{self.achieved_rate:.4f}x"
                + ("" if not self.requested_rate else
                   f" ({self.rate_error * 100:+.3f} %); lateness mean "
                   f"{self.lateness_mean_ms:.3f} ms, p95 {self.lateness_p95_ms:.3f} ms, "
                   f"max {self.lateness_max_ms:.3f} ms"))


class BagReplayer:
    """Publishes a bag's messages with their original timing (``rate`` x faster; 0 = as
    fast as possible), optionally looped, and ``/clock``.

    ``clock``: ``auto`` (default) republishes the bag's own ``/clock`` messages when it has
    that topic, else synthesises ``/clock`` from the bag time at ``clock_hz``;
    ``generate`` always synthesises (the recorded ``/clock`` is then not replayed);
    ``off`` publishes no ``/clock``. Each topic's publisher uses the first offered QoS
    stored in the bag (reliable keep-last 10 when none is stored, as ``ros2 bag play``).
    Topics without rclpy type support here (the package's record types) are skipped and
    listed in :attr:`ReplayStats.skipped_topics`. A loop restarts the bag time (as
    ``ros2 bag play --loop``).
    """

    def __init__(self, path, *, context=None, rate: float = 1.0, loop: bool = False,
                 topics=None, clock: str = "auto", clock_hz: float = 100.0,
                 node_name: str = "rotor_replay"):
        if not (rate >= 0 and np.isfinite(rate)):
            raise BagError(f"--rate must be a finite number >= 0, got {rate}")
        if clock not in ("auto", "generate", "off"):
            raise BagError(f"clock must be auto, generate or off, got {clock!r}")
        if not clock_hz > 0:
            raise BagError(f"clock rate must be > 0 Hz, got {clock_hz}")
        self.path = path
        self.rate = float(rate)
        self.loop = loop
        self.clock_hz = float(clock_hz)
        with bag_io.BagReader(path) as r:             # validates the bag (BagError)
            self.info = r.info
        wanted = set(self.info.topics) if topics is None else set(topics)
        unknown = wanted - set(self.info.topics)
        if unknown:
            raise BagError(f"topic(s) {', '.join(sorted(unknown))} not in {self.info.path}; "
                           f"it has {', '.join(sorted(self.info.topics))}")
        has_clock = bag_io.CLOCK in self.info.topics
        self.generate_clock = clock == "generate" or (clock == "auto" and not has_clock)
        if clock == "auto" and has_clock:
            wanted.add(bag_io.CLOCK)           # whatever the topic selection
        else:
            wanted.discard(bag_io.CLOCK)
        self.node = Node(node_name, context=context)
        self.publishers = {}
        self.skipped = {}
        for t in sorted(wanted):
            ts = self.info.topics[t]
            try:
                cls = message_class(ts.msgtype)
            except BagError as e:
                self.skipped[t] = str(e)
                continue
            q = rclpy_qos(ts.offered_qos[0]) if ts.offered_qos else QoSProfile(depth=10)
            self.publishers[t] = self.node.create_publisher(cls, t, q)
        self.clock_pub = None
        if self.generate_clock:
            from rosgraph_msgs.msg import Clock
            self.clock_pub = self.node.create_publisher(Clock, bag_io.CLOCK, 10)
        if not self.publishers:
            raise BagError(f"{self.info.path}: nothing to replay (no topic with rclpy type "
                           "support selected)")

    def wait_for_subscribers(self, timeout: float = 5.0, topics=None, stop_event=None) -> bool:
        """Wait until each publisher (of ``topics``, default all) has a subscriber (or
        ``stop_event`` is set)."""
        pubs = [p for t, p in self.publishers.items() if topics is None or t in topics]
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            if stop_event is not None and stop_event.is_set():
                break
            time.sleep(0.02)
        return all(p.get_subscription_count() > 0 for p in pubs)

    def _stream(self):
        """(t_ns, topic, bytes | None) in bag-time order; None = a synthesised /clock tick."""
        it = bag_io.read_bag(self.path, list(self.publishers), raw=True)
        if not self.generate_clock:
            for m in it:
                yield m.t_ns, m.topic, m.msg
            return
        step = int(round(1e9 / self.clock_hz))
        tick = None
        for m in it:
            if tick is None:
                tick = m.t_ns
            while tick <= m.t_ns:
                yield tick, bag_io.CLOCK, None
                tick += step
            yield m.t_ns, m.topic, m.msg

    def run(self, stop_event: threading.Event | None = None, max_loops: int | None = None,
            spin_sleep_s: float = 0.0003) -> ReplayStats:
        """Replay (blocking) until the bag ends (``loop``: ``max_loops`` times or until
        ``stop_event``); returns the timing statistics."""
        from rosgraph_msgs.msg import Clock

        stats = ReplayStats(self.rate, skipped_topics=dict(self.skipped))
        clock = Clock()
        late = collections.deque(maxlen=200_000)   # recent lateness samples (percentiles)
        late_sum, late_max, late_n = 0.0, 0.0, 0
        bag_total = 0            # ns of bag time covered, summed over loops
        wall_total = 0.0         # s of wall time between each loop's first and last message
        loops = 0
        pubs = self.publishers
        cpub = self.clock_pub.publish if self.clock_pub else None
        inv = 1.0 / self.rate if self.rate > 0 else 0.0
        stop = stop_event or threading.Event()
        counts = {t: 0 for t in pubs}
        t_origin = None          # (bag ns, wall s) the schedule refers to
        while not stop.is_set():
            loop_first = loop_last = None
            wall_first = wall_last = None
            for t_ns, topic, data in self._stream():
                if stop.is_set():
                    break
                if t_origin is None or loop_first is None:
                    t_origin = (t_ns, time.perf_counter())
                    loop_first = t_ns
                due = t_origin[1] + (t_ns - t_origin[0]) * 1e-9 * inv
                if inv:
                    while True:
                        d = due - time.perf_counter()
                        if d <= 0:
                            break
                        if d > spin_sleep_s:     # time.sleep is finer than Event.wait
                            time.sleep(min(d - spin_sleep_s, 0.05))
                            if stop.is_set():
                                break
                        # else: spin the last fraction of a millisecond
                    if stop.is_set():
                        break
                if data is None:
                    clock.clock.sec, clock.clock.nanosec = divmod(t_ns, 1_000_000_000)
                    cpub(clock)
                    stats.clock_messages += 1
                else:
                    pubs[topic].publish(data)
                    counts[topic] += 1
                    if topic == bag_io.CLOCK:
                        stats.clock_messages += 1
                now = time.perf_counter()
                lt = now - due
                late.append(lt)
                late_sum += lt
                late_n += 1
                late_max = max(late_max, lt)
                if wall_first is None:
                    wall_first = now
                wall_last = now
                loop_last = t_ns
            if loop_first is not None and loop_last is not None:
                bag_total += loop_last - loop_first
                wall_total += wall_last - wall_first
                loops += 1
            if stop.is_set():
                stats.interrupted = True
                break
            if not self.loop or (max_loops is not None and loops >= max_loops):
                break
            t_origin = None
        stats.loops = loops
        stats.per_topic = counts
        stats.messages = sum(counts.values()) + (stats.clock_messages if self.clock_pub else 0)
        stats.bag_span_s = bag_total * 1e-9
        stats.wall_span_s = wall_total
        if wall_total > 0:
            stats.achieved_rate = stats.bag_span_s / wall_total
        if late and inv:                  # flat out nothing is "due": no lateness
            stats.lateness_mean_ms = late_sum / late_n * 1e3
            stats.lateness_p95_ms = float(np.percentile(np.asarray(late), 95)) * 1e3
            stats.lateness_max_ms = late_max * 1e3
        return stats

    def wait_acked(self, timeout_s: float = 5.0):
        """Wait until reliable subscribers acknowledged everything published."""
        for p in list(self.publishers.values()) + ([self.clock_pub] if self.clock_pub else []):
            try:
                p.wait_for_all_acked(Duration(seconds=timeout_s))
            except Exception:  # noqa: BLE001
                pass

    def destroy(self):
        self.node.destroy_node()


def measure_replay_timing(path, rate: float = 1.0, *, max_bag_s: float | None = None,
                          domain_id: int | None = None) -> ReplayStats:
    """Replay timing accuracy for the benchmark: replays ``path`` once at ``rate`` on a
    private context (no subscribers needed) and returns :class:`ReplayStats`
    (achieved vs requested rate, lateness). ``max_bag_s`` limits the bag time replayed."""
    ctx = rclpy.Context()
    dom = domain_id if domain_id is not None else private_domain_id()
    rclpy.init(context=ctx, args=[], domain_id=dom)
    try:
        rep = BagReplayer(path, context=ctx, rate=rate)
        if max_bag_s is not None:
            orig = rep._stream

            def limited():
                t0 = None
                for item in orig():
                    t0 = item[0] if t0 is None else t0
                    if item[0] - t0 > max_bag_s * 1e9:
                        return
                    yield item
            rep._stream = limited
        try:
            return rep.run()
        finally:
            rep.destroy()
    finally:
        rclpy.try_shutdown(context=ctx)


# ------------------------------------------------------------------------------ dataset capture
#: wall-clock measurements in the sim's statuses, recorded as 'n/a' in the dataset
WALL_CLOCK_KEYS = ("solve_time_s", "last_solve_time_s", "real_time_factor_achieved")
_CONVERGED = re.compile(r"^trim converged \([^)]*\)$")


def _deterministic_diagnostics(arr):
    for s in arr.status:
        for kv in s.values:
            if kv.key in WALL_CLOCK_KEYS:
                kv.value = "n/a"
        if _CONVERGED.match(s.message):
            s.message = "trim converged"
    return arr


class _Capture:
    """Stands in for a publisher of the sim: serialises each message as it is published
    (the node reuses its message objects), with zeroed CDR padding
    (:func:`rotor_sim.bag_io.canonical_cdr`)."""

    def __init__(self, topic, sink, transform=None):
        self.topic = topic
        self.msgtype = bag_io.RECORD_TOPICS[topic]
        self.sink = sink
        self.transform = transform

    def publish(self, msg):
        if self.transform is not None:
            msg = self.transform(msg)
        self.sink.append((self.topic, bag_io.canonical_cdr(serialize_message(msg),
                                                           self.msgtype)))


@dataclass
class CaptureResult:
    records: list              # (t_ns, topic, cdr bytes), bag-time order (stable)
    samples_per_rev: int
    sample_rate_hz: float
    rotor_speed_rad_s: float
    switch_revolution: int | None
    switch_stamp_ns: int | None
    end_stamp_ns: int
    solve_s: float = 0.0


def capture_scenario(parameters: dict, healthy_revs: int, fault_revs: int,
                     fault_kind: str | None, *, context, start_ns: int,
                     node_name: str = "rotor_sim_node", solve_timeout_s: float = 300.0,
                     **node_kwargs) -> CaptureResult:
    """Stream one scenario through RotorSimNode's publishing loop, flat out in simulated
    time, capturing what it publishes.

    The node starts with ``parameters`` (healthy: ``faults`` empty). When the stream
    reaches the block holding the first sample of revolution ``healthy_revs``, ``faults``
    is set to ``[fault_kind]`` through ``set_parameters``; the node solves it in its
    solver thread (the loop waits) and switches it in at that revolution boundary. The
    stream stops after revolution ``healthy_revs + fault_revs - 1``; messages stamped
    later (the loop's last block, /clock ticks ahead of it) are dropped. ``node_kwargs``
    go to the node (e.g. ``start_parameter_services=False``).
    """
    from .rotor_sim_node import RotorSimNode

    node = RotorSimNode(parameters, autostart=False, context=context, node_name=node_name,
                        **node_kwargs)
    try:
        st = node.stream
        N = st.samples_per_rev
        node.flat_out_block_samples = max(1, N // 4)     # one /clock tick per block
        sink = []
        node.pub_wrench = _Capture(bag_io.HUB_WRENCH, sink)
        node.pub_tip = _Capture(bag_io.TIP_STATE, sink)
        node.pub_loads = _Capture(bag_io.BLADE_LOADS, sink)
        node.pub_diag = _Capture(bag_io.DIAGNOSTICS, sink, _deterministic_diagnostics)
        node.pub_clock = _Capture(bag_io.CLOCK, sink)
        node.start_ns = int(start_ns)
        node._pace = (st.next_index, time.monotonic())

        def first_index_of_rev(rev):
            lo, hi = 0, (rev + 2) * N + 8
            revs = st._azimuth(np.arange(lo, hi, dtype=np.int64))[0]
            return int(np.nonzero(revs >= rev)[0][0])

        total = healthy_revs + fault_revs
        switch_index = first_index_of_rev(healthy_revs) if fault_kind else None
        end_index = first_index_of_rev(total)          # first sample not recorded
        end_stamp = node.stamp_ns(end_index - 1)
        orig = st.next_block
        state = {"switched": False, "solve_s": 0.0}

        def next_block(n):
            k0 = st.next_index
            if fault_kind and not state["switched"] and k0 + n > switch_index:
                if k0 > switch_index:
                    raise RuntimeError("missed the switch revolution")
                t0 = time.perf_counter()
                res = node.set_parameters([Parameter("faults", Parameter.Type.STRING_ARRAY,
                                                     [fault_kind])])
                if not res[0].successful:
                    raise RuntimeError(f"fault {fault_kind} refused: {res[0].reason}")
                t_end = time.monotonic() + solve_timeout_s
                while not (st.pending and not node._solving):
                    if node._last_failed:
                        raise RuntimeError(f"fault solve failed: {node._last_error}")
                    if time.monotonic() > t_end:
                        raise RuntimeError(f"fault solve took more than {solve_timeout_s} s")
                    time.sleep(0.01)
                time.sleep(0.2)             # let the solver thread settle (diag flags)
                state["solve_s"] = time.perf_counter() - t0
                state["switched"] = True
            if k0 + n >= end_index:
                node._stop.set()            # this is the last block of the loop
            return orig(n)

        st.next_block = next_block
        node._run()
        switch = None
        if fault_kind:
            switch = st.switches[-1]
            if switch.revolution != healthy_revs or switch.index != switch_index:
                raise RuntimeError(f"fault switched in at revolution {switch.revolution}, "
                                   f"expected {healthy_revs}")
        records = []
        for topic, data in sink:
            t = bag_io.cdr_stamp_ns(data)
            if t <= end_stamp:
                records.append((t, topic, data))
        records.sort(key=lambda r: r[0])             # stable: publication order at ties
        return CaptureResult(records, N, st.sample_rate_hz, st.omega_nominal,
                             switch.revolution if switch else None,
                             node.stamp_ns(switch.index) if switch else None, end_stamp,
                             state["solve_s"])
    finally:
        node.destroy_node()
