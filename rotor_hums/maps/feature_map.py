"""The fault feature map: what each fault does to every harmonic of every channel.

A :class:`FeatureMap` holds, for one flight condition, the undamaged model phasors and,
per *entry*, signatures: the change of the own-azimuth phasors of all channels against the
undamaged solution, ``(C, H)`` complex, at a few magnitudes of the fault on its default
blade(s). An entry is a fault kind, and for the *located* kinds (those with a
``default_location`` in :data:`rotor_sim.faults.FAULT_KINDS`: the cracks and the local
stiffness defect) a kind at one location ``x/R``; entries are keyed by their id
(:func:`entry_id`: ``"friction_lag_hinge"``, ``"torsion_crack@0.80"``). They are computed by
:mod:`rotor_hums.maps.build` and cached on disk by :mod:`rotor_hums.maps.cache`; this
module is the map itself and its file format. The signatures of the other blades come from
the rotor's symmetry (:mod:`rotor_hums.maps.rotation`);
:class:`~rotor_hums.maps.atlas.FeatureAtlas` interpolates maps over the flight envelope.

**A map file is never trusted unchecked.** :meth:`FeatureMap.load` raises
:class:`FeatureMapError` (a ``ValueError``) unless the file reads, its format version is
:data:`MAP_VERSION`, a SHA-256 checksum over every array (name, dtype, shape, bytes) and
the metadata matches the one stored at save time, the channel list is the layout's, the
baseline is ``(C, H)`` and every entry's magnitudes ``(M,)`` and signatures ``(M, C, H)``
with finite values, every entry's location is there exactly for the located kinds and
within :data:`rotor_sim.faults.LOCATION_RANGE`, and (when given) the cache key and the
flight condition are the ones asked for. The cache
(:func:`rotor_hums.maps.cache.load_or_build`) rebuilds on any such error and says
why in the log; a node started with an explicit map path reports the reason instead of
using the map.

Shapes: ``M`` magnitudes of an entry, ``C`` channels, ``H`` harmonics (0..N per revolution).
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rotor_sim.faults import FAULT_KINDS, LOCATION_RANGE

from ..channels import DEFAULT_LAYOUT, ChannelLayout
from .rotation import rotate_blade_sets, rotate_phasors

#: bump when the map's content or layout changes (3: content checksum in the metadata;
#: 4: located entries, ``location`` per entry, arrays named by entry id; 5: the file packs
#: every entry's magnitudes and signatures into one array each, see :meth:`FeatureMap.save`)
MAP_VERSION = 5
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


def entry_id(kind: str, location: float | None = None) -> str:
    """The id of a map entry: ``kind``, or ``f"{kind}@{location:.2f}"`` for a located one."""
    return kind if location is None else f"{kind}@{float(location):.2f}"


@dataclass
class MapEntry:
    """One entry of the map: ``kind`` (at ``location`` x/R for the located kinds, else None)
    on its reference ``blades``, ``signatures (M, C, H)`` at ``magnitudes (M,)`` (the kind's
    unit)."""

    kind: str
    blades: tuple
    magnitudes: np.ndarray
    signatures: np.ndarray
    unit: str
    solve_time_s: float = 0.0
    location: float | None = None

    @property
    def id(self) -> str:
        """The entry id (:func:`entry_id`)."""
        return entry_id(self.kind, self.location)


@dataclass
class Candidate:
    """A fault hypothesis: a kind (at ``location`` x/R, located kinds; else None) on a blade
    set, with its signature path over magnitude.

    ``magnitudes (M+1,)`` include 0 (no fault, zero signature); ``signatures (M+1, C, H)``.
    """

    kind: str
    blades: tuple
    magnitudes: np.ndarray
    signatures: np.ndarray
    unit: str
    magnitude_range: tuple
    location: float | None = None


@dataclass
class FeatureMap:
    """Signatures of every fault entry at one flight condition (see the module docstring).

    ``flight`` is ``{"advance_ratio": mu, "thrust_coefficient_over_solidity": C_T/sigma}``;
    ``entries`` maps entry ids (:func:`entry_id`) to :class:`MapEntry`; ``failed`` maps
    what is missing (a case label ``"<entry id>=<magnitude>"`` or an entry id) to the reason;
    ``interpolation`` says how a map from :meth:`~rotor_hums.maps.atlas.FeatureAtlas.at`
    was made ('' for a map solved at its condition).
    """

    flight: dict
    baseline: np.ndarray                # (C, H) undamaged model phasors, own azimuth
    entries: dict                       # entry id -> MapEntry
    key: str = ""
    n_blades: int = 4
    channels: tuple = DEFAULT_LAYOUT.names
    build_time_s: float = 0.0
    failed: dict = field(default_factory=dict)   # case label or entry id -> reason
    interpolation: str = ""

    @property
    def n_harmonics(self) -> int:
        return self.baseline.shape[1] - 1

    @property
    def layout(self) -> ChannelLayout:
        return ChannelLayout(self.n_blades)

    @property
    def condition(self) -> tuple:
        """``(advance_ratio, thrust_coefficient_over_solidity)`` of the map (floats)."""
        return (float(self.flight["advance_ratio"]),
                float(self.flight["thrust_coefficient_over_solidity"]))

    def locations(self, kind: str) -> tuple:
        """The mapped locations x/R of ``kind``, ascending (``()`` for an unlocated kind)."""
        return tuple(sorted(float(e.location) for e in self.entries.values()
                            if e.kind == kind and e.location is not None))

    def entry(self, kind: str, location: float | None = None) -> MapEntry:
        """The entry of ``kind`` at ``location`` x/R (None: the kind's default location;
        ignored for the unlocated kinds). ``KeyError`` naming what the map holds."""
        if kind not in FAULT_KINDS:
            raise KeyError(f"unknown fault kind {kind!r}")
        default = FAULT_KINDS[kind].default_location
        loc = None if default is None else (default if location is None else float(location))
        e = self.entries.get(entry_id(kind, loc))
        if e is None or (loc is not None and not np.isclose(e.location, loc, atol=1e-9)):
            where = f" at x/R {loc:g} (mapped: {self.locations(kind)})" if loc is not None \
                else ""
            raise KeyError(f"{kind}{where} not in the map")
        return e

    def signature(self, kind: str, blades=None, magnitude=None,
                  location: float | None = None) -> np.ndarray:
        """Signature ``(C, H)`` of ``kind`` (at ``location`` x/R, default the kind's default
        location) on ``blades`` at one of the map's magnitudes (default: the kind's default
        magnitude), rotated from the reference solve."""
        e = self.entry(kind, location)
        mag = FAULT_KINDS[kind].default_magnitude if magnitude is None else magnitude
        i = int(np.argmin(np.abs(e.magnitudes - mag)))
        if not np.isclose(e.magnitudes[i], mag):
            raise KeyError(f"{e.id}: magnitude {mag} not in the map ({e.magnitudes})")
        blades = e.blades if blades is None else tuple(sorted(blades))
        for s in range(self.n_blades):
            if rotate_blade_sets(e.blades, s, self.n_blades) == blades:
                return rotate_phasors(e.signatures[i], s, self.layout)
        raise KeyError(f"{kind} cannot sit on blades {blades} (reference {e.blades})")

    def candidates(self) -> list:
        """Every (kind, location, blade set) hypothesis with its signature path,
        ``Candidate`` list (entries in map order, blade sets in rotation order)."""
        out = []
        for e in self.entries.values():
            k = FAULT_KINDS[e.kind]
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
                out.append(Candidate(e.kind, blades, mags[order],
                                     rotate_phasors(sigs, s, self.layout), e.unit,
                                     tuple(k.magnitude_range), e.location))
        return out

    # -- file ---------------------------------------------------------------------------
    def _arrays(self) -> dict:
        arrays = {"baseline": self.baseline}
        for eid, e in self.entries.items():
            arrays[f"{eid}.magnitudes"] = e.magnitudes
            arrays[f"{eid}.signatures"] = e.signatures
        return arrays

    def _meta(self) -> dict:
        return {"version": MAP_VERSION, "key": self.key, "flight": self.flight,
                "n_blades": self.n_blades, "channels": list(self.channels),
                "build_time_s": self.build_time_s, "failed": self.failed,
                "interpolation": self.interpolation,
                "entries": [{"id": eid, "kind": e.kind, "location": e.location,
                             "blades": list(e.blades), "unit": e.unit,
                             "solve_time_s": e.solve_time_s,
                             "magnitudes_shape": list(np.shape(e.magnitudes)),
                             "signatures_shape": list(np.shape(e.signatures))}
                            for eid, e in self.entries.items()]}

    def _file_arrays(self) -> dict:
        """The arrays of a map file: the baseline, and every entry's magnitudes and
        signatures raveled and concatenated in entry order into ``magnitudes`` and
        ``signatures`` (their shapes in the metadata): three members instead of two per
        entry, since reading an ``.npz`` costs a zip member and a parsed header per array."""
        es = list(self.entries.values())
        return {"baseline": np.asarray(self.baseline),
                "magnitudes": np.concatenate([np.ravel(e.magnitudes) for e in es]
                                             or [np.zeros(0)]),
                "signatures": np.concatenate([np.ravel(e.signatures) for e in es]
                                             or [np.zeros(0, complex)])}

    def save(self, path) -> Path:
        """Write a compressed ``.npz`` (:meth:`_file_arrays` plus a JSON ``meta`` string with
        the content checksum of :meth:`_arrays`); written to a temporary name and renamed,
        so a reader never sees half."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        meta = self._meta()
        meta["checksum"] = content_checksum(self._arrays(), meta)
        tmp = p.with_name(p.name + f".{os.getpid()}.tmp.npz")
        np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **self._file_arrays())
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
            The cache key (:func:`rotor_hums.maps.cache.cache_key`) the map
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
        if meta.get("checksum") != content_checksum(fm._arrays(), meta):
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
        """The map of a file's metadata and arrays (:meth:`_file_arrays`); ValueError,
        KeyError or TypeError where they do not fit together."""
        entries = {}
        packed = {k: np.asarray(arrays[k]).ravel() for k in ("magnitudes", "signatures")}
        at = {k: 0 for k in packed}
        for e in meta["entries"]:
            eid, loc = str(e["id"]), e["location"]
            if eid in entries:
                raise ValueError(f"entry {eid!r} twice")
            parts = {}
            for k in packed:
                shape = tuple(int(n) for n in e[f"{k}_shape"])
                n = int(np.prod(shape))
                if min(shape, default=0) < 0 or at[k] + n > packed[k].size:
                    raise ValueError(f"entry {eid!r}: {k} shape {shape} beyond the array")
                parts[k] = packed[k][at[k]:at[k] + n].reshape(shape)
                at[k] += n
            entries[eid] = MapEntry(str(e["kind"]), tuple(int(b) for b in e["blades"]),
                                    parts["magnitudes"], parts["signatures"],
                                    str(e["unit"]), float(e["solve_time_s"]),
                                    None if loc is None else float(loc))
        for k, arr in packed.items():
            if at[k] != arr.size:
                raise ValueError(f"{arr.size - at[k]} {k} values belong to no entry")
        return cls(dict(meta["flight"]), arrays["baseline"], entries, str(meta["key"]),
                   int(meta["n_blades"]), tuple(meta["channels"]),
                   float(meta["build_time_s"]), dict(meta["failed"]),
                   str(meta["interpolation"]))

    def validate(self) -> str:
        """'' when the content is consistent: the layout's channels, ``(C, H)`` baseline,
        entries keyed by their id, a location in :data:`~rotor_sim.faults.LOCATION_RANGE`
        on exactly the located kinds, ``(M,)`` positive magnitudes and ``(M, C, H)``
        signatures, all finite; else why not."""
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
        lo, hi = LOCATION_RANGE
        for eid, e in self.entries.items():
            kind = e.kind
            if kind not in FAULT_KINDS:
                return f"unknown fault kind {kind!r}"
            located = FAULT_KINDS[kind].default_location is not None
            if located != (e.location is not None):
                return (f"{eid}: {kind} is {'' if located else 'not '}a located kind, "
                        f"location {e.location}")
            if located and not (np.isfinite(e.location) and lo <= e.location <= hi):
                return f"{eid}: location x/R {e.location} outside [{lo}, {hi}]"
            if eid != e.id:
                return f"entry {eid!r} holds {e.id!r}"
            m, sig = np.asarray(e.magnitudes), np.asarray(e.signatures)
            if m.ndim != 1 or m.size == 0 or not np.isfinite(m).all() or (m <= 0).any():
                return f"{eid}: magnitudes {m.shape} not a positive finite vector"
            if sig.shape != (m.size,) + b.shape:
                return f"{eid}: signatures shape {sig.shape}, expected {(m.size,) + b.shape}"
            if not np.isfinite(sig).all():
                return f"{eid}: non-finite signature values"
        return ""

