"""The data status of the HUMS: recent problem counts and each stream's presence and lateness.

Each stream's presence and lateness (revolutions it was absent from, samples that arrived
after their revolution was processed, and the caller's wall-clock silence and lag:
``note_stream_timing``) is a :class:`StreamHealth` on the data status (``stream_health``).
The data status is WARN/ERROR from the problems of the last ``quality_hold_reports``
reports, so it clears when the input is clean again.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from rotor_sim import wire
from rotor_sim.status import ERROR, LEVEL_NAMES, OK, STALE, WARN

from ..hums_config import HumsConfig
from ..revolutions import SampleBuffer, StreamJoiner

#: the three data streams in joiner order (tach and tip state, loads, hub): the data
#: status's per-stream keys are the topic's last name (``hub_wrench_level`` ...)
STREAMS = (wire.TIP_STATE, wire.BLADE_LOADS, wire.HUB_WRENCH)
STREAM_KEYS = tuple(t.rsplit("/", 1)[-1] for t in STREAMS)
#: a stream whose recent late samples reach this fraction of what it delivered is an
#: ERROR (most of it cannot be used), fewer a WARN
LATE_ERROR_FRACTION = 0.5
#: a stream absent from this fraction of the recent revolutions is an ERROR (most
#: revolutions cannot be judged); absent from fewer, a WARN (the rest are judged: a
#: revolution lost to a starved or congested link now and then is not unusable data)
ABSENT_ERROR_FRACTION = 0.5


@dataclass
class StreamHealth:
    """One stream's presence and lateness on the data status (:meth:`DataStatus.stream_health`).

    ``level`` is a :mod:`rotor_sim.status` level: OK on time, WARN late samples dropped or
    arriving later than the join waits for, or absent from a few recent revolutions (those
    are not judged), ERROR absent from most recent revolutions or most samples late, STALE
    no message for longer than the join waits
    (or none yet). ``values``: ``(key, value)`` pairs of the data status.
    """

    topic: str
    key: str
    level: int
    reason: str
    values: list


class DataStatus:
    """The data status of :class:`~rotor_hums.core.HumsCore` (the module docstring), from
    the counters of its intake and assembly."""

    # the intake's, the assembly's and the monitor's state it reports on
    quality: dict
    skipped: dict
    revolutions_used: int
    stream_revs: list
    stream_missing_revs: list
    _stream_front: dict
    tach: SampleBuffer
    loads: SampleBuffer
    hub: SampleBuffer
    joiner: StreamJoiner
    required_streams: Callable[[], tuple]

    def _init_status(self, config: HumsConfig) -> None:
        #: wall-clock view of the streams from the node (:meth:`note_stream_timing`)
        self.stream_wall: tuple | None = None
        self._quality_snaps: deque = deque(maxlen=max(1, config.quality_hold_reports))

    # -- data quality -------------------------------------------------------------------
    def recent_quality(self) -> dict:
        """Problem counts of the last ``quality_hold_reports`` calls (key -> count).

        Keys: those of :data:`~rotor_hums.ingest.intake.INPUT_PROBLEMS` and
        :data:`~rotor_hums.ingest.assembly.EXCLUDED`, ``revolutions_used``
        and ``skipped``. Each call records the counters and returns their increase since
        the oldest record kept, so one call per publication (the data status of
        :func:`rotor_hums.reports.status_reports`) makes the data status clear
        ``quality_hold_reports`` publications after the input is clean again.
        """
        now = dict(self.quality)
        now["revolutions_used"] = self.revolutions_used
        now["skipped"] = sum(self.skipped.values())
        late = self.joiner.stats.late_by_stream
        for i, (key, buf) in enumerate(zip(STREAM_KEYS, (self.tach, self.loads, self.hub))):
            now[f"{key}_revolutions"] = self.stream_revs[i]
            now[f"{key}_missing_revolutions"] = self.stream_missing_revs[i]
            now[f"{key}_late_samples"] = late[i]
            now[f"{key}_messages"] = buf.total
        then = self._quality_snaps[0] if self._quality_snaps else dict.fromkeys(now, 0)
        self._quality_snaps.append(now)
        return {k: now[k] - then.get(k, 0) for k in now}

    # -- stream presence and lateness ---------------------------------------------------
    def stream_fronts(self) -> tuple:
        """Newest accepted stamp of each stream (:data:`STREAMS` order), ns (0: none)."""
        return tuple(self._stream_front.get(k, 0) for k in ("tip", "loads", "hub"))

    def note_stream_timing(self, silent_s, lag_s, timeout_s: float) -> None:
        """The caller's wall-clock view of the streams (the node's; offline there is none).

        Parameters
        ----------
        silent_s : sequence of float or None
            ``(3,)`` seconds since each stream last delivered a message, None: never.
        lag_s : sequence of float
            ``(3,)`` seconds each stream's newest instant arrived after the first stream
            that delivered the same instant (0: on time or first).
        timeout_s : float
            How long the join waits for a silent stream (the node's ``stream_timeout``),
            s: silence beyond it is STALE, a lag beyond it a WARN.
        """
        self.stream_wall = (tuple(silent_s), tuple(lag_s), float(timeout_s))

    def stream_health(self, recent: dict) -> list:
        """Presence and lateness of each stream.

        From the revolutions a stream was absent from and its samples that arrived after
        their revolution was processed (``late``, left out), plus :attr:`stream_wall` when
        the caller has a wall clock. A stream the baseline has no channel of
        (:meth:`required_streams`) is reported but never raises the level by its silence.

        Parameters
        ----------
        recent : dict
            :meth:`recent_quality` of this report (the counts of the hold).

        Returns
        -------
        list of StreamHealth
            One per stream, in :data:`STREAMS` order.
        """
        out = []
        wall = self.stream_wall
        any_data = any(self.stream_revs) or any(
            b.total for b in (self.tach, self.loads, self.hub))
        required = self.required_streams()
        for i, (topic, key) in enumerate(zip(STREAMS, STREAM_KEYS)):
            missing = recent.get(f"{key}_missing_revolutions", 0)
            there = recent.get(f"{key}_revolutions", 0)
            late = recent.get(f"{key}_late_samples", 0)
            msgs = recent.get(f"{key}_messages", 0)
            level = OK
            why: list = []
            silent = lag = None
            if wall is not None:
                silent, lag = wall[0][i], wall[1][i]
            # a silent stream the baseline has no channel of holds back no judgement:
            # reported, at level OK
            quiet = "" if required[i] else " (not in the baseline)"
            if wall is not None and silent is None and any_data:
                level = STALE if required[i] else OK
                why.append("no message received" + quiet)
            elif wall is not None and silent is not None and silent > wall[2]:
                level = STALE if required[i] else OK
                why.append(f"no message for {silent:.1f} s" + quiet)
            if missing and required[i]:
                if not there:
                    level = max(level, STALE)
                    why.append(f"absent from the last {missing} revolutions (not judged)")
                else:
                    absent = ERROR if missing >= ABSENT_ERROR_FRACTION * (missing + there) \
                        else WARN
                    level = max(level, absent) if level != STALE else level
                    why.append(f"absent from {missing} of the last {missing + there} "
                               "revolutions (not judged)")
            if late:
                frac = late / max(msgs, late, 1)  # (late ones were received too)
                if level != STALE:
                    level = max(level, ERROR if frac >= LATE_ERROR_FRACTION else WARN)
                why.append(f"{late} samples arrived after their revolution was processed "
                           "(left out)")
            if wall is not None and lag is not None and lag > wall[2]:
                if level == OK:
                    level = WARN
                why.append(f"arriving {lag:.1f} s after the same instant on the other "
                           "streams")
            reason = "; ".join(why) or "on time"
            vals = [(f"{key}_level", LEVEL_NAMES[level]), (f"{key}_reason", reason),
                    (f"{key}_late_samples", self.joiner.stats.late_by_stream[i]),
                    (f"{key}_missing_revolutions", self.stream_missing_revs[i])]
            if silent is not None:
                vals.append((f"{key}_silent_s", silent))
            if lag is not None:
                vals.append((f"{key}_lag_s", lag))
            out.append(StreamHealth(topic, key, level, reason, vals))
        return out
