"""``rotor_sim_node``: streams the trimmed rotor solution as an instrumented rotor.

Thin ROS 2 adapter over :mod:`rotor_sim.stream` (sampling), :mod:`rotor_sim.sim_params` /
:mod:`rotor_sim.fault_params` (parameter schema and validation) and
:func:`rotor_sim.api.solve_with_faults` (the physics). Topics (SI, REP-103):

* ``/rotor/hub_wrench`` -- geometry_msgs/WrenchStamped, frame ``rotor_hub`` (x forward,
  y left, z up; non-rotating): summed hub forces (N) and moments (N m);
* ``/rotor/blade_tip_state`` -- sensor_msgs/JointState: ``rotor/azimuth`` (blade-1 azimuth,
  rad in [0, 2 pi), velocity Omega rad/s), then per blade ``blade_<k>/tip_flap``,
  ``blade_<k>/tip_lag`` (m, m/s), ``blade_<k>/tip_twist`` (rad, rad/s);
* ``/rotor/blade_loads`` -- sensor_msgs/JointState efforts: per blade
  ``blade_<k>/pitch_link`` (N), ``blade_<k>/lag_damper`` (N), ``blade_<k>/flap_moment_15``
  (N m at 15 % span);
* ``/diagnostics`` -- 1 Hz (stream time): ``<node name>: ground truth`` (what streams, keys
  of :mod:`rotor_sim.truth`), ``<node name>: solver``, ``<node name>: stream`` (names from
  :func:`rotor_sim.wire.status_name`, so renamed instances are told apart); ``hardware_id``
  ``main_rotor`` (truth, solver) and ``main_rotor/sensors`` (stream); numbers are plain
  numbers with the unit in the key (``solve_time_s``, ``noise.tip_flap_m``); a value that
  is not known (e.g. no solve yet) is left out, never ``nan``;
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
Parameter changes are validated in the set-parameters callback; flight-condition and fault
changes are solved in a background thread and switched in at a revolution boundary.
"""
from __future__ import annotations

import math
import threading
import time
import traceback
from dataclasses import dataclass

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .. import api, truth, wire
from ..sim_params import (
    all_parameter_specs,
    coerce_parameter,
    unknown_parameter_reason,
    validate_parameters,
)
from ..stream import NOISE_CHANNELS, PeriodicStream
from ..trim import FlightCondition
from . import runtime

NODE_NAME = wire.SIM_NODE
DATA_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)
WALL_WAKE_S = 0.02
CLOCK_TICKS_PER_REV = 4
SOLVE_DEBOUNCE_S = 0.05
_TYPES = {
    "bool": ParameterType.PARAMETER_BOOL, "integer": ParameterType.PARAMETER_INTEGER,
    "double": ParameterType.PARAMETER_DOUBLE, "string": ParameterType.PARAMETER_STRING,
    "integer_array": ParameterType.PARAMETER_INTEGER_ARRAY,
    "string_array": ParameterType.PARAMETER_STRING_ARRAY,
}
_PTYPES = {"bool": Parameter.Type.BOOL, "integer": Parameter.Type.INTEGER,
           "double": Parameter.Type.DOUBLE, "string": Parameter.Type.STRING,
           "integer_array": Parameter.Type.INTEGER_ARRAY,
           "string_array": Parameter.Type.STRING_ARRAY}


@dataclass(frozen=True)
class ActiveConfiguration:
    """What a solution streams: the tag the stream carries for each solution."""

    generation: int
    flight: FlightCondition
    faults: tuple
    trim_deg: dict
    converged: bool
    solve_time_s: float
    iterations: int
    rotor_solves: int


def descriptor_for(spec) -> ParameterDescriptor:
    d = ParameterDescriptor(name=spec.name, type=_TYPES[spec.type], description=spec.description,
                            read_only=spec.read_only)
    notes = []
    if spec.unit:
        notes.append(f"unit: {spec.unit}")
    if spec.range is not None:
        if spec.type == "double":
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.range[0]),
                                                         to_value=float(spec.range[1]), step=0.0)]
        elif spec.type == "integer":
            d.integer_range = [IntegerRange(from_value=int(spec.range[0]),
                                            to_value=int(spec.range[1]), step=1)]
        else:
            notes.append(f"each element within [{spec.range[0]}, {spec.range[1]}]")
    if spec.choices:
        notes.append("choices: " + ", ".join(spec.choices))
    if spec.runtime and not spec.read_only:
        notes.append(f"runtime change: {spec.runtime}")
    d.additional_constraints = "; ".join(notes)
    return d


def to_parameters(values: dict) -> list:
    """``{name: value}`` -> rclpy Parameters typed by the node's schema (ints for doubles
    become floats, lists get their array type even when empty)."""
    specs = {s.name: s for s in all_parameter_specs()}
    out = []
    for name, v in values.items():
        s = specs.get(name)
        if s is None:
            out.append(Parameter(name, value=v))
            continue
        if s.type == "double" and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        elif s.type in ("integer_array", "string_array"):
            v = list(v)
        out.append(Parameter(name, _PTYPES[s.type], v))
    return out


def _plain(v):
    if isinstance(v, (list, tuple)) or hasattr(v, "tolist"):
        return list(v.tolist() if hasattr(v, "tolist") else v)
    return v


def _kv(key, value) -> KeyValue:
    return KeyValue(key=key, value=truth.fmt(value))


def _known(pairs) -> list:
    """KeyValues of ``(key, value)`` pairs, leaving out unknown values (None, NaN)."""
    return [_kv(k, v) for k, v in pairs
            if v is not None and not (isinstance(v, float) and not math.isfinite(v))]


class UndeclaredParameterError(ParameterNotDeclaredException):
    """rclpy's refusal of an undeclared parameter, with a reason that names it (rclpy
    7.1.6's own names nothing) and points at the node's parameter list."""

    def __init__(self, message: str):
        Exception.__init__(self, message)


def _finite_solution(sol) -> bool:
    L = sol.loads
    arrays = (L.hub_force_n, L.hub_moment_n_m, L.pitch_link_n, L.lag_damper_n,
              L.flap_moment_15_n_m, L.tip_flap_m, L.tip_lag_m, L.tip_twist_rad)
    return all(np.all(np.isfinite(a)) for a in arrays) and np.all(np.isfinite(sol.trim.x))


limit_blas_threads = runtime.limit_blas_threads


_BASELINES: dict = {}
_BASELINES_LOCK = threading.Lock()


def baseline_solution(flight: FlightCondition = FlightCondition()):
    """The undamaged trimmed solution at ``flight``, solved once per process and shared
    (by every sim node of the process, e.g. the in-process demo and tests)."""
    with _BASELINES_LOCK:
        base = _BASELINES.get(flight)
        if base is None:
            base = api.solve_rotor(flight=flight)
            if not base.converged or not _finite_solution(base):
                raise RuntimeError(f"baseline trim did not converge at {flight}")
            _BASELINES[flight] = base
        return base


class RotorSimNode(Node):
    """The instrumented-rotor emulator.

    ``RotorSimNode(parameters={...})`` (values as Python objects, typed by the schema) or
    ``RotorSimNode(parameter_overrides=[Parameter, ...])``; command-line ``--ros-args -p``
    and ``--params-file`` work as for any node. Start-up solves the configuration
    synchronously (about a second) and raises ``ValueError`` on an invalid configuration.
    ``autostart=False`` defers the publishing thread to :meth:`start`.
    """

    #: samples per block when running flat out in simulated time (``real_time_factor``
    #: 0); ``None`` = four revolutions. A pending solution switches in at the first
    #: revolution boundary of the next block, so the dataset generator uses short blocks.
    flat_out_block_samples: int | None = None

    def __init__(self, parameters: dict | None = None, *, autostart: bool = True,
                 node_name: str = NODE_NAME, **node_kwargs):
        overrides = list(node_kwargs.pop("parameter_overrides", None) or [])
        overrides += to_parameters(parameters or {})
        super().__init__(node_name, parameter_overrides=overrides, **node_kwargs)
        try:
            self._setup(autostart)
        except BaseException:
            super().destroy_node()          # a refused configuration leaves no node behind
            raise

    def _setup(self, autostart):
        self._specs = {s.name: s for s in all_parameter_specs()}
        self._declare_all()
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
        self._stop = threading.Event()
        self._solving = False
        self._last_error = ""
        self._last_failed = False          # the last solve failed (solver status ERROR)
        self._failed_request = ()          # the faults of that solve
        self._request_failed = False       # ... and it was the latest request (truth WARN)
        self._last_solve_time = float("nan")
        self._solves_ok = 0
        self._solves_failed = 0
        self._requested = (cfg.flight, tuple(cfg.faults))
        self._diag_dirty = True
        # initial solution (synchronous: the first sample already shows the configuration)
        base = self._baseline(cfg.flight)
        sol, tag = base, self._tag(0, cfg.flight, (), base)
        if cfg.faults:
            try:
                sol, tag = self._solve(0, cfg.flight, tuple(cfg.faults))
            except Exception as e:      # start streaming the healthy rotor, report ERROR
                self._record_failure(e, cfg.faults)
        self.stream = PeriodicStream(sol, cfg.samples_per_rev, cfg.realism, tag=tag)
        # publishers
        self.pub_wrench = self.create_publisher(WrenchStamped, wire.HUB_WRENCH, DATA_QOS)
        self.pub_tip = self.create_publisher(JointState, wire.TIP_STATE, DATA_QOS)
        self.pub_loads = self.create_publisher(JointState, wire.BLADE_LOADS, DATA_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS, 10)
        self.pub_clock = (self.create_publisher(Clock, wire.CLOCK, 10) if self.sim_time
                          else None)
        nb = self.stream.n_blades
        self.tip_names = wire.tip_joint_names(nb)
        self.load_names = wire.load_joint_names(nb)
        name = self.get_name()
        self.status_truth = wire.status_name(name, wire.TASK_TRUTH)
        self.status_solver = wire.status_name(name, wire.TASK_SOLVER)
        self.status_stream = wire.status_name(name, wire.TASK_STREAM)
        self._refusals = threading.local()
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.srv_clear = self.create_service(Trigger, "~/clear_faults", self._on_clear_faults)
        # stream bookkeeping
        self.start_ns = time.time_ns()
        self.samples_published = 0
        self.publish_cpu_s = 0.0       # CPU time of the publishing thread so far
        self.blocks_skipped = 0
        self._sim_time_s = 0.0
        self._next_diag_s = 0.0
        self._pace = (0, time.monotonic())
        self._solver_thread = threading.Thread(target=self._solver_loop, daemon=True,
                                               name="rotor_sim solver")
        self._pub_thread = threading.Thread(target=self._publish_loop, daemon=True,
                                            name="rotor_sim publisher")
        self._solver_thread.start()
        if autostart:
            self.start()

    # ------------------------------------------------------------------ parameters
    def _declare_all(self):
        # start-up values (``-p``, ``--params-file``, launch) get the same conversions as
        # runtime changes: an empty list of any type, a plain string for ``faults``, ...
        for name, ov in list(self._parameter_overrides.items()):
            s = self._specs.get(name)
            if s is None or ov.type_ == Parameter.Type.NOT_SET:
                continue
            v = coerce_parameter(s, _plain(ov.value))
            if isinstance(v, list) and not v:
                # rclpy re-types an override's value from the value itself at declaration
                # (an empty list becomes a BYTE_ARRAY): leave the empty default instead
                if list(s.default) != v:
                    validate_parameters({name: v})          # raises the reason
                del self._parameter_overrides[name]
                continue
            self._parameter_overrides[name] = Parameter(name, _PTYPES[s.type], v)
        for name, s in self._specs.items():
            d = descriptor_for(s)
            if s.type == "string_array":      # an empty default needs its type spelled out
                p = self.declare_parameter(name, Parameter.Type.STRING_ARRAY, d)
                if p.type_ == Parameter.Type.NOT_SET:
                    self.set_parameters([Parameter(name, Parameter.Type.STRING_ARRAY,
                                                   list(s.default))])
            else:
                self.declare_parameter(name, s.default, d)

    def _current_values(self) -> dict:
        return {n: _plain(self.get_parameter(n).value) for n in self._specs}

    def _pre_set_parameters(self, params) -> list:
        """Before rclpy's type and range checks: refuse undeclared names with a clear
        reason; convert what the ROS tools send for a value (an empty list of any type, an
        integer for a double, a string for ``faults``); a value that cannot be converted is
        replaced by the current one and refused by :meth:`_on_set_parameters` with a
        reason naming the parameter (rclpy's own type message names none)."""
        reasons = {}
        self._refusals.reasons = reasons
        undeclared = [p.name for p in params if not self.has_parameter(p.name)]
        if undeclared:
            raise UndeclaredParameterError(
                unknown_parameter_reason(undeclared, self.get_fully_qualified_name()))
        out = []
        for p in params:
            s = self._specs.get(p.name)
            if s is None or p.type_ == Parameter.Type.NOT_SET:
                out.append(p)
                continue
            try:
                v = coerce_parameter(s, _plain(p.value))
            except ValueError as e:
                reasons[p.name] = str(e)
                v = _plain(self.get_parameter(p.name).value)
            out.append(Parameter(p.name, _PTYPES[s.type], v))
        return out

    def _on_set_parameters(self, params) -> SetParametersResult:
        reasons = getattr(self._refusals, "reasons", None) or {}
        self._refusals.reasons = {}
        bad = [reasons[p.name] for p in params if p.name in reasons]
        if bad:
            return SetParametersResult(successful=False, reason="; ".join(bad))
        values = self._current_values()
        changed = {}
        for p in params:
            if p.name not in self._specs:
                continue                      # use_sim_time etc.: rclpy's business
            changed[p.name] = _plain(p.value)
        values.update(changed)
        try:
            cfg = validate_parameters(values)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        if "real_time_factor" in changed and not self.sim_time and cfg.real_time_factor != 1.0:
            return SetParametersResult(
                successful=False,
                reason="real_time_factor must stay 1.0 in wall-clock time; start the node "
                       "with publish_clock:=true (or a real_time_factor != 1) for simulated time")
        # accepted: apply
        if any(k.startswith("noise.") for k in changed):
            self.stream.set_noise(cfg.realism.noise)
        if "drop_probability" in changed:
            self.stream.set_drop_probability(cfg.realism.drop_probability)
        if "real_time_factor" in changed:
            self._rtf = cfg.real_time_factor
            self._pace = (self.stream.next_index, time.monotonic())
        request = (cfg.flight, tuple(cfg.faults))
        if request != self._requested:     # flight condition or an active fault changed
            self._request_solve(request)
        self._cfg = cfg
        self._diag_dirty = True
        return SetParametersResult(successful=True)

    def clear_faults(self) -> tuple:
        """Request the healthy rotor through the parameter machinery (the ``faults``
        parameter then reads ``[]``); what ``~/clear_faults`` does.

        Returns
        -------
        tuple
            ``(success, message)``.
        """
        before = list(_plain(self.get_parameter("faults").value))
        res = self.set_parameters([Parameter("faults", Parameter.Type.STRING_ARRAY, [])])[0]
        if not res.successful:
            return False, f"faults not cleared: {res.reason}"
        streaming = [f.kind for f in self.stream.active_tag.faults]
        if not before and not streaming:
            return True, "no faults were set: the healthy rotor is streaming"
        return True, ("faults cleared (were: " + (", ".join(before) or "none")
                      + "; streaming: " + (", ".join(streaming) or "none")
                      + "): the healthy rotor switches in at a revolution boundary once "
                      "solved (the ground truth status shows when)")

    def _on_clear_faults(self, request, response):
        response.success, response.message = self.clear_faults()
        return response

    # ------------------------------------------------------------------ solving
    def _request_solve(self, request):
        with self._lock:
            self._generation += 1
            self._requested = request
            self._job = (self._generation, *request)
            self._request_failed = False
        self._job_event.set()

    def _baseline(self, flight):
        return baseline_solution(flight)

    def _tag(self, gen, flight, faults, sol):
        return ActiveConfiguration(gen, flight, tuple(faults), sol.trim_deg, sol.converged,
                                   sol.solve_time_s, sol.trim.iterations, sol.trim.rotor_solves)

    def _solve(self, gen, flight, faults):
        t0 = time.perf_counter()
        base = self._baseline(flight)
        sol = api.solve_with_faults(list(faults), flight=flight, baseline=base)
        self._last_solve_time = time.perf_counter() - t0
        if not sol.converged:
            raise RuntimeError("trim did not converge (max |residual| "
                               f"{float(np.max(np.abs(sol.trim.residual))):.2e})")
        if not _finite_solution(sol):
            raise RuntimeError("solution has non-finite values")
        return sol, self._tag(gen, flight, faults, sol)

    def _record_failure(self, e, faults=(), latest: bool = True):
        if latest:                         # set before the ERROR, so readers see both
            self._request_failed = True
        self._last_failed = True
        self._failed_request = tuple(faults)
        self._solves_failed += 1
        self._last_error = f"{type(e).__name__}: {e}"
        self.get_logger().error(f"solve failed, keeping the last good solution: {self._last_error}")

    def _solver_loop(self):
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
            gen, flight, faults = job
            self._diag_dirty = True
            try:
                sol, tag = self._solve(gen, flight, faults)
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

    @property
    def solving(self) -> bool:
        """True while a requested configuration is not yet solved or switched in."""
        with self._lock:
            return self._solving or self._job is not None or self.stream.pending

    @property
    def active(self) -> ActiveConfiguration:
        return self.stream.active_tag

    # ------------------------------------------------------------------ publishing
    def start(self):
        if not self._pub_thread.is_alive():
            self.start_ns = time.time_ns()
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
        return self.start_ns + int(round(index * self.stream.sample_period_s * 1e9))

    def _publish_loop(self):
        try:
            self._run()
        except Exception as e:  # noqa: BLE001 - shutdown races end the loop quietly
            if not self._stop.is_set() and rclpy.ok(context=self.context):
                self.get_logger().error(f"publishing stopped: {type(e).__name__}: {e}")

    def _run(self):
        st = self.stream
        dt = st.sample_period_s
        N = st.samples_per_rev
        tick = max(1, N // CLOCK_TICKS_PER_REV)      # /clock every ``tick`` samples
        stamp = TimeMsg()
        wrench = WrenchStamped()
        wrench.header.frame_id = wire.HUB_FRAME
        wrench.header.stamp = stamp
        tip = JointState()
        tip.header.stamp = stamp
        tip.name = self.tip_names
        loads = JointState()
        loads.header.stamp = stamp
        loads.name = self.load_names
        clock = Clock()
        force, torque = wrench.wrench.force, wrench.wrench.torque
        pw, pt, pl = self.pub_wrench.publish, self.pub_tip.publish, self.pub_loads.publish
        pc = self.pub_clock.publish if self.sim_time else None
        wall_t0 = time.monotonic()
        cpu_t0 = time.thread_time()
        while not self._stop.is_set():
            self.publish_cpu_s = time.thread_time() - cpu_t0
            k0 = st.next_index
            if self.sim_time:
                n = self.flat_out_block_samples or 4 * N   # flat out: 4 revs per block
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
            b = st.next_block(n)
            self._sim_time_s = (k0 + n) * dt
            m = len(b)
            nb = st.n_blades
            pos = np.empty((m, 1 + 3 * nb))          # message layouts (see the names)
            vel = np.empty((m, 1 + 3 * nb))
            eff = np.empty((m, 3 * nb))
            hub = np.empty((m, 6))
            pos[:, 0], vel[:, 0] = b.azimuth, b.omega
            pos[:, 1::3], pos[:, 2::3], pos[:, 3::3] = b.tip_flap, b.tip_lag, b.tip_twist
            vel[:, 1::3], vel[:, 2::3], vel[:, 3::3] = (b.tip_flap_rate, b.tip_lag_rate,
                                                        b.tip_twist_rate)
            eff[:, 0::3], eff[:, 1::3], eff[:, 2::3] = b.pitch_link, b.lag_damper, b.flap_moment_15
            hub[:, :3], hub[:, 3:] = b.hub_force, b.hub_moment
            if not (np.isfinite(pos).all() and np.isfinite(vel).all()
                    and np.isfinite(eff).all() and np.isfinite(hub).all()):
                self.blocks_skipped += 1          # never publish NaN
                self.get_logger().error("non-finite samples skipped", throttle_duration_sec=5)
                continue
            P, V, E, H = pos.tolist(), vel.tolist(), eff.tolist(), hub.tolist()
            t_ns = (np.rint(b.time_s * 1e9).astype(np.int64) + self.start_ns).tolist()
            if pc is not None:
                # clock ticks at fixed sample numbers, whatever is dropped: before the samples
                # of a tick interval, /clock jumps to that interval's last stamp
                ticks = np.arange(-(-k0 // tick) * tick, k0 + n, tick)
                if ticks.size == 0 or ticks[0] != k0:
                    ticks = np.concatenate([[k0], ticks])
                at = np.searchsorted(b.index, ticks).tolist()
                clk = [self.stamp_ns(min(int(t) + tick, k0 + n) - 1) for t in ticks]
                segments = list(zip(at, at[1:] + [m], clk))
            else:
                segments = [(0, m, None)]
            for lo, hi, c_ns in segments:
                if c_ns is not None:
                    clock.clock.sec, clock.clock.nanosec = divmod(c_ns, 1_000_000_000)
                    pc(clock)
                for i in range(lo, hi):
                    stamp.sec, stamp.nanosec = divmod(t_ns[i], 1_000_000_000)
                    h = H[i]
                    force.x, force.y, force.z = h[0], h[1], h[2]
                    torque.x, torque.y, torque.z = h[3], h[4], h[5]
                    tip.position = P[i]
                    tip.velocity = V[i]
                    loads.effort = E[i]
                    pw(wrench)
                    pt(tip)
                    pl(loads)
            self.samples_published += m
            if self._diag_dirty or self._sim_time_s >= self._next_diag_s:
                self._diag_dirty = False
                if self._sim_time_s >= self._next_diag_s:
                    self._next_diag_s = math.floor(self._sim_time_s) + 1.0
                self.publish_diagnostics(self.stamp_ns(k0 + n - 1), time.monotonic() - wall_t0)

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self, stamp_ns: int | None = None, wall_elapsed_s: float | None = None):
        """The node's DiagnosticArray now (also published at 1 Hz of stream time).

        Parameters
        ----------
        stamp_ns : int, optional
            Header stamp (default: the stamp of the last sample streamed).
        wall_elapsed_s : float, optional
            Wall time since the stream started (for the achieved real-time factor; left
            out when not given).

        Returns
        -------
        DiagnosticArray
            Ground truth, solver and stream statuses (see the module docstring).
        """
        st = self.stream
        tag: ActiveConfiguration = st.active_tag
        arr = DiagnosticArray()
        if stamp_ns is None:
            stamp_ns = self.stamp_ns(max(st.next_index - 1, 0))
        arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        solving = self.solving
        req_flight, req_faults = self._requested
        failed = self._request_failed
        # ground truth: what is being streamed (rotor_sim.truth is the codec)
        switch = st.switches[-1]
        level, message, pairs = truth.encode_truth(
            tag.faults, advance_ratio=tag.flight.advance_ratio,
            thrust_coefficient_over_solidity=tag.flight.thrust_coefficient_over_solidity,
            configuration=tag.generation, since_revolution=switch.revolution,
            since_stamp_ns=self.stamp_ns(switch.index), change_pending=solving,
            requested_faults=req_faults, request_failed=failed)
        status_truth = DiagnosticStatus(
            name=self.status_truth, hardware_id=wire.HW_ROTOR, level=bytes([level]),
            message=message, values=[KeyValue(key=k, value=v) for k, v in pairs])
        # solver
        solver = DiagnosticStatus(name=self.status_solver, hardware_id=wire.HW_ROTOR)
        td = tag.trim_deg
        req_kinds = ",".join(s.kind for s in req_faults) or "none"
        if self._last_failed:
            solver.level = DiagnosticStatus.ERROR
            failed_kinds = ",".join(s.kind for s in self._failed_request) or "none"
            solver.message = (f"solve of the requested configuration (faults: {failed_kinds}) "
                              "failed, streaming the last good solution: " + self._last_error)
        else:
            solver.level = DiagnosticStatus.OK
            solver.message = ("solving the requested configuration" if solving else
                              f"trim converged ({tag.solve_time_s:.2f} s)")
        solver.values = _known([
            ("state", "solving" if solving else ("failed" if failed else "idle")),
            ("trim_converged", bool(tag.converged)),
            ("collective_theta0_deg", td["theta0"]), ("cyclic_theta1c_deg", td["theta1c"]),
            ("cyclic_theta1s_deg", td["theta1s"]),
            ("fuselage_pitch_nose_down_deg", td["pitch"]), ("fuselage_roll_deg", td["roll"]),
            ("lambda0", td["lambda0"]), ("lambda_c", td["lambda_c"]),
            ("lambda_s", td["lambda_s"]),
            ("trim_iterations", tag.iterations), ("rotor_solves", tag.rotor_solves),
            ("solve_time_s", tag.solve_time_s), ("last_solve_time_s", self._last_solve_time),
            ("solves_ok", self._solves_ok), ("solves_failed", self._solves_failed),
            ("requested_faults", req_kinds), ("request_failed", bool(failed)),
            ("last_error", self._last_error or "none")])
        # stream (the emulated data acquisition)
        stream = DiagnosticStatus(name=self.status_stream, hardware_id=wire.HW_SENSORS,
                                  level=DiagnosticStatus.OK)
        sim_s = st.next_index * st.sample_period_s
        achieved = sim_s / wall_elapsed_s if wall_elapsed_s else None
        stream.message = (f"{'simulated' if self.sim_time else 'wall-clock'} time, "
                          f"{st.samples_per_rev}/rev at {st.sample_rate_hz:.1f} Hz")
        stream.values = _known([
            ("time_mode", "sim" if self.sim_time else "wall"),
            ("samples_per_rev", st.samples_per_rev), ("sample_rate_hz", st.sample_rate_hz),
            ("rotor_speed_nominal_rad_s", st.omega_nominal),
            ("samples_published", self.samples_published),
            ("samples_dropped", st.samples_dropped), ("blocks_skipped", self.blocks_skipped),
            ("revolution", st.next_index // st.samples_per_rev),
            ("stream_time_s", sim_s), ("real_time_factor_target", self._rtf),
            ("real_time_factor_achieved", achieved),
            *[(f"noise.{c}_{truth.unit_key(u)}", float(st.realism.noise.get(c, 0.0)))
              for c, u in NOISE_CHANNELS.items()],
            ("rotor_speed_drift_fraction", float(st.realism.rotor_speed_drift)),
            ("drop_probability", float(st.realism.drop_probability))])
        arr.status = [status_truth, solver, stream]
        return arr

    def publish_diagnostics(self, stamp_ns=None, wall_elapsed_s=None):
        self.pub_diag.publish(self.diagnostics(stamp_ns, wall_elapsed_s))


def main(args=None):
    """Console script / ``ros2 run sh60_rotor rotor_sim_node``. Exit 0 on SIGINT/SIGTERM, 2
    on an invalid start-up configuration (the reason is printed)."""
    return runtime.run(lambda stop: RotorSimNode(), NODE_NAME, args)


if __name__ == "__main__":
    raise SystemExit(main())
