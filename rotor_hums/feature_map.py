"""The fault feature map: what each fault does to every harmonic of every channel.

For a flight condition the physics (``rotor_sim``) is solved undamaged and with each of the
twelve fault kinds on its default blade(s) at a few magnitudes (by default 0.5, 1 and 2 x
the paper's value, clipped to the kind's range). A *signature* is the change of the own-azimuth phasors of
all channels against the undamaged solution, ``(C, H)`` complex.

Signatures of the other blades come from the rotor's symmetry, not from more solves: a
fault on blade ``1 + s`` is the blade-1 fault with the rotor advanced by ``s 2 pi / Nb``.
With phasors in the ``x = Re z e^{i n psi}`` convention (``x = A cos(n psi - phi)``):

* blade columns permute: blade ``m`` of the rotated case is blade ``m - s`` of the
  reference case (own-azimuth phasors make this a pure permutation);
* hub columns turn: ``z_n -> z_n e^{+i n s 2 pi / Nb}``, i.e. ``phi_n -> phi_n - n s 2 pi/Nb``.

``track_split`` (default blades 1 and 3) rotates to blades 2 and 4; a rotation that gives
the same blade set again is not listed twice. Negative magnitudes are not mapped: after the
re-trim, blades 1 and 3 set low look like blades 2 and 4 set high, which is how the HUMS
reports them.

Building takes one trim per magnitude (about 38 warm-started trims, ~15-25 s on this
machine), so maps are cached on disk (:func:`default_cache_dir`), keyed by the flight
condition, the magnitudes and a hash of the physics code and rotor configuration
(:func:`cache_key`), and can be built in a background thread or process
(:class:`BackgroundBuild`; ``python -m rotor_hums.feature_map`` builds one from a shell).

**A cached map is never trusted unchecked.** :meth:`FeatureMap.load` raises
:class:`FeatureMapError` (a ``ValueError``) unless the file reads, its format version is
:data:`MAP_VERSION`, a SHA-256 checksum over every array (name, dtype, shape, bytes) and
the metadata matches the one stored at save time, the channel list is the layout's, the
baseline is ``(C, H)`` and every entry's magnitudes ``(M,)`` and signatures ``(M, C, H)``
with finite values, and (when given) the cache key and the flight condition are the ones
asked for. :func:`load_or_build` and :class:`BackgroundBuild` rebuild on any such error
(and say why in the log); a node started with an explicit map path reports the reason
instead of using the map.

Shapes: ``M`` magnitudes of a kind, ``C`` channels, ``H`` harmonics.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .channels import DEFAULT_LAYOUT, ChannelLayout, solution_phasors

#: bump when the map's content or layout changes (3: content checksum in the metadata)
MAP_VERSION = 3
MAGNITUDE_FACTORS = (0.5, 1.0, 2.0)
#: relative tolerance of the flight-condition check of a loaded map
FLIGHT_RTOL = 1e-9

log = logging.getLogger(__name__)


class FeatureMapError(ValueError):
    """A map file that must not be used (unreadable, wrong version, shape, checksum, ...)."""


def content_checksum(arrays: dict, meta: dict) -> str:
    """SHA-256 hex digest of a map's arrays (sorted by name: name, dtype, shape, bytes) and
    its metadata (canonical JSON, without the ``checksum`` field itself)."""
    h = hashlib.sha256()
    m = {k: v for k, v in meta.items() if k != "checksum"}
    h.update(json.dumps(m, sort_keys=True).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(a.dtype.str.encode())
        h.update(json.dumps(list(a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def flight_matches(flight: dict, advance_ratio: float, ct_sigma: float) -> bool:
    """Whether a map's ``flight`` dict is the condition (``mu``, ``C_T/sigma``) asked for."""
    try:
        mu = float(flight["advance_ratio"])
        ct = float(flight["thrust_coefficient_over_solidity"])
    except (KeyError, TypeError, ValueError):
        return False
    return bool(np.isclose(mu, advance_ratio, rtol=FLIGHT_RTOL, atol=1e-12)
                and np.isclose(ct, ct_sigma, rtol=FLIGHT_RTOL, atol=1e-12))


def map_magnitudes(kind: str, factors=MAGNITUDE_FACTORS) -> np.ndarray:
    """Magnitudes (kind's unit) at which ``kind`` is solved: ``factors`` x default; one
    beyond the kind's range is pulled back to the middle of [default, range end] (a crack
    losing 99 % of its stiffness is far outside the near-linear range of the others);
    sorted, unique, no zero."""
    from rotor_sim.faults import FAULT_KINDS
    k = FAULT_KINDS[kind]
    lo, hi = k.magnitude_range
    d = k.default_magnitude
    m = [f * d if lo <= f * d <= hi else 0.5 * (d + (hi if f * d > hi else lo)) for f in factors]
    m = np.unique(np.round(m, 12))
    return m[m > 0.0]


def rotate_blade_sets(blades, steps: int, n_blades: int = 4) -> tuple:
    """The blade set of a fault moved ``steps`` blades on: ``(1, 3)`` by 1 -> ``(2, 4)``."""
    return tuple(sorted(((b - 1 + steps) % n_blades) + 1 for b in blades))


def rotate_phasors(Z, steps: int, layout: ChannelLayout = DEFAULT_LAYOUT) -> np.ndarray:
    """Phasors ``(..., C, H)`` of a rotor state advanced by ``steps`` blade spacings.

    The blade columns of blade ``m`` take those of blade ``m - steps``; the hub columns are
    multiplied by ``e^{+i n steps 2 pi / Nb}``.
    """
    Z = np.asarray(Z)
    nb = layout.n_blades
    out = np.empty_like(Z)
    blade = layout.blade
    for m in range(1, nb + 1):
        src = ((m - 1 - steps) % nb) + 1
        out[..., blade == m, :] = Z[..., blade == src, :]
    hub = blade == 0
    n = np.arange(Z.shape[-1])
    out[..., hub, :] = Z[..., hub, :] * np.exp(1j * n * steps * 2 * np.pi / nb)
    return out


@dataclass
class MapEntry:
    """One fault kind in the map: ``signatures (M, C, H)`` at ``magnitudes (M,)``."""

    kind: str
    blades: tuple
    magnitudes: np.ndarray
    signatures: np.ndarray
    unit: str
    solve_time_s: float = 0.0


@dataclass
class Candidate:
    """A fault hypothesis: a kind on a blade set, with its signature path over magnitude.

    ``magnitudes (M+1,)`` include 0 (no fault, zero signature); ``signatures (M+1, C, H)``.
    """

    kind: str
    blades: tuple
    magnitudes: np.ndarray
    signatures: np.ndarray
    unit: str
    magnitude_range: tuple


@dataclass
class FeatureMap:
    """Signatures of every fault kind at one flight condition (see the module docstring)."""

    flight: dict
    baseline: np.ndarray                # (C, H) undamaged model phasors, own azimuth
    entries: dict                       # kind -> MapEntry
    key: str = ""
    n_blades: int = 4
    channels: tuple = DEFAULT_LAYOUT.names
    build_time_s: float = 0.0
    failed: dict = field(default_factory=dict)   # kind -> reason

    @property
    def n_harmonics(self) -> int:
        return self.baseline.shape[1] - 1

    @property
    def layout(self) -> ChannelLayout:
        return ChannelLayout(self.n_blades)

    def signature(self, kind: str, blades=None, magnitude=None) -> np.ndarray:
        """Signature ``(C, H)`` of ``kind`` on ``blades`` at one of the map's magnitudes
        (default: the kind's default magnitude), rotated from the reference solve."""
        from rotor_sim.faults import FAULT_KINDS
        e = self.entries[kind]
        mag = FAULT_KINDS[kind].default_magnitude if magnitude is None else magnitude
        i = int(np.argmin(np.abs(e.magnitudes - mag)))
        if not np.isclose(e.magnitudes[i], mag):
            raise KeyError(f"{kind}: magnitude {mag} not in the map ({e.magnitudes})")
        blades = e.blades if blades is None else tuple(sorted(blades))
        for s in range(self.n_blades):
            if rotate_blade_sets(e.blades, s, self.n_blades) == blades:
                return rotate_phasors(e.signatures[i], s, self.layout)
        raise KeyError(f"{kind} cannot sit on blades {blades} (reference {e.blades})")

    def candidates(self) -> list:
        """Every (kind, blade set) hypothesis with its signature path, ``Candidate`` list."""
        from rotor_sim.faults import FAULT_KINDS
        out = []
        for kind, e in self.entries.items():
            k = FAULT_KINDS[kind]
            mags = np.concatenate((e.magnitudes, [0.0]))
            order = np.argsort(mags)
            sigs = np.concatenate((e.signatures, np.zeros((1,) + e.signatures.shape[1:],
                                                          complex)))[order]
            seen = set()
            for s in range(self.n_blades):
                blades = rotate_blade_sets(e.blades, s, self.n_blades)
                if blades in seen:
                    continue
                seen.add(blades)
                out.append(Candidate(kind, blades, mags[order],
                                     rotate_phasors(sigs, s, self.layout), e.unit,
                                     tuple(k.magnitude_range)))
        return out

    # -- file ---------------------------------------------------------------------------
    def _arrays(self) -> dict:
        arrays = {"baseline": self.baseline}
        for e in self.entries.values():
            arrays[f"{e.kind}.magnitudes"] = e.magnitudes
            arrays[f"{e.kind}.signatures"] = e.signatures
        return arrays

    def save(self, path) -> Path:
        """Write a compressed ``.npz`` (arrays plus a JSON ``meta`` string with the content
        checksum); written to a temporary name and renamed, so a reader never sees half."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        meta = {"version": MAP_VERSION, "key": self.key, "flight": self.flight,
                "n_blades": self.n_blades, "channels": list(self.channels),
                "build_time_s": self.build_time_s, "failed": self.failed,
                "entries": [{"kind": e.kind, "blades": list(e.blades), "unit": e.unit,
                             "solve_time_s": e.solve_time_s} for e in self.entries.values()]}
        arrays = self._arrays()
        meta["checksum"] = content_checksum(arrays, meta)
        tmp = p.with_name(p.name + f".{os.getpid()}.tmp.npz")
        np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **arrays)
        tmp.replace(p)
        return p

    @classmethod
    def load(cls, path, key: str | None = None, flight: tuple | None = None) -> FeatureMap:
        """Read and validate a map file (see the module docstring).

        Parameters
        ----------
        path : path-like
            The ``.npz`` written by :meth:`save`.
        key : str, optional
            The :func:`cache_key` the map must have been built for.
        flight : (float, float), optional
            ``(advance_ratio, thrust_coefficient_over_solidity)`` it must be built for.

        Raises
        ------
        FeatureMapError
            With the reason, for anything that makes the file unusable.
        """
        try:
            with np.load(path, allow_pickle=False) as f:
                meta = json.loads(str(f["meta"]))
                arrays = {k: f[k] for k in f.files if k != "meta"}
        except FeatureMapError:
            raise
        except Exception as exc:                      # noqa: BLE001 - zip, zlib, OS, JSON
            raise FeatureMapError(f"{path}: unreadable feature map ({exc!r})") from None
        if not isinstance(meta, dict) or meta.get("version") != MAP_VERSION:
            got = meta.get("version") if isinstance(meta, dict) else None
            raise FeatureMapError(f"{path}: feature map version {got}, expected {MAP_VERSION}")
        try:
            fm = cls._from_content(meta, arrays)
        except (KeyError, TypeError, ValueError) as exc:
            raise FeatureMapError(f"{path}: malformed feature map ({exc!r})") from None
        if meta.get("checksum") != content_checksum(arrays, meta):
            raise FeatureMapError(f"{path}: content checksum mismatch (corrupt or edited)")
        problem = fm.validate()
        if problem:
            raise FeatureMapError(f"{path}: {problem}")
        if key is not None and fm.key != key:
            raise FeatureMapError(f"{path}: built for cache key {fm.key[:16]}..., expected "
                                  f"{key[:16]}... (other code, configuration or condition)")
        if flight is not None and not flight_matches(fm.flight, *flight):
            raise FeatureMapError(f"{path}: built for flight condition {fm.flight}, expected "
                                  f"advance_ratio {flight[0]:g}, C_T/sigma {flight[1]:g}")
        return fm

    @classmethod
    def _from_content(cls, meta: dict, arrays: dict) -> FeatureMap:
        entries = {}
        for e in meta["entries"]:
            k = e["kind"]
            entries[k] = MapEntry(k, tuple(int(b) for b in e["blades"]),
                                  arrays[f"{k}.magnitudes"], arrays[f"{k}.signatures"],
                                  str(e["unit"]), float(e["solve_time_s"]))
        return cls(dict(meta["flight"]), arrays["baseline"], entries, str(meta["key"]),
                   int(meta["n_blades"]), tuple(meta["channels"]),
                   float(meta["build_time_s"]), dict(meta["failed"]))

    def validate(self) -> str:
        """'' when the content is consistent: the layout's channels, ``(C, H)`` baseline,
        ``(M,)`` positive magnitudes and ``(M, C, H)`` signatures, all finite; else why not."""
        from rotor_sim.faults import FAULT_KINDS
        layout = ChannelLayout(self.n_blades)
        if tuple(self.channels) != layout.names:
            return "channel list differs from the HUMS layout"
        b = np.asarray(self.baseline)
        if b.ndim != 2 or b.shape[0] != layout.n_channels or b.shape[1] < 2:
            return f"baseline shape {b.shape}, expected ({layout.n_channels}, H)"
        if not np.isfinite(b).all():
            return "non-finite baseline values"
        if not self.entries:
            return "no fault entries"
        for kind, e in self.entries.items():
            if kind not in FAULT_KINDS:
                return f"unknown fault kind {kind!r}"
            m, sig = np.asarray(e.magnitudes), np.asarray(e.signatures)
            if m.ndim != 1 or m.size == 0 or not np.isfinite(m).all() or (m <= 0).any():
                return f"{kind}: magnitudes {m.shape} not a positive finite vector"
            if sig.shape != (m.size,) + b.shape:
                return f"{kind}: signatures shape {sig.shape}, expected {(m.size,) + b.shape}"
            if not np.isfinite(sig).all():
                return f"{kind}: non-finite signature values"
        return ""


# -- building ---------------------------------------------------------------------------
def _flight(advance_ratio: float, ct_sigma: float):
    from rotor_sim.trim import FlightCondition
    f = FlightCondition(float(advance_ratio), float(ct_sigma))
    f.validate()
    return f


def build_feature_map(advance_ratio: float = 0.3, thrust_coefficient_over_solidity: float = 0.0726,
                      factors=MAGNITUDE_FACTORS, kinds=None, n_harmonics: int = 8,
                      progress=None, key: str = "") -> FeatureMap:
    """Solve the physics for every fault kind and magnitude (see the module docstring).

    ``progress(kind, magnitude, seconds)`` is called after each solve. A magnitude whose
    trim does not converge is left out; a kind with none left is listed in ``failed``.
    """
    from rotor_sim.api import solve_rotor, solve_with_faults
    from rotor_sim.faults import FAULT_KINDS, FaultSpec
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


def _physics_files():
    """Source files of the physics the map is computed with: ``rotor_sim.api`` and
    ``rotor_sim.faults`` and every ``rotor_sim`` module they import, transitively (found by
    parsing the imports, so nodes, tools and reports of the package do not count)."""
    import ast

    import rotor_sim
    root = Path(rotor_sim.__file__).parent
    todo, seen = ["api", "faults"], set()
    while todo:
        mod = todo.pop()
        f = root / (mod.replace(".", "/") + ".py")
        if mod in seen or not f.is_file():
            continue
        seen.add(mod)
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level == 1:
                    base = node.module or ""
                    todo += [base] if base else [a.name for a in node.names]
                elif node.module and node.module.startswith("rotor_sim."):
                    todo.append(node.module[len("rotor_sim."):])
            elif isinstance(node, ast.Import):
                todo += [a.name[len("rotor_sim."):] for a in node.names
                         if a.name.startswith("rotor_sim.")]
    return sorted(root / (m.replace(".", "/") + ".py") for m in seen)


def _code_files():
    """Files whose content defines the map: the physics sources, the rotor configuration,
    and this package's map/channel modules."""
    from rotor_sim.baseline import config_dir
    files = _physics_files()
    try:
        files += sorted(p for p in config_dir().iterdir()
                        if p.suffix in (".yaml", ".csv") and not p.name.startswith(("fault_", "params_")))
    except FileNotFoundError:
        pass
    here = Path(__file__).parent
    return files + [here / "feature_map.py", here / "channels.py"]


def cache_key(advance_ratio: float = 0.3, thrust_coefficient_over_solidity: float = 0.0726,
              factors=MAGNITUDE_FACTORS, n_harmonics: int = 8) -> str:
    """Hex digest identifying a map: flight condition, magnitudes, code and configuration."""
    h = hashlib.sha256()
    h.update(json.dumps({"v": MAP_VERSION, "mu": round(float(advance_ratio), 6),
                         "ct": round(float(thrust_coefficient_over_solidity), 6),
                         "f": [float(f) for f in factors], "n": n_harmonics}).encode())
    for f in _code_files():
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def default_cache_dir() -> Path:
    """``$SH60_ROTOR_CACHE`` or ``$XDG_CACHE_HOME/sh60_rotor`` (default ``~/.cache/sh60_rotor``)."""
    if os.environ.get("SH60_ROTOR_CACHE"):
        return Path(os.environ["SH60_ROTOR_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sh60_rotor"


def cache_path(advance_ratio: float, thrust_coefficient_over_solidity: float, cache_dir=None,
               factors=MAGNITUDE_FACTORS, n_harmonics: int = 8) -> Path:
    key = cache_key(advance_ratio, thrust_coefficient_over_solidity, factors, n_harmonics)
    d = Path(cache_dir) if cache_dir else default_cache_dir()
    return d / (f"feature_map_mu{advance_ratio:.4f}_ct{thrust_coefficient_over_solidity:.5f}"
                f"_{key[:16]}.npz")


def load_or_build(advance_ratio: float = 0.3, thrust_coefficient_over_solidity: float = 0.0726,
                  cache_dir=None, factors=MAGNITUDE_FACTORS, n_harmonics: int = 8,
                  progress=None) -> FeatureMap:
    """The cached map for this condition and code version, built (and cached) if absent."""
    p = cache_path(advance_ratio, thrust_coefficient_over_solidity, cache_dir, factors, n_harmonics)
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
    immediately). Otherwise ``mode='process'`` (default) runs
    ``python -m rotor_hums.feature_map`` in a child interpreter (the ~20-40 s of solves do
    not compete with the caller for the GIL, and :meth:`cancel` can stop it), ``'thread'``
    a daemon thread. Poll :meth:`done`, then take :meth:`result` (raises ``RuntimeError``
    with the reason if the build failed).
    """

    def __init__(self, advance_ratio: float = 0.3,
                 thrust_coefficient_over_solidity: float = 0.0726, cache_dir=None,
                 mode: str = "process"):
        if mode not in ("process", "thread"):
            raise ValueError(f"mode must be 'process' or 'thread', not {mode!r}")
        self.args = (float(advance_ratio), float(thrust_coefficient_over_solidity))
        self.cache_dir = Path(cache_dir) if cache_dir else default_cache_dir()
        self.path = cache_path(*self.args, self.cache_dir)
        self.mode = mode
        self._map: FeatureMap | None = None
        self._error: str | None = None
        self._proc = None
        self._thread = None
        self._log = None
        self.started = time.monotonic()
        self.key = cache_key(*self.args)
        self._map = load_cached(self.path, self.key, self.args)
        if self._map is not None:
            return
        if mode == "process":
            import subprocess
            import sys
            import tempfile
            self._log = tempfile.TemporaryFile()
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "rotor_hums.feature_map", "--advance-ratio",
                 repr(self.args[0]), "--thrust-coefficient-over-solidity", repr(self.args[1]),
                 "--cache-dir", str(self.cache_dir)],
                stdout=subprocess.DEVNULL, stderr=self._log)
        else:
            import threading

            def run():
                try:
                    self._map = load_or_build(*self.args, self.cache_dir)
                except Exception as exc:          # noqa: BLE001 - reported via result()
                    self._error = repr(exc)
            self._thread = threading.Thread(target=run, name="feature_map", daemon=True)
            self._thread.start()

    def done(self) -> bool:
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
                self._log.seek(0)
                tail = self._log.read().decode(errors="replace").strip().splitlines()[-3:]
                self._error = f"map build exited with {rc}: " + " | ".join(tail)
            return True
        return self._thread is not None and not self._thread.is_alive()

    def result(self) -> FeatureMap:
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


def main(argv=None) -> int:
    """``python -m rotor_hums.feature_map``: build (or find) the cached map, print its path."""
    import argparse
    ap = argparse.ArgumentParser(description="Build the HUMS fault feature map into the cache.")
    ap.add_argument("--advance-ratio", type=float, default=0.3)
    ap.add_argument("--thrust-coefficient-over-solidity", type=float, default=0.0726)
    ap.add_argument("--cache-dir", default=None)
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)

    def progress(kind, m, dt):
        if not a.quiet:
            print(f"  {kind:24s} {m:10.4g}  {dt:5.2f} s", flush=True)
    fm = load_or_build(a.advance_ratio, a.thrust_coefficient_over_solidity, a.cache_dir,
                       progress=progress)
    print(cache_path(a.advance_ratio, a.thrust_coefficient_over_solidity, a.cache_dir))
    if fm.failed:
        print("failed:", fm.failed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
