"""``rotor_replay``: publish a bag's messages on their topics with the original timing.

::

    rotor_replay bags/torsion_crack                 # original timing, once
    rotor_replay bags/torsion_crack --rate 10       # 10x faster
    rotor_replay bags/healthy --loop                # until Ctrl-C
    rotor_replay bags/healthy --rate 0              # as fast as possible

Messages are published byte for byte as stored (raw CDR), with each topic's stored
offered QoS (reliable keep-last 10 when none is stored). ``/clock`` follows the bag time so
``use_sim_time:=true`` nodes (e.g. ``hums_node``) follow the bag: the bag's own recorded
``/clock`` is replayed when it has one (``--clock auto``), otherwise ``/clock`` is
synthesised from the bag time at ``--clock-hz``. The package's record types
(``sh60_rotor/msg/*``) have no rclpy type support and are skipped. At the end the achieved
rate is printed against the requested one. A bad bag (missing, truncated, corrupt, not
closed -- rebuild it with ``rotor_record --reindex`` --, no rotor topics, a rotor topic of
the wrong message type, unknown type) is a one-line error and exit status 2. SIGINT,
SIGTERM (and a second one) stop the replay: exit status 0.
On a ROS 2 install the same bags play with ``ros2 bag play <bag> [--rate R] [--loop]``
(add ``--clock`` only for bags without a recorded ``/clock``).
"""
from __future__ import annotations

import argparse
import sys

from .. import bag_io
from ..bag_io import BagError

PROG = "rotor_replay"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", help="bag directory (or its .mcap / .db3 file)")
    ap.add_argument("--rate", "-r", type=float, default=1.0,
                    help="playback rate (default 1 = original timing; 0 = as fast as possible)")
    ap.add_argument("--loop", "-l", action="store_true", help="replay until Ctrl-C")
    ap.add_argument("--topics", default="", help="comma-separated subset of the bag's topics")
    ap.add_argument("--clock", choices=("auto", "generate", "off"), default="auto",
                    help="/clock: auto = the bag's own if recorded, else synthesised (default)")
    ap.add_argument("--clock-hz", type=float, default=100.0,
                    help="rate of a synthesised /clock in bag time (default 100 Hz)")
    ap.add_argument("--delay", type=float, default=0.5,
                    help="seconds to wait after creating the publishers (discovery; default 0.5)")
    ap.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                    help="wait up to S seconds for a subscriber on every topic first")
    ap.add_argument("--quiet", "-q", action="store_true")
    return ap


def _split_ros_args(argv: list) -> list:
    """The tool's own arguments (``--ros-args ... [--]`` removed, as rclpy does)."""
    from ..ros.tools import strip_ros_args
    return strip_ros_args(PROG, argv)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(_split_ros_args(argv))
    from ..ros.runtime import StopFlag
    stop = StopFlag().install()              # SIGINT/SIGTERM (any number) only set it
    try:
        if not (args.rate >= 0 and args.rate < float("inf")):
            raise BagError(f"--rate must be a finite number >= 0, got {args.rate}")
        # check before ROS: missing/corrupt/unreindexed bag, no rotor topics, wrong types
        info = bag_io.bag_info(args.bag, require_rotor_topics=True)
        topics = [t.strip() for t in args.topics.split(",") if t.strip()] or None
        from ..ros.tools import run_replayer
    except BagError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    return run_replayer(PROG, args, argv, info, topics, stop)


if __name__ == "__main__":
    raise SystemExit(main())
