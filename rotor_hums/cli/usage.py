"""``rotor_usage``: the usage of recorded flights (regimes, fatigue damage, exceedances).

::

    rotor_usage FLIGHT_BAG                       # per-flight report
    rotor_usage bags/*/ --json usage.json        # many flights: each, then the fleet
    rotor_usage FLIGHT_BAG --png plots/          # load history with the counted cycles
    rotor_usage FLIGHT_BAG --record usage_bag    # UsageReport records (/hums/usage)
    rotor_usage FLIGHT_BAG --start-ns T0         # from bag time T0 (ns) on

For each bag (``rotor_record`` output or the dataset): the mission flown (from the sim's
``mission`` status, when recorded), flight time and revolutions, time in each regime,
damage (Miner sum, life used at 1), damage per flight hour and exceedances per blade and
component, computed by the tracker ``hums_node`` runs (:mod:`rotor_hums.usage.bag_usage`);
with more than one bag, the fleet roll-up (flights summed). When the bag holds the live
``hums_node: usage`` status its last values are shown beside the bag's. The damage numbers
are relative (generic S-N curves scaled to a stated life: docs/usage.md).

Exit status: 0; 2 for bad input (a missing or unreadable bag: one line on stderr); 1 for
an internal error.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from rotor_sim.blas import limit_blas_threads
from rotor_sim.error_report import run_tool

PROG = "rotor_usage"
#: the components in the report's column order (the sim's load channels)
COMPONENT_TITLES = {"pitch_link": "pitch link (N)", "lag_damper": "lag damper (N)",
                    "flap_moment_15": "flap moment 15 % (N m)"}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Exit status: 0 done, 2 bad input, 1 internal error.")
    ap.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 bags of flights")
    ap.add_argument("--json", metavar="PATH", help="write the reports (and the fleet "
                    "roll-up) as JSON")
    ap.add_argument("--png", metavar="DIR", help="write <bag name>_usage.png per bag: load "
                    "history of the most damaged blade and the counted cycles")
    ap.add_argument("--start-ns", type=int, default=None, help="only messages at or after "
                    "this bag time (ns)")
    ap.add_argument("--stop-ns", type=int, default=None, help="only messages before this "
                    "bag time (ns)")
    ap.add_argument("--record", metavar="PATH", help="write a bag of UsageReport records "
                    "(/hums/usage): one per flight, then the fleet's")
    return ap


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def flight_text(f) -> str:
    """The per-flight report (a few lines)."""
    s = f.summary
    lines = [f"{f.source}: mission {f.mission or '(none recorded)'}, "
             f"{s['flight_time_s']:.1f} s ({s['flight_hours']:.4f} h), "
             f"{s['revolutions']} revolutions, last regime {s['regime']}"]
    spent = [f"{r} {t:.1f} s" for r, t in s["time_s"].items() if t > 0]
    lines.append("  time in regime: " + (", ".join(spent) or "none"))
    lines.append("  joint                     damage      per hour    exceedances")
    for name, j in s["joints"].items():
        lines.append(f"  {name:24s}  {j['damage']:.4e}  {j['damage_per_hour']:.4e}  "
                     f"{int(j['exceedances'])}")
    if f.live is not None:
        lines.append(f"  live usage status (last recorded): {f.live.get('flight_hours', 0):.4f}"
                     f" h, max damage {f.live.get('damage_max', 0):.4e}")
    return "\n".join(lines)


def fleet_text(fleet: dict) -> str:
    lines = [f"fleet: {fleet['flights']} flights, {fleet['flight_hours']:.4f} h, "
             f"max damage {fleet['damage_max']:.4e}, {fleet['exceedances_total']} exceedances"]
    for name, j in fleet["joints"].items():
        lines.append(f"  {name:24s}  {j['damage']:.4e}  {j['damage_per_hour']:.4e}  "
                     f"{j['exceedances']}")
    return "\n".join(lines)


def write_png(f, path: Path) -> None:
    """Load history (envelope) of the blade with the largest damage, its three components,
    and the histogram of their counted cycle ranges."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    joints = f.summary["joints"]
    blade = max(joints, key=lambda n: joints[n]["damage"]).split("/")[0]
    fig, axes = plt.subplots(len(COMPONENT_TITLES), 2, figsize=(11, 8),
                             gridspec_kw={"width_ratios": [3, 1]}, squeeze=False)
    for row, (ch, title) in enumerate(COMPONENT_TITLES.items()):
        name = f"{blade}/{ch}"
        ax, axh = axes[row]
        if name in f.envelope:
            t, lo, hi = f.envelope[name]
            ax.fill_between(t, lo, hi, step="post", alpha=0.6, lw=0)
        ax.set_ylabel(title)
        ax.set_title(f"{name}: damage {joints[name]['damage']:.3e}", fontsize=9)
        if name in f.ranges:
            edges, counts = f.ranges[name]
            axh.barh(0.5 * (edges[:-1] + edges[1:]), counts, height=edges[1] - edges[0])
            axh.set_xscale("symlog", linthresh=1.0)
            axh.set_ylabel("cycle range")
            axh.set_xlabel("cycles counted")
    axes[-1][0].set_xlabel("time from the first sample (s)")
    fig.suptitle(f"{Path(f.source).name}: {f.mission or 'flight'}, "
                 f"{f.summary['flight_hours']:.4f} h")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run(args) -> int:
    limit_blas_threads(1)     # small matrix-vector products: threads only contend
    from rotor_sim import bag_io
    from rotor_sim.bags.types import USAGE_REPORT, USAGE_TOPIC

    from ..usage.bag_usage import fleet_rollup, usage_of_bag, usage_record

    flights = []
    for b in args.bags:
        f = usage_of_bag(b, history=bool(args.png), start_ns=args.start_ns,
                         stop_ns=args.stop_ns)
        flights.append(f)
        print(flight_text(f))
        if args.png:
            out = Path(args.png) / f"{Path(f.source).name}_usage.png"
            write_png(f, out)
            print(f"  wrote {out}")
    fleet = fleet_rollup(flights)
    if len(flights) > 1:
        print(fleet_text(fleet))
    if args.json:
        doc = {"flights": [{"source": f.source, "mission": f.mission, "start_ns": f.start_ns,
                            "end_ns": f.end_ns, **f.summary, "live": f.live}
                           for f in flights], "fleet": fleet}
        Path(args.json).write_text(json.dumps(_plain(doc), indent=1, allow_nan=False))
    if args.record:
        with bag_io.BagWriter(args.record, custom_data={"recorded_by": PROG}) as w:
            w.add_topic(USAGE_TOPIC, USAGE_REPORT)
            for f in flights:
                w.write(USAGE_TOPIC, usage_record(f.summary, f.end_ns, f.source, f.mission),
                        f.end_ns)
            end = max(f.end_ns for f in flights)
            w.write(USAGE_TOPIC, usage_record(fleet, end, "fleet"), end)
    return 0


def main(argv=None) -> int:
    return run_tool(PROG, build_parser, run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
