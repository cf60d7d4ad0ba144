"""``rotor_record``: record the sim topics, ``/diagnostics`` and ``/clock`` to a rosbag2 bag.

::

    rotor_record -o run1                      # until Ctrl-C / SIGTERM
    rotor_record -o run1 --duration 30        # 30 s of wall-clock time
    rotor_record -o run1 --bag-duration 10    # 10 s of bag time (stamps; sim time too)
    rotor_record -o run1 --storage sqlite3 --topics /rotor/hub_wrench,/diagnostics

Subscriptions are raw (messages are written byte for byte as received, no
deserialisation) with a QoS matching the publishers found at start-up (reliable, as the
sim's, when none is visible yet); each topic's offered QoS is stored in the bag. Bag time
is each message's ``header.stamp`` (``/clock``: its value). On Ctrl-C, SIGTERM or the
duration the recorder drains what already arrived, closes the bag cleanly (MCAP index and
summary, metadata.yaml) and prints, per topic, the messages received and written (equal).
Exit status: 0 ok, 1 a write failed, 2 bad arguments / output (one-line error).
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

from .. import bag_io
from ..bag_io import BagError
from .errors import report_error

PROG = "rotor_record"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", required=True, help="bag directory to create (must not exist)")
    ap.add_argument("--topics", default="",
                    help="comma-separated topics (default: " + ", ".join(bag_io.RECORD_TOPICS) + ")")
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


def record(recorder, executor, stop: threading.Event, *, duration: float | None = None,
           drain_s: float = 0.3, log=None) -> None:
    """Spin ``executor`` until ``stop``, ``duration`` (wall s) or the recorder's bag
    duration; then drain the messages still arriving (up to ``drain_s`` of quiet)."""
    t_end = None if duration is None else time.monotonic() + duration
    next_log = time.monotonic() + 5.0
    while not stop.is_set() and not recorder.done:
        executor.spin_once(timeout_sec=0.05)
        now = time.monotonic()
        if t_end is not None and now >= t_end:
            break
        if log and now >= next_log:
            next_log = now + 5.0
            log(f"{sum(recorder.written.values())} messages written")
    # drain: whatever is queued already
    last = -1
    quiet_since = time.monotonic()
    hard_end = time.monotonic() + 5.0
    while time.monotonic() < hard_end:
        executor.spin_once(timeout_sec=0.02)
        n = sum(recorder.received.values())
        if n != last:
            last = n
            quiet_since = time.monotonic()
        elif time.monotonic() - quiet_since >= drain_s:
            break


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    args = build_parser().parse_args(argv)
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    try:
        topics = _topics(args.topics)
        for name, v in (("--duration", args.duration), ("--bag-duration", args.bag_duration)):
            if v is not None and not v > 0:
                raise BagError(f"{name} must be > 0 s, got {v}")
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from ..ros.bag_node import BagRecorder
    except BagError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    ctx = rclpy.Context()
    rec = None
    status = 0
    try:
        rclpy.init(context=ctx, args=["rotor_record", *ros_args],
                   signal_handler_options=SignalHandlerOptions.NO)
        executor = SingleThreadedExecutor(context=ctx)
        rec = BagRecorder(args.output, topics, context=ctx, storage=args.storage,
                          compression=args.compression, discovery_s=args.discovery_wait,
                          stop_after_bag_s=args.bag_duration, executor=executor)
        if not args.quiet:
            print(f"{PROG}: recording {', '.join(topics)} to {args.output} "
                  "(Ctrl-C to stop)", file=sys.stderr, flush=True)
        record(rec, executor, stop, duration=args.duration,
               log=None if args.quiet else (lambda s: print(f"{PROG}: {s}", file=sys.stderr,
                                                           flush=True)))
    except Exception as e:  # noqa: BLE001 - one line, no traceback
        status = report_error(PROG, e)
    finally:
        if rec is not None:
            try:
                rec.close()
            except BagError as e:
                print(f"{PROG}: error: {e}", file=sys.stderr)
                status = 1
            print("\n".join(rec.summary_lines()), flush=True)
            if rec.error:
                print(f"{PROG}: error: writing failed: {rec.error}", file=sys.stderr)
                status = status or 1
            elif rec.received != rec.written:
                print(f"{PROG}: error: received and written counts differ", file=sys.stderr)
                status = status or 1
            try:
                rec.node.destroy_node()
            except Exception:  # noqa: BLE001
                pass
        rclpy.try_shutdown(context=ctx)
        for s, h in old.items():
            signal.signal(s, h)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
