"""The bag recorder node: :class:`BagRecorder` (the ROS half of ``rotor_record``).

Subscribes (raw, no deserialisation) to the sim topics and writes every message it receives
to a bag with :class:`rotor_sim.bag_io.BagWriter` (bag time = the message's
``header.stamp``), storing the publishers' offered QoS.
"""
from __future__ import annotations

import threading
import time

from rclpy.node import Node

from .. import bag_io, wire
from .bag_common import message_class
from .qos import rosbags_qos, subscription_qos

__all__ = ["BagRecorder"]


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
        self.topics = dict(topics or wire.RECORD_TOPICS)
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
                 f"{self.writer.compression}): {sum(w.values())} messages written in total, "
                 f"{span:.3f} s of bag time",
                 f"  {'topic':<26} {'type':<36} {'received':>9} {'written':>9}"]
        for t, m in self.topics.items():
            lines.append(f"  {t:<26} {m:<36} {self.received[t]:>9} {w[t]:>9}")
        ign = sum(self.ignored.values())
        if ign:
            lines.append(f"  ({ign} message(s) after the end of the recording not recorded)")
        return lines
