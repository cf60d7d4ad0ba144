"""Building the fault feature map from the physics, and its on-disk cache.

For a flight condition the physics (``rotor_sim``) is solved undamaged and with each of
the twelve fault kinds on its default blade(s) at a few magnitudes
(:func:`map_magnitudes`: by default 0.5, 1 and 2 x the paper's value, clipped to the
kind's range), the located kinds (cracks, stiffness defect) at each of
:data:`MAP_LOCATIONS`; the differences of the phasors are the signatures of a
:class:`~rotor_hums.feature_map.FeatureMap` (:func:`build_feature_map`).

**A build is a list of independent cases** (:func:`map_cases`: the undamaged rotor and one
:class:`MapCase` per kind, location and magnitude), a top-level picklable function mapped
over them (:func:`solve_case`, one trim each, 96 in all by default) and an assembly of the
results (:func:`assemble_map`). :func:`run_cases` maps the cases on any executor with a
``submit`` method (a ``concurrent.futures`` pool, a ``dask.distributed.Client``); by
default a process pool of :func:`usable_cpus` workers (``spawn`` processes: no fork of a
caller that runs rclpy or other threads), serially in the caller when ``workers=1``. Each
case warm-starts from the undamaged trim of its flight condition, which every worker
solves once and keeps (:func:`baseline_solution`), so the cases share nothing and the map
is the same whichever executor ran them, in whatever order. Pool workers run with one BLAS
thread (:func:`init_worker`; on a dask cluster ``client.run(init_worker)`` or a worker
plugin calling it) and exit with their parent. As with any ``spawn`` pool, the workers
import the caller's main module: a script building a map on the default pool guards its
entry point with ``if __name__ == "__main__":`` (the console tools and nodes do).

Maps are cached on disk (:func:`default_cache_dir`), keyed by the flight condition, the
magnitudes, locations and kinds and a hash of every source file that determines the map's
content and of the rotor configuration (:func:`cache_key`, :func:`map_source_files`).
:func:`load_or_build` takes a valid cached map or builds and caches one;
:class:`BackgroundBuild` does the same off the caller's thread, for a node that must keep
running (``hums_feature_map``, :mod:`rotor_hums.cli.feature_map`, builds one from a shell).

**Over the envelope**: :data:`MAP_FLIGHT_GRID` (advance ratio x C_T/sigma, 12 conditions)
gives one map per condition, each cached exactly like a single-condition map (its own key
and file). :func:`load_or_build_atlas` runs the cases of every condition not in the cache
on one pool (so every worker stays busy across conditions), conditions in priority order,
writes each condition's file as soon as its last case is in, and returns a
:class:`~rotor_hums.feature_map.FeatureAtlas`; a condition whose baseline trim fails has no
map (the atlas lists it in ``missing``), a magnitude whose trim fails is left out of its
map (``failed``) as in a single build. :class:`BackgroundAtlasBuild` does this for a node:
its configured condition first (a usable map in seconds), then the grid nearest-first, the
maps finished so far available at any time (:meth:`BackgroundAtlasBuild.snapshot`).
"""
from __future__ import annotations

import ast
import functools
import hashlib
import json
import logging
import multiprocessing
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

import rotor_hums
import rotor_sim
from rotor_sim.api import RotorSolution, solve_rotor, solve_with_faults
from rotor_sim.baseline import rotor_config_files
from rotor_sim.baseline_cache import default_cache_dir  # one cache directory for both caches
from rotor_sim.blas import limit_blas_threads
from rotor_sim.fault_study import NONLINEAR_KINDS
from rotor_sim.faults import FAULT_KINDS, LOCATION_RANGE, FaultSpec
from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA, FlightCondition

from .channels import DEFAULT_LAYOUT, solution_phasors
from .feature_map import (
    ATLAS_SNAP,
    MAP_VERSION,
    WEIGHT_STEP,
    FeatureAtlas,
    FeatureMap,
    FeatureMapError,
    MapEntry,
    entry_id,
    mean_step,
)

__all__ = ["MAGNITUDE_FACTORS", "MAP_LOCATIONS", "MAP_ADVANCE_RATIOS", "MAP_CT_SIGMAS",
           "MAP_FLIGHT_GRID", "MapCase", "CaseResult", "map_magnitudes", "map_locations",
           "map_cases", "solve_case", "run_cases", "assemble_map", "build_feature_map",
           "usable_cpus", "init_worker", "baseline_solution", "map_source_files",
           "map_sources_digest", "cache_key", "default_cache_dir", "cache_path", "load_cached",
           "load_or_build", "BackgroundBuild", "grid_conditions", "build_order",
           "load_or_build_atlas", "BackgroundAtlasBuild"]

#: magnitudes of each kind in the map, as multiples of its default (paper) magnitude
MAGNITUDE_FACTORS = (0.5, 1.0, 2.0)
#: centres x/R of the located kinds' entries (every kind's default location, 0.5, is one).
#: All lie within rotor_sim.faults.LOCATION_RANGE (0.1-0.95), and the longest segment, the
#: stiffness defect's 7.7 % of R, fits whole at every one: 0.1615-0.2385 R at 0.2 (outboard
#: of the 0.15 R root cut-out) to 0.8615-0.9385 R at 0.9; nothing is clipped. Every 0.05 R:
#: with 0.15 R steps, linear interpolation between stations left off-station faults
#: misnamed or unexplained (noiseless at mu 0.3: a stiffness defect at 0.88 R named a
#: compound crack, a compound crack at 0.72 R a poor match, 22 % unexplained); at 0.05 R
#: the location is found within 0.01-0.05 R and the magnitude within 2 %
MAP_LOCATIONS = tuple(round(0.2 + 0.05 * i, 2) for i in range(15))
#: advance ratios of the map grid over the envelope (the paper's 0.3 among them) ...
MAP_ADVANCE_RATIOS = (0.1, 0.2, DEFAULT_ADVANCE_RATIO, 0.4)
#: ... and its C_T/sigma values (the paper's 0.0726 among them)
MAP_CT_SIGMAS = (0.06, DEFAULT_CT_SIGMA, 0.09)
#: the rectilinear grid of flight conditions of a feature atlas: (advance ratios, C_T/sigma)
MAP_FLIGHT_GRID = (MAP_ADVANCE_RATIOS, MAP_CT_SIGMAS)
#: harmonics 0..N_HARMONICS per revolution in a map
N_HARMONICS = 8
#: where the content of a map comes from: these modules and every package module they
#: import, transitively (:func:`map_source_files`)
MAP_SOURCE_ROOTS = ("rotor_hums.feature_map_build",)
#: the module a child build runs (:class:`BackgroundBuild`)
CLI_MODULE = "rotor_hums.cli.feature_map"
#: start method of the pool's processes: a fresh interpreter, never a fork of the caller
#: (a fork of a process running rclpy's or any other threads can deadlock in the child)
START_METHOD = "spawn"
#: BLAS threads per worker: the trims are small dense solves, and more threads per
#: process only oversubscribe the cores the other workers use (see rotor_sim.blas)
WORKER_BLAS_THREADS = 1

log = logging.getLogger(__name__)


#: kinds whose signature is far from linear in the magnitude (Coulomb friction, freeplay,
#: the track split's pitch): mapped at DENSE_FACTORS too. With 0.5 / 1 / 2 x only, a
#: friction of 1.5 x its default was estimated 7 % low and the path's interpolation error
#: (~0.2-1 % of its largest entry, in other harmonics) was "explained" by a spurious tiny
#: second fault on another blade
DENSE_KINDS = NONLINEAR_KINDS + ("track_split",)
DENSE_FACTORS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0)


def map_magnitudes(kind: str, factors=MAGNITUDE_FACTORS) -> np.ndarray:
    """Magnitudes at which ``kind`` is solved, ``(M,)`` in the kind's unit.

    ``factors`` x the default magnitude (and :data:`DENSE_FACTORS` for the kinds of
    :data:`DENSE_KINDS`); one beyond the kind's range is pulled back to the
    middle of [default, range end] (a crack losing 99 % of its stiffness is far outside
    the near-linear range of the others); sorted, unique, no zero.
    """
    k = FAULT_KINDS[kind]
    lo, hi = k.magnitude_range
    d = k.default_magnitude
    if kind in DENSE_KINDS:
        factors = tuple(sorted(set(factors) | set(DENSE_FACTORS)))
    raw = [f * d if lo <= f * d <= hi else 0.5 * (d + (hi if f * d > hi else lo))
           for f in factors]
    m = np.unique(np.round(raw, 12))
    return m[m > 0.0]


def map_locations(kind: str, locations: Sequence[float] | None = MAP_LOCATIONS) -> tuple:
    """Locations x/R at which ``kind`` is solved: ``(None,)`` for an unlocated kind; else
    ``locations`` and the kind's default location, ascending and unique (None: the
    default location only). ``ValueError`` for a location outside
    :data:`rotor_sim.faults.LOCATION_RANGE`."""
    default = FAULT_KINDS[kind].default_location
    if default is None:
        return (None,)
    lo, hi = LOCATION_RANGE
    locs = sorted({round(float(x), 6) for x in (locations or ())} | {default})
    bad = [x for x in locs if not (np.isfinite(x) and lo <= x <= hi)]
    if bad:
        raise ValueError(f"map locations {bad} outside x/R [{lo}, {hi}]")
    return tuple(locs)


def _flight(advance_ratio: float, ct_sigma: float) -> FlightCondition:
    f = FlightCondition(float(advance_ratio), float(ct_sigma))
    f.validate()
    return f


# -- the cases of a build ---------------------------------------------------------------
@dataclass(frozen=True)
class MapCase:
    """One independent solve of a map build (small and picklable: it travels to a worker).

    ``kind`` None is the undamaged rotor; otherwise the fault ``kind`` at ``magnitude`` (its
    unit; at ``location`` x/R for a located kind, None: its default) on its default blades,
    re-trimmed at the same flight condition (mu, C_T/sigma).
    """

    advance_ratio: float
    thrust_coefficient_over_solidity: float
    kind: str | None = None
    magnitude: float = 0.0
    n_harmonics: int = N_HARMONICS
    location: float | None = None

    @property
    def condition(self) -> tuple:
        return (self.advance_ratio, self.thrust_coefficient_over_solidity)

    @property
    def entry(self) -> str:
        """The map entry id the case belongs to (:func:`~rotor_hums.feature_map.entry_id`)."""
        if self.kind is None:
            return "baseline"
        default = FAULT_KINDS[self.kind].default_location if self.kind in FAULT_KINDS \
            else None
        loc = self.location if self.location is not None else default
        return entry_id(self.kind, loc)

    @property
    def label(self) -> str:
        """``"baseline"`` or ``"<entry id>=<magnitude>"`` (``"torsion_crack@0.80=0.25"``)."""
        return "baseline" if self.kind is None else f"{self.entry}={self.magnitude:g}"


@dataclass(frozen=True)
class CaseResult:
    """What a worker sends back for a :class:`MapCase`.

    ``phasors`` ``(C, H)`` complex own-azimuth phasors of the solution (None when the case
    failed, ``error`` then says why); ``solve_time_s`` wall and ``cpu_s`` process CPU
    seconds of the solve (the undamaged trim a worker solves first is not included).
    """

    case: MapCase
    phasors: np.ndarray | None
    error: str = ""
    solve_time_s: float = 0.0
    cpu_s: float = 0.0


def map_cases(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
              thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
              factors=MAGNITUDE_FACTORS, kinds=None,
              n_harmonics: int = N_HARMONICS,
              locations: Sequence[float] | None = MAP_LOCATIONS) -> list[MapCase]:
    """The cases of a map: the undamaged rotor first, then every kind (default: all of
    :data:`rotor_sim.faults.FAULT_KINDS`, in that order) at each of its
    :func:`map_locations` (located kinds) and :func:`map_magnitudes`."""
    mu, ct = float(advance_ratio), float(thrust_coefficient_over_solidity)
    _flight(mu, ct)                                 # refuse a bad condition before any work
    cases = [MapCase(mu, ct, None, 0.0, n_harmonics)]
    kinds = tuple(kinds or FAULT_KINDS)
    unknown = [k for k in kinds if k not in FAULT_KINDS]
    if unknown:
        raise ValueError(f"unknown fault kinds {unknown}; valid kinds: {', '.join(FAULT_KINDS)}")
    for kind in kinds:
        for loc in map_locations(kind, locations):
            cases += [MapCase(mu, ct, kind, float(m), n_harmonics, loc)
                      for m in map_magnitudes(kind, factors)]
    return cases


@functools.lru_cache(maxsize=4)     # an atlas build's worker may alternate conditions
def baseline_solution(advance_ratio: float,
                      thrust_coefficient_over_solidity: float) -> RotorSolution:
    """The undamaged trim at a flight condition, solved once per process (the cases of a
    build, and of the next build at the same condition, warm-start from it)."""
    return solve_rotor(flight=_flight(advance_ratio, thrust_coefficient_over_solidity))


def solve_case(case: MapCase) -> CaseResult:
    """Solve one case (the function an executor maps; top level, so it pickles by name).

    Never raises for a solve that fails or does not converge: the result carries the
    reason and the build leaves the magnitude out.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        base = baseline_solution(case.advance_ratio, case.thrust_coefficient_over_solidity)
        if not base.converged:
            return CaseResult(case, None, "baseline trim did not converge")
        t0, c0 = time.perf_counter(), time.process_time()
        if case.kind is None:
            sol = base
        else:
            k = FAULT_KINDS[case.kind]
            spec = FaultSpec(case.kind, k.default_blades, case.magnitude, case.location)
            sol = solve_with_faults([spec], flight=base.flight, baseline=base)
            if not sol.converged:
                return CaseResult(case, None, "trim did not converge",
                                  time.perf_counter() - t0, time.process_time() - c0)
        z = solution_phasors(sol, DEFAULT_LAYOUT, case.n_harmonics)
    except Exception as exc:                          # noqa: BLE001 - keep the other cases
        return CaseResult(case, None, repr(exc), time.perf_counter() - t0,
                          time.process_time() - c0)
    return CaseResult(case, z, "", time.perf_counter() - t0, time.process_time() - c0)


class Executor(Protocol):
    """What :func:`run_cases` needs of an executor: ``submit(fn, arg)`` returning a future
    with ``result()`` (``concurrent.futures``, ``dask.distributed.Client``)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any: ...


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                            # not Linux
        return max(1, os.cpu_count() or 1)


def _exit_with_parent() -> None:
    """End this worker when the process that started it dies (a cancelled or killed build
    must not leave its workers solving: a pool's workers would otherwise wait forever)."""
    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def watch():
        parent.join()
        os._exit(1)
    threading.Thread(target=watch, name="exit_with_parent", daemon=True).start()


_WORKER_LIMITS: list = []     # keeps the BLAS limiter of a worker process alive


def init_worker() -> None:
    """Prepare a worker process: one BLAS thread (:data:`WORKER_BLAS_THREADS`). The pool of
    :func:`run_cases` runs it in each of its processes; on a dask cluster
    ``client.run(init_worker)`` (or a worker plugin calling it) does."""
    _WORKER_LIMITS.append(limit_blas_threads(WORKER_BLAS_THREADS))


def _init_pool_worker() -> None:
    init_worker()
    _exit_with_parent()


def _dispatch_order(cases: Sequence[MapCase]) -> list[int]:
    """Indices of ``cases``, flight condition by condition (in the order each first
    appears: an atlas build's priority), the slow ones first within each: the re-trims of
    the non-smooth root elements (freeplay, friction: damped Newton steps) take 1.5-5x the
    others, and one of them left for last would keep one worker busy while the others
    idle."""
    rank: dict = {}
    for c in cases:
        rank.setdefault(c.condition, len(rank))
    return sorted(range(len(cases)),
                  key=lambda i: (rank[cases[i].condition], cases[i].kind not in NONLINEAR_KINDS))


def run_cases(cases: Sequence[MapCase], workers: int | None = None,
              executor: Executor | None = None,
              on_result: Callable[[CaseResult], None] | None = None) -> list[CaseResult]:
    """:func:`solve_case` of every case, results in the order of ``cases``.

    Parameters
    ----------
    cases : sequence of MapCase
    workers : int, optional
        Processes of the default pool (default :func:`usable_cpus`, never more than there
        are cases); 1 solves in the calling thread, without a pool (as does a daemon
        process, which may not have children).
    executor : optional
        Anything with ``submit(fn, case)`` returning a future with ``result()`` (a
        ``concurrent.futures`` executor, a ``dask.distributed.Client``); ``workers`` is
        then ignored and the caller owns the executor.
    on_result : callable, optional
        ``on_result(result)`` as each result is collected (in the order of ``cases``).

    The cases are submitted slow ones first (:func:`_dispatch_order`); each result is the
    same whichever process solved it, in whatever order.
    """
    cases = list(cases)
    out: list[CaseResult] = []

    def collect(r: CaseResult) -> None:
        out.append(r)
        if on_result:
            on_result(r)

    def submit_all(ex: Executor) -> None:
        futures = {i: ex.submit(solve_case, cases[i]) for i in _dispatch_order(cases)}
        for i in range(len(cases)):
            collect(futures[i].result())
    if executor is not None:
        submit_all(executor)
        return out
    n = min(usable_cpus() if workers is None else int(workers), len(cases))
    if n <= 1 or multiprocessing.current_process().daemon:
        # a daemon process (a pool's or a dask worker running a whole build as one task)
        # may not start processes of its own: it solves the cases itself
        for c in cases:
            collect(solve_case(c))
        return out
    pool = ProcessPoolExecutor(n, multiprocessing.get_context(START_METHOD),
                               initializer=_init_pool_worker)
    try:
        submit_all(pool)
    finally:                 # on an error or an interrupt: drop the queued cases at once
        pool.shutdown(wait=True, cancel_futures=True)
    return out


def assemble_map(results: Iterable[CaseResult], key: str = "",
                 build_time_s: float = 0.0) -> FeatureMap:
    """The :class:`FeatureMap` of the results of one flight condition's :func:`map_cases`:
    signatures are the fault phasors minus the undamaged ones, entries (kind, location) in
    the order of the cases, a failed magnitude left out (listed in ``failed`` by its case
    label, as is an entry with none left, by its id).

    Raises ``RuntimeError`` when the undamaged case is missing or failed.
    """
    results = list(results)
    b = next((r for r in results if r.case.kind is None), None)
    zb = None if b is None else b.phasors
    if b is None or zb is None:
        c = results[0].case if results else None
        where = f" at mu {c.advance_ratio:g}, C_T/sigma {c.thrust_coefficient_over_solidity:g}" \
            if c else ""
        raise RuntimeError(f"baseline trim failed{where}: "
                           f"{b.error if b else 'no undamaged case'}")
    by_entry: dict[str, list[CaseResult]] = {}
    for r in results:
        if r.case.kind is not None:
            by_entry.setdefault(r.case.entry, []).append(r)
    entries, failed = {}, {}
    for eid, rs in by_entry.items():
        ok = [(r.case.magnitude, r.phasors - zb) for r in rs if r.phasors is not None]
        failed.update({r.case.label: r.error for r in rs if r.phasors is None})
        if not ok:
            failed[eid] = "no magnitude converged"
            continue
        c = rs[0].case
        assert c.kind is not None
        k = FAULT_KINDS[c.kind]
        loc = None if k.default_location is None else \
            (k.default_location if c.location is None else float(c.location))
        entries[eid] = MapEntry(c.kind, tuple(k.default_blades), np.array([m for m, _ in ok]),
                                np.array([z for _, z in ok]), k.unit,
                                sum(r.solve_time_s for r in rs), loc)
    fdict = {"advance_ratio": b.case.advance_ratio,
             "thrust_coefficient_over_solidity": b.case.thrust_coefficient_over_solidity}
    return FeatureMap(fdict, zb, entries, key, DEFAULT_LAYOUT.n_blades, DEFAULT_LAYOUT.names,
                      build_time_s, failed)


def build_feature_map(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
                      thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
                      factors=MAGNITUDE_FACTORS, kinds=None, n_harmonics: int = N_HARMONICS,
                      progress=None, key: str = "", workers: int | None = None,
                      executor: Executor | None = None,
                      locations: Sequence[float] | None = MAP_LOCATIONS) -> FeatureMap:
    """Solve the physics for every fault kind, location and magnitude (see the module
    docstring).

    Parameters
    ----------
    advance_ratio, thrust_coefficient_over_solidity : float
        The flight condition (mu, C_T/sigma).
    factors : sequence of float
        Magnitudes as multiples of each kind's default (:func:`map_magnitudes`).
    kinds : iterable of str, optional
        Fault kinds to map (default: all of :data:`rotor_sim.faults.FAULT_KINDS`).
    n_harmonics : int
        Highest harmonic per revolution of the signatures.
    progress : callable, optional
        ``progress(kind, magnitude, seconds)`` after each successful fault solve.
    key : str
        Cache key stored in the map (:func:`cache_key`).
    workers, executor
        Where the cases run (:func:`run_cases`): default a pool of :func:`usable_cpus`
        processes; ``workers=1`` serially in this thread.
    locations : sequence of float, optional
        x/R of the located kinds (:func:`map_locations`; None: their default location).

    Returns
    -------
    FeatureMap
        The same map for any ``workers`` or executor. A magnitude whose trim does not
        converge is left out; a kind with none left is listed in ``failed``.
    """
    t0 = time.perf_counter()
    cases = map_cases(advance_ratio, thrust_coefficient_over_solidity, factors, kinds,
                      n_harmonics, locations)

    def report(r: CaseResult) -> None:
        if progress and r.case.kind is not None and r.phasors is not None:
            progress(r.case.kind, r.case.magnitude, r.solve_time_s)
    results = run_cases(cases, workers, executor, report)
    return assemble_map(results, key, time.perf_counter() - t0)


# -- cache ------------------------------------------------------------------------------
_PACKAGES = {"rotor_sim": Path(rotor_sim.__file__).resolve().parent,
             "rotor_hums": Path(rotor_hums.__file__).resolve().parent}


def _module_file(module: str) -> Path | None:
    """The source file of a module of :data:`_PACKAGES` (None: another package, a
    package ``__init__`` or not a module)."""
    top, _, rest = module.partition(".")
    root = _PACKAGES.get(top)
    if root is None or not rest:
        return None
    f = root / (rest.replace(".", "/") + ".py")
    return f if f.is_file() else None


def _imports(module: str, tree: ast.AST) -> list[str]:
    """Dotted names of the modules ``tree`` (the source of ``module``) may import: every
    ``import``/``from`` statement, relative ones resolved, ``from a import b`` giving both
    ``a`` and ``a.b`` (``b`` may be a submodule)."""
    package = module.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{base}.{node.module}" if node.module else base
            else:
                base = node.module or ""
            out.append(base)
            out += [f"{base}.{a.name}" for a in node.names]
    return out


def map_source_files(roots=MAP_SOURCE_ROOTS) -> list[Path]:
    """Source files that determine a map's content: the modules ``roots`` and every module
    of ``rotor_sim`` and ``rotor_hums`` they import, transitively (found by parsing the
    imports, so the nodes, tools and reports of the packages do not count; package
    ``__init__`` files are left out). With the default roots: this module, the map
    (:mod:`rotor_hums.feature_map`), the channel layout and the physics."""
    todo, seen = list(roots), {}
    while todo:
        mod = todo.pop()
        f = _module_file(mod)
        if f is None or mod in seen:
            continue
        seen[mod] = f
        todo += _imports(mod, ast.parse(f.read_text()))
    return sorted(seen.values())


def map_sources_digest() -> str:
    """SHA-256 hex digest of the map's source files (:func:`map_source_files`) and the
    rotor configuration files, names and bytes (what :func:`cache_key` hashes besides the
    map's parameters; ~0.1 s: compute it once for many keys)."""
    h = hashlib.sha256()
    for f in map_source_files() + rotor_config_files():
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def cache_key(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
              thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
              factors=MAGNITUDE_FACTORS, n_harmonics: int = N_HARMONICS,
              locations: Sequence[float] | None = MAP_LOCATIONS, kinds=None,
              sources: str | None = None) -> str:
    """SHA-256 hex digest identifying a map: flight condition, magnitudes, harmonics,
    locations, kinds (None: all), the map's source files and the rotor configuration files
    (``sources``: their :func:`map_sources_digest`, computed when not given)."""
    h = hashlib.sha256()
    locs = sorted({round(float(x), 6) for x in (locations or ())})
    h.update(json.dumps({"v": MAP_VERSION, "mu": round(float(advance_ratio), 6),
                         "ct": round(float(thrust_coefficient_over_solidity), 6),
                         "f": [float(f) for f in factors], "n": n_harmonics, "loc": locs,
                         "k": None if kinds is None else list(kinds)}).encode())
    h.update((sources or map_sources_digest()).encode())
    return h.hexdigest()


def cache_path(advance_ratio: float, thrust_coefficient_over_solidity: float, cache_dir=None,
               factors=MAGNITUDE_FACTORS, n_harmonics: int = N_HARMONICS,
               locations: Sequence[float] | None = MAP_LOCATIONS, kinds=None,
               key: str | None = None) -> Path:
    """The cache file of a map (in ``cache_dir``, default :func:`default_cache_dir`;
    ``key``: its :func:`cache_key` when already known)."""
    key = key or cache_key(advance_ratio, thrust_coefficient_over_solidity, factors,
                           n_harmonics, locations, kinds)
    d = Path(cache_dir) if cache_dir else default_cache_dir()
    return d / (f"feature_map_mu{advance_ratio:.4f}_ct{thrust_coefficient_over_solidity:.5f}"
                f"_{key[:16]}.npz")


def load_or_build(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
                  thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
                  cache_dir=None, factors=MAGNITUDE_FACTORS, n_harmonics: int = N_HARMONICS,
                  progress=None, workers: int | None = None,
                  executor: Executor | None = None,
                  locations: Sequence[float] | None = MAP_LOCATIONS,
                  kinds=None) -> FeatureMap:
    """The cached map for this condition and code version, built (and cached) if absent
    or unusable (arguments as :func:`build_feature_map`)."""
    key = cache_key(advance_ratio, thrust_coefficient_over_solidity, factors, n_harmonics,
                    locations, kinds)
    p = cache_path(advance_ratio, thrust_coefficient_over_solidity, cache_dir, key=key)
    fm = load_cached(p, key, (advance_ratio, thrust_coefficient_over_solidity))
    if fm is not None:
        return fm
    fm = build_feature_map(advance_ratio, thrust_coefficient_over_solidity, factors,
                           kinds=kinds, n_harmonics=n_harmonics, progress=progress, key=key,
                           workers=workers, executor=executor, locations=locations)
    try:
        fm.save(p)
        _prune(p)
    except OSError:
        pass                                        # read-only cache: keep it in memory
    return fm


def load_cached(path, key: str, flight: tuple) -> FeatureMap | None:
    """The validated map at ``path`` (see :meth:`FeatureMap.load`), or None when it is
    missing or unusable (the reason is logged: the caller rebuilds)."""
    p = Path(path)
    if not p.is_file():
        return None
    try:
        return FeatureMap.load(p, key=key, flight=flight)
    except FeatureMapError as exc:
        log.warning("feature map cache not used, rebuilding: %s", exc)
        return None


def _prune(path: Path, keep: int = 3) -> None:
    """Remove all but the ``keep`` newest maps of the same flight condition."""
    stem = path.name.rsplit("_", 1)[0]
    old = sorted(path.parent.glob(stem + "_*.npz"), key=lambda q: q.stat().st_mtime)[:-keep]
    for q in old:
        if q != path:
            try:
                q.unlink()
            except OSError:
                pass


def _join(thread: threading.Thread | None, proc: subprocess.Popen | None,
          timeout: float | None) -> None:
    """Wait up to ``timeout`` s for a background build's thread or child process."""
    if thread is not None:
        thread.join(timeout)
    elif proc is not None:
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            pass


def _stop_child(proc: subprocess.Popen | None) -> None:
    """Terminate a background build's child process (killed if it lingers 5 s)."""
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except Exception:                         # noqa: BLE001
            proc.kill()


class BackgroundBuild:
    """:func:`load_or_build` off the caller's thread, for a node that must keep running.

    If the cache already holds the map it is loaded at once (:attr:`done` is then true
    immediately). Otherwise ``mode='process'`` (default) runs ``python -m``
    :data:`CLI_MODULE` in a child interpreter (the solves do not compete with the caller
    for the GIL, :meth:`cancel` can stop it, and it solves the cases on ``workers``
    processes, default :func:`usable_cpus`); ``'thread'`` solves them one after the other
    in a daemon thread of the caller (no child process at all: the pool's ``spawn``
    children would re-import the caller's main script, a node's with rclpy).
    Poll :meth:`done`, then take :meth:`result` (raises ``RuntimeError`` with the reason if
    the build failed).
    """

    def __init__(self, advance_ratio: float = DEFAULT_ADVANCE_RATIO,
                 thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA, cache_dir=None,
                 mode: str = "process", workers: int | None = None):
        if mode not in ("process", "thread"):
            raise ValueError(f"mode must be 'process' or 'thread', not {mode!r}")
        self.args = (float(advance_ratio), float(thrust_coefficient_over_solidity))
        self.cache_dir = Path(cache_dir) if cache_dir else default_cache_dir()
        self.path = cache_path(*self.args, self.cache_dir)
        self.mode = mode
        self._map: FeatureMap | None = None
        self._error: str | None = None
        self._proc: subprocess.Popen | None = None
        self._thread: threading.Thread | None = None
        self._log = None
        self.started = time.monotonic()
        self.key = cache_key(*self.args)
        self._map = load_cached(self.path, self.key, self.args)
        if self._map is not None:
            return
        if mode == "process":
            self._log = tempfile.TemporaryFile()
            self._proc = subprocess.Popen(
                [sys.executable, "-m", CLI_MODULE, "--advance-ratio",
                 repr(self.args[0]), "--thrust-coefficient-over-solidity", repr(self.args[1]),
                 "--cache-dir", str(self.cache_dir)]
                + ([] if workers is None else ["--workers", str(int(workers))]),
                stdout=subprocess.DEVNULL, stderr=self._log)
        else:
            def run():
                try:
                    self._map = load_or_build(*self.args, self.cache_dir, workers=1)
                except Exception as exc:          # noqa: BLE001 - reported via result()
                    self._error = repr(exc)
            self._thread = threading.Thread(target=run, name="feature_map", daemon=True)
            self._thread.start()

    def done(self) -> bool:
        """Whether the build has ended (successfully or not); never blocks."""
        if self._map is not None or self._error is not None:
            return True
        if self._proc is not None:
            rc = self._proc.poll()
            if rc is None:
                return False
            if rc == 0:
                try:
                    self._map = FeatureMap.load(self.path, key=self.key, flight=self.args)
                except FeatureMapError as exc:
                    self._error = f"built map unusable: {exc}"
            else:
                tail = []
                if self._log is not None:
                    self._log.seek(0)
                    tail = self._log.read().decode(errors="replace").strip().splitlines()[-3:]
                self._error = f"map build exited with {rc}: " + " | ".join(tail)
            return True
        return self._thread is not None and not self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the build has ended or ``timeout`` s passed; returns :meth:`done`."""
        _join(self._thread, self._proc, timeout)
        return self.done()

    def result(self) -> FeatureMap:
        """The map; ``RuntimeError`` while building or with the reason the build failed."""
        if not self.done():
            raise RuntimeError("feature map still building")
        if self._map is None:
            raise RuntimeError(self._error or "feature map build failed")
        return self._map

    def cancel(self) -> None:
        """Stop a build in a child process (a thread build cannot be stopped)."""
        _stop_child(self._proc)


# -- over the envelope ------------------------------------------------------------------
#: what the atlas command line prints before a condition's failure reason (the
#: :class:`BackgroundAtlasBuild` of a child process reads it back)
FAILED_TAG = "FAILED:"


def condition_label(condition) -> str:
    """``"mu 0.3000 C_T/sigma 0.07260"``: a flight condition in the atlas build's output."""
    return f"mu {condition[0]:.4f} C_T/sigma {condition[1]:.5f}"


def grid_conditions(grid=MAP_FLIGHT_GRID) -> list[tuple[float, float]]:
    """The conditions ``(mu, C_T/sigma)`` of a grid ``(advance ratios, C_T/sigma values)``,
    advance ratio slowest; ``ValueError`` for a value outside the flight envelope
    (:class:`rotor_sim.flight.FlightCondition`) or a repeated one."""
    mus, cts = grid
    out = [(float(m), float(c)) for m in mus for c in cts]
    for c in out:
        _flight(*c)
    if not out or len(set(out)) != len(out):
        raise ValueError(f"a map grid needs distinct advance ratios and C_T/sigma, got {grid}")
    return out


def build_order(first, conditions) -> list[tuple[float, float]]:
    """``conditions`` nearest-first from ``first`` (distance in grid steps: each axis
    scaled by the mean spacing of its distinct values); ``first`` itself leads, prepended
    when it is not one of them (within :data:`~rotor_hums.feature_map.ATLAS_SNAP`).
    ``first`` None: as given."""
    conds = [(float(a), float(b)) for a, b in conditions]
    if first is None or not conds:
        return conds
    c, x = np.array(conds), np.array(first, dtype=float)
    step = np.array([mean_step(c[:, 0]), mean_step(c[:, 1])])
    d = np.hypot(*((c - x) / step).T)
    out = [conds[i] for i in np.argsort(d, kind="stable")]
    if np.abs(c - x).max(axis=1).min() > ATLAS_SNAP:
        out.insert(0, (float(x[0]), float(x[1])))
    return out


@dataclass
class _Condition:
    """One condition of an atlas build: where its map is cached and what it is for."""

    condition: tuple
    key: str
    path: Path
    extra: bool                     # an off-grid condition
    n_cases: int = 0
    results: list | None = None


def _atlas_plan(grid, extra, first, cache_dir, factors, n_harmonics, locations,
                kinds) -> list[_Condition]:
    """The conditions of an atlas build in build order (``first``, default the first extra
    condition, then nearest-first), each with its cache key and file; an extra condition
    within :data:`~rotor_hums.feature_map.ATLAS_SNAP` of a grid point is that grid point."""
    grid_c = grid_conditions(grid)
    g = np.array(grid_c)
    if first is None and len(extra):
        first = extra[0]
    extra_c: list[tuple[float, float]] = []
    for e in extra:
        c = (float(e[0]), float(e[1]))
        _flight(*c)
        near = [x for x in grid_c + extra_c if max(abs(x[0] - c[0]), abs(x[1] - c[1]))
                <= ATLAS_SNAP]
        if not near:
            extra_c.append(c)
    if first is not None and np.abs(g - np.array(first, float)).max(axis=1).min() > ATLAS_SNAP \
            and not any(max(abs(x[0] - first[0]), abs(x[1] - first[1])) <= ATLAS_SNAP
                        for x in extra_c):
        extra_c.insert(0, (float(first[0]), float(first[1])))
    sources = map_sources_digest()
    out = []
    for c in build_order(first, extra_c + grid_c):
        key = cache_key(*c, factors, n_harmonics, locations, kinds, sources)
        out.append(_Condition(c, key, cache_path(*c, cache_dir, key=key), c in extra_c))
    return out


class _Cancelled(Exception):
    """Raised from a result callback to stop an atlas build."""


def _build_conditions(plan: Sequence[_Condition], factors, n_harmonics, locations, kinds,
                      workers, executor, on_map, stop=None) -> None:
    """Load or build the map of every condition of ``plan`` (in its order), all the cases
    to be solved on one pool (:func:`run_cases`); ``on_map(condition, map or None, note)``
    as each is ready (note ``'cached'``, ``'built'`` or why it failed), its cache file
    written first. ``stop()`` true ends the build (``_Cancelled``)."""
    todo: dict[tuple, _Condition] = {}
    cases: list[MapCase] = []
    for c in plan:
        fm = load_cached(c.path, c.key, c.condition)
        if fm is not None:
            on_map(c.condition, fm, "cached")
            continue
        mu, ct = c.condition
        cs = map_cases(mu, ct, factors, kinds, n_harmonics, locations)
        c.n_cases, c.results = len(cs), []
        todo[c.condition] = c
        cases += cs
    if not cases:
        return
    last = [time.perf_counter()]

    def on_result(r: CaseResult) -> None:
        if stop is not None and stop():
            raise _Cancelled()
        c = todo[r.case.condition]
        assert c.results is not None
        c.results.append(r)
        if len(c.results) < c.n_cases:
            return
        now = time.perf_counter()
        results, c.results = c.results, None
        try:
            fm = assemble_map(results, c.key, now - last[0])
        except RuntimeError as exc:
            last[0] = now
            on_map(c.condition, None, str(exc))
            return
        last[0] = now
        try:
            fm.save(c.path)
            _prune(c.path)
        except OSError:
            pass                                    # read-only cache: keep it in memory
        on_map(c.condition, fm, "built")
    run_cases(cases, workers, executor, on_result)


def load_or_build_atlas(grid=MAP_FLIGHT_GRID, extra=(), workers: int | None = None,
                        cache_dir=None, progress=None, *, first=None,
                        factors=MAGNITUDE_FACTORS, n_harmonics: int = N_HARMONICS,
                        locations: Sequence[float] | None = MAP_LOCATIONS, kinds=None,
                        executor: Executor | None = None,
                        weight_step: float = WEIGHT_STEP) -> FeatureAtlas:
    """The feature atlas over ``grid``: every condition's map from the cache, or built (on
    one pool for all conditions) and cached.

    Parameters
    ----------
    grid : (sequence of float, sequence of float)
        Advance ratios and C_T/sigma values (default :data:`MAP_FLIGHT_GRID`).
    extra : sequence of (float, float), optional
        Off-grid conditions ``(mu, C_T/sigma)`` to map as well (one within
        :data:`~rotor_hums.feature_map.ATLAS_SNAP` of a grid point is that point).
    workers, executor
        Where the cases run (:func:`run_cases`); ``workers=1`` serially in this thread.
    cache_dir : path-like, optional
        The cache (default :func:`default_cache_dir`).
    progress : callable, optional
        ``progress(condition, map_or_None, note)`` as each condition's map is ready:
        ``condition`` ``(mu, C_T/sigma)``, ``note`` ``'cached'``, ``'built'`` (the map's
        ``build_time_s`` is then the wall time since the previous condition was ready) or,
        with None, why it has no map.
    first : (float, float), optional
        Build this condition first, then the others nearest-first (default: the first
        extra condition; none: the grid's order).
    factors, n_harmonics, locations, kinds
        As :func:`build_feature_map` (each condition's cache key covers them).
    weight_step : float
        The atlas's rounding of cell coordinates (:class:`FeatureAtlas`).

    Returns
    -------
    FeatureAtlas
        Grid maps in the grid's order, the extra maps; ``missing`` lists the conditions
        without a map and why.

    Raises
    ------
    RuntimeError
        When no condition has a map at all.
    """
    plan = _atlas_plan(grid, extra, first, cache_dir, factors, n_harmonics, locations, kinds)
    maps: dict[tuple, FeatureMap] = {}
    missing: dict[tuple, str] = {}

    def on_map(c, fm, note):
        if fm is None:
            missing[c] = note
        else:
            maps[c] = fm
        if progress:
            progress(c, fm, note)
    _build_conditions(plan, factors, n_harmonics, locations, kinds, workers, executor, on_map)
    if not maps:
        raise RuntimeError("no condition of the feature atlas has a map: "
                           + "; ".join(f"{condition_label(c)}: {r}" for c, r in missing.items()))
    grid_order = grid_conditions(grid)
    extra_c = [c.condition for c in plan if c.extra]
    return FeatureAtlas([maps[c] for c in grid_order if c in maps],
                        [maps[c] for c in extra_c if c in maps], missing, weight_step)


class BackgroundAtlasBuild:
    """:func:`load_or_build_atlas` off the caller's thread, for a node that must keep
    running: its configured condition first, then the grid nearest-first.

    Parameters
    ----------
    advance_ratio, ct_sigma : float
        The configured flight condition (mapped first; an extra map when off the grid).
    cache_dir : path-like, optional
        The cache (default :func:`default_cache_dir`).
    workers : int, optional
        Processes of the child's pool (default :func:`usable_cpus`); ``mode='thread'``
        always solves serially.
    grid : (sequence of float, sequence of float)
        Default :data:`MAP_FLIGHT_GRID`.
    mode : {'process', 'thread'}
        ``'process'`` (default) runs ``python -m`` :data:`CLI_MODULE` ``--atlas`` in a child
        interpreter (no GIL contention, :meth:`cancel` stops it at once) and picks up each
        condition's cache file as the child writes it; ``'thread'`` solves in a daemon
        thread of the caller (no child processes at all).
    kinds : sequence of str, optional
        Fault kinds to map (default all; the cache key covers them).
    weight_step : float
        The snapshots' rounding of cell coordinates (:class:`FeatureAtlas`).

    Maps already in the cache are loaded at once (:meth:`done` is then true immediately
    when all are). :meth:`snapshot` is thread-safe and cheap (it checks for new files and
    returns the same atlas object until another map arrives).
    """

    def __init__(self, advance_ratio: float = DEFAULT_ADVANCE_RATIO,
                 ct_sigma: float = DEFAULT_CT_SIGMA, cache_dir=None,
                 workers: int | None = None, *, grid=MAP_FLIGHT_GRID, mode: str = "process",
                 kinds=None, weight_step: float = WEIGHT_STEP):
        if mode not in ("process", "thread"):
            raise ValueError(f"mode must be 'process' or 'thread', not {mode!r}")
        self.condition = (float(advance_ratio), float(ct_sigma))
        _flight(*self.condition)
        self.cache_dir = Path(cache_dir) if cache_dir else default_cache_dir()
        self.mode = mode
        self.weight_step = float(weight_step)
        self.started = time.monotonic()
        self._lock = threading.RLock()
        self._plan = _atlas_plan(grid, (self.condition,), self.condition, self.cache_dir,
                                 MAGNITUDE_FACTORS, N_HARMONICS, MAP_LOCATIONS, kinds)
        self._maps: dict[tuple, FeatureMap] = {}
        self._missing: dict[tuple, str] = {}
        self._tried: dict[Path, tuple] = {}
        self._atlas: FeatureAtlas | None = None
        self._atlas_n = 0
        self._error = ""
        self._ended = False
        self._snapped = False              # a snapshot() was taken (see done())
        self._cancelled = False
        self._proc: subprocess.Popen | None = None
        self._thread: threading.Thread | None = None
        for c in self._plan:
            fm = load_cached(c.path, c.key, c.condition)
            if fm is not None:
                self._maps[c.condition] = fm
        if len(self._maps) == len(self._plan):
            self._ended = True
            return
        if mode == "process":
            self._out = tempfile.TemporaryFile()
            self._log = tempfile.TemporaryFile()
            mus, cts = grid
            cmd = [sys.executable, "-m", CLI_MODULE, "--atlas", "--quiet",
                   "--advance-ratio", repr(self.condition[0]),
                   "--thrust-coefficient-over-solidity", repr(self.condition[1]),
                   "--cache-dir", str(self.cache_dir),
                   "--grid-advance-ratios", ",".join(repr(float(m)) for m in mus),
                   "--grid-ct-sigmas", ",".join(repr(float(c)) for c in cts)]
            cmd += [] if workers is None else ["--workers", str(int(workers))]
            cmd += [] if kinds is None else ["--kinds", ",".join(kinds)]
            self._proc = subprocess.Popen(cmd, stdout=self._out, stderr=self._log)
        else:
            def on_map(c, fm, note):
                with self._lock:
                    if fm is None:
                        self._missing[c] = note
                    else:
                        self._maps[c] = fm

            def run():
                try:
                    _build_conditions(self._plan, MAGNITUDE_FACTORS, N_HARMONICS,
                                      MAP_LOCATIONS, kinds, 1, None, on_map,
                                      lambda: self._cancelled)
                except _Cancelled:
                    pass
                except Exception as exc:          # noqa: BLE001 - reported via error
                    with self._lock:
                        self._error = repr(exc)
                with self._lock:
                    self._ended = True
            self._thread = threading.Thread(target=run, name="feature_atlas", daemon=True)
            self._thread.start()

    # -- state --------------------------------------------------------------------------
    @property
    def conditions(self) -> list:
        """The conditions in build order (the configured one first)."""
        return [c.condition for c in self._plan]

    @property
    def missing(self) -> dict:
        """``{(mu, C_T/sigma): reason}`` of the conditions whose map failed."""
        with self._lock:
            self._poll()
            return dict(self._missing)

    @property
    def error(self) -> str:
        """Why the build as a whole failed or stopped ('' when fine; a condition that
        failed alone is in :attr:`missing`)."""
        with self._lock:
            self._poll()
            return self._error

    def _poll(self) -> None:
        """Pick up the cache files a child has written; note its end (call with the lock)."""
        if self._proc is None or self._ended:
            return
        rc = self._proc.poll()          # before the files: none is written after the exit
        for c in self._plan:
            if c.condition in self._maps or not c.path.is_file():
                continue
            try:
                st = c.path.stat()
            except OSError:
                continue
            stamp = (st.st_mtime_ns, st.st_size)
            if self._tried.get(c.path) == stamp:
                continue
            try:
                self._maps[c.condition] = FeatureMap.load(c.path, c.key, c.condition)
            except FeatureMapError:
                self._tried[c.path] = stamp      # an old file the child will replace
        if rc is None:
            return
        self._ended = True
        self._out.seek(0)
        lines = self._out.read().decode(errors="replace").splitlines()
        for c in self._plan:
            if c.condition in self._maps:
                continue
            label = condition_label(c.condition)
            said = [ln.split(FAILED_TAG, 1)[1].strip() for ln in lines
                    if ln.startswith(label) and FAILED_TAG in ln]
            self._missing[c.condition] = said[0] if said else "no map written"
        if self._cancelled:
            self._error = "cancelled"
        elif rc != 0:
            self._log.seek(0)
            tail = self._log.read().decode(errors="replace").strip().splitlines()[-3:]
            self._error = f"atlas build exited with {rc}: " + " | ".join(tail)

    def snapshot(self) -> FeatureAtlas | None:
        """The atlas of the maps finished so far (None before the first): the configured
        condition's map first (:attr:`FeatureAtlas.conditions`); the same object until
        another map arrives."""
        with self._lock:
            self._poll()
            self._snapped = True
            if len(self._maps) != self._atlas_n:
                done = [c for c in self._plan if c.condition in self._maps]
                self._atlas = FeatureAtlas(
                    [self._maps[c.condition] for c in done if not c.extra],
                    [self._maps[c.condition] for c in done if c.extra],
                    dict(self._missing), self.weight_step)
                self._atlas_n = len(self._maps)
            return self._atlas

    def done(self) -> bool:
        """Whether the build has ended (successfully or not) and, once :meth:`snapshot` has
        been called, the last snapshot holds every map (so a caller polling
        ``snapshot()`` and ``done()`` in either order never misses the last maps); never
        blocks."""
        with self._lock:
            self._poll()
            return self._ended and (not self._snapped or self._atlas_n == len(self._maps))

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the build has ended or ``timeout`` s passed; returns :meth:`done`."""
        _join(self._thread, self._proc, timeout)
        return self.done()

    def result(self) -> FeatureAtlas:
        """The atlas; ``RuntimeError`` while building or when no map at all was made."""
        with self._lock:
            self._poll()
            ended = self._ended
        if not ended:
            raise RuntimeError("feature atlas still building")
        atlas = self.snapshot()
        if atlas is None:
            raise RuntimeError(self.error or "no map of the feature atlas was built: "
                               + "; ".join(f"{condition_label(c)}: {r}"
                                           for c, r in self.missing.items()))
        return atlas

    def cancel(self) -> None:
        """Stop the build (a child process at once; a thread build after its current
        solve). The maps finished so far stay available."""
        with self._lock:
            self._cancelled = True
            if self._thread is not None and not self._ended:
                self._error = "cancelled"
        _stop_child(self._proc)
