"""``rtb_node``: rotor track and balance (RTB) as a ROS 2 node, and the ROS side of ``rotor_rtb``.

A thin adapter over the ROS-free RTB core: :class:`rotor_hums.rtb.acquisition.RtbAcquisition`,
:func:`rotor_hums.rtb.result.solve_set` and the statuses of :mod:`rotor_hums.rtb.report`.
Subscribes (reliable,
keep-last :data:`rotor_sim.wire.DATA_QOS_DEPTH`, raw bytes taken in batches by a steady
timer as ``hums_node`` does: at many times real time a callback per message costs more than
the budget) to ``/rotor/blade_tip_state`` (tach azimuth, tip flap and lag),
``/rotor/hub_wrench`` and ``/rotor/flight_condition``. Each schedule regime (parameter
``regimes``, recognised from the flight condition within ``regime_tolerance_*``) is measured
over ``revolutions_per_regime`` complete clean revolutions after ``settle_revolutions``;
when every regime of the schedule is measured the set is solved (model influence
coefficients of :mod:`rotor_hums.rtb.influence`, computed or loaded from their cache in a
background daemon thread at start, abandoned when the node stops; the discrete solver in
another) and a new set starts.
A regime is measured again on its next visit; the service ``~/restart_measurement``
(std_srvs/srv/Trigger) starts a new set at once (after an adjustment, say).

Publishes diagnostic_msgs/DiagnosticArray on ``/diagnostics`` at ``publish_rate`` Hz of ROS
time (``use_sim_time`` works) and at once when a solution is ready: ``<node>: rtb
solution`` (hardware ``main_rotor/rtb``; OK within limits, WARN adjustments recommended
(also when predicted within ``REACH_MARGIN`` of the limits), ERROR out of reach; per-blade
``blade_<k>_pitch_link_flats`` / ``_trim_tab_deg`` / ``_balance_weight_lb``, measured and
predicted 1/rev vibration and track split per regime,
``within_limits``, ``confidence``) and ``<node>: rtb measurement`` (progress and data
quality: WARN while bad data are left out, STALE ``stale_timeout`` after the last message).
Bad input (NaN, missing joints, undecodable bytes, azimuth gaps, lost revolutions) never
stops the node and never becomes a measurement. ``solution_log:=<bag>`` writes each solution
as a ``sh60_rotor/msg/RtbSolution`` record on ``/hums/rtb_solution``.

Also here, because it needs rclpy: :func:`run_live` (``rotor_rtb live``); the closed loop
over separate processes (``rotor_rtb demo``) is :mod:`rotor_hums.ros.rtb_demo`.
"""
from __future__ import annotations

import concurrent.futures
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rotor_sim import wire
from rotor_sim.codec.diagnostics import serialize_diagnostic_array
from rotor_sim.ros import runtime
from rotor_sim.ros.param_guard import ParameterGuard
from rotor_sim.ros.params import parameter_change_handler
from rotor_sim.ros.qos import DATA_QOS, STATUS_QOS

from ..rtb.acquisition import RtbAcquisition
from ..rtb.parameters import (
    RTB_NODE,
    RtbSettings,
    installed_parameter,
    rtb_parameter_specs,
    rtb_settings,
)
from ..rtb.report import measurement_report, print_result, solution_record, solution_report
from ..rtb.result import RtbResult, coefficients_for, solve_set

__all__ = ["RtbNode", "main", "run_live"]

#: parameters a running node takes (the others are read-only)
_RUNTIME = {s.name for s in rtb_parameter_specs() if not s.read_only}


class RtbNode(Node):
    """Rotor track and balance from the rotor streams (see the module docstring)."""

    #: steady-clock period of taking queued raw messages (s), as hums_node
    TAKE_S = 0.02
    #: steady-clock period of joining, segmenting and measuring (s)
    PROCESS_S = 0.1
    TAKE_LIMIT = 100_000

    def __init__(self, node_name: str = RTB_NODE, on_solution=None, previous=None,
                 **kwargs):
        super().__init__(node_name, **kwargs)
        #: an earlier flight's set (rotor_rtb live --previous): the learned update's "before"
        #: until this node has solved a set of its own
        self._previous = previous
        guard = ParameterGuard(self, rtb_parameter_specs())
        self.params = guard.declare()
        self.settings: RtbSettings = rtb_settings(self.params)
        self.acq = RtbAcquisition(self.settings, freeze=True)
        guard.install(parameter_change_handler(
            self.params, lambda: self.params, rtb_settings, self._apply_parameters))
        self._on_solution = on_solution
        self._lock = threading.Lock()
        # raw at the DDS level (an undecodable message must reach our code), on a companion
        # node that no executor spins; the take timer empties the queues in one loop
        self._intake, self._subs = runtime.intake_node(
            self, ((JointState, wire.TIP_STATE), (WrenchStamped, wire.HUB_WRENCH),
                   (Vector3Stamped, wire.FLIGHT_CONDITION)), DATA_QOS)
        self._raw: tuple[list, list, list] = ([], [], [])
        self.pub = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS, STATUS_QOS)
        self.create_service(Trigger, "~/restart_measurement", self._on_restart)
        self.result: RtbResult | None = None
        self.solutions = 0
        self._pending: list = []                 # measurement sets waiting for coefficients
        self._solving: concurrent.futures.Future | None = None
        self.coefficients = None
        self.coefficient_state = "computing"
        # daemon threads (runtime.abandonable): a signal during a cold-cache computation
        # (minutes) ends the node at once instead of waiting for it
        self._coef_future: concurrent.futures.Future | None = runtime.abandonable(
            coefficients_for, self.settings.regimes, self.settings.adjustments,
            self.params["coefficient_cache_dir"] or None, name="rtb coefficients")
        writer = None
        if self.params["solution_log"]:
            from rotor_sim import bag_io
            from rotor_sim.bags.types import RTB_SOLUTION, RTB_SOLUTION_TOPIC
            try:
                writer = bag_io.BagWriter(self.params["solution_log"],
                                          custom_data={"recorded_by": RTB_NODE}).open()
                writer.add_topic(RTB_SOLUTION_TOPIC, RTB_SOLUTION)
            except Exception as exc:          # noqa: BLE001 - BagError, OSError
                raise ValueError(f"solution_log: {exc}") from None
            self._log_topic = RTB_SOLUTION_TOPIC
        self.log = runtime.GuardedLog(writer, "solution_log", self.get_logger())
        self._last_data_mono: float | None = None
        self._last_data_ros = 0
        self._last_publish_mono = time.monotonic()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.TAKE_S, self._take_all, clock=steady)
        self.create_timer(self.PROCESS_S, self._process, clock=steady)
        self.create_timer(1.0 / self.params["publish_rate"], self._publish)
        self.create_timer(0.25, self._tick, clock=steady)
        self.get_logger().info(
            f"rtb_node: regimes {', '.join(r.name for r in self.settings.regimes)}, "
            f"{self.settings.revolutions_per_regime} revolutions each")

    # -- parameters and services -------------------------------------------------------
    def _apply_parameters(self, changed: dict, s: RtbSettings) -> None:
        """Take validated settings (:func:`rtb_settings`) into effect."""
        self.params.update(changed)
        with self._lock:
            self.settings = s
            self.acq.settings = s
        return None

    def _on_restart(self, _request, response):
        with self._lock:
            self.acq.restart(self.get_clock().now().nanoseconds)
        response.success = True
        response.message = ("new measurement set: regimes "
                            + ", ".join(r.name for r in self.settings.regimes))
        return response

    # -- data ---------------------------------------------------------------------------
    def _take_all(self) -> int:
        n = runtime.take_raw_messages(self._subs, self._raw, self.TAKE_LIMIT)
        if n:
            self._last_data_mono = time.monotonic()
            self._last_data_ros = self.get_clock().now().nanoseconds
        return n

    def _process(self):
        self._take_all()
        tip, hub, flight = (lst[:] for lst in self._raw)
        for lst in self._raw:
            lst.clear()
        done = None
        with self._lock:
            try:
                self.acq.add_serialized(tip, hub, flight)
                done = self.acq.process()
            except Exception as exc:                   # noqa: BLE001 - bad data never kills
                self.acq.count_malformed(len(tip) + len(hub) + len(flight))
                self.get_logger().error(f"processing failed: {exc!r}",
                                        throttle_duration_sec=5.0)
        if done is not None:
            self._pending.append((done, self.settings))
        self._poll_solver()

    def _poll_solver(self):
        f = self._coef_future
        if f is not None and f.done():
            self._coef_future = None
            try:
                self.coefficients = f.result()
                self.coefficient_state = "ready"
                self.get_logger().info("influence coefficients ready")
            except Exception as exc:                   # noqa: BLE001 - report, keep measuring
                self.coefficient_state = f"failed: {exc}"
                self.get_logger().error(f"influence coefficients: {exc}")
        if self._solving is not None and self._solving.done():
            fut, self._solving = self._solving, None
            try:
                res = fut.result()
            except Exception as exc:                   # noqa: BLE001
                self.get_logger().error(f"solve failed: {exc!r}")
            else:
                self.result = res
                self.solutions = res.number
                if res.learned:
                    self.coefficients = res.coefficients      # refined: used from now on
                self._write_log(res)
                self.get_logger().info(f"RTB solution {res.number}: {res.words()}")
                self._publish()
                if self._on_solution is not None:
                    self._on_solution(res)
        if self._solving is None and self._pending and self.coefficients is not None:
            measured, settings = self._pending.pop(0)
            self._solving = runtime.abandonable(solve_set, measured, self.coefficients,
                                                settings, self.solutions + 1,
                                                self.result or self._previous,
                                                name="rtb solve")

    def _write_log(self, res: RtbResult):
        if self.log.active:
            self.log.call("write", self._log_topic, solution_record(res))

    # -- publishing ---------------------------------------------------------------------
    def _stale(self) -> tuple[bool, float]:
        if self._last_data_mono is None:
            return False, 0.0
        wall = time.monotonic() - self._last_data_mono
        now = self.get_clock().now().nanoseconds
        # ROS time counts only once it runs (it jumps from 0 at the first /clock)
        ros = (now - self._last_data_ros) * 1e-9 if self._last_data_ros > 0 else 0.0
        age = max(wall, ros)
        return age > self.params["stale_timeout"], age

    def reports(self):
        stale, age = self._stale()
        with self._lock:
            meas = measurement_report(self.get_name(), self.acq, stale=stale, stale_for_s=age,
                                      coefficients=self.coefficient_state)
            sol = solution_report(self.get_name(), self.result,
                                  progress=meas.message if self.result is None else "")
        return [sol, meas]

    def _publish(self):
        self.pub.publish(serialize_diagnostic_array(self.reports(),
                                                    self.get_clock().now().nanoseconds))
        self._last_publish_mono = time.monotonic()

    def _tick(self):
        """Steady clock: keep /diagnostics going when ROS time stops (no /clock)."""
        if time.monotonic() - self._last_publish_mono > 1.5 / self.params["publish_rate"] + 0.5:
            self._publish()

    def destroy_node(self):
        self.log.close()
        if self._intake is not None:
            self._intake.destroy_node()
            self._intake = None
            self._subs = []
        return super().destroy_node()


def main(args=None):
    """Console script / ``ros2 run sh60_rotor rtb_node``. Exit 0 on SIGINT/SIGTERM, 2 with a
    one-line reason on an invalid start-up configuration."""
    return runtime.run(lambda stop: RtbNode(), RTB_NODE, args, blas_threads=1)


def _overrides(settings: RtbSettings, use_sim_time: bool = False) -> list:
    from rclpy.parameter import Parameter
    return [Parameter("use_sim_time", value=bool(use_sim_time)),
            Parameter("regimes", value=[r.name for r in settings.regimes]),
            Parameter("revolutions_per_regime", value=settings.revolutions_per_regime),
            Parameter("adjustments", value=list(settings.adjustments)),
            Parameter("no_adjust_blade", value=settings.no_adjust_blade),
            Parameter("max_adjustments", value=settings.max_adjustments),
            *[Parameter(installed_parameter(k), value=[float(x) for x in v])
              for k, v in settings.installed_arrays().items()]]


# ------------------------------------------------------------------ rotor_rtb live
def run_live(settings: RtbSettings, count: int = 1, timeout_s: float = 0.0,
             use_sim_time: bool = False, previous=None) -> int:
    """``rotor_rtb live``: an RTB node in this process, printing progress and solutions;
    exit 0 after ``count`` solutions (0: until SIGINT), 1 on ``timeout_s`` without them.
    ``settings.installed``: the totals on the rotor (the node's ``installed.*``);
    ``previous``: an earlier flight's :class:`~rotor_hums.rtb.result.PreviousSet`
    (the learned update's "before" for the first set)."""
    got: list = []
    t0 = time.monotonic()
    last = [""]
    node_box: list = []

    def on_solution(res):
        got.append(res)
        print_result(res)

    def make(_stop):
        n = RtbNode("rotor_rtb_live", on_solution=on_solution, previous=previous,
                    parameter_overrides=_overrides(settings, use_sim_time))
        node_box.append(n)
        return n

    def until():
        if node_box:
            msg = node_box[0].reports()[1].message
            if msg != last[0]:
                last[0] = msg
                print(f"[{time.monotonic() - t0:7.1f} s] {msg}", flush=True)
        if count and len(got) >= count:
            return True
        return bool(timeout_s) and time.monotonic() - t0 > timeout_s

    rc = runtime.run(make, "rotor_rtb", [], until=until)
    if rc:
        return rc
    return 0 if (not count or len(got) >= count) else 1


if __name__ == "__main__":
    raise SystemExit(main())
