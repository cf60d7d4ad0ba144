"""``rotor_evaluate``: score the HUMS against recorded bags (offline or live).

::

    rotor_evaluate                              # the reference dataset (bags/), offline
    rotor_evaluate bags/torsion_crack bags/healthy
    rotor_evaluate --live --rate 4              # replay into a running hums_node
    rotor_evaluate --features-csv features.csv --features-bag features

One line per bag (truth, final verdict, confidence, time to detection, and the outcome:
``right``, ``right (ambiguous: kinds)`` when the verdict names an ambiguity group holding
the true kind, or ``wrong``; the rule is :mod:`rotor_hums.evaluate`'s), then a confusion
matrix over (fault kind, blades) labels and a summary line (right, of them ambiguous,
wrong; time to detection; throughput). Bags with ``/rotor/flight_condition`` feed it to the
HUMS too. Exit status: 0 when
every verdict is right, 1 when one is wrong (or an internal error), 2 on bad input
(missing path, truncated or corrupt bag, a bag whose recording did not end cleanly --
rebuild it with ``rotor_record --reindex BAG`` --, no rotor topics, a rotor topic recorded
with the wrong message type, unknown type, no ground truth) with a one-line error on
stderr.

Feature records: ``--features-csv PATH`` writes the per-revolution harmonic features
(one row per revolution x channel x harmonic: magnitude, phase, Δ against the baseline,
Table 2 classes, bag and truth label); ``--features-bag PATH`` writes HarmonicFeatures
(``/hums/features``) and HumsVerdict (``/hums/verdict``) records: PATH is the bag when one
bag is evaluated, else a new directory with one record bag per evaluated bag. In live mode
the records are the node's own ``feature_log``.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

from rotor_sim.bag_io import BagError
from rotor_sim.blas import limit_blas_threads
from rotor_sim.error_report import run_tool

PROG = "rotor_evaluate"


def build_parser() -> argparse.ArgumentParser:
    from ..hums_config import HumsConfig
    d = HumsConfig()
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Exit status: 0 all verdicts right, 1 a verdict wrong, "
                                        "2 bad input.")
    ap.add_argument("bags", nargs="*", metavar="BAG",
                    help="bags or dataset directories (default: the reference dataset, "
                         "bags/ of the source tree or share/sh60_rotor/bags)")
    ap.add_argument("--live", action="store_true",
                    help="replay each bag into an in-process hums_node (use_sim_time) and "
                         "score its /diagnostics")
    ap.add_argument("--rate", type=float, default=4.0,
                    help="live: replay rate, x real time (default 4)")
    ap.add_argument("--publish-rate", type=float, default=10.0,
                    help="live: the node's /diagnostics rate, Hz of bag time (default 10)")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="live: ROS domain (default private: $SH60_EVALUATE_ROS_DOMAIN or "
                         "one reserved through domain_coordinator)")
    ap.add_argument("--average-revs", type=int, default=d.average_revs,
                    help=f"revolutions averaged per verdict (default {d.average_revs})")
    ap.add_argument("--learn-revs", type=int, default=d.learn_revs,
                    help=f"revolutions learned into the baseline (default {d.learn_revs})")
    ap.add_argument("--feature-map", default=None, metavar="NPZ",
                    help="one fault feature map file (default: the feature atlas over the "
                         "flight envelope, as hums_node uses it: cached, built on first use)")
    ap.add_argument("--features-csv", default=None, metavar="PATH",
                    help="write the per-revolution harmonic features as CSV")
    ap.add_argument("--features-bag", default=None, metavar="PATH",
                    help="write HarmonicFeatures + HumsVerdict records to a bag (a directory "
                         "of bags when several bags are evaluated)")
    ap.add_argument("--json", default=None, metavar="PATH",
                    help="write the results (per bag, verdict history, confusion) as JSON")
    ap.add_argument("--history", action="store_true",
                    help="print each bag's verdict history (one entry per change)")
    ap.add_argument("-q", "--quiet", action="store_true", help="only the summary lines")
    return ap


def _check_new(path: Path, what: str):
    if path.exists():
        raise BagError(f"{what} {path} exists already; choose a new output path")
    if not path.parent.is_dir():
        raise BagError(f"{what} {path}: directory {path.parent} does not exist")


def _history_lines(r) -> list:
    from ..records import label_text
    out, prev = [], None
    for s in r.steps:
        key = (s.state, s.label)
        if key == prev:
            continue
        prev = key
        out.append(f"    t={(s.t_ns - r.start_ns) * 1e-9:7.3f} s rev {s.revolution:3d}  "
                   f"{s.state:<10} {label_text(s.label)}")
    return out


def run(args) -> int:
    limit_blas_threads(1)     # small matrix-vector products: threads only contend
    from .. import evaluate as ev_mod
    from ..hums_config import HumsConfig
    from ..records import CsvExport, FeatureLog

    if args.average_revs < 1 or args.learn_revs < 2:
        raise BagError("--average-revs must be >= 1 and --learn-revs >= 2")
    if args.live and not (args.rate > 0 and args.rate < float("inf")):
        raise BagError(f"--rate must be a finite number > 0 for live mode, got {args.rate}")
    if args.live and not (0.01 <= args.publish_rate <= 100.0):
        raise BagError(f"--publish-rate must be within [0.01, 100] Hz, got {args.publish_rate}")
    paths = ev_mod.expand_inputs(args.bags)
    from rotor_sim import bag_io
    for p in paths:                                   # bad input first, before any work
        bag_io.bag_info(p, require_rotor_topics=True)
    names = [ev_mod.bag_name(p) for p in paths]
    dup = sorted({n for n in names if names.count(n) > 1})
    fbag = Path(args.features_bag) if args.features_bag else None
    if fbag is not None:
        _check_new(fbag, "--features-bag")
        if len(paths) > 1 and dup:
            raise BagError(f"--features-bag: several bags are named {', '.join(dup)}")
    csv_path = Path(args.features_csv) if args.features_csv else None
    if csv_path is not None and not csv_path.parent.is_dir():
        raise BagError(f"--features-csv {csv_path}: directory {csv_path.parent} does not exist")
    if args.json and not Path(args.json).parent.is_dir():
        raise BagError(f"--json {args.json}: directory {Path(args.json).parent} does not exist")

    def bag_out(name) -> Path:
        assert fbag is not None                      # only called with --features-bag
        return fbag if len(paths) == 1 else fbag / name

    config = HumsConfig(average_revs=args.average_revs, learn_revs=args.learn_revs)
    say = (lambda s: None) if args.quiet else print

    def err(s):
        print(f"{PROG}: {s}", file=sys.stderr)
    fm = ev_mod.load_feature_map(args.feature_map, progress=err)
    width = max([len(n) for n in names] + [22]) + 1

    def on_result(r):
        say(ev_mod.result_line(r, width))
        for n in r.notes:
            say(f"    note: {n}")
        if r.replay:
            rp = r.replay
            rx = ", ".join(f"{t.rsplit('/', 1)[-1]} {rp['received'].get(t, 0)}/{n}"
                           for t, n in rp["sent"].items() if t in rp["received"])
            say(f"    replay {rp['achieved_rate']:.2f}x (requested {rp['requested_rate']:g}x); "
                f"HUMS received {rx}; {rp['statuses']} fault-isolation statuses")
        if args.history:
            for line in _history_lines(r):
                say(line)

    csv_out = CsvExport(csv_path) if csv_path is not None else None
    tmp = None
    try:
        if fbag is not None and len(paths) > 1:
            fbag.mkdir()
        if args.live:
            # the node gets the map object scored offline: the atlas unless a file is named
            map_file = args.feature_map or fm
            logs = {}
            if fbag is not None or csv_out is not None:
                tmp = Path(tempfile.mkdtemp(prefix="rotor_evaluate_"))

                def log_for(name):
                    logs[name] = bag_out(name) if fbag is not None else tmp / name
                    return str(logs[name])
                feature_log_for = log_for
            else:
                feature_log_for = None
            say(f"live: replay at {args.rate:g}x into hums_node (use_sim_time, "
                f"average_revs {config.average_revs}, learn_revs {config.learn_revs})")
            from ..ros.live_evaluate import evaluate_live
            ev = evaluate_live(paths, map_file, config, rate=args.rate,
                               domain_id=args.domain_id, publish_rate=args.publish_rate,
                               feature_log_for=feature_log_for, on_result=on_result)
            if csv_out is not None:
                for p, name in zip(paths, names):
                    truth = bag_io.ground_truth(p)
                    t0 = bag_io.bag_info(p).start_ns
                    for m in bag_io.read_bag(logs[name], [bag_io.FEATURES_TOPIC],
                                             require_rotor_topics=False):
                        csv_out.add(m.msg, name, truth, t0)
        else:
            writers = {}
            starts = {n: bag_io.bag_info(p).start_ns for p, n in zip(paths, names)} \
                if csv_out is not None else {}

            def writer(name):
                if name not in writers:
                    writers[name] = FeatureLog(bag_out(name), custom_data={
                        "recorded_by": PROG, "source_bag": name,
                        "average_revs": str(config.average_revs),
                        "learn_revs": str(config.learn_revs)})
                return writers[name]

            def features(name, msg, truth):
                if fbag is not None:
                    writer(name).write_features([msg])
                if csv_out is not None:
                    csv_out.add(msg, name, truth, starts[name])

            def verdicts(name, msg, truth):
                writer(name).write_verdict(msg)
            say(f"offline: average_revs {config.average_revs}, learn_revs {config.learn_revs}")
            try:
                ev = ev_mod.evaluate_offline(
                    paths, fm, config, on_result=on_result,
                    features=features if (fbag is not None or csv_out is not None) else None,
                    verdicts=verdicts if fbag is not None else None)
            finally:
                for w in writers.values():
                    w.close()
    finally:
        if csv_out is not None:
            csv_out.close()
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    if not args.quiet:
        for line in ev_mod.confusion_lines(ev):
            print(line)
    print(ev_mod.summary_line(ev))
    if csv_out is not None:
        say(f"wrote {csv_out.rows} feature rows to {csv_path}")
    if fbag is not None:
        say(f"wrote feature records to {fbag}")
    if args.json:
        Path(args.json).write_text(json.dumps(ev.to_dict(), indent=1) + "\n")
    wrong = [r.name for r in ev.results if not r.ok]
    if wrong:
        print(f"{PROG}: WRONG verdict for {', '.join(wrong)}", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    return run_tool(PROG, build_parser, run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
