"""``rotor_make_dataset``: regenerate the reference bag dataset (``bags/``) from the sim.

One bag per scenario (healthy, the twelve fault kinds, ``healthy_flight_ramp`` and
``two_faults``; :mod:`rotor_sim.dataset`),
generated deterministically (fixed seeds, fixed start stamp, canonical CDR bytes) by
running RotorSimNode's own publishing loop in simulated time with capturing publishers
(:func:`rotor_sim.ros.capture.capture_scenario`), plus ``README.md`` and ``manifest.json``::

    rotor_make_dataset                         # -> ./bags (refuses to overwrite)
    rotor_make_dataset --output bags --force   # regenerate in place
    rotor_make_dataset --scenarios healthy,torsion_crack --output /tmp/bags

rclpy is needed (the node is real; nothing is sent over DDS): it runs on a private
domain (``--domain-id``) with parameter services and rosout off.
"""
from __future__ import annotations

import argparse

from .. import bag_io, dataset
from ..blas import limit_blas_threads
from ..error_report import report_error

PROG = "rotor_make_dataset"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--output", "-o", default="bags", help="dataset directory (default bags)")
    ap.add_argument("--force", action="store_true", help="replace existing bags")
    ap.add_argument("--scenarios", default="",
                    help="comma-separated subset (default all: healthy, every fault kind, "
                         + ", ".join(dataset.EXTENDED) + ")")
    ap.add_argument("--healthy-revs", type=int, default=dataset.HEALTHY_REVS,
                    help=f"healthy revolutions before the fault (default {dataset.HEALTHY_REVS})")
    ap.add_argument("--fault-revs", type=int, default=dataset.FAULT_REVS,
                    help=f"faulted revolutions (default {dataset.FAULT_REVS})")
    ap.add_argument("--seed-base", type=int, default=dataset.SEED_BASE,
                    help="seed of the healthy bag; scenario k of --list gets seed-base + k "
                         "(default 1)")
    ap.add_argument("--storage", choices=bag_io.STORAGES, default="mcap")
    ap.add_argument("--compression", choices=bag_io.COMPRESSIONS, default=None,
                    help="default zstd for mcap (chunk compression), none for sqlite3")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="private ROS domain for the in-process node (default: one reserved "
                         "through domain_coordinator)")
    ap.add_argument("--list", action="store_true", help="list the scenarios and exit")
    return ap


def main(argv=None) -> int:
    limit_blas_threads(1)
    args = build_parser().parse_args(argv)
    try:
        if args.list:
            for s in dataset.scenarios(seed_base=args.seed_base):
                changes, total = s.timeline(args.healthy_revs, args.fault_revs)
                faults = "; ".join(f"{f['kind']} blade {','.join(map(str, f['blades']))} "
                                   f"{f['magnitude']:g} {f['unit']}" for f in s.faults())
                print(f"{s.name:<24} seed {s.seed:<3} {total} revs, {len(changes)} "
                      f"change(s); faults: {faults or 'none'}")
            return 0
        names = [n.strip() for n in args.scenarios.split(",") if n.strip()]
        from ..ros.dataset_capture import generate_dataset
        generate_dataset(args.output, names or None, healthy_revs=args.healthy_revs,
                         fault_revs=args.fault_revs, seed_base=args.seed_base,
                         storage=args.storage, compression=args.compression,
                         force=args.force, domain_id=args.domain_id)
    except (KeyboardInterrupt, Exception) as e:  # noqa: BLE001 - one line, no traceback
        return report_error(PROG, e)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
