"""Dataset capture into bags (the ROS half of ``rotor_make_dataset``).

One bag per scenario (healthy, the twelve fault kinds, the flight-condition ramp and two
faults at once; :mod:`rotor_sim.dataset`),
generated deterministically (fixed seeds, fixed start stamp, canonical CDR bytes): the real
RotorSimNode streams each scenario in simulated time into serialising sinks
(:func:`rotor_sim.ros.capture.capture_scenario`), and the records are written here. rclpy
is needed (the node is real; nothing is sent over DDS): it runs on a private domain with
parameter services and rosout off.
"""
from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import rclpy

from .. import bag_io, dataset
from ..bag_io import BagError
from ..flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA
from .capture import ParameterChange, capture_scenario
from .runtime import limit_blas_threads, private_domain_id

PROG = "rotor_make_dataset"


def generate_bag(s: dataset.Scenario, path: Path, *, context, healthy_revs: int,
                 fault_revs: int, storage: str = "mcap", compression: str | None = None,
                 cfg: Path | None = None):
    """Generate one scenario's bag at ``path`` (must not exist). Returns (CaptureResult
    without records, BagInfo, GroundTruth)."""
    params = dataset.node_parameters(s, cfg)
    changes, total = s.timeline(healthy_revs, fault_revs)
    res = capture_scenario(params, [ParameterChange(r, p) for r, p in changes], total,
                           context=context, start_ns=dataset.EPOCH_NS,
                           node_name="rotor_sim_node", start_parameter_services=False,
                           enable_rosout=False)
    onset = next((r for r, p in changes if "faults" in p), None)
    custom = {"generator": PROG, "scenario": s.name, "fault": s.fault_label,
              "blades": ",".join(str(b) for b in s.blades), "seed": str(s.seed),
              "healthy_revolutions": str(total if onset is None else onset),
              "fault_revolutions": str(0 if onset is None else total - onset),
              "changes": str(len(changes))}
    offered = bag_io.sim_offered_qos()
    with bag_io.BagWriter(path, storage=storage, compression=compression,
                          custom_data=custom) as w:
        for topic in bag_io.RECORD_TOPICS:       # fixed connection order
            q = offered.get(topic)
            w.add_topic(topic, bag_io.RECORD_TOPICS[topic], q)
        for t, topic, data in res.records:
            w.write(topic, data, t)
    info = bag_io.bag_info(path, require_rotor_topics=True)
    truth = bag_io.ground_truth(path)
    res.records = []
    return res, info, truth


def generate_dataset(out_dir, names=None, *, healthy_revs: int = dataset.HEALTHY_REVS,
                     fault_revs: int = dataset.FAULT_REVS, seed_base: int = dataset.SEED_BASE,
                     storage: str = "mcap", compression: str | None = None,
                     force: bool = False, domain_id: int | None = None, log=print,
                     write_manifest: bool = True) -> dict:
    """Generate the bags of ``names`` (default all scenarios) into ``out_dir``; returns
    the manifest document. Existing bags are replaced only with ``force``.

    With a subset, the manifest of a dataset already in ``out_dir`` keeps the entries of
    its other bags (those still there, in scenario order), provided it was made with the
    same settings; otherwise :class:`BagError` says to regenerate it whole."""
    limit_blas_threads(1)                  # deterministic, and faster on a small machine
    out_dir = Path(out_dir)
    all_sc = dataset.scenarios(seed_base=seed_base)
    if names:
        known = {s.name: s for s in all_sc}
        bad = [n for n in names if n not in known]
        if bad:
            raise BagError(f"unknown scenario(s) {', '.join(bad)}; valid: "
                           + ", ".join(known))
        chosen = [known[n] for n in names]
    else:
        chosen = all_sc
    if healthy_revs < 1 or fault_revs < 1:
        raise BagError("--healthy-revs and --fault-revs must be >= 1")
    out_dir.mkdir(parents=True, exist_ok=True)
    # the settings every bag of a dataset shares, known before any is made
    fixed = {"sensors": dataset.sensor_parameters(), "healthy_revolutions": healthy_revs,
             "fault_revolutions": fault_revs, "seed_base": seed_base,
             "epoch_ns": dataset.EPOCH_NS, "storage": storage,
             "compression": compression or ("zstd" if storage == "mcap" else "none")}
    old = _old_manifest(out_dir, fixed) if names and write_manifest else None
    for s in chosen:
        p = out_dir / s.name
        if p.exists():
            if not force:
                raise BagError(f"{p} exists; pass --force to regenerate")
            if not (p / "metadata.yaml").is_file():
                raise BagError(f"{p} exists and is not a bag; not removing it")
    ctx = rclpy.Context()
    dom = domain_id if domain_id is not None else private_domain_id()
    rclpy.init(context=ctx, args=[], domain_id=dom)
    entries = []
    settings = None
    try:
        for s in chosen:
            p = out_dir / s.name
            if p.exists():
                shutil.rmtree(p)
            t0 = time.perf_counter()
            res, info, truth = generate_bag(s, p, context=ctx, healthy_revs=healthy_revs,
                                            fault_revs=fault_revs, storage=storage,
                                            compression=compression)
            entries.append(dataset.manifest_entry(s, p, info, truth, healthy_revs, fault_revs,
                                                  res.samples_per_rev))
            if settings is None:
                settings = {
                    "advance_ratio": DEFAULT_ADVANCE_RATIO,
                    "thrust_coefficient_over_solidity": DEFAULT_CT_SIGMA,
                    "samples_per_rev": res.samples_per_rev,
                    "sample_rate_hz": res.sample_rate_hz,
                    "rotor_speed_rad_s": res.rotor_speed_rad_s,
                    **fixed,
                }
            log(f"{s.name:<24} {info.message_count:>6} messages {info.duration_s:7.3f} s "
                f"{info.size_bytes / 1e3:7.0f} kB  truth {s.fault_label} "
                f"{list(s.blades)} from rev {truth.onset_revolution}, "
                f"{len(truth.segments)} configuration(s)  ({time.perf_counter() - t0:.1f} s)")
    finally:
        rclpy.try_shutdown(context=ctx)
    if old is not None:
        entries = _merged_entries(out_dir, entries, old, all_sc)
    doc = {"settings": settings, "bags": entries}
    if write_manifest:
        jpath, rpath = dataset.write_manifest(out_dir, entries, settings)
        log(f"wrote {jpath} and {rpath}: {len(entries)} bags, "
            f"{sum(e['size_bytes'] for e in entries) / 1e6:.2f} MB")
    return doc


def _old_manifest(out_dir: Path, known: dict):
    """The manifest in ``out_dir`` (None: there is none), refused (:class:`BagError`) when
    it is not one or was made with settings other than ``known``'s."""
    path = out_dir / "manifest.json"
    if not path.is_file():
        return None
    try:
        old = json.loads(path.read_text())
        entries, settings = list(old["bags"]), dict(old["settings"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise BagError(f"{path}: not a dataset manifest ({exc!r}); regenerate the whole "
                       "dataset (no --scenarios) or write to another directory") from None
    differ = sorted(k for k, v in known.items() if settings.get(k) != v)
    if old.get("format") != dataset.DATASET_FORMAT or differ:
        raise BagError(f"{path}: the dataset there was made with other settings "
                       f"({', '.join(differ) or 'format'}); regenerate it whole (no "
                       "--scenarios) or write to another directory")
    return entries


def _merged_entries(out_dir: Path, new: list, old: list, all_sc) -> list:
    """``new`` entries with the ``old`` ones of the other scenarios whose bags are still in
    ``out_dir``, in scenario order (see :func:`generate_dataset`)."""
    made = {e["scenario"] for e in new}
    kept = [e for e in old if e.get("scenario") not in made
            and (out_dir / str(e.get("bag"))).is_dir()]
    order = {s.name: i for i, s in enumerate(all_sc)}
    return sorted(kept + new, key=lambda e: order.get(e.get("scenario"), len(order)))
