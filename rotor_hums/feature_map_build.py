"""Building the fault feature map from the physics, and its on-disk cache.

For a flight condition the physics (``rotor_sim``) is solved undamaged and with each of
the twelve fault kinds on its default blade(s) at a few magnitudes
(:func:`map_magnitudes`: by default 0.5, 1 and 2 x the paper's value, clipped to the
kind's range); the differences of the phasors are the signatures of a
:class:`~rotor_hums.feature_map.FeatureMap` (:func:`build_feature_map`).

**A build is a list of independent cases** (:func:`map_cases`: the undamaged rotor and one
:class:`MapCase` per kind and magnitude), a top-level picklable function mapped over them
(:func:`solve_case`, one trim each, 36 in all by default) and an assembly of the results
(:func:`assemble_map`). :func:`run_cases` maps the cases on any executor with a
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
magnitudes and a hash of every source file that determines the map's content and of the
rotor configuration (:func:`cache_key`, :func:`map_source_files`). :func:`load_or_build`
takes a valid cached map or builds and caches one; :class:`BackgroundBuild` does the same
off the caller's thread, for a node that must keep running (``hums_feature_map``,
:mod:`rotor_hums.cli.feature_map`, builds one from a shell).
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
from rotor_sim.faults import FAULT_KINDS, FaultSpec
from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA, FlightCondition

from .channels import DEFAULT_LAYOUT, solution_phasors
from .feature_map import MAP_VERSION, FeatureMap, FeatureMapError, MapEntry

__all__ = ["MAGNITUDE_FACTORS", "MapCase", "CaseResult", "map_magnitudes", "map_cases",
           "solve_case", "run_cases", "assemble_map", "build_feature_map", "usable_cpus",
           "init_worker", "baseline_solution", "map_source_files", "cache_key",
           "default_cache_dir", "cache_path", "load_cached", "load_or_build",
           "BackgroundBuild"]

#: magnitudes of each kind in the map, as multiples of its default (paper) magnitude
MAGNITUDE_FACTORS = (0.5, 1.0, 2.0)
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


def map_magnitudes(kind: str, factors=MAGNITUDE_FACTORS) -> np.ndarray:
    """Magnitudes at which ``kind`` is solved, ``(M,)`` in the kind's unit.

    ``factors`` x the default magnitude; one beyond the kind's range is pulled back to the
    middle of [default, range end] (a crack losing 99 % of its stiffness is far outside
    the near-linear range of the others); sorted, unique, no zero.
    """
    k = FAULT_KINDS[kind]
    lo, hi = k.magnitude_range
    d = k.default_magnitude
    raw = [f * d if lo <= f * d <= hi else 0.5 * (d + (hi if f * d > hi else lo))
           for f in factors]
    m = np.unique(np.round(raw, 12))
    return m[m > 0.0]


def _flight(advance_ratio: float, ct_sigma: float) -> FlightCondition:
    f = FlightCondition(float(advance_ratio), float(ct_sigma))
    f.validate()
    return f


# -- the cases of a build ---------------------------------------------------------------
@dataclass(frozen=True)
class MapCase:
    """One independent solve of a map build (small and picklable: it travels to a worker).

    ``kind`` None is the undamaged rotor; otherwise the fault ``kind`` at ``magnitude`` (its
    unit) on its default blades, re-trimmed at the same flight condition (mu, C_T/sigma).
    """

    advance_ratio: float
    thrust_coefficient_over_solidity: float
    kind: str | None = None
    magnitude: float = 0.0
    n_harmonics: int = N_HARMONICS

    @property
    def label(self) -> str:
        return "baseline" if self.kind is None else f"{self.kind}@{self.magnitude:g}"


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
              n_harmonics: int = N_HARMONICS) -> list[MapCase]:
    """The cases of a map: the undamaged rotor first, then every kind (default: all of
    :data:`rotor_sim.faults.FAULT_KINDS`, in that order) at its :func:`map_magnitudes`."""
    mu, ct = float(advance_ratio), float(thrust_coefficient_over_solidity)
    _flight(mu, ct)                                 # refuse a bad condition before any work
    cases = [MapCase(mu, ct, None, 0.0, n_harmonics)]
    for kind in (kinds or FAULT_KINDS):
        cases += [MapCase(mu, ct, kind, float(m), n_harmonics)
                  for m in map_magnitudes(kind, factors)]
    return cases


@functools.lru_cache(maxsize=1)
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
            sol = solve_with_faults([FaultSpec(case.kind, k.default_blades, case.magnitude)],
                                    flight=base.flight, baseline=base)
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
    """Indices of ``cases``, the slow ones first: the re-trims of the non-smooth root
    elements (freeplay, friction: damped Newton steps) take 1.5-5x the others, and one
    of them left for last would keep one worker busy while the others idle."""
    return sorted(range(len(cases)), key=lambda i: cases[i].kind not in NONLINEAR_KINDS)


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
    signatures are the fault phasors minus the undamaged ones, kinds in the order of the
    cases, a failed magnitude left out (listed in ``failed``, as is a kind with none left).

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
    by_kind: dict[str, list[CaseResult]] = {}
    for r in results:
        if r.case.kind is not None:
            by_kind.setdefault(r.case.kind, []).append(r)
    entries, failed = {}, {}
    for kind, rs in by_kind.items():
        ok = [(r.case.magnitude, r.phasors - zb) for r in rs if r.phasors is not None]
        failed.update({r.case.label: r.error for r in rs if r.phasors is None})
        if not ok:
            failed[kind] = "no magnitude converged"
            continue
        k = FAULT_KINDS[kind]
        entries[kind] = MapEntry(kind, tuple(k.default_blades), np.array([m for m, _ in ok]),
                                 np.array([z for _, z in ok]), k.unit,
                                 sum(r.solve_time_s for r in rs))
    fdict = {"advance_ratio": b.case.advance_ratio,
             "thrust_coefficient_over_solidity": b.case.thrust_coefficient_over_solidity}
    return FeatureMap(fdict, zb, entries, key, DEFAULT_LAYOUT.n_blades, DEFAULT_LAYOUT.names,
                      build_time_s, failed)


def build_feature_map(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
                      thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
                      factors=MAGNITUDE_FACTORS, kinds=None, n_harmonics: int = N_HARMONICS,
                      progress=None, key: str = "", workers: int | None = None,
                      executor: Executor | None = None) -> FeatureMap:
    """Solve the physics for every fault kind and magnitude (see the module docstring).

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

    Returns
    -------
    FeatureMap
        The same map for any ``workers`` or executor. A magnitude whose trim does not
        converge is left out; a kind with none left is listed in ``failed``.
    """
    t0 = time.perf_counter()
    cases = map_cases(advance_ratio, thrust_coefficient_over_solidity, factors, kinds,
                      n_harmonics)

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


def cache_key(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
              thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
              factors=MAGNITUDE_FACTORS, n_harmonics: int = N_HARMONICS) -> str:
    """SHA-256 hex digest identifying a map: flight condition, magnitudes, harmonics, the
    map's source files (:func:`map_source_files`) and the rotor configuration files."""
    h = hashlib.sha256()
    h.update(json.dumps({"v": MAP_VERSION, "mu": round(float(advance_ratio), 6),
                         "ct": round(float(thrust_coefficient_over_solidity), 6),
                         "f": [float(f) for f in factors], "n": n_harmonics}).encode())
    for f in map_source_files() + rotor_config_files():
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def cache_path(advance_ratio: float, thrust_coefficient_over_solidity: float, cache_dir=None,
               factors=MAGNITUDE_FACTORS, n_harmonics: int = N_HARMONICS) -> Path:
    """The cache file of a map (in ``cache_dir``, default :func:`default_cache_dir`)."""
    key = cache_key(advance_ratio, thrust_coefficient_over_solidity, factors, n_harmonics)
    d = Path(cache_dir) if cache_dir else default_cache_dir()
    return d / (f"feature_map_mu{advance_ratio:.4f}_ct{thrust_coefficient_over_solidity:.5f}"
                f"_{key[:16]}.npz")


def load_or_build(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
                  thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
                  cache_dir=None, factors=MAGNITUDE_FACTORS, n_harmonics: int = N_HARMONICS,
                  progress=None, workers: int | None = None,
                  executor: Executor | None = None) -> FeatureMap:
    """The cached map for this condition and code version, built (and cached) if absent
    or unusable (arguments as :func:`build_feature_map`)."""
    p = cache_path(advance_ratio, thrust_coefficient_over_solidity, cache_dir, factors,
                   n_harmonics)
    key = cache_key(advance_ratio, thrust_coefficient_over_solidity, factors, n_harmonics)
    fm = load_cached(p, key, (advance_ratio, thrust_coefficient_over_solidity))
    if fm is not None:
        return fm
    fm = build_feature_map(advance_ratio, thrust_coefficient_over_solidity, factors,
                           n_harmonics=n_harmonics, progress=progress, key=key,
                           workers=workers, executor=executor)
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
        if self._thread is not None:
            self._thread.join(timeout)
        elif self._proc is not None:
            try:
                self._proc.wait(timeout)
            except subprocess.TimeoutExpired:
                pass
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
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5)
            except Exception:                     # noqa: BLE001
                self._proc.kill()
