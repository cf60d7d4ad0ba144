"""The on-disk cache of feature maps, keyed on what determines a map.

A map's :func:`cache_key` digests its parameters (flight condition, magnitudes,
harmonics, locations, kinds), the map format version
(:data:`~rotor_hums.maps.feature_map.MAP_VERSION`) and :func:`map_sources_digest`: the
digest of the code that makes the map (:func:`code_digest` of :func:`map_source_files`:
the build's modules and every package module they import, found by parsing the imports)
and of the rotor configuration files (:func:`config_digest`).

**Once per process, never at import.** The code digest of an installed copy is written at
build time: ``setup.py``'s ``build_py`` hashes the sources it installs into
:data:`BUILT_DIGEST` (:mod:`rotor_hums.maps.sources`), and a process only reads it. A
checkout, an editable install (``pip install -e``, ``colcon build --symlink-install``) has
no such file, since its sources change under it: there the digest is computed from the
sources on first use, once per process (``functools.cache``), so it always follows them,
and memoised in the cache directory (:data:`DIGEST_MEMO`) against the size and
modification time of every package source file: a process whose sources are unchanged
since the last computation reads the digest back (a few milliseconds of ``stat`` calls
instead of parsing the imports of ~50 modules, ~0.3 s); any change recomputes it. The
configuration files are hashed once per process as well (their directory is chosen at
run time, ``$SH60_ROTOR_CONFIG``); the physics reads them once per process too
(:func:`rotor_sim.baseline.load_config`).

A cached map is still checked when it is read (:meth:`~rotor_hums.maps.feature_map.FeatureMap.load`:
format version, content checksum, shapes, key, flight condition):
:func:`load_or_build` takes a valid cached map or builds and caches one, logging why a
file was not used. Files live in :func:`default_cache_dir` (the sim's baseline cache's
directory), the three newest of each flight condition kept.
"""
from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
from collections.abc import Sequence
from pathlib import Path

import rotor_hums
import rotor_sim
from rotor_sim.baseline import rotor_config_files
from rotor_sim.baseline_cache import default_cache_dir  # one cache directory for both caches
from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA

from .build import build_feature_map
from .cases import MAGNITUDE_FACTORS, MAP_LOCATIONS, N_HARMONICS
from .executor import Executor
from .feature_map import MAP_VERSION, FeatureMap, FeatureMapError
from .sources import DIGEST_FILE, MAP_SOURCE_ROOTS, files_digest, source_files

log = logging.getLogger(__name__)

_PACKAGES = {"rotor_sim": Path(rotor_sim.__file__).resolve().parent,
             "rotor_hums": Path(rotor_hums.__file__).resolve().parent}
#: the code digest of an installed copy, written at build time by ``setup.py``
#: (:data:`~rotor_hums.maps.sources.DIGEST_FILE`; absent in a checkout)
BUILT_DIGEST = Path(__file__).with_name(DIGEST_FILE)
#: the memo of a checkout's code digest, in the cache directory (see the module docstring)
DIGEST_MEMO = "code_digest_memo.json"
#: the memo's format; a memo of another format is recomputed
DIGEST_MEMO_VERSION = 1


def map_source_files(roots=MAP_SOURCE_ROOTS) -> list[Path]:
    """Source files that determine a map's content
    (:func:`rotor_hums.maps.sources.source_files` of this copy of the packages): with the
    default roots the build, its cases and executor, the map
    (:mod:`rotor_hums.maps.feature_map`), the channel layout and the physics."""
    return source_files(_PACKAGES, roots)


def package_file_stats() -> list[list]:
    """``[name, directory, [[relative path, size, mtime_ns], ...]]`` of every ``.py`` file of
    both packages, sorted: what a checkout's code digest memo is validated against."""
    out = []
    for name, root in sorted(_PACKAGES.items()):
        files = []
        for d, subdirs, names in os.walk(root):
            subdirs[:] = sorted(x for x in subdirs if x != "__pycache__")
            for n in sorted(names):
                if n.endswith(".py"):
                    st = os.stat(os.path.join(d, n))
                    files.append([os.path.relpath(os.path.join(d, n), root), st.st_size,
                                  st.st_mtime_ns])
        out.append([name, str(root), files])
    return out


def _memoised_digest(memo_dir: Path | None = None) -> str:
    """A checkout's code digest through the memo :data:`DIGEST_MEMO` in ``memo_dir``
    (default :func:`default_cache_dir`): read back when every package file's size and
    modification time are those recorded with it, else computed from
    :func:`map_source_files` and recorded (best effort: a cache directory that cannot be
    written only costs the recomputation next time)."""
    memo = Path(memo_dir or default_cache_dir()) / DIGEST_MEMO
    stats = package_file_stats()
    try:
        rec = json.loads(memo.read_text())
        if (rec.get("version") == DIGEST_MEMO_VERSION and rec.get("files") == stats
                and isinstance(rec.get("digest"), str) and len(rec["digest"]) == 64):
            return rec["digest"]
    except (OSError, ValueError, AttributeError):
        pass
    digest = files_digest(map_source_files())
    try:
        memo.parent.mkdir(parents=True, exist_ok=True)
        tmp = memo.with_name(f"{memo.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"version": DIGEST_MEMO_VERSION, "digest": digest,
                                   "files": stats}))
        os.replace(tmp, memo)
    except OSError as e:
        log.debug("code digest memo not written (%s): %s", memo, e)
    return digest


@functools.cache
def code_digest() -> str:
    """SHA-256 hex digest of the map's source files: the one written at build time
    (:data:`BUILT_DIGEST`) when there is one, else computed from
    :func:`map_source_files` (through the memo :data:`DIGEST_MEMO`). Once per process
    (see the module docstring)."""
    try:
        built = BUILT_DIGEST.read_text().strip()
    except OSError:
        built = ""
    return built or _memoised_digest()


@functools.cache
def config_digest() -> str:
    """SHA-256 hex digest of the rotor configuration files
    (:func:`rotor_sim.baseline.rotor_config_files`, names and bytes), once per process."""
    return files_digest(rotor_config_files())


@functools.cache
def map_sources_digest() -> str:
    """What :func:`cache_key` hashes besides the map's parameters: :func:`code_digest`
    and :func:`config_digest`, once per process (``clear_digests()`` forgets them)."""
    return hashlib.sha256((code_digest() + config_digest()).encode()).hexdigest()


def clear_digests() -> None:
    """Forget the digests of this process (the next key reads the files again)."""
    for f in (code_digest, config_digest, map_sources_digest):
        f.cache_clear()


def cache_key(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
              thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
              factors=MAGNITUDE_FACTORS, n_harmonics: int = N_HARMONICS,
              locations: Sequence[float] | None = MAP_LOCATIONS, kinds=None,
              sources: str | None = None) -> str:
    """SHA-256 hex digest identifying a map: flight condition, magnitudes, harmonics,
    locations, kinds (None: all), the map format version, the map's source files and the
    rotor configuration files (``sources``: their digest, default
    :func:`map_sources_digest`, once per process)."""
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
    or unusable (arguments as :func:`~rotor_hums.maps.build.build_feature_map`)."""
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
        prune_cache(p)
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


def prune_cache(path: Path, keep: int = 3) -> None:
    """Remove all but the ``keep`` newest maps of the same flight condition."""
    stem = path.name.rsplit("_", 1)[0]
    old = sorted(path.parent.glob(stem + "_*.npz"), key=lambda q: q.stat().st_mtime)[:-keep]
    for q in old:
        if q != path:
            try:
                q.unlink()
            except OSError:
                pass

