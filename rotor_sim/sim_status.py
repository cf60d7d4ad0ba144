"""The sim node's ``/diagnostics`` content, ROS-free: :func:`sim_reports`.

Three :class:`~rotor_sim.status.StatusReport` s, named ``"<node name>: <task>"``
(:func:`rotor_sim.wire.status_name`, so renamed instances are told apart):

* ``ground truth`` (hardware ``main_rotor``) -- what streams, keys and levels of the codec
  :func:`rotor_sim.truth.encode_truth`;
* ``solver`` (``main_rotor``) -- trim of the streamed solution (deg, inflow), solve
  counts and times (s), the last request and error; ERROR while the last solve failed;
* ``stream`` (``main_rotor/sensors``) -- the emulated data acquisition: time mode, rates
  (Hz, rad/s), counters, stream time (s), real-time factors, noise levels
  (``noise.<channel>_<unit key>``), drift and drop probability.

Numbers are plain numbers with the unit in the key (:func:`rotor_sim.status.value_pairs`);
a value not known (no solve yet, no wall time) is left out, never ``nan``.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from . import truth, wire
from .flight import FlightCondition
from .status import ERROR, OK, StatusReport, value_pairs
from .stream import NOISE_CHANNELS, PeriodicStream

__all__ = ["ActiveConfiguration", "PublishingState", "SolverState", "sim_reports"]


@dataclass(frozen=True)
class ActiveConfiguration:
    """What a solution streams: the tag the stream carries for each solution.

    ``trim_deg``: the trim (``theta0``, ``theta1c``, ``theta1s``, ``pitch``, ``roll`` in
    deg; inflow ``lambda0``, ``lambda_c``, ``lambda_s`` dimensionless); ``solve_time_s``:
    wall time of its solve, s.
    """

    generation: int
    flight: FlightCondition
    faults: tuple
    trim_deg: dict
    converged: bool
    solve_time_s: float
    iterations: int
    rotor_solves: int
    #: the track-and-balance adjustments streamed (rotor_sim.adjustments.Adjustment)
    adjustments: tuple = ()


@dataclass(frozen=True)
class SolverState:
    """The node's solver bookkeeping at one instant.

    ``solving``: a requested configuration is not yet solved or switched in;
    ``requested_faults``: FaultSpecs last requested; ``request_failed``: that request
    failed to solve; ``last_failed``: the last solve failed (``failed_request`` its
    FaultSpecs, ``last_error`` its reason, ``""`` when none); ``last_solve_time_s``: wall
    time of the last solve, s (NaN before the first).
    """

    solving: bool
    requested_faults: tuple
    request_failed: bool
    last_failed: bool
    failed_request: tuple
    last_error: str
    last_solve_time_s: float
    solves_ok: int
    solves_failed: int


@dataclass(frozen=True)
class PublishingState:
    """The publishing loop's counters: ``sim_time`` (simulated time, else wall clock),
    ``real_time_factor`` (target; 0 = flat out), ``wall_elapsed_s`` (wall time since the
    stream started, s; None = not known: the achieved factor is left out)."""

    sim_time: bool
    real_time_factor: float
    samples_published: int
    blocks_skipped: int
    wall_elapsed_s: float | None = None


def flying_text(tag: ActiveConfiguration) -> str:
    """What a configuration streams, for the log: ``mu 0.300, C_T/sigma 0.0726; faults:
    torsion_crack on blade 3 (...)`` (or ``healthy rotor``), then the adjustments."""
    f = tag.flight
    faults = "; ".join(truth.FaultTruth.from_spec(s).words() if not isinstance(
        s, truth.FaultTruth) else s.words() for s in tag.faults)
    text = (f"mu {f.advance_ratio:.3f}, C_T/sigma {f.thrust_coefficient_over_solidity:.4f}; "
            + (f"faults: {faults}" if faults else "healthy rotor (no faults)"))
    if tag.adjustments:
        text += "; adjustments: " + ", ".join(
            f"{a.kind} blade {a.blade} {float(a.amount):+g}" for a in tag.adjustments)
    return text


def _kinds(specs) -> str:
    return ",".join(s.kind for s in specs) or "none"


def sim_reports(node_name: str, stream: PeriodicStream, solver: SolverState,
                publishing: PublishingState, stamp_ns: Callable[[int], int]
                ) -> list[StatusReport]:
    """The sim's three statuses now (see the module docstring).

    Parameters
    ----------
    node_name : str
        The node's name (the status names' prefix).
    stream : PeriodicStream
        The stream; its ``active_tag`` is an :class:`ActiveConfiguration`.
    solver : SolverState
    publishing : PublishingState
    stamp_ns : callable
        Stamp (ns) of a sample number (for the truth's ``active_since_stamp_ns``).

    Returns
    -------
    list of StatusReport
        Ground truth, solver, stream.
    """
    st = stream
    tag: ActiveConfiguration = st.active_tag
    solving, failed = solver.solving, solver.request_failed
    switch = st.switches[-1]
    level, message, pairs = truth.encode_truth(
        tag.faults, advance_ratio=tag.flight.advance_ratio,
        thrust_coefficient_over_solidity=tag.flight.thrust_coefficient_over_solidity,
        configuration=tag.generation, since_revolution=switch.revolution,
        since_stamp_ns=stamp_ns(switch.index), change_pending=solving,
        requested_faults=solver.requested_faults, request_failed=failed,
        adjustments=tuple(tag.adjustments), n_blades=st.n_blades)
    status_truth = StatusReport(wire.status_name(node_name, wire.TASK_TRUTH), level, message,
                                list(pairs), wire.HW_ROTOR)
    # solver
    td = tag.trim_deg
    if solver.last_failed:
        s_level = ERROR
        s_message = (f"solve of the requested configuration (faults: "
                     f"{_kinds(solver.failed_request)}) failed, streaming the last good "
                     "solution: " + solver.last_error)
    else:
        s_level = OK
        s_message = ("solving the requested configuration" if solving else
                     f"trim converged ({tag.solve_time_s:.2f} s)")
    status_solver = StatusReport(wire.status_name(node_name, wire.TASK_SOLVER), s_level,
                                 s_message, value_pairs([
        ("state", "solving" if solving else ("failed" if failed else "idle")),
        ("trim_converged", bool(tag.converged)),
        ("collective_theta0_deg", td["theta0"]), ("cyclic_theta1c_deg", td["theta1c"]),
        ("cyclic_theta1s_deg", td["theta1s"]),
        ("fuselage_pitch_nose_down_deg", td["pitch"]), ("fuselage_roll_deg", td["roll"]),
        ("lambda0", td["lambda0"]), ("lambda_c", td["lambda_c"]),
        ("lambda_s", td["lambda_s"]),
        ("trim_iterations", tag.iterations), ("rotor_solves", tag.rotor_solves),
        ("solve_time_s", tag.solve_time_s), ("last_solve_time_s", solver.last_solve_time_s),
        ("solves_ok", solver.solves_ok), ("solves_failed", solver.solves_failed),
        ("requested_faults", _kinds(solver.requested_faults)),
        ("request_failed", bool(failed)),
        ("last_error", solver.last_error or "none")]), wire.HW_ROTOR)
    # stream (the emulated data acquisition)
    pub = publishing
    sim_s = st.next_index * st.sample_period_s
    achieved = sim_s / pub.wall_elapsed_s if pub.wall_elapsed_s else None
    status_stream = StatusReport(
        wire.status_name(node_name, wire.TASK_STREAM), OK,
        f"{'simulated' if pub.sim_time else 'wall-clock'} time, "
        f"{st.samples_per_rev}/rev at {st.sample_rate_hz:.1f} Hz", value_pairs([
            ("time_mode", "sim" if pub.sim_time else "wall"),
            ("samples_per_rev", st.samples_per_rev), ("sample_rate_hz", st.sample_rate_hz),
            ("rotor_speed_nominal_rad_s", st.omega_nominal),
            ("samples_published", pub.samples_published),
            ("samples_dropped", st.samples_dropped),
            ("blocks_skipped", pub.blocks_skipped),
            ("revolution", st.next_index // st.samples_per_rev),
            ("stream_time_s", sim_s), ("real_time_factor_target", pub.real_time_factor),
            ("real_time_factor_achieved", achieved),
            *[(f"noise.{c}_{truth.unit_key(u)}", float(st.realism.noise.get(c, 0.0)))
              for c, u in NOISE_CHANNELS.items()],
            ("rotor_speed_drift_fraction", float(st.realism.rotor_speed_drift)),
            ("drop_probability", float(st.realism.drop_probability))]), wire.HW_SENSORS)
    return [status_truth, status_solver, status_stream]
