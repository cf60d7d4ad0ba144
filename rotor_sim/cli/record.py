"""``rotor_record``: record the sim topics, ``/diagnostics`` and ``/clock`` to a rosbag2 bag.

::

    rotor_record -o run1                      # until Ctrl-C / SIGTERM
    rotor_record -o run1 --duration 30        # 30 s of wall-clock time
    rotor_record -o run1 --bag-duration 10    # 10 s of bag time (stamps; sim time too)
    rotor_record -o run1 --storage sqlite3 --topics /rotor/hub_wrench,/diagnostics
    rotor_record --reindex run1               # rebuild a bag whose recorder was killed

Subscriptions are raw (messages are written byte for byte as received, no
deserialisation) with a QoS matching the publishers found at start-up (reliable, as the
sim's, when none is visible yet); each topic's offered QoS is stored in the bag. Bag time
is each message's ``header.stamp`` (``/clock``: its value).

Surviving a kill: every second (``--flush-period``) the open MCAP chunk is written to the
file (sqlite3: committed). A recorder killed hard (SIGKILL, power cut, OOM) leaves a bag
without ``metadata.yaml`` and without MCAP summary; ``rotor_record --reindex BAG`` (as
``ros2 bag reindex``) rebuilds it from every complete record, so at most the last second
is lost. Readers (``rotor_evaluate``, ``rotor_replay``) refuse such a bag with a one-line
hint to reindex it.

Stopping: on Ctrl-C, SIGTERM (a second signal too) or the duration the recorder takes the
messages already queued (at most 0.3 s), closes the bag cleanly (MCAP index and summary,
metadata.yaml) and prints, per topic, the messages received and written (equal).
Exit status: 0 ok (also on a signal), 1 a write failed, 2 bad arguments / output
(one-line error).
"""
from __future__ import annotations

import argparse
import sys

from .. import bag_io
from ..bag_io import BagError

PROG = "rotor_record"
def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=None,
                    help="bag directory to create (must not exist)")
    ap.add_argument("--reindex", default=None, metavar="BAG",
                    help="rebuild metadata.yaml and the MCAP index of BAG (a recording that "
                         "did not end cleanly) and exit")
    ap.add_argument("--topics", default="",
                    help="comma-separated topics (default: "
                         + ", ".join(bag_io.RECORD_TOPICS) + ")")
    ap.add_argument("--duration", type=float, default=None,
                    help="stop after this many seconds of wall-clock time")
    ap.add_argument("--bag-duration", type=float, default=None,
                    help="stop after this many seconds of bag time (message stamps, i.e. "
                         "simulated time when the sim runs in simulated time)")
    ap.add_argument("--storage", choices=bag_io.STORAGES, default="mcap")
    ap.add_argument("--compression", choices=bag_io.COMPRESSIONS, default=None,
                    help="default zstd for mcap (chunk compression), none for sqlite3")
    ap.add_argument("--discovery-wait", type=float, default=1.0,
                    help="seconds to wait for the publishers before subscribing, to match "
                         "their QoS (default 1)")
    ap.add_argument("--flush-period", type=float, default=1.0, metavar="S",
                    help="write the recorded messages to the file every S seconds (default "
                         "1): what a hard kill can lose")
    ap.add_argument("--quiet", "-q", action="store_true", help="only the final summary")
    return ap


def _topics(arg: str) -> dict:
    if not arg:
        return dict(bag_io.RECORD_TOPICS)
    out = {}
    for t in (x.strip() for x in arg.split(",")):
        if not t:
            continue
        if t not in bag_io.RECORD_TOPICS:
            raise BagError(f"cannot record {t}: known topics are "
                           + ", ".join(bag_io.RECORD_TOPICS))
        out[t] = bag_io.RECORD_TOPICS[t]
    return out


def _split_ros_args(argv: list) -> list:
    """The tool's own arguments (``--ros-args ... [--]`` removed, as rclpy does)."""
    from ..ros.tools import strip_ros_args
    return strip_ros_args(PROG, argv)


def reindex_main(path: str) -> int:
    try:
        res = bag_io.reindex(path)
    except BagError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    print(res.line(), flush=True)
    for t, n in sorted(res.counts.items()):
        print(f"  {t:<26} {n:>9}")
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = build_parser()
    args = ap.parse_args(_split_ros_args(argv))
    if args.reindex is not None:
        if args.output is not None:
            ap.error("--reindex and -o/--output exclude each other")
        return reindex_main(args.reindex)
    if args.output is None:
        ap.error("the following arguments are required: -o/--output (or --reindex BAG)")
    from ..ros.runtime import StopFlag
    stop = StopFlag().install()              # before anything slow: a signal only sets it
    try:
        topics = _topics(args.topics)
        for name, v in (("--duration", args.duration), ("--bag-duration", args.bag_duration)):
            if v is not None and not v > 0:
                raise BagError(f"{name} must be > 0 s, got {v}")
        if not args.flush_period > 0:
            raise BagError(f"--flush-period must be > 0 s, got {args.flush_period}")
        from pathlib import Path
        if Path(args.output).exists():
            raise BagError(f"{args.output} exists already; choose a new output path")
        from ..ros.tools import run_recorder
    except BagError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    return run_recorder(PROG, args, argv, topics, stop)


if __name__ == "__main__":
    raise SystemExit(main())
