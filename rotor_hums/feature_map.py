"""The fault feature map: what each fault does to every harmonic of every channel.

A :class:`FeatureMap` holds, for one flight condition, the undamaged model phasors and,
per fault kind, *signatures*: the change of the own-azimuth phasors of all channels
against the undamaged solution, ``(C, H)`` complex, at a few magnitudes of the fault on
its default blade(s). They are computed by :mod:`rotor_hums.feature_map_build` (which
also caches them on disk); this module is the map itself and its file format.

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

**A map file is never trusted unchecked.** :meth:`FeatureMap.load` raises
:class:`FeatureMapError` (a ``ValueError``) unless the file reads, its format version is
:data:`MAP_VERSION`, a SHA-256 checksum over every array (name, dtype, shape, bytes) and
the metadata matches the one stored at save time, the channel list is the layout's, the
baseline is ``(C, H)`` and every entry's magnitudes ``(M,)`` and signatures ``(M, C, H)``
with finite values, and (when given) the cache key and the flight condition are the ones
asked for. The cache (:func:`rotor_hums.feature_map_build.load_or_build`) rebuilds on any
such error and says why in the log; a node started with an explicit map path reports the
reason instead of using the map.

Shapes: ``M`` magnitudes of a kind, ``C`` channels, ``H`` harmonics (0..N per revolution).
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rotor_sim.faults import FAULT_KINDS

from .channels import DEFAULT_LAYOUT, ChannelLayout

#: bump when the map's content or layout changes (3: content checksum in the metadata)
MAP_VERSION = 3
#: relative tolerance of the flight-condition check of a loaded map
FLIGHT_RTOL = 1e-9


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
            The cache key (:func:`rotor_hums.feature_map_build.cache_key`) the map
            must have been built for.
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
