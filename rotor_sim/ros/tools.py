"""The ROS halves of the bag tools ``rotor_record`` and ``rotor_replay``.

The console tools in :mod:`rotor_sim.cli` parse and check their arguments (ROS-free, one-line
errors) and hand over here: rclpy is initialised without its own signal handlers (the
tool's :class:`~rotor_sim.ros.runtime.StopFlag` takes SIGINT/SIGTERM, any number of times),
and shutdown is bounded by the runtime's watchdog.
"""
from __future__ import annotations

import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ..bag_io import BagError
from ..error_report import report_error
from .recorder import BagRecorder
from .replayer import BagReplayer
from .runtime import SHUTDOWN_TIMEOUT_S, StopFlag, force_exit_after, ignore_stop_signals

#: after a stop, take what is already queued for at most this long (s)
DRAIN_S = 0.3
#: ... and stop taking when nothing arrived for this long (s)
DRAIN_QUIET_S = 0.05




def strip_ros_args(prog: str, argv: list) -> list:
    """``argv`` without its ROS arguments (``--ros-args ... [--]``)."""
    if "--ros-args" not in argv:
        return list(argv)
    return remove_ros_args([prog, *argv])[1:]


def drain(recorder, executor, *, max_s: float = DRAIN_S, quiet_s: float = DRAIN_QUIET_S):
    """Take the messages already queued: spin until nothing arrived for ``quiet_s`` or
    ``max_s`` passed (bounded, so a stop takes effect even while the sim streams)."""
    t_end = time.monotonic() + max_s
    last = -1
    quiet_since = time.monotonic()
    while time.monotonic() < t_end:
        executor.spin_once(timeout_sec=0.01)
        n = sum(recorder.received.values()) + sum(recorder.ignored.values())
        if n != last:
            last, quiet_since = n, time.monotonic()
        elif time.monotonic() - quiet_since >= quiet_s:
            break


def record(recorder, executor, stop, *, duration: float | None = None, log=None) -> None:
    """Spin ``executor`` until ``stop`` (anything with ``is_set()``), ``duration`` (wall s)
    or the recorder's bag duration; then :func:`drain`."""
    t_end = None if duration is None else time.monotonic() + duration
    next_log = time.monotonic() + 5.0
    while not stop.is_set() and not recorder.done:
        executor.spin_once(timeout_sec=0.05)
        now = time.monotonic()
        if t_end is not None and now >= t_end:
            break
        if log and now >= next_log:
            next_log = now + 5.0
            # a running count: the summary at the end gives the total (drained included)
            log(f"{sum(recorder.written.values())} messages written so far")
    drain(recorder, executor)


def run_recorder(prog: str, args, argv: list, topics: dict, stop: StopFlag) -> int:
    """The recording half of ``rotor_record`` (arguments checked by the CLI): record until
    ``stop``, close the bag within the shutdown bound, print the summary. Exit status."""
    status = 0
    ctx = rclpy.Context()
    rec = None
    t_stop = None
    try:
        rclpy.init(context=ctx, args=[prog, *argv],
                   signal_handler_options=SignalHandlerOptions.NO)
        executor = SingleThreadedExecutor(context=ctx)
        rec = BagRecorder(args.output, topics, context=ctx, storage=args.storage,
                          compression=args.compression, discovery_s=args.discovery_wait,
                          stop_after_bag_s=args.bag_duration, executor=executor,
                          flush_s=args.flush_period, stop_event=stop)
        if not args.quiet:
            print(f"{prog}: recording {', '.join(topics)} to {args.output} "
                  "(Ctrl-C to stop)", file=sys.stderr, flush=True)
        record(rec, executor, stop, duration=args.duration,
               log=None if args.quiet else (lambda s: print(f"{prog}: {s}", file=sys.stderr,
                                                           flush=True)))
    except Exception as e:  # noqa: BLE001 - one line, no traceback
        status = report_error(prog, e)
    finally:
        # bounded shutdown: a second signal only sets the flag again
        watchdog = force_exit_after(SHUTDOWN_TIMEOUT_S, prog)
        t_stop = time.monotonic()
        if rec is not None:
            try:
                rec.close()
            except BagError as e:
                print(f"{prog}: error: {e}", file=sys.stderr)
                status = 1
            print("\n".join(rec.summary_lines()), flush=True)
            if rec.error:
                print(f"{prog}: error: writing failed: {rec.error}", file=sys.stderr)
                status = status or 1
            elif rec.received != rec.written:
                print(f"{prog}: error: received and written counts differ", file=sys.stderr)
                status = status or 1
            try:
                rec.node.destroy_node()
            except Exception:  # noqa: BLE001
                pass
        rclpy.try_shutdown(context=ctx)
        watchdog.cancel()
        if stop.is_set() and not args.quiet:
            print(f"{prog}: stopped by signal; bag closed in "
                  f"{time.monotonic() - t_stop:.3f} s", file=sys.stderr, flush=True)
        ignore_stop_signals()
    return status


def run_replayer(prog: str, args, argv: list, info, topics, stop: StopFlag) -> int:
    """The replaying half of ``rotor_replay`` (arguments and bag checked by the CLI)."""
    ctx = rclpy.Context()
    status = 0
    rep = None
    try:
        rclpy.init(context=ctx, args=[prog, *argv],
                   signal_handler_options=SignalHandlerOptions.NO)
        rep = BagReplayer(args.bag, context=ctx, rate=args.rate, loop=args.loop, topics=topics,
                          clock=args.clock, clock_hz=args.clock_hz)
        for t, why in rep.skipped.items():
            print(f"{prog}: skipping {t}: {why}", file=sys.stderr)
        if args.wait_for_subscribers > 0:
            rep.wait_for_subscribers(args.wait_for_subscribers, stop_event=stop)
        if args.delay > 0:
            stop.wait(args.delay)
        if not args.quiet:
            print(f"{prog}: replaying {info.path} ({info.message_count} messages, "
                  f"{info.duration_s:.3f} s) at rate "
                  f"{'max' if args.rate == 0 else f'{args.rate:g}'}"
                  f"{', looped' if args.loop else ''}", file=sys.stderr, flush=True)
        stats = rep.run(stop_event=stop)
        if not stop.is_set():
            rep.wait_acked(2.0)
        print(f"{prog}: {stats.line()}" + (" (interrupted)" if stats.interrupted else ""),
              flush=True)
    except Exception as e:  # noqa: BLE001 - one line, no traceback
        status = report_error(prog, e)
    finally:
        watchdog = force_exit_after(SHUTDOWN_TIMEOUT_S, prog)   # bounded shutdown
        if rep is not None:
            try:
                rep.destroy()
            except Exception:  # noqa: BLE001
                pass
        rclpy.try_shutdown(context=ctx)
        watchdog.cancel()
        ignore_stop_signals()
    return status
