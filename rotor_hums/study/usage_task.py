"""A usage study task: one mission flown in-process as the sim flies it, its loads and
flight conditions through the usage tracker, to a flat record (one Parquet row).

The schedule is the sim node's: :class:`rotor_sim.mission_player.MissionPlayer` says per
revolution (mission time ``r T_rev``, ``T_rev`` the rotor's revolution period) what the
node streams -- the hold's condition, a ramp's staircase step (a re-trim every
:data:`~rotor_sim.mission_player.RAMP_RETRIM_REVS` revolutions, rounded to its grid), the
faults present -- and the solution switches at that revolution boundary, as the node's
stream does in simulated time (:func:`mission_pieces`). The solutions are the study
harness's (:func:`~rotor_hums.study.harness.healthy_solution`,
:func:`~rotor_hums.study.harness.fault_solution`, cached per process); the samples are
:func:`rotor_hums.synthetic.schedule_stream`'s, with the task's sensor profile (noise
times ``noise_scale``, lost samples), in chunks of at most :data:`CHUNK_REVS` revolutions
(bounded memory over a long flight; the rainflow residue carries across chunks).

The stream goes straight into a :class:`~rotor_hums.usage.tracker.UsageTracker`, not
through a :class:`~rotor_hums.core.HumsCore`: the core hands its tracker exactly the
flight-condition messages and load batches its intake accepts, and a synthetic stream has
nothing the intake would refuse (finite values, ordered stamps), so the core would add its
harmonic analysis (about a quarter of the usage's cost per revolution, docs/usage.md) and
change no usage number. Each revolution's flight condition goes in before its loads, which
are booked to the regime recognised, as ``hums_node`` and ``rotor_usage`` take them (in
runs of one regime: :func:`track_stream`).

Fault choices (``Task.kind``): None, the mission flown healthy (its fault events left
out); :data:`~rotor_hums.study.spec.MISSION_FAULTS`, its own fault events at their times;
a fault kind, present from the start on ``blade`` at ``magnitude_factor`` x the kind's
default (the mission's events left out).
"""
from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterator
from dataclasses import asdict

import numpy as np

from rotor_sim.mission_player import MissionPlayer
from rotor_sim.wire import LOAD_CHANNELS, load_joint_names

from ..channels import DEFAULT_LAYOUT
from ..usage.fatigue import HOUR_S
from ..usage.regimes import REGIME_NAMES
from ..usage.tracker import UsageTracker, usage_key
from .spec import MISSION_FAULTS, Task, applied_fault, resolve_mission

__all__ = ["CHUNK_REVS", "mission_pieces", "mission_stream", "run_usage_task",
           "track_stream", "usage_columns"]

#: revolutions synthesised at a time (64 samples x 60 channels x 8 B = 31 kB a revolution)
CHUNK_REVS = 2000
#: blades of the sim's rotor (the load joints streamed)
N_BLADES = 4
#: most revolutions of loads handed to the tracker in one call (:func:`track_stream`)
LOAD_BATCH_REVS = 64


def usage_columns(n_blades: int = N_BLADES) -> tuple[str, ...]:
    """The record's columns beyond the task's fields, in order: the mission's name (the
    task's ``mission`` may be a file), the fault as flown (its label, the events flown
    with their times, the magnitude and unit of a fault from the start), the
    flight, time per regime, the regime accuracy, per joint damage (Miner sum), damage per
    flight hour and exceedances, per component the damage per flight hour of its most
    used blade, and the task's CPU seconds."""
    joints = load_joint_names(n_blades)
    return (("task_id", "mission_name", "fault", "fault_events", "magnitude", "unit",
             "flight_time_s", "flight_hours", "revolutions", "regime_accuracy",
             "samples_skipped", "damage_max", "exceedances_total")
            + tuple(usage_key("time_s", r) for r in REGIME_NAMES)
            + tuple(usage_key(q, j) for q in ("damage", "damage_per_hour", "exceedances")
                    for j in joints)
            + tuple(usage_key("damage_per_hour", c) for c in LOAD_CHANNELS) + ("cpu_s",))


def _fault_tuple(spec) -> tuple:
    return (spec.kind, tuple(spec.blades), spec.magnitude, spec.location)


def task_faults(task: Task) -> tuple[tuple | None, str, float, str]:
    """``(faults from the start or None for the mission's own, description, magnitude,
    unit)`` of a usage task."""
    if task.kind is None:
        return (), "none", 0.0, ""
    if task.kind == MISSION_FAULTS:
        return None, MISSION_FAULTS, 0.0, ""
    faults, _, magnitude, unit = applied_fault(task)
    kind, blades, _, _ = faults[0]
    return tuple(faults), f"{kind}@{'+'.join(map(str, blades))}", magnitude, unit


def fault_events(mission, faults) -> str:
    """The faults a flight carries, in words: ``kind@blades magnitude unit at t s`` per
    event (``; ``-joined), ``none`` without."""
    from rotor_sim.faults import FAULT_KINDS
    if faults is None:
        items = [(e.spec.kind, e.spec.blades, e.spec.magnitude, e.at_s)
                 for e in mission.faults]
    else:
        items = [(k, b, m, 0.0) for k, b, m, _ in faults]
    return "; ".join(f"{k}@{'+'.join(map(str, b))} {m:g} {FAULT_KINDS[k].unit} at {t:g} s"
                     for k, b, m, t in items) or "none"


def mission_pieces(mission, revolution_period_s: float, faults=None) -> list:
    """The schedule the sim streams: ``[((mu, C_T/sigma), faults, n_revs), ...]``.

    Parameters
    ----------
    mission : rotor_sim.mission.Mission
    revolution_period_s : float
        The rotor's revolution period (s); revolution ``r`` streams
        :meth:`MissionPlayer.state_at` ``(r T)``, ``ceil(duration / T)`` revolutions.
    faults : tuple, optional
        ``(kind, blades, magnitude, location)`` tuples present throughout instead of the
        mission's fault events; None: the mission's events at their times.
    """
    player = MissionPlayer(mission, revolution_period_s)
    n = math.ceil(mission.duration_s / revolution_period_s - 1e-9)
    out: list = []
    for r in range(n):
        s = player.state_at(r * revolution_period_s)
        f = tuple(_fault_tuple(x) for x in s.faults) if faults is None else tuple(faults)
        if out and out[-1][0] == s.condition and out[-1][1] == f:
            out[-1][2] += 1
        else:
            out.append([s.condition, f, 1])
    return [(c, f, k) for c, f, k in out]


def nominal_regimes(mission, revolution_period_s: float, n_revs: int) -> list[str]:
    """The nominal regime of each revolution: its mission segment's (at its start)."""
    return [mission.segment_at(min(r * revolution_period_s, mission.duration_s)).regime
            for r in range(n_revs)]


def _solution(condition, faults):
    from .harness import fault_solution, healthy_solution
    mu, ct = condition
    return fault_solution(list(faults), mu, ct) if faults else healthy_solution(mu, ct)


def mission_stream(pieces, omega_rad_s: float, noise=None, drop: float = 0.0, rng=None,
                   chunk_revs: int = CHUNK_REVS) -> Iterator:
    """The :class:`~rotor_hums.synthetic.ScheduledStream` of ``pieces``
    (:func:`mission_pieces`), chunk by chunk of at most ``chunk_revs`` revolutions,
    contiguous in time and azimuth (a piece longer than a chunk is split)."""
    from ..synthetic import schedule_stream
    rng = np.random.default_rng(rng)
    t0, psi0 = 0, 0.0
    chunk: list = []
    n_chunk = 0

    def flush():
        nonlocal t0, psi0
        s = schedule_stream(chunk, omega=omega_rad_s, noise=noise, drop=drop, rng=rng,
                            t0_ns=t0, psi0=psi0)
        t0, psi0 = s.next_t0_ns, s.next_psi0
        return s
    for cond, faults, n in pieces:
        sol = _solution(cond, faults)
        while n > 0:
            take = min(n, chunk_revs - n_chunk)
            chunk.append((sol, take))
            n_chunk += take
            n -= take
            if n_chunk >= chunk_revs:
                yield flush()
                chunk, n_chunk = [], 0
    if chunk:
        yield flush()


#: columns of the layout holding the load joints, in load_joint_names order
_LOAD_COLUMNS = [DEFAULT_LAYOUT.index[n] for n in load_joint_names(N_BLADES)]


def track_stream(tracker: UsageTracker, s, nominal=None,
                 batch_revs: int = LOAD_BATCH_REVS) -> int:
    """Feed one :class:`~rotor_hums.synthetic.ScheduledStream` into ``tracker``; returns
    how many of its revolutions were recognised as ``nominal`` (a sequence of regime
    names, one per revolution of ``s``; 0 without).

    Each revolution's flight condition goes in before its loads, and its loads are booked
    to the regime recognised at it, as with one revolution per call; the loads go in runs
    of revolutions of one regime (at most ``batch_revs``), found by a look-ahead
    recogniser on the same flight conditions (the tracker's own is the same deterministic
    one: checked after every run), because the per-call cost of the 12 channels dominates
    one revolution's samples. The totals do not depend on the batching (the rainflow
    count is exact under any; the time is the stamps' span).
    """
    names = load_joint_names(N_BLADES)
    starts = np.searchsorted(s.stamp_ns, s.flight_stamp_ns)
    ends = np.r_[starts[1:], len(s)]
    loads = s.values[:, _LOAD_COLUMNS]
    look = copy.deepcopy(tracker.regimes)
    omega = np.full(starts.size, s.omega)
    regimes = [look.update(int(t) * 1e-9, float(mu), float(ct), s.omega)
               for t, mu, ct in zip(s.flight_stamp_ns, s.flight_advance_ratio,
                                    s.flight_ct_sigma)]
    hits = sum(r == n for r, n in zip(regimes, nominal)) if nominal is not None else 0
    a = 0
    while a < starts.size:
        b = a + 1
        while b < starts.size and b - a < batch_revs and regimes[b] == regimes[a]:
            b += 1
        tracker.add_flight_conditions(s.flight_stamp_ns[a:b], s.flight_advance_ratio[a:b],
                                      s.flight_ct_sigma[a:b], omega[a:b])
        if tracker.regime != regimes[a]:
            raise RuntimeError(f"look-ahead regime {regimes[a]} is not the tracker's "
                               f"{tracker.regime}")
        if ends[b - 1] > starts[a]:
            tracker.add_loads(s.stamp_ns[starts[a]:ends[b - 1]], names,
                              loads[starts[a]:ends[b - 1]])
        a = b
    return int(hits)


def run_usage_task(task: Task) -> dict:
    """The record of one usage task (module docstring; columns :func:`usage_columns`)."""
    from ..synthetic import sensor_profile
    from .harness import healthy_solution
    t0 = time.process_time()
    mission = resolve_mission(task.mission)
    first = mission.segments[0].start
    omega = float(healthy_solution(*first).rotor.rotor_speed_rad_s)
    period = 2.0 * math.pi / omega
    faults, fault, magnitude, unit = task_faults(task)
    pieces = mission_pieces(mission, period, faults)
    n_revs = sum(n for _, _, n in pieces)
    nominal = nominal_regimes(mission, period, n_revs)
    prof = sensor_profile(task.noise)
    noise = {q: sd * float(task.noise_scale) for q, sd in prof.noise.items()}
    tracker = UsageTracker(N_BLADES)
    hits, r0 = 0, 0
    for s in mission_stream(pieces, omega, noise, prof.drop,
                            np.random.default_rng(int(task.seed))):
        n = s.flight_stamp_ns.size
        hits += track_stream(tracker, s, nominal[r0:r0 + n])
        r0 += n
    rec = {**asdict(task), "task_id": task.id, "mission_name": mission.name, "fault": fault,
           "fault_events": fault_events(mission, faults), "magnitude": magnitude,
           "unit": unit}
    rec.update(usage_record_values(tracker.summary(), hits / max(n_revs, 1)))
    rec["cpu_s"] = time.process_time() - t0
    return rec


def usage_record_values(summary: dict, accuracy: float) -> dict:
    """The record's usage values from a :meth:`UsageTracker.summary`."""
    out = {"flight_time_s": float(summary["flight_time_s"]),
           "flight_hours": float(summary["flight_hours"]),
           "revolutions": int(summary["revolutions"]), "regime_accuracy": float(accuracy),
           "samples_skipped": int(summary["load_samples_skipped"]),
           "damage_max": float(summary["damage_max"]),
           "exceedances_total": int(summary["exceedances_total"])}
    out.update({usage_key("time_s", r): float(summary["time_s"][r]) for r in REGIME_NAMES})
    joints = summary["joints"]
    for q in ("damage", "damage_per_hour"):
        out.update({usage_key(q, j): float(v[q]) for j, v in joints.items()})
    out.update({usage_key("exceedances", j): int(v["exceedances"]) for j, v in joints.items()})
    hours = summary["flight_time_s"] / HOUR_S
    for c in LOAD_CHANNELS:
        worst = max(v["damage"] for j, v in joints.items() if j.endswith("/" + c))
        out[usage_key("damage_per_hour", c)] = worst / hours if hours > 0 else math.nan
    return out
