"""Flying a :class:`~rotor_sim.mission.Mission` in the sim, ROS-free: :class:`MissionPlayer`.

The sim node asks the player, before each block of samples, what to stream at the
mission time of that block (its stream time since the start: mission time runs with the
sim's own clock, simulated or wall). The answer (:class:`MissionState`) is the flight
condition to trim and the faults present; the node requests a solve when it differs from
the last one, exactly as a parameter change does, and the stream switches the solution in
at a revolution boundary.

* A **hold** streams its condition for the whole segment.
* A **ramp** is flown as a staircase of steady trims: one every :data:`RAMP_RETRIM_REVS`
  revolutions, at the ramp's condition at the middle of that step (the least-error
  constant over the step), rounded to :data:`RAMP_GRID` (so repeated flights reuse the
  trims cached on disk).
* **Faults** are added at their mission time and stay (:meth:`Mission.faults_at`).
* At the **end** the last segment's end condition and the faults are held (the stream
  keeps running; the status says ``ended``).

:func:`mission_report` is the ``<node>: mission`` status (keys :data:`rotor_sim.wire.MISSION_KEYS`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import wire
from .flight import FlightCondition
from .mission import Mission
from .status import OK, StatusReport, value_pairs

__all__ = ["RAMP_GRID", "RAMP_RETRIM_REVS", "MissionPlayer", "MissionState", "compose_request",
           "mission_report"]

#: revolutions between two re-trims on a ramp. Four revolutions (0.93 s at the nominal
#: 4.3 rev/s) put four steps in the regime recogniser's 16-revolution slope window
#: (rotor_hums.usage.regimes), so a ramp reads as a steady rate of change, and leave the
#: solver about one solve time (about a second: a trim at a new condition) per step, so a
#: wall-clock run keeps up on an unloaded machine
RAMP_RETRIM_REVS = 4
#: rounding of a ramp step's (advance ratio, C_T/sigma): far below the regime table's
#: hysteresis margins (0.01, 0.003), coarse enough that ramp points repeat between flights
#: and missions (each trimmed condition is cached on disk by rotor_sim.baseline_cache)
RAMP_GRID = (0.005, 0.0005)


@dataclass(frozen=True)
class MissionState:
    """What the mission asks for at one mission time.

    ``time_s``: mission time (s; held at the mission's length once ended);
    ``condition``: ``(advance ratio, C_T/sigma)`` to stream; ``faults``: the mission's
    FaultSpecs present; ``segment_index``/``segment_kind``/``regime``: the segment flown
    and its nominal regime; ``ended``: past the last segment (holding its end condition).
    """

    time_s: float
    condition: tuple[float, float]
    faults: tuple
    segment_index: int
    segment_kind: str
    regime: str
    ended: bool


def _rounded(x: float, step: float) -> float:
    # round half up, then to the grid's decimals (no 0.30000000000000004 in a cache key)
    decimals = max(0, -math.floor(math.log10(step)) + 1)
    return round(math.floor(x / step + 0.5) * step, decimals)


class MissionPlayer:
    """The schedule of one mission flown by the sim.

    Parameters
    ----------
    mission : Mission
        The validated mission (:func:`rotor_sim.mission.load_mission`).
    revolution_period_s : float
        Nominal time of one rotor revolution, s (the ramp step is
        :data:`RAMP_RETRIM_REVS` of them).
    """

    def __init__(self, mission: Mission, revolution_period_s: float):
        if not (math.isfinite(revolution_period_s) and revolution_period_s > 0.0):
            raise ValueError(f"revolution_period_s must be > 0, got {revolution_period_s}")
        self.mission = mission
        self.ramp_step_s = RAMP_RETRIM_REVS * revolution_period_s

    def state_at(self, t_s: float) -> MissionState:
        """What to stream at mission time ``t_s`` (s, >= 0; past the end: the held end).

        Raises
        ------
        ValueError
            For a negative or non-finite ``t_s``.
        """
        if not (math.isfinite(t_s) and t_s >= 0.0):
            raise ValueError(f"mission time must be a finite number >= 0, got {t_s}")
        m = self.mission
        ended = t_s >= m.duration_s
        t = min(t_s, m.duration_s)
        seg = m.segments[m.segment_at(t).index]
        if ended:
            cond = seg.end
        elif seg.kind == "ramp":
            # (a step's own start time belongs to it despite the rounding of k * step)
            k = math.floor((t - seg.start_s) / self.ramp_step_s + 1e-9)
            t0 = seg.start_s + k * self.ramp_step_s
            mid = 0.5 * (t0 + min(t0 + self.ramp_step_s, seg.end_s))
            mu, ct = seg.condition_at(mid)
            cond = (_rounded(mu, RAMP_GRID[0]), _rounded(ct, RAMP_GRID[1]))
        else:
            cond = seg.end
        return MissionState(t, cond, m.faults_at(t), seg.index, seg.kind, seg.regime, ended)

    def retrim_times(self) -> list[float]:
        """Mission times (s) at which the streamed condition or the faults change, in order
        (for tests and planning: one solve each)."""
        times, last = [0.0], self.state_at(0.0)
        for seg in self.mission.segments:
            n = 1 if seg.kind == "hold" else math.ceil(seg.duration_s / self.ramp_step_s)
            candidates = [seg.start_s + i * self.ramp_step_s for i in range(n)]
            candidates += [e.at_s for e in self.mission.faults
                           if seg.start_s <= e.at_s < seg.end_s]
            for t in sorted(candidates):
                s = self.state_at(t)
                if (s.condition, s.faults) != (last.condition, last.faults):
                    times.append(t)
                    last = s
        return times


def mission_report(node_name: str, mission: Mission, state: MissionState) -> StatusReport:
    """The ``<node name>: mission`` status (keys :data:`rotor_sim.wire.MISSION_KEYS`, in
    that order; level OK: the mission is information, the faults it switched on are the
    ground truth's).

    Parameters
    ----------
    node_name : str
        The sim node's name.
    mission : Mission
        The mission flown.
    state : MissionState
        Its state at the last streamed block (:meth:`MissionPlayer.state_at`).
    """
    n = len(mission.segments)
    if state.ended:
        message = (f"mission {mission.name} ended at {mission.duration_s:g} s: holding "
                   f"mu {state.condition[0]:g}, C_T/sigma {state.condition[1]:g}")
    elif state.time_s == 0.0:
        message = f"mission {mission.name} started ({n} segments, {mission.duration_s:g} s)"
    else:
        message = (f"mission {mission.name}: segment {state.segment_index + 1}/{n} "
                   f"{state.segment_kind} ({state.regime}) at {state.time_s:.1f} s")
    values = dict(zip(wire.MISSION_KEYS, (
        mission.name, wire.MISSION_ENDED if state.ended else wire.MISSION_FLYING,
        state.segment_index, n, state.segment_kind, state.regime, float(state.time_s),
        float(mission.duration_s), float(state.condition[0]), float(state.condition[1]),
        ",".join(f.kind for f in state.faults) or "none")))
    return StatusReport(wire.status_name(node_name, wire.TASK_MISSION), OK, message,
                        value_pairs(values.items()), wire.HW_ROTOR)


def compose_request(cfg, state: MissionState | None) -> tuple:
    """``(flight, faults, adjustments)`` the sim solves: the parameters' (``cfg``, a
    :class:`rotor_sim.sim_params.SimConfig`), with a flying mission's condition in place
    of the flight-condition parameters and its faults added (a mission fault replaces a
    parameter fault of the same kind: each kind is present at most once).

    Parameters
    ----------
    cfg : SimConfig
        The validated parameters.
    state : MissionState or None
        The mission's state now; None = no mission.
    """
    if state is None:
        return (cfg.flight, tuple(cfg.faults), tuple(cfg.adjustments))
    kinds = {f.kind for f in state.faults}
    faults = tuple(f for f in cfg.faults if f.kind not in kinds) + tuple(state.faults)
    return (FlightCondition(*state.condition), faults, tuple(cfg.adjustments))
