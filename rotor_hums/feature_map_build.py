"""Building the fault feature map from the physics, and its on-disk cache.

For a flight condition the physics (``rotor_sim``) is solved undamaged and with each of
the twelve fault kinds on its default blade(s) at a few magnitudes
(:func:`map_magnitudes`: by default 0.5, 1 and 2 x the paper's value, clipped to the
kind's range); the differences of the phasors are the signatures of a
:class:`~rotor_hums.feature_map.FeatureMap` (:func:`build_feature_map`).

Building takes one trim per magnitude (about 38 warm-started trims, ~15-25 s on this
machine), so maps are cached on disk (:func:`default_cache_dir`), keyed by the flight
condition, the magnitudes and a hash of every source file that determines the map's
content and of the rotor configuration (:func:`cache_key`, :func:`map_source_files`).
:func:`load_or_build` takes a valid cached map or builds and caches one;
:class:`BackgroundBuild` does the same off the caller's thread, for a node that must keep
running (``hums_feature_map``, :mod:`rotor_hums.cli.feature_map`, builds one from a shell).
"""
from __future__ import annotations

import ast
import hashlib
import json
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import rotor_hums
import rotor_sim
from rotor_sim.api import solve_rotor, solve_with_faults
from rotor_sim.baseline import config_dir
from rotor_sim.faults import FAULT_KINDS, FaultSpec
from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA, FlightCondition

from .channels import DEFAULT_LAYOUT, solution_phasors
from .feature_map import MAP_VERSION, FeatureMap, FeatureMapError, MapEntry

__all__ = ["MAGNITUDE_FACTORS", "map_magnitudes", "build_feature_map", "map_source_files",
           "cache_key", "default_cache_dir", "cache_path", "load_cached", "load_or_build",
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


def build_feature_map(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
                      thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
                      factors=MAGNITUDE_FACTORS, kinds=None, n_harmonics: int = N_HARMONICS,
                      progress=None, key: str = "") -> FeatureMap:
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
        ``progress(kind, magnitude, seconds)`` after each solve.
    key : str
        Cache key stored in the map (:func:`cache_key`).

    Returns
    -------
    FeatureMap
        A magnitude whose trim does not converge is left out; a kind with none left is
        listed in ``failed``.
    """
    t0 = time.perf_counter()
    flight = _flight(advance_ratio, thrust_coefficient_over_solidity)
    layout = DEFAULT_LAYOUT
    base = solve_rotor(flight=flight)
    if not base.converged:
        raise RuntimeError(f"baseline trim did not converge at {flight}")
    zb = solution_phasors(base, layout, n_harmonics)
    entries, failed = {}, {}
    for kind in (kinds or FAULT_KINDS):
        k = FAULT_KINDS[kind]
        mags, sigs = [], []
        t1 = time.perf_counter()
        for m in map_magnitudes(kind, factors):
            ts = time.perf_counter()
            try:
                sol = solve_with_faults([FaultSpec(kind, k.default_blades, m)], flight=flight,
                                        baseline=base)
            except Exception as exc:                  # noqa: BLE001 - keep the other kinds
                failed[f"{kind}@{m:g}"] = repr(exc)
                continue
            if not sol.converged:
                failed[f"{kind}@{m:g}"] = "trim did not converge"
                continue
            mags.append(m)
            sigs.append(solution_phasors(sol, layout, n_harmonics) - zb)
            if progress:
                progress(kind, m, time.perf_counter() - ts)
        if not mags:
            failed[kind] = "no magnitude converged"
            continue
        entries[kind] = MapEntry(kind, tuple(k.default_blades), np.array(mags), np.array(sigs),
                                 k.unit, time.perf_counter() - t1)
    fdict = {"advance_ratio": flight.advance_ratio,
             "thrust_coefficient_over_solidity": flight.thrust_coefficient_over_solidity}
    return FeatureMap(fdict, zb, entries, key, layout.n_blades, layout.names,
                      time.perf_counter() - t0, failed)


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


def _config_files() -> list[Path]:
    """The rotor configuration (blade, structure, ...; not fault or parameter files)."""
    try:
        return sorted(p for p in config_dir().iterdir() if p.suffix in (".yaml", ".csv")
                      and not p.name.startswith(("fault_", "params_")))
    except FileNotFoundError:
        return []


def cache_key(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
              thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
              factors=MAGNITUDE_FACTORS, n_harmonics: int = N_HARMONICS) -> str:
    """SHA-256 hex digest identifying a map: flight condition, magnitudes, harmonics, the
    map's source files (:func:`map_source_files`) and the rotor configuration files."""
    h = hashlib.sha256()
    h.update(json.dumps({"v": MAP_VERSION, "mu": round(float(advance_ratio), 6),
                         "ct": round(float(thrust_coefficient_over_solidity), 6),
                         "f": [float(f) for f in factors], "n": n_harmonics}).encode())
    for f in map_source_files() + _config_files():
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def default_cache_dir() -> Path:
    """``$SH60_ROTOR_CACHE`` or ``$XDG_CACHE_HOME/sh60_rotor`` (default
    ``~/.cache/sh60_rotor``)."""
    if os.environ.get("SH60_ROTOR_CACHE"):
        return Path(os.environ["SH60_ROTOR_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sh60_rotor"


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
                  progress=None) -> FeatureMap:
    """The cached map for this condition and code version, built (and cached) if absent
    or unusable (arguments as :func:`build_feature_map`)."""
    p = cache_path(advance_ratio, thrust_coefficient_over_solidity, cache_dir, factors,
                   n_harmonics)
    key = cache_key(advance_ratio, thrust_coefficient_over_solidity, factors, n_harmonics)
    fm = load_cached(p, key, (advance_ratio, thrust_coefficient_over_solidity))
    if fm is not None:
        return fm
    fm = build_feature_map(advance_ratio, thrust_coefficient_over_solidity, factors,
                           n_harmonics=n_harmonics, progress=progress, key=key)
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
    :data:`CLI_MODULE` in a child interpreter (the ~20-40 s of solves do not compete with
    the caller for the GIL, and :meth:`cancel` can stop it), ``'thread'`` a daemon thread.
    Poll :meth:`done`, then take :meth:`result` (raises ``RuntimeError`` with the reason if
    the build failed).
    """

    def __init__(self, advance_ratio: float = DEFAULT_ADVANCE_RATIO,
                 thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA, cache_dir=None,
                 mode: str = "process"):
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
                 "--cache-dir", str(self.cache_dir)],
                stdout=subprocess.DEVNULL, stderr=self._log)
        else:
            def run():
                try:
                    self._map = load_or_build(*self.args, self.cache_dir)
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
