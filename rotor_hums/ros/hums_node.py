"""``hums_node``: the rotor HUMS as a ROS 2 node (a thin adapter over :mod:`rotor_hums.core`).

Subscribes (reliable, keep-last ``qos_depth``: a reliable reader lets DDS repair what its
transport dropped, which a best-effort one loses) to ``/rotor/blade_tip_state`` and
``/rotor/blade_loads`` (sensor_msgs/JointState), ``/rotor/hub_wrench``
(geometry_msgs/WrenchStamped) and ``/rotor/flight_condition`` (geometry_msgs/Vector3Stamped:
advance ratio, C_T/sigma, rotor speed, once per revolution; :mod:`rotor_sim.wire`). Without
a flight condition on the wire (an older sim, a bag recorded before it) the monitor
assumes its ``advance_ratio`` / ``thrust_coefficient_over_solidity`` parameters. Publishes
diagnostic_msgs/DiagnosticArray on ``/diagnostics`` (reliable) at ``publish_rate`` Hz of ROS
time (``use_sim_time`` works).
Status names follow diagnostic_updater, ``"<node name>: <task>"`` with the tasks of
:mod:`rotor_sim.wire` (``fault isolation``, ``track and balance``, ``blade <k>``,
``data``), so a renamed node (``__node:=``) is told apart; ``hardware_id`` is the device:
``main_rotor`` (isolation, track and balance), ``main_rotor/blade_<k>``,
``main_rotor/sensors`` (data). Values are plain numbers with the unit in the key.

With ``raw_subscriptions`` (default) no callback runs per message: the data subscriptions
belong to a hidden companion node ``_<node name>_intake`` that no executor spins
(:func:`rotor_sim.ros.runtime.intake_node`), a 50 Hz
steady-clock timer takes every queued serialised message in one loop, and the processing
timer (``process_rate`` Hz) decodes the batch with numpy (:mod:`rotor_sim.codec.decode`), then
joins, segments and fits. Otherwise each message object is copied into preallocated
buffers by its callback. Revolutions that never arrive (lost in a full queue, or upstream)
are counted from the gaps in the revolution sequence (``skipped_never_arrived`` on the
``data`` status, part of ``revolutions_skipped``). The fault feature map is loaded from the cache or
built in a child process at start.

Bad input (undecodable messages, NaN/inf, unknown or missing joints, name/value length
mismatches, zero stamps, a tach running backwards, lost samples) never stops the node and
never produces a fault verdict: :class:`~rotor_hums.core.HumsCore` counts it, leaves the
revolutions it touches out of the averages (an undecodable message is a lost sample: its
revolution is judged by coverage) and reports it on the ``data`` status
(WARN/ERROR with counts). Each stream's wall-clock silence and lag (how long after
another stream delivered the same instant it arrived) go to the core
(:meth:`~rotor_hums.core.HumsCore.note_stream_timing`): a stream silent past
``stream_timeout`` stops holding back the join and is STALE on the ``data`` status, its
revolutions are not judged; one arriving later than ``stream_timeout`` is a WARN. A
steady-clock tick (10 Hz) watches the input: the ``data`` status turns STALE
``stale_timeout`` after the last message, in wall time or ROS time, whichever is first,
and is published at once (also when ROS time has stopped because the sim stopped
publishing ``/clock``). With ``use_sim_time`` and no ``/clock`` within
``clock_timeout`` s a warning is logged and reported on the ``data`` status.

``feature_log:=<path>`` records the monitor's features and verdicts to a bag
(:class:`rotor_hums.records.FeatureLog`): one ``HarmonicFeatures`` per fitted revolution
(written from the processing timer, not the message callbacks) and one ``HumsVerdict`` per
``/diagnostics`` publication; the bag is closed cleanly by ``destroy_node``.
"""
from __future__ import annotations

import bisect
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from rotor_sim import wire
from rotor_sim.codec.diagnostics import serialize_diagnostic_array
from rotor_sim.ros import runtime
from rotor_sim.ros.diagnostics import to_diagnostic_array
from rotor_sim.ros.param_guard import ParameterGuard
from rotor_sim.ros.params import parameter_change_handler
from rotor_sim.ros.qos import STATUS_QOS, data_qos
from rotor_sim.wire import HUMS_NODE

from ..core import HumsCore
from ..maps.background import BackgroundAtlasBuild, BackgroundBuild
from ..maps.feature_map import FeatureMap
from ..params import (
    BASELINE_CHOICES,
    HUMS_PARAMETERS,
    PARAMETERS,
    RUNTIME,
    hums_config,
    validate_hums_parameters,
)
from ..reports import status_reports

__all__ = ["PARAMETERS", "RUNTIME", "HumsNode", "main"]


class HumsNode(Node):
    """Health and usage monitoring of the rotor streams (see the module docstring)."""

    #: period of the steady-clock watch of staleness, /clock and ROS-time stops (s)
    TICK_S = 0.1
    #: period of the steady-clock timer that only takes queued raw messages (s): keeps the
    #: subscription queues short between two processing runs
    TAKE_S = 0.02
    #: messages taken per topic and call at most
    TAKE_LIMIT = 100_000
    #: entries of each stream's (arrival, newest stamp) history for its lag; at the
    #: processing timer's 20 Hz and more, half of it is a few tens of seconds, far beyond
    #: any lag the join waits for (``stream_timeout``)
    FRONT_HISTORY = 4096

    def __init__(self, **kwargs):
        super().__init__(HUMS_NODE, **kwargs)
        # the schema of rotor_hums.params: descriptors, conversions, then the offline
        # validation
        guard = ParameterGuard(self, HUMS_PARAMETERS)
        p = validate_hums_parameters(guard.declare(), strict=False)
        self.params = p
        try:
            self.core = HumsCore(hums_config(p, node_name=self.get_name()))
        except OSError as exc:                        # the baseline file
            raise ValueError(f"baseline {p['baseline']!r}: {exc.strerror or exc}; baseline "
                             f"must be {BASELINE_CHOICES}") from None
        guard.install(parameter_change_handler(
            PARAMETERS, lambda: self.params,
            lambda values: validate_hums_parameters(values, strict=False),
            self._apply_parameters))

        qos = data_qos(p["qos_depth"])
        # tip, loads, hub, flight condition
        self._raw = ([], [], [], []) if p["raw_subscriptions"] else None
        # always raw at the DDS level: an undecodable message must reach our code (a
        # typed subscription would raise inside the executor and end the process)
        types = ((JointState, wire.TIP_STATE), (JointState, wire.BLADE_LOADS),
                 (WrenchStamped, wire.HUB_WRENCH),
                 (Vector3Stamped, wire.FLIGHT_CONDITION))
        self._intake = None
        self._intake_subs: list = []
        if self._raw is not None:
            # raw: the data subscriptions live on a node no executor spins, and the timers
            # take every queued message in one loop (_take_all). An executor would wake and
            # dispatch once per message (~81 000/s at 100x real time), far more than the
            # whole budget; topics are resolved here so this node's remappings apply
            self._intake, self._intake_subs = runtime.intake_node(self, types, qos)
        else:
            for (typ, topic), cb in zip(types, (self._on_tip, self._on_loads, self._on_hub,
                                                self._on_flight)):
                self.create_subscription(typ, topic, self._typed(cb, typ), qos, raw=True)
        self.pub = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS, STATUS_QOS)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._rx_total = [0, 0, 0]
        self._rx_time = [None, None, None]        # monotonic time of the last new rows
        # per stream: monotonic times at which its newest stamp grew, and those stamps
        self._front_t: tuple = ([], [], [])
        self._front_ns: tuple = ([], [], [])
        self._rx_msgs = 0                         # messages received (any, bad ones too)
        self._rx_msgs_seen = 0
        self._last_data_mono = None
        self._last_data_ros = None
        self._last_publish_mono = time.monotonic()
        self._published_stale = None              # data status STALE in the last publish
        self._start_mono = time.monotonic()
        self._clock_warning = ""
        self._map_build = None
        self._map_installed = None
        self._last_reports: tuple | None = None       # (status reports, stamp ns)
        self._logged_verdict: tuple | None = None     # (state, findings) last logged
        feature_log = None
        if p["feature_log"]:
            # deferred: the bag writer (rosbags, ~0.13 s of imports) only with a feature_log
            from ..records import FeatureLog
            try:
                feature_log = FeatureLog(p["feature_log"], self.core, custom_data={
                    "recorded_by": "hums_node", "average_revs": str(p["average_revs"]),
                    "baseline": p["baseline"], "learn_revs": str(p["learn_revs"])})
            except Exception as exc:                  # noqa: BLE001 - BagError, OSError
                raise ValueError(f"feature_log: {exc}") from None
        self.feature_log = runtime.GuardedLog(feature_log, "feature_log", self.get_logger())
        self._start_feature_map(p)
        self.create_timer(1.0 / p["process_rate"], self._process, clock=self._steady)
        if self._intake is not None:
            self.create_timer(self.TAKE_S, self._take_all, clock=self._steady)
        self.create_timer(1.0 / p["publish_rate"], self._publish)
        self.create_timer(self.TICK_S, self._tick, clock=self._steady)
        self.get_logger().info(
            f"hums_node: baseline={p['baseline']}, average_revs={p['average_revs']}, "
            f"feature map {self.core.map_state}")

    # -- parameters ---------------------------------------------------------------------
    def _apply_parameters(self, changed: dict, p: dict) -> None:
        """Runtime changes (rclpy has checked type, range and read-only), validated with
        the schema's :func:`~rotor_hums.params.validate_hums_parameters`: an accepted
        change of an isolation setting restarts the averaging."""
        iso = self.core.config.isolation
        changes = {k: p[k] for k in changed if k in RUNTIME}
        if changes and any(getattr(iso, k) != v for k, v in changes.items()):
            self.core.reconfigure(**changes)          # the averaging restarts
        self.params = p
        return None

    def _start_feature_map(self, p):
        fm = p["feature_map"]
        if fm == "none":
            return
        if fm not in ("auto", "thread"):
            try:                                      # validated, for this flight condition
                self.core.set_feature_map(FeatureMap.load(fm, flight=(
                    p["advance_ratio"], p["thrust_coefficient_over_solidity"])))
            except (OSError, ValueError, KeyError) as exc:
                self.core.map_failed(f"cannot use {fm}: {exc}")
                self.get_logger().error(f"feature map: {exc}")
            return
        mode = "process" if fm == "auto" else "thread"
        try:
            if p["feature_map_envelope"]:
                # the configured condition first (usable in seconds), then the envelope grid
                self._map_build = BackgroundAtlasBuild(
                    p["advance_ratio"], p["thrust_coefficient_over_solidity"],
                    p["feature_map_cache_dir"] or None, mode=mode)
            else:
                self._map_build = BackgroundBuild(p["advance_ratio"],
                                                  p["thrust_coefficient_over_solidity"],
                                                  p["feature_map_cache_dir"] or None, mode)
        except Exception as exc:                      # noqa: BLE001 - report, keep running
            self.core.map_failed(repr(exc))
            return
        self.core.map_state = "building"
        self._map_installed = None
        self._poll_map()

    def _poll_map(self):
        b = self._map_build
        if b is None:
            return
        if isinstance(b, BackgroundAtlasBuild):
            snap = b.snapshot()
            if snap is not None and snap is not self._map_installed:
                self._map_installed = snap
                self.core.set_feature_map(snap)
                self.get_logger().info(
                    f"feature map: {len(snap.conditions)} flight condition(s) ready "
                    f"({len(self.core.isolator.hypotheses)} fault hypotheses)")
            if b.done():
                self._map_build = None
                if snap is None:
                    self.core.map_failed(b.error or "no condition could be mapped")
                    self.get_logger().error(f"feature map: {self.core.map_error}")
                elif b.error:
                    self.get_logger().warning(f"feature map: {b.error}")
            return
        if not b.done():
            return
        self._map_build = None
        try:
            self.core.set_feature_map(b.result())
            self.get_logger().info(f"feature map ready ({len(self.core.isolator.hypotheses)} "
                                   "fault hypotheses)")
        except RuntimeError as exc:
            self.core.map_failed(str(exc))
            self.get_logger().error(f"feature map: {exc}")

    # -- callbacks: copy and return -----------------------------------------------------
    def _typed(self, callback, msg_type):
        """A raw callback that deserialises to ``msg_type`` and calls ``callback``; an
        undecodable message is counted as malformed (raw_subscriptions false)."""
        def on_bytes(data):
            try:
                msg = deserialize_message(data, msg_type)
            except Exception:                         # noqa: BLE001 - bad bytes, any error
                self._rx_msgs += 1
                self.core.count_malformed()
                return
            callback(msg)
        return on_bytes

    def _on_tip(self, msg):
        self._rx_msgs += 1
        s = msg.header.stamp
        self.core.add_tip_state(s.sec * 1_000_000_000 + s.nanosec, msg.name, msg.position,
                                msg.velocity)

    def _on_loads(self, msg):
        self._rx_msgs += 1
        s = msg.header.stamp
        self.core.add_loads(s.sec * 1_000_000_000 + s.nanosec, msg.name, msg.effort)

    def _on_hub(self, msg):
        self._rx_msgs += 1
        s = msg.header.stamp
        f, t = msg.wrench.force, msg.wrench.torque
        self.core.add_hub(s.sec * 1_000_000_000 + s.nanosec, f.x, f.y, f.z, t.x, t.y, t.z)

    def _on_flight(self, msg):
        self._rx_msgs += 1
        s = msg.header.stamp
        self.core.add_flight_condition(s.sec * 1_000_000_000 + s.nanosec, msg.vector.x,
                                       msg.vector.y, msg.vector.z)

    # -- timers -------------------------------------------------------------------------
    def _take_all(self) -> int:
        """Take every message queued on the raw subscriptions (bytes) into the batches;
        returns how many. Bounded per call (``TAKE_LIMIT`` per topic) so a flood cannot
        hold the executor."""
        return runtime.take_raw_messages(self._intake_subs, self._raw, self.TAKE_LIMIT)

    def _decode_raw(self):
        if self._raw is None:
            return
        self._take_all()
        batches = []
        for lst in self._raw:
            k = len(lst)
            batches.append(lst[:k])
            del lst[:k]
            self._rx_msgs += k
        tip, loads, hub, flight = batches
        try:
            self.core.add_serialized(tip, loads, hub, flight=flight)
        except Exception as exc:                      # noqa: BLE001 - bad data never kills
            self.core.count_malformed(sum(len(b) for b in batches))
            self.get_logger().error(f"undecodable messages: {exc!r}",
                                    throttle_duration_sec=5.0)

    def _process(self):
        self._decode_raw()
        now = time.monotonic()
        bufs = (self.core.tach, self.core.loads, self.core.hub)
        for i, b in enumerate(bufs):
            if b.total != self._rx_total[i]:
                self._rx_total[i] = b.total
                self._rx_time[i] = now
        if self._rx_msgs != self._rx_msgs_seen:       # anything arrived, bad data too
            self._rx_msgs_seen = self._rx_msgs
            self._last_data_mono = now
            self._last_data_ros = self.get_clock().now().nanoseconds
        tmo = self.params["stream_timeout"]
        active = tuple(t is not None and now - t < tmo for t in self._rx_time)
        self._note_fronts(now)
        self.core.note_stream_timing(
            [None if t is None else now - t for t in self._rx_time],
            [self._lag(i) for i in range(3)], tmo)
        try:
            batch = self.core.process(active)
            if self.feature_log.active and batch is not None and batch.rev.size:
                self.feature_log.call("add_batch", batch)
        except Exception as exc:                      # noqa: BLE001 - never die on data
            self.get_logger().error(f"processing failed: {exc!r}", throttle_duration_sec=5.0)
        self._poll_map()

    def _note_fronts(self, now: float) -> None:
        """Record when each stream's newest stamp grew (for :meth:`_lag`)."""
        for i, f in enumerate(self.core.stream_fronts()):
            ts, fs = self._front_t[i], self._front_ns[i]
            if f and (not fs or f > fs[-1]):
                ts.append(now)
                fs.append(f)
                if len(fs) > self.FRONT_HISTORY:
                    del ts[:len(ts) // 2]
                    del fs[:len(fs) // 2]

    def _lag(self, i: int) -> float:
        """Wall seconds between another stream delivering the newest instant of stream
        ``i`` and stream ``i`` delivering it (0: it was first; the other streams' history
        bounds it from below)."""
        ts, fs = self._front_t[i], self._front_ns[i]
        if not fs:
            return 0.0
        lag = 0.0
        for j in range(3):
            tj, fj = self._front_t[j], self._front_ns[j]
            if j == i or not fj or fj[-1] < fs[-1]:
                continue
            k = bisect.bisect_left(fj, fs[-1])
            lag = max(lag, ts[-1] - tj[k])
        return lag

    def _stale(self):
        if self._last_data_mono is None:
            return True, 0.0
        wall = time.monotonic() - self._last_data_mono
        ros = (self.get_clock().now().nanoseconds - self._last_data_ros) * 1e-9
        age = max(wall, ros)
        return age > self.params["stale_timeout"], age

    def _publish(self, process: bool = True):
        if process:
            self._process()
        stale, age = self._stale()
        now_ns = self.get_clock().now().nanoseconds
        stale = stale and self._last_data_mono is not None
        verdict = self.core.evaluate()
        self._log_verdict_change(verdict)
        self.feature_log.call("add_verdict", verdict, now_ns, stale)
        self._published_stale = stale
        reports = status_reports(self.core, stale=stale, stale_for_s=age, verdict=verdict,
                                 clock_warning=self._clock_warning)
        # CDR bytes, not a typed array: once per second of ROS time is 100 times a wall
        # second at 100x real time, and rclpy's conversion of ~200 KeyValue objects costs
        # more than the statuses themselves
        self.pub.publish(serialize_diagnostic_array(reports, now_ns))
        self._last_publish_mono = time.monotonic()
        self._last_reports = (reports, now_ns)

    def _log_verdict_change(self, verdict) -> None:
        """INFO (WARN for a fault) when the verdict changes: its state or the faults it
        names, not every publication."""
        key = (verdict.state, tuple((tuple(f.kinds), tuple(f.blades))
                                    for f in verdict.findings))
        if key == self._logged_verdict:
            return
        self._logged_verdict = key
        text = f"verdict: {verdict.state}: {verdict.message}"
        # two call sites: rclpy refuses a second severity from one call site
        if verdict.findings:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    @property
    def last_published(self) -> DiagnosticArray | None:
        """The last ``/diagnostics`` publication as a message (None before the first)."""
        if self._last_reports is None:
            return None
        return to_diagnostic_array(*self._last_reports)

    def _check_clock(self):
        """With use_sim_time: warn once when no /clock arrived within clock_timeout."""
        if not self.get_parameter("use_sim_time").value:
            self._clock_warning = ""
            return
        if self.get_clock().now().nanoseconds > 0:
            if self._clock_warning:
                self.get_logger().info("/clock received: ROS time runs")
            self._clock_warning = ""
        elif not self._clock_warning and \
                time.monotonic() - self._start_mono > self.params["clock_timeout"]:
            self._clock_warning = (f"use_sim_time is true but no {wire.CLOCK} message in "
                                   f"{self.params['clock_timeout']:g} s")
            self.get_logger().warning(self._clock_warning)

    def _tick(self):
        """Steady clock: STALE is published as soon as it is due (in wall or ROS time),
        and /diagnostics keeps going when ROS time has stopped (no /clock)."""
        self._check_clock()
        self._process()
        stale, _ = self._stale()
        stale = stale and self._last_data_mono is not None
        overdue = time.monotonic() - self._last_publish_mono > \
            1.5 / self.params["publish_rate"] + 0.5
        if overdue or (self._published_stale is not None and stale != self._published_stale):
            self._publish(process=False)

    def destroy_node(self):
        if self._map_build is not None:
            self._map_build.cancel()
        self.feature_log.close()
        if self._intake is not None:
            self._intake.destroy_node()
            self._intake = None
            self._intake_subs = []
        return super().destroy_node()


def main(args=None):
    """Console script / ``ros2 run sh60_rotor hums_node``. Exit 0 on SIGINT/SIGTERM, 2 with
    a one-line reason on an invalid start-up configuration (bad parameter, unreadable
    baseline file, an existing feature_log path)."""
    return runtime.run(lambda stop: HumsNode(), HUMS_NODE, args, blas_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
