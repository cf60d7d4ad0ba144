"""``hums_feature_map`` (``python -m rotor_hums.cli.feature_map``): build the HUMS fault
feature map into the cache, or find it there, and print its path.

The map's content and its cache are described in :mod:`rotor_hums.feature_map_build`; a
node's :class:`~rotor_hums.feature_map_build.BackgroundBuild` runs this in a child process.
"""
from __future__ import annotations

import argparse

from rotor_sim.blas import limit_blas_threads
from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA

from ..feature_map_build import cache_path, load_or_build, usable_cpus


def main(argv=None) -> int:
    """Build (or find) the cached map; print one line per solve, then the map's path.

    Exit status 0 (also when some magnitudes failed: they are printed after the path).
    """
    ap = argparse.ArgumentParser(description="Build the HUMS fault feature map into the cache.")
    ap.add_argument("--advance-ratio", type=float, default=DEFAULT_ADVANCE_RATIO)
    ap.add_argument("--thrust-coefficient-over-solidity", type=float, default=DEFAULT_CT_SIGMA)
    ap.add_argument("--cache-dir", default=None,
                    help="cache directory (default $SH60_ROTOR_CACHE or ~/.cache/sh60_rotor)")
    ap.add_argument("--workers", type=int, default=None,
                    help=f"processes solving the cases (default: the usable CPUs, here "
                         f"{usable_cpus()}; 1: serially in this process)")
    ap.add_argument("--quiet", action="store_true", help="no line per solve")
    a = ap.parse_args(argv)
    limit_blas_threads(1)

    def progress(kind, m, dt):
        if not a.quiet:
            print(f"  {kind:24s} {m:10.4g}  {dt:5.2f} s", flush=True)
    fm = load_or_build(a.advance_ratio, a.thrust_coefficient_over_solidity, a.cache_dir,
                       progress=progress, workers=a.workers)
    print(cache_path(a.advance_ratio, a.thrust_coefficient_over_solidity, a.cache_dir))
    if fm.failed:
        print("failed:", fm.failed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
