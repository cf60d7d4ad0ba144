"""The sim's undamaged solutions, ROS-free: solved once per process per flight condition,
kept in a small LRU, cached on disk for the next start.

* :func:`physics_api` -- :mod:`rotor_sim.api`, imported on first use (a cached start
  streams before scipy and the model are loaded); :func:`limit_blas_on_physics_load` asks
  for the BLAS libraries to be limited once they are;
* :func:`baseline_solution` -- the trimmed undamaged solution at a flight condition,
  shared by every sim node of the process while it is among the :data:`BASELINES_KEPT`
  most recently used; its streamed parts go to :mod:`rotor_sim.baseline_cache`;
* :func:`stream_baseline` -- what to start streaming at a flight condition: the solved
  baseline, else its valid on-disk copy, else a solve now;
* :func:`finite_solution` -- whether every streamed channel and the trim are finite.
"""
from __future__ import annotations

import logging
import threading

import numpy as np

from . import baseline_cache
from .flight import FlightCondition

__all__ = ["BASELINES_KEPT", "baseline_solution", "finite_solution",
           "limit_blas_on_physics_load", "physics_api", "stream_baseline"]

_log = logging.getLogger(__name__)

_PHYSICS_LOCK = threading.Lock()
#: BLAS threads to limit the process to once the physics is loaded (None: leave as is);
#: set by :func:`limit_blas_on_physics_load`
_blas_threads: int | None = None
_blas_limited = False


def limit_blas_on_physics_load(n: int | None) -> None:
    """Limit the process to ``n`` BLAS threads once the physics is imported
    (:func:`physics_api`; None: leave them as they are). ``rotor_sim_node`` asks for 1, as
    :func:`rotor_sim.ros.runtime.run` does at start for the other tools."""
    global _blas_threads
    _blas_threads = n


def physics_api():
    """:mod:`rotor_sim.api`, imported on first use: the physics (scipy among it, ~0.3-0.5 s
    of imports) is not needed before the first message when the baseline is cached."""
    global _blas_limited
    from . import api
    with _PHYSICS_LOCK:
        if _blas_threads and not _blas_limited:
            # after the import: threadpoolctl limits the BLAS libraries loaded by then
            from .blas import limit_blas_threads
            limit_blas_threads(_blas_threads)
            _blas_limited = True
    return api


def finite_solution(sol) -> bool:
    """Whether the streamed channels and the trim of a solution are all finite."""
    L = sol.loads
    arrays = (L.hub_force_n, L.hub_moment_n_m, L.pitch_link_n, L.lag_damper_n,
              L.flap_moment_15_n_m, L.tip_flap_m, L.tip_lag_m, L.tip_twist_rad)
    return bool(all(np.all(np.isfinite(a)) for a in arrays)
                and np.all(np.isfinite(sol.trim.x)))


#: undamaged solutions kept in memory, the most recently used (an LRU): every flight
#: condition the sim is flown at has one (about 4 MB each, measured with tracemalloc), so
#: a sim driven through many conditions must not keep them all. Eight: twice the four
#: flight conditions of the track-and-balance regime schedule
#: (``rotor_hums.rtb.regimes.REGIMES``), so a sweep through them re-solves none; an evicted
#: one is solved again (about a second) when its condition returns
BASELINES_KEPT = 8
_BASELINES: dict = {}            # FlightCondition -> solution, least recently used first
_BASELINES_LOCK = threading.Lock()


def _recent_baseline(flight):
    """The kept solution at ``flight`` (made the most recently used), or None; call with
    :data:`_BASELINES_LOCK` held."""
    base = _BASELINES.pop(flight, None)
    if base is not None:
        _BASELINES[flight] = base
    return base


def baseline_solution(flight: FlightCondition = FlightCondition()):
    """The undamaged trimmed solution at ``flight``, solved once per process and shared
    (by every sim node of the process, e.g. the in-process demo and tests) while it is
    among the :data:`BASELINES_KEPT` most recently used; its streamed parts are cached on
    disk (:mod:`rotor_sim.baseline_cache`) for the next start."""
    with _BASELINES_LOCK:
        base = _recent_baseline(flight)
        if base is None:
            base = physics_api().solve_rotor(flight=flight)
            if not base.converged or not finite_solution(base):
                raise RuntimeError(f"baseline trim did not converge at {flight}")
            _BASELINES[flight] = base
            while len(_BASELINES) > BASELINES_KEPT:
                del _BASELINES[next(iter(_BASELINES))]
            cached = baseline_cache.load(flight)
            if cached is None or not cached.same_stream(base):
                if cached is not None:
                    # another process's solve of the same key differs at the roundoff of
                    # its warm start and BLAS: not a user's concern, the stream swaps to
                    # this solve at a revolution boundary either way
                    _log.debug("cached sim baseline differs from this process's solve: "
                               "replacing the cache")
                baseline_cache.save(base)
        return base


def stream_baseline(flight: FlightCondition = FlightCondition()):
    """What to start streaming at ``flight``: the solved baseline when this process has it,
    else its valid on-disk copy (:class:`rotor_sim.baseline_cache.StreamBaseline`: no
    physics import, no trim), else :func:`baseline_solution` (solved now, and cached)."""
    with _BASELINES_LOCK:
        base = _BASELINES.get(flight)
    if base is None:
        base = baseline_cache.load(flight)
    return base if base is not None else baseline_solution(flight)
