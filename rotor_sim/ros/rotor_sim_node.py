"""``rotor_sim_node``: streams the trimmed rotor solution as an instrumented rotor.

Thin ROS 2 adapter over :mod:`rotor_sim.stream` (sampling), :mod:`rotor_sim.sim_params` /
:mod:`rotor_sim.fault_params` (parameter schema and validation) and
:func:`rotor_sim.api.solve_with_faults` (the physics); the messages are filled by
:class:`rotor_sim.ros.encoder.MessageEncoder`, the statuses built ROS-free by
:func:`rotor_sim.sim_status.sim_reports`. Topics (SI, REP-103):

* ``/rotor/hub_wrench`` -- geometry_msgs/WrenchStamped, frame ``rotor_hub`` (x forward,
  y left, z up; non-rotating): summed hub forces (N) and moments (N m);
* ``/rotor/blade_tip_state`` -- sensor_msgs/JointState: ``rotor/azimuth`` (blade-1 azimuth,
  rad in [0, 2 pi), velocity Omega rad/s), then per blade ``blade_<k>/tip_flap``,
  ``blade_<k>/tip_lag`` (m, m/s), ``blade_<k>/tip_twist`` (rad, rad/s);
* ``/rotor/blade_loads`` -- sensor_msgs/JointState efforts: per blade
  ``blade_<k>/pitch_link`` (N), ``blade_<k>/lag_damper`` (N), ``blade_<k>/flap_moment_15``
  (N m at 15 % span);
* ``/rotor/flight_condition`` -- geometry_msgs/Vector3Stamped, once per revolution,
  stamped with the revolution's first sample: x advance ratio (-), y C_T/sigma (-) of the
  configuration streamed from that sample on (a flight-condition change shows at the
  revolution boundary where it switched in), z rotor speed (rad/s, the drift included);
  see :mod:`rotor_sim.wire`;
* ``/diagnostics`` -- 1 Hz (stream time) and after each change: ``<node name>: ground
  truth``, ``<node name>: solver``, ``<node name>: stream`` (:mod:`rotor_sim.sim_status`);
* ``/clock`` -- rosgraph_msgs/Clock, in simulated time only.

Service ``~/clear_faults`` (std_srvs/srv/Trigger): sets ``faults`` to the healthy rotor
through the parameter machinery (so the parameter reads back ``[]``) and answers success
with what was cleared. The other ways to clear: ``faults`` ``[]``, ``['']`` or ``['none']``
(the CLI's empty list arrives as an empty BOOL_ARRAY: any empty array is taken as ``[]``; a
plain string is split at commas, as launch flattens ``[LaunchConfiguration(..)]``).
Parameter changes with a wrong but convertible type are converted (an integer for a
double); others, and undeclared names, are refused with a reason naming the parameter.

The three data topics of one instant carry one ``header.stamp``: ``start + k dt`` exactly
(``dt = 2 pi / (samples_per_rev Omega)``), ``start`` the wall time at start-up. A
dedicated publishing thread streams the samples: in wall-clock time it publishes every
sample that is due (in blocks, ~50 wakes per second); in simulated time it publishes
``/clock`` (ahead of each block of a quarter revolution, set to that block's last stamp, so
data never come from the future) and paces to ``real_time_factor`` (0 = flat out).
Parameter changes are validated in the set-parameters callback; flight-condition, fault
and track-and-balance (``rtb.*``, :mod:`rotor_sim.adjustment_params`) changes are solved in
a background thread and switched in at a revolution boundary. With a ``mission``
(:mod:`rotor_sim.mission_player`) the condition and the mission's faults are requested the
same way, before each block, from the block's stream time; in simulated time the stream
waits for those trims (one-revolution blocks flat out), and a ``mission`` status is added.
The data messages and the flight condition go out pre-serialised (CDR bytes encoded per
block, :meth:`rotor_sim.ros.encoder.MessageEncoder.serialize`).

Start-up: a healthy start streams the baseline from its on-disk cache
(:mod:`rotor_sim.baseline_cache`; validated by key and checksum, solved and cached when
missing or bad), so the first message waits neither for the trim nor for the import of the
physics (:func:`rotor_sim.sim_baselines.physics_api`: scipy and the model load on first
use); the solver thread then solves the full baseline in the background (fault solves start
from it) and checks the cache against it.
"""
from __future__ import annotations

import math
import threading
import time
import traceback

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .. import baseline_cache, wire
from ..mission_player import MissionPlayer, compose_request, mission_report
from ..sim_baselines import (
    baseline_solution,
    finite_solution,
    limit_blas_on_physics_load,
    physics_api,
    stream_baseline,
)
from ..sim_params import all_parameter_specs, coerce_parameter, validate_parameters
from ..sim_status import (
    ActiveConfiguration,
    PublishingState,
    SolverState,
    flying_text,
    sim_reports,
)
from ..stream import PeriodicStream
from . import runtime
from .diagnostics import to_diagnostic_array
from .encoder import MessageEncoder, SimPublishers
from .param_guard import ParameterGuard
from .params import parameter_change_handler, to_parameters
from .qos import DATA_QOS, STATUS_QOS
from .sim_node_params import SimParameters

NODE_NAME = wire.SIM_NODE
WALL_WAKE_S = 0.02
SOLVE_DEBOUNCE_S = 0.05
#: how long the solver thread lets the first block go out before it solves the baseline
#: behind a cached start (s)
WARM_UP_DELAY_S = 2.0


class RotorSimNode(SimParameters, Node):
    """The instrumented-rotor emulator.

    ``RotorSimNode(parameters={...})`` (values as Python objects, typed by the schema) or
    ``RotorSimNode(parameter_overrides=[Parameter, ...])``; command-line ``--ros-args -p``
    and ``--params-file`` work as for any node. Start-up prepares the configuration
    synchronously (the cached baseline when healthy, else a solve of about a second) and
    raises ``ValueError`` on an invalid configuration.
    ``autostart=False`` defers the publishing thread to :meth:`start`.

    ``publishers``: where the messages go (:class:`rotor_sim.ros.encoder.SimPublishers`;
    default: DDS publishers of the topics, ``/clock`` only in simulated time). ``start_ns``:
    the stamp of sample 0 (ns; default the wall time at :meth:`start`). With both and
    ``autostart=False`` the stream can be driven synchronously with :meth:`publish_block`
    (what :func:`rotor_sim.ros.capture.capture_scenario` does).
    """

    def __init__(self, parameters: dict | None = None, *, autostart: bool = True,
                 node_name: str = NODE_NAME, publishers: SimPublishers | None = None,
                 start_ns: int | None = None, **node_kwargs):
        overrides = list(node_kwargs.pop("parameter_overrides", None) or [])
        overrides += to_parameters(parameters or {})
        super().__init__(node_name, parameter_overrides=overrides, **node_kwargs)
        try:
            self._setup(autostart, publishers, start_ns)
        except BaseException:
            super().destroy_node()          # a refused configuration leaves no node behind
            raise

    def _setup(self, autostart, publishers, start_ns):
        self._specs = {s.name: s for s in all_parameter_specs()}
        # start-up values get the runtime conversions (a plain string for ``faults`` ...)
        self._guard = ParameterGuard(self, self._specs.values(), coerce_parameter)
        self._guard.declare()
        cfg = validate_parameters(self._current_values())
        self._cfg = cfg
        self.sim_time = cfg.publish_clock
        if cfg.real_time_factor != 1.0 and not self.get_parameter("publish_clock").value:
            self.get_logger().info("real_time_factor != 1: running in simulated time, "
                                   "publishing /clock")
        self._rtf = cfg.real_time_factor
        # solver state
        self._lock = threading.Lock()
        self._generation = 0
        self._job = None
        self._job_event = threading.Event()
        self._idle = threading.Event()     # no request left, the solver's bookkeeping done
        self._idle.set()
        self._stop = threading.Event()
        self._solving = False
        self._last_error = ""
        self._last_failed = False          # the last solve failed (solver status ERROR)
        self._failed_request = ()          # the faults of that solve
        self._request_failed = False       # ... and it was the latest request (truth WARN)
        self._last_solve_time = float("nan")
        self._solves_ok = 0
        self._solves_failed = 0
        # a mission sets the flight condition and adds its faults (rotor_sim.mission_player;
        # at mission time 0, a hold, the ramp step and so the revolution period do not matter)
        self._mission_state = (MissionPlayer(cfg.mission, 1.0).state_at(0.0)
                               if cfg.mission is not None else None)
        self._requested = compose_request(cfg, self._mission_state)
        flight, faults, adjustments = self._requested
        self._diag_dirty = True
        # publishers first: DDS discovers them while the configuration is prepared (a
        # subscriber then gets the first message without waiting for a later discovery
        # round)
        if publishers is None:
            publishers = SimPublishers(
                wrench=self.create_publisher(WrenchStamped, wire.HUB_WRENCH, DATA_QOS).publish,
                tip=self.create_publisher(JointState, wire.TIP_STATE, DATA_QOS).publish,
                loads=self.create_publisher(JointState, wire.BLADE_LOADS, DATA_QOS).publish,
                diagnostics=self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS,
                                                  STATUS_QOS).publish,
                clock=(self.create_publisher(Clock, wire.CLOCK, STATUS_QOS).publish
                       if self.sim_time else None),
                serialized=True,         # pre-serialised CDR: ~5x cheaper than typed
                flight=self.create_publisher(Vector3Stamped, wire.FLIGHT_CONDITION,
                                             DATA_QOS).publish)
        self.sim_publishers = publishers  # (Node.publishers is rclpy's list)
        # initial solution (synchronous: the first sample already shows the configuration);
        # the healthy rotor from the on-disk cache when valid (the full baseline, needed by
        # fault solves, is then solved by the solver thread once the stream runs)
        self._first_block = threading.Event()
        changed = bool(faults or adjustments)
        base = self._baseline(flight) if changed else stream_baseline(flight)
        sol, tag = base, self._tag(0, flight, (), base)
        if changed:
            try:
                sol, tag = self._solve(0, flight, faults, adjustments)
            except Exception as e:      # start streaming the healthy rotor, report ERROR
                self._record_failure(e, faults)
        self.stream = PeriodicStream(sol, cfg.samples_per_rev, cfg.realism, tag=tag)
        self._player = (MissionPlayer(cfg.mission, cfg.samples_per_rev
                                      * self.stream.sample_period_s)
                        if cfg.mission is not None else None)
        self._switches_logged = len(self.stream.switches)
        self.get_logger().info(f"flying {flying_text(tag)}")
        # the encoder of the messages
        self._fixed_start = start_ns is not None
        st = self.stream
        self.encoder = MessageEncoder(st.n_blades, st.sample_period_s, st.samples_per_rev,
                                      time.time_ns() if start_ns is None else start_ns,
                                      clock=self.sim_time)
        self._guard.install(parameter_change_handler(
            self._specs, self._current_values, validate_parameters, self._apply_parameters))
        self.srv_clear = self.create_service(Trigger, "~/clear_faults", self._on_clear_faults)
        # stream bookkeeping
        self.samples_published = 0
        self.publish_cpu_s = 0.0       # CPU time of the publishing thread so far
        self.blocks_skipped = 0
        self._sim_time_s = 0.0
        self._next_diag_s = 0.0
        self._wall_t0 = time.monotonic()
        self._pace = (0, time.monotonic())
        self._solver_thread = threading.Thread(target=self._solver_loop, daemon=True,
                                               name="rotor_sim solver")
        self._pub_thread = threading.Thread(target=self._publish_loop, daemon=True,
                                            name="rotor_sim publisher")
        self._solver_thread.start()
        if autostart:
            self.start()

    # ------------------------------------------------------------------ solving
    def _request_solve(self, request):
        with self._lock:
            self._generation += 1
            self._requested = request
            self._job = (self._generation, *request)
            self._request_failed = False
            self._idle.clear()
        self._job_event.set()

    def _baseline(self, flight):
        return baseline_solution(flight)

    def _tag(self, gen, flight, faults, sol, adjustments=()):
        return ActiveConfiguration(gen, flight, tuple(faults), sol.trim_deg, sol.converged,
                                   sol.solve_time_s, sol.trim.iterations, sol.trim.rotor_solves,
                                   tuple(adjustments))

    def _solve(self, gen, flight, faults, adjustments=()):
        t0 = time.perf_counter()
        base = self._baseline(flight)
        sol = physics_api().solve_with_faults(list(faults), flight=flight, baseline=base,
                                       adjustments=tuple(adjustments))
        self._last_solve_time = time.perf_counter() - t0
        if not sol.converged:
            raise RuntimeError("trim did not converge (max |residual| "
                               f"{float(np.max(np.abs(sol.trim.residual))):.2e})")
        if not finite_solution(sol):
            raise RuntimeError("solution has non-finite values")
        return sol, self._tag(gen, flight, faults, sol, adjustments)

    def _record_failure(self, e, faults=(), latest: bool = True):
        if latest:                         # set before the ERROR, so readers see both
            self._request_failed = True
        self._last_failed = True
        self._failed_request = tuple(faults)
        self._solves_failed += 1
        self._last_error = f"{type(e).__name__}: {e}"
        self.get_logger().error(f"solve failed, keeping the last good solution: {self._last_error}")

    def _warm_up(self):
        """Behind a start from the cached baseline: solve the full baseline (fault solves
        start from it) once the first block is out, and check the cache against it (a
        difference: the solved one switches in and replaces the cache)."""
        cached = self.stream.active_solution
        if not isinstance(cached, baseline_cache.StreamBaseline):
            return
        self._first_block.wait(WARM_UP_DELAY_S)
        if self._stop.is_set():
            return
        try:
            base = self._baseline(cached.flight)
        except Exception as e:  # noqa: BLE001 - the fault solves will report it
            self.get_logger().warning(f"baseline solve behind the cached start failed: {e}")
            return
        if not cached.same_stream(base) and self.stream.active_solution is cached:
            self.stream.set_solution(base, tag=self._tag(0, cached.flight, (), base))

    def _solver_loop(self):
        self._warm_up()
        while not self._stop.is_set():
            if not self._job_event.wait(0.1):
                continue
            # coalesce a burst of changes (set_parameters calls the callback once per
            # parameter: faults, then <kind>.blade ...) into one solve
            if self._stop.wait(SOLVE_DEBOUNCE_S):
                break
            with self._lock:
                job, self._job = self._job, None
                self._job_event.clear()
                if job is None:
                    continue
                self._solving = True
            gen, flight, faults, adjustments = job
            self._diag_dirty = True
            try:
                sol, tag = self._solve(gen, flight, faults, adjustments)
                with self._lock:
                    superseded = gen != self._generation
                if not superseded:
                    self.stream.set_solution(sol, tag=tag)
                    self._solves_ok += 1
                    self._last_failed = False
                    self._last_error = ""
                    self._failed_request = ()
            except Exception as e:  # noqa: BLE001 - any solver failure keeps the last state
                with self._lock:           # not pending any more when the failure shows
                    latest = gen == self._generation
                    self._solving = self._job is not None
                self._record_failure(e, faults, latest)
                self.get_logger().debug(traceback.format_exc())
            finally:
                with self._lock:
                    self._solving = self._job is not None
                self._diag_dirty = True
                with self._lock:
                    if self._job is None and not self._solving:
                        self._idle.set()

    def _solver_busy(self) -> bool:
        with self._lock:
            return self._solving or self._job is not None

    def _fly_mission(self, index: int) -> None:
        """The mission's state at the stream time of sample ``index`` (its mission time):
        a solve requested when its condition or faults differ from the last request."""
        s = self._player.state_at(index * self.stream.sample_period_s)
        prev, self._mission_state = self._mission_state, s
        if (s.segment_index, s.ended) != (prev.segment_index, prev.ended):
            self._diag_dirty = True                 # progress shows at once
        request = compose_request(self._cfg, s)
        if request != self._requested:
            self._request_solve(request)

    @property
    def solving(self) -> bool:
        """True while a requested configuration is not yet solved or switched in."""
        with self._lock:
            return self._solving or self._job is not None or self.stream.pending

    @property
    def active(self) -> ActiveConfiguration:
        return self.stream.active_tag

    # ------------------------------------------------------------------ publishing
    @property
    def start_ns(self) -> int:
        """Stamp of sample 0, ns."""
        return self.encoder.start_ns

    def start(self):
        """Start the publishing thread (the stamps start at the wall time now unless the
        node was given ``start_ns``)."""
        if not self._pub_thread.is_alive():
            if not self._fixed_start:
                self.encoder.start_ns = time.time_ns()
            self._pace = (self.stream.next_index, time.monotonic())
            self._pub_thread.start()

    def stop(self, timeout: float = 0.5):
        self._stop.set()
        for t in (self._pub_thread, self._solver_thread):
            if t.is_alive() and t is not threading.current_thread():
                t.join(timeout)

    def destroy_node(self):
        self.stop()
        return super().destroy_node()

    def stamp_ns(self, index) -> int:
        """Stamp of sample number ``index``, ns."""
        return self.encoder.stamp_ns(index)

    def _publish_loop(self):
        try:
            self._run()
        except Exception as e:  # noqa: BLE001 - shutdown races end the loop quietly
            if not self._stop.is_set() and rclpy.ok(context=self.context):
                self.get_logger().error(f"publishing stopped: {type(e).__name__}: {e}")

    def _run(self):
        """The publishing thread: pace (simulated time) or follow the wall clock, then
        :meth:`publish_block`, until :meth:`stop`."""
        st = self.stream
        dt = st.sample_period_s
        N = st.samples_per_rev
        tick = self.encoder.tick
        self._wall_t0 = time.monotonic()
        cpu_t0 = time.thread_time()
        while not self._stop.is_set():
            self.publish_cpu_s = time.thread_time() - cpu_t0
            k0 = st.next_index
            if self._player is not None:
                self._fly_mission(k0)
                if self.sim_time and self._solver_busy():
                    # simulated time waits for the mission's trim: the condition follows
                    # the schedule to a revolution, whatever a solve costs in wall time
                    self._stop.wait(WALL_WAKE_S)
                    self._pace = (k0, time.monotonic())
                    continue
            if self.sim_time:
                # flat out: 4 revs per block (1 on a mission: its times to a revolution)
                n = N if self._player is not None else 4 * N
                if self._rtf > 0.0:            # pace: block due when its first sample is
                    i0, w0 = self._pace
                    delay = w0 + (k0 - i0) * dt / self._rtf - time.monotonic()
                    if delay > 0:
                        n = tick               # finer blocks when paced (smooth delivery)
                        if self._stop.wait(delay):
                            break
            else:
                due_index = int((time.time_ns() - self.start_ns) * 1e-9 / dt) + 1
                n = min(due_index - k0, 8 * N)
                if n <= 0:
                    self._stop.wait(WALL_WAKE_S)
                    continue
            self.publish_block(n)

    def publish_block(self, n: int) -> int:
        """Stream the next ``n`` samples now: the data messages (and ``/clock`` ticks) of
        the kept ones, then ``/diagnostics`` when due (1 Hz of stream time, or at once
        after a change).

        A block with a non-finite value is not published (counted in ``blocks_skipped``).
        Called by the publishing thread; with ``autostart=False`` a caller may drive the
        stream with it instead (never both).

        Parameters
        ----------
        n : int
            Samples to generate (kept + dropped).

        Returns
        -------
        int
            Instants published (0 for a skipped block).
        """
        st = self.stream
        k0 = st.next_index
        if self._player is not None:
            self._fly_mission(k0)
        b = st.next_block(n)
        if len(st.switches) > self._switches_logged:     # a re-solved rotor switched in
            for sw in st.switches[self._switches_logged:]:
                self.get_logger().info(f"switched in at revolution {sw.revolution}: "
                                       f"{flying_text(sw.tag)}")
            self._switches_logged = len(st.switches)
        self._sim_time_s = (k0 + n) * st.sample_period_s
        enc = self.encoder.encode(b, k0, n)
        if enc is None:
            self.blocks_skipped += 1          # never publish NaN
            self.get_logger().error("non-finite samples skipped", throttle_duration_sec=5)
            return 0
        self.encoder.publish(enc, self.sim_publishers)
        self.samples_published += len(enc)
        self._first_block.set()
        if self._diag_dirty or self._sim_time_s >= self._next_diag_s:
            self._diag_dirty = False
            if self._sim_time_s >= self._next_diag_s:
                self._next_diag_s = math.floor(self._sim_time_s) + 1.0
            self.publish_diagnostics(self.stamp_ns(k0 + n - 1), time.monotonic() - self._wall_t0)
        return len(enc)

    def wait_solved(self, timeout_s: float, period_s: float = 0.01) -> None:
        """Block until the solver thread is idle (no request left, its bookkeeping done).

        Raises
        ------
        RuntimeError
            When the last solve failed (with its reason) or after ``timeout_s`` (s).
        """
        t_end = time.monotonic() + timeout_s
        while not self._idle.wait(period_s) or self._job is not None:
            if time.monotonic() > t_end:
                raise RuntimeError(f"solve took more than {timeout_s} s")
        if self._last_failed:
            raise RuntimeError(f"solve failed: {self._last_error}")

    # ------------------------------------------------------------------ diagnostics
    def status_reports(self, wall_elapsed_s: float | None = None) -> list:
        """The node's statuses now, ROS-free (:func:`rotor_sim.sim_status.sim_reports`).

        Parameters
        ----------
        wall_elapsed_s : float, optional
            Wall time since the stream started, s (for the achieved real-time factor;
            left out when not given).
        """
        with self._lock:
            req_faults = self._requested[1]
        solver = SolverState(
            solving=self.solving, requested_faults=req_faults,
            request_failed=self._request_failed, last_failed=self._last_failed,
            failed_request=self._failed_request, last_error=self._last_error,
            last_solve_time_s=self._last_solve_time, solves_ok=self._solves_ok,
            solves_failed=self._solves_failed)
        publishing = PublishingState(self.sim_time, self._rtf, self.samples_published,
                                     self.blocks_skipped, wall_elapsed_s)
        reports = sim_reports(self.get_name(), self.stream, solver, publishing, self.stamp_ns)
        if self._player is not None:
            reports.append(mission_report(self.get_name(), self._player.mission,
                                          self._mission_state))
        return reports

    def diagnostics(self, stamp_ns: int | None = None, wall_elapsed_s: float | None = None):
        """The node's DiagnosticArray now (also published at 1 Hz of stream time).

        Parameters
        ----------
        stamp_ns : int, optional
            Header stamp, ns (default: the stamp of the last sample streamed).
        wall_elapsed_s : float, optional
            Wall time since the stream started, s (see :meth:`status_reports`).

        Returns
        -------
        DiagnosticArray
            Ground truth, solver and stream statuses (see :mod:`rotor_sim.sim_status`).
        """
        if stamp_ns is None:
            stamp_ns = self.stamp_ns(max(self.stream.next_index - 1, 0))
        return to_diagnostic_array(self.status_reports(wall_elapsed_s), stamp_ns)

    def publish_diagnostics(self, stamp_ns=None, wall_elapsed_s=None):
        self.sim_publishers.diagnostics(self.diagnostics(stamp_ns, wall_elapsed_s))


def main(args=None):
    """Console script / ``ros2 run sh60_rotor rotor_sim_node``. Exit 0 on SIGINT/SIGTERM, 2
    on an invalid start-up configuration (the reason is printed)."""
    limit_blas_on_physics_load(1)
    return runtime.run(lambda stop: RotorSimNode(), NODE_NAME, args, blas_threads=None)


if __name__ == "__main__":
    raise SystemExit(main())
