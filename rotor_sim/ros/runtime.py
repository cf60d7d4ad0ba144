"""What every node and ROS tool of the package shares: start, spin, stop, exit status.

One function, :func:`run`, is the body of each console script's ``main(args=None)``:

* ``rclpy.init`` **without** rclpy's own signal handlers; SIGINT and SIGTERM set a stop
  flag instead. The executor is spun with ``spin_once(timeout_sec=SPIN_PERIOD_S)``, so the
  flag is seen within a tenth of a second, and a second signal during shutdown (what
  ``ros2 launch`` sends after the user's Ctrl-C) only sets the flag again: no
  ``KeyboardInterrupt`` traceback from inside ``destroy_node``.
* A supported executor: ``SingleThreadedExecutor`` (default) or ``MultiThreadedExecutor``.
  ``rclpy.experimental.EventsExecutor`` deadlocks in the ros-jazzy-rclpy 7.1.6 wheel (a
  node with one timer gets no ticks and ignores SIGINT; PLATFORM-NOTES), so it is never used.
* A bounded shutdown: the node's ``destroy_node`` runs on the main thread; a watchdog
  thread ends the process with :data:`EXIT_FORCED` if shutdown takes longer than
  ``shutdown_timeout_s`` (a stuck DDS call or thread must not leave a process that only
  SIGKILL stops).
* Background work a node starts (a long computation: influence coefficients, a solve) runs
  in :func:`abandonable` daemon threads, never in a ``concurrent.futures`` pool: the
  interpreter joins a pool's worker threads at exit, so a stopped node would wait for the
  computation; a daemon thread is abandoned when the process ends.
* Exit status: 0 on a signal or a normal end, 2 with a one-line reason on an invalid
  start-up configuration (``ValueError``, ``OSError``, rclpy's parameter exceptions),
  :data:`EXIT_FORCED` when the shutdown watchdog fired.

:func:`run` caps BLAS at one thread (:func:`rotor_sim.blas.limit_blas_threads`).
"""
from __future__ import annotations

import atexit
import concurrent.futures
import os
import signal
import sys
import threading
import time
from collections.abc import Callable

import domain_coordinator
import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterAlreadyDeclaredException,
    ParameterUninitializedException,
)
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import HIDDEN_NODE_PREFIX
from rclpy.signals import SignalHandlerOptions

from ..blas import limit_blas_threads

#: how long the executor waits for work before it looks at the stop flag (s)
SPIN_PERIOD_S = 0.1
#: default bound on destroy_node + rclpy shutdown (s): inside the product's requirement of an
#: exit within 2 s of SIGINT / SIGTERM (docs/ros_interface.md), with room for the exit itself
SHUTDOWN_TIMEOUT_S = 1.5
EXIT_OK = 0
EXIT_CONFIG = 2
#: exit status when the shutdown watchdog had to end the process
EXIT_FORCED = 3


def take_raw_messages(subscriptions, batches, limit: int) -> int:
    """Take the messages queued on raw (bytes) subscriptions into lists, without callbacks.

    ``subscriptions``: ``(subscription, message type)`` pairs created with ``raw=True``;
    ``batches``: one list per subscription, appended to in arrival order; at most ``limit``
    messages per subscription per call (a flood cannot hold the executor). Returns how many
    were taken. At many times real time a callback per message costs more than the budget:
    the HUMS and RTB nodes take their streams in batches on a timer instead.
    """
    n = 0
    for (sub, typ), lst in zip(subscriptions, batches):
        take = sub.handle.take_message
        with sub.handle:
            for _ in range(limit):
                m = take(typ, True)
                if m is None:
                    break
                lst.append(m[0])
                n += 1
    return n


def intake_node(node, topics, qos):
    """A companion node holding raw (bytes) subscriptions of ``node`` that no executor spins.

    The HUMS and RTB nodes take their streams in batches (:func:`take_raw_messages`) from
    subscriptions on this companion. Its name is ``_<node's final name>_intake``: derived
    from the name after any ``__node:=`` remap, so two renamed nodes never share one, and
    hidden (rcl's ``_`` prefix) so ``ros2 node list`` and ``ros2 param list`` skip a node
    that has no parameter services (nobody spins it; ``ros2 node list -a`` shows it). It
    takes no global arguments (a launch file's ``__node:=`` would otherwise rename it to
    the main node's name) but the main node's namespace, and each topic is resolved
    through the main node, so its remaps (``-r /rotor/hub_wrench:=...``) apply.

    Parameters
    ----------
    node : rclpy.node.Node
        The main node.
    topics : iterable of (message type, topic name)
        The subscriptions, in the order of the returned list.
    qos : rclpy.qos.QoSProfile
        Their QoS.

    Returns
    -------
    tuple
        ``(companion node, [(subscription, message type), ...])``.
    """
    intake = rclpy.create_node(f"{HIDDEN_NODE_PREFIX}{node.get_name()}_intake",
                               namespace=node.get_namespace(), context=node.context,
                               use_global_arguments=False, start_parameter_services=False,
                               enable_rosout=False)
    subs = [(intake.create_subscription(typ, node.resolve_topic_name(topic), _never_called,
                                        qos, raw=True), typ) for typ, topic in topics]
    return intake, subs


def _never_called(_msg) -> None:
    """Callback of the intake subscriptions (never spun: their messages are taken)."""


def abandonable(fn: Callable, *args, name: str) -> concurrent.futures.Future:
    """``fn(*args)`` in a new daemon thread; its result or exception in the returned future.

    What a node computes in the background goes here rather than to a
    ``concurrent.futures`` executor: the interpreter joins an executor's worker threads at
    exit (``concurrent.futures.thread``'s exit hook, whatever ``shutdown(wait=False)`` was
    asked), so a node stopped during a long computation would exit only when it ends. A
    daemon thread is abandoned at exit; the computation must therefore keep nothing that
    needs finishing (files are written atomically, as the caches are).

    Parameters
    ----------
    fn : callable
        The computation.
    *args
        Its arguments.
    name : str
        The thread's name (shown by debuggers and ``threading.enumerate``).

    Returns
    -------
    concurrent.futures.Future
        Done when ``fn`` returned (``result()``) or raised (``exception()``).
    """
    future: concurrent.futures.Future = concurrent.futures.Future()
    future.set_running_or_notify_cancel()

    def work():
        try:
            out = fn(*args)
        except BaseException as exc:            # noqa: BLE001 - handed to the future
            future.set_exception(exc)
        else:
            future.set_result(out)

    threading.Thread(target=work, name=name, daemon=True).start()
    return future


class GuardedLog:
    """A node's optional recording (a bag writer) whose failure never stops the node: the
    first error (disk full, ...) is logged once as ``"<name>: <error>; logging stopped"``
    and the writer closed; later calls do nothing.

    ``writer``: the recorder or None (no log); ``name``: the parameter that asked for it
    (``feature_log``, ``solution_log``); ``logger``: the node's logger.
    """

    def __init__(self, writer, name: str, logger):
        self.writer, self.name, self.logger = writer, name, logger

    @property
    def active(self) -> bool:
        """Whether the log is still being written."""
        return self.writer is not None

    def call(self, method: str, *args) -> None:
        """``writer.<method>(*args)``; on an error: log it, close the writer, stop."""
        if self.writer is None:
            return
        try:
            getattr(self.writer, method)(*args)
        except Exception as exc:                       # noqa: BLE001 - disk full, ...
            self.logger.error(f"{self.name}: {exc}; logging stopped")
            self.close()

    def close(self) -> None:
        """Close the writer (once); a failing close is logged, not raised."""
        writer, self.writer = self.writer, None
        if writer is not None:
            try:
                writer.close()
            except Exception as exc:                   # noqa: BLE001
                self.logger.error(f"{self.name}: {exc}")


class StopFlag:
    """Set by SIGINT / SIGTERM (any number of times); ``wait`` for it from any thread."""

    def __init__(self):
        self._event = threading.Event()
        self.signals: list[int] = []

    def set(self, signum: int | None = None, _frame=None):
        if signum is not None:
            self.signals.append(signum)
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        return self._event.wait(timeout)

    def install(self):
        """Route SIGINT and SIGTERM to this flag (main thread only), and ignore them once
        the interpreter exits (:func:`ignore_stop_signals`)."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self.set)
        atexit.register(ignore_stop_signals)
        return self


def ignore_stop_signals():
    """Ignore SIGINT and SIGTERM from here on (a process whose cleanup is done).

    At interpreter exit CPython puts the handlers it installed back to the default action
    (it leaves SIG_IGN alone): a second SIGINT landing then (``ros2 launch`` sends one after
    the user's Ctrl-C) would end a cleanly stopped process with -SIGINT instead of its exit
    status. :meth:`StopFlag.install` registers this to run at exit."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except (ValueError, OSError):       # not the main thread / interpreter going away
            pass


_PRIVATE_DOMAIN: list = []


def private_domain_id(env_var: str | None = None) -> int:
    """A ROS domain id for this process's private in-process graph (tools, benchmarks).

    ``$<env_var>`` when set; else one id in 1..100 reserved for the life of the process
    through ``domain_coordinator`` (the port lock ROS's own tests use), so two tools
    running at once never share a domain, and ids stay in the range the ROS docs advise
    on Linux (<= 101). One id per process (its graphs run one after the other).
    """
    if env_var and os.environ.get(env_var):
        return int(os.environ[env_var])
    if not _PRIVATE_DOMAIN:
        held = domain_coordinator.domain_id()
        _PRIVATE_DOMAIN.append((held.__enter__(), held))   # released at process exit
    return _PRIVATE_DOMAIN[0][0]


def make_executor(kind: str = "single", num_threads: int | None = None):
    """A supported rclpy executor: ``'single'`` or ``'multi'`` (never EventsExecutor)."""
    if kind == "multi":
        return MultiThreadedExecutor(num_threads=num_threads)
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"executor must be 'single' or 'multi', not {kind!r}")


def force_exit_after(seconds: float, who: str):
    """A daemon timer that ends the process with :data:`EXIT_FORCED` after ``seconds``
    (cancel it when shutdown finished in time)."""
    def fire():
        print(f"{who}: shutdown took longer than {seconds:g} s; exiting", file=sys.stderr,
              flush=True)
        os._exit(EXIT_FORCED)
    t = threading.Timer(seconds, fire)
    t.daemon = True
    t.start()
    return t


def config_errors() -> tuple:
    """Exceptions that mean "invalid start-up configuration" (exit 2)."""
    return (ValueError, OSError, InvalidParameterValueException,
            InvalidParameterTypeException, ParameterAlreadyDeclaredException,
            ParameterUninitializedException)


def run(make_node: Callable, who: str, args=None, *, executor: str = "single",
        num_threads: int | None = None, until: Callable[[], bool] | None = None,
        shutdown_timeout_s: float = SHUTDOWN_TIMEOUT_S, blas_threads: int | None = 1) -> int:
    """Init rclpy, build the node(s), spin until a signal (or ``until()``), shut down.

    Parameters
    ----------
    make_node : callable
        ``make_node(stop)`` -> a Node or a list of Nodes; ``stop`` is the :class:`StopFlag`
        (a tool that ends by itself sets it).
    who : str
        Name used in the one-line messages (the executable's name).
    args : list of str, optional
        Command line for ``rclpy.init`` (``None`` = ``sys.argv``).
    until : callable, optional
        Also stop when it returns true (polled every :data:`SPIN_PERIOD_S`).

    Returns
    -------
    int
        The process exit status (see the module docstring).
    """

    if blas_threads:
        limit_blas_threads(blas_threads)
    stop = StopFlag()
    if threading.current_thread() is threading.main_thread():
        stop.install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    context = rclpy.get_default_context()
    nodes: list = []
    status = EXIT_OK
    ex = None
    try:
        made = make_node(stop)
        nodes = list(made) if isinstance(made, (list, tuple)) else [made]
        ex = make_executor(executor, num_threads)
        for n in nodes:
            ex.add_node(n)
        while not stop.is_set() and context.ok():
            ex.spin_once(timeout_sec=SPIN_PERIOD_S)
            if until is not None and until():
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except config_errors() as e:
        if not stop.is_set():
            print(f"{who}: invalid configuration: {' '.join(str(e).split())}", file=sys.stderr)
            status = EXIT_CONFIG
    finally:
        watchdog = force_exit_after(shutdown_timeout_s, who)
        t0 = time.monotonic()
        for n in reversed(nodes):
            try:
                n.destroy_node()
            except Exception as e:          # noqa: BLE001 - report, keep shutting down
                print(f"{who}: error while stopping {n.get_name()}: {e!r}", file=sys.stderr)
        if ex is not None:
            ex.shutdown(timeout_sec=max(0.0, shutdown_timeout_s - (time.monotonic() - t0)))
        rclpy.try_shutdown(context=context)
        watchdog.cancel()
    return status
