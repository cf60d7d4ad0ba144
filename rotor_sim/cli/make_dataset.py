"""``rotor_make_dataset``: regenerate the reference bag dataset (``bags/``) from the sim.

One bag per scenario (healthy + the twelve fault kinds, :mod:`rotor_sim.dataset`),
generated deterministically (fixed seeds, fixed start stamp, canonical CDR bytes) by
running RotorSimNode's own publishing loop in simulated time with capturing publishers
(:func:`rotor_sim.ros.bag_node.capture_scenario`), plus ``README.md`` and ``manifest.json``::

    rotor_make_dataset                         # -> ./bags (refuses to overwrite)
    rotor_make_dataset --output bags --force   # regenerate in place
    rotor_make_dataset --scenarios healthy,torsion_crack --output /tmp/bags

rclpy is needed (the node is real; nothing is sent over DDS): it runs on a private
domain (``--domain-id``) with parameter services and rosout off.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

from .. import bag_io, dataset
from ..bag_io import BagError
from .errors import report_error

PROG = "rotor_make_dataset"


def generate_bag(s: dataset.Scenario, path: Path, *, context, healthy_revs: int,
                 fault_revs: int, storage: str = "mcap", compression: str | None = None,
                 cfg: Path | None = None):
    """Generate one scenario's bag at ``path`` (must not exist). Returns (CaptureResult
    without records, BagInfo, GroundTruth)."""
    from ..ros.bag_node import capture_scenario

    params = dataset.node_parameters(s, cfg)
    h, f = (healthy_revs, fault_revs) if s.kind else (healthy_revs + fault_revs, 0)
    res = capture_scenario(params, h, f, s.kind, context=context, start_ns=dataset.EPOCH_NS,
                           node_name="rotor_sim_node", start_parameter_services=False,
                           enable_rosout=False)
    custom = {"generator": PROG, "scenario": s.name, "fault": s.kind or dataset.HEALTHY,
              "blades": ",".join(str(b) for b in s.blades), "seed": str(s.seed),
              "healthy_revolutions": str(healthy_revs if s.kind else healthy_revs + fault_revs),
              "fault_revolutions": str(fault_revs if s.kind else 0)}
    with bag_io.BagWriter(path, storage=storage, compression=compression,
                          custom_data=custom) as w:
        for topic in bag_io.RECORD_TOPICS:       # fixed connection order
            w.add_topic(topic, bag_io.RECORD_TOPICS[topic])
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
    the manifest document. Existing bags are replaced only with ``force``."""
    import rclpy

    from ..ros.rotor_sim_node import limit_blas_threads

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
    for s in chosen:
        p = out_dir / s.name
        if p.exists():
            if not force:
                raise BagError(f"{p} exists; pass --force to regenerate")
            if not (p / "metadata.yaml").is_file():
                raise BagError(f"{p} exists and is not a bag; not removing it")
    ctx = rclpy.Context()
    dom = domain_id if domain_id is not None else 100 + os.getpid() % 100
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
                flight = truth.segments[0]
                settings = {
                    "advance_ratio": flight.advance_ratio,
                    "thrust_coefficient_over_solidity": flight.thrust_coefficient_over_solidity,
                    "samples_per_rev": res.samples_per_rev,
                    "sample_rate_hz": res.sample_rate_hz,
                    "rotor_speed_rad_s": res.rotor_speed_rad_s,
                    "sensors": dataset.sensor_parameters(),
                    "healthy_revolutions": healthy_revs, "fault_revolutions": fault_revs,
                    "seed_base": seed_base, "epoch_ns": dataset.EPOCH_NS,
                    "storage": info.storage,
                    "compression": compression or ("zstd" if storage == "mcap" else "none"),
                }
            log(f"{s.name:<24} {info.message_count:>6} messages {info.duration_s:7.3f} s "
                f"{info.size_bytes / 1e3:7.0f} kB  truth {truth.label[0]} "
                f"{list(truth.label[1])} from rev {truth.onset_revolution}  "
                f"({time.perf_counter() - t0:.1f} s)")
    finally:
        rclpy.try_shutdown(context=ctx)
    doc = {"settings": settings, "bags": entries}
    if write_manifest:
        jpath, rpath = dataset.write_manifest(out_dir, entries, settings)
        log(f"wrote {jpath} and {rpath}: {len(entries)} bags, "
            f"{sum(e['size_bytes'] for e in entries) / 1e6:.2f} MB")
    return doc


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--output", "-o", default="bags", help="dataset directory (default bags)")
    ap.add_argument("--force", action="store_true", help="replace existing bags")
    ap.add_argument("--scenarios", default="",
                    help="comma-separated subset (default all: healthy and every fault kind)")
    ap.add_argument("--healthy-revs", type=int, default=dataset.HEALTHY_REVS,
                    help=f"healthy revolutions before the fault (default {dataset.HEALTHY_REVS})")
    ap.add_argument("--fault-revs", type=int, default=dataset.FAULT_REVS,
                    help=f"faulted revolutions (default {dataset.FAULT_REVS})")
    ap.add_argument("--seed-base", type=int, default=dataset.SEED_BASE,
                    help="seed of the healthy bag; fault k gets seed-base + k (default 1)")
    ap.add_argument("--storage", choices=bag_io.STORAGES, default="mcap")
    ap.add_argument("--compression", choices=bag_io.COMPRESSIONS, default=None,
                    help="default zstd for mcap (chunk compression), none for sqlite3")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="private ROS domain for the in-process node (default 100 + pid %% 100)")
    ap.add_argument("--list", action="store_true", help="list the scenarios and exit")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.list:
            for s in dataset.scenarios(seed_base=args.seed_base):
                print(f"{s.name:<24} fault {s.kind or 'healthy':<24} blades "
                      f"{','.join(map(str, s.blades)) or '-':<5} magnitude "
                      f"{'' if s.magnitude is None else f'{s.magnitude:g} {s.unit}'} seed {s.seed}")
            return 0
        names = [n.strip() for n in args.scenarios.split(",") if n.strip()]
        generate_dataset(args.output, names or None, healthy_revs=args.healthy_revs,
                         fault_revs=args.fault_revs, seed_base=args.seed_base,
                         storage=args.storage, compression=args.compression,
                         force=args.force, domain_id=args.domain_id)
    except (KeyboardInterrupt, Exception) as e:  # noqa: BLE001 - one line, no traceback
        return report_error(PROG, e)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
