"""A background view of a ROS graph for tools, demos and tests.

:class:`GraphClient` is a node of its own in its own rclpy ``Context`` (so it can live
beside other nodes of the same process, and on another domain), spun by a
``SingleThreadedExecutor`` in a daemon thread. It keeps what arrives on ``/diagnostics``
by task, and offers the parameter and ``std_srvs/Trigger`` calls the tools make, each
bounded by a timeout. Used by ``rotor_rtb demo``, the ingest benchmark and the node tests.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Iterable

from .. import wire

__all__ = ["GraphClient", "GraphTimeout", "status_level", "status_values"]

# /diagnostics is published reliable at 1 Hz per node; a deep reliable queue keeps every
# array while the client thread is starved on a loaded machine
DIAGNOSTICS_DEPTH = 200


class GraphTimeout(RuntimeError):
    """A service or parameter call had no answer within its timeout."""


def status_level(status) -> int:
    """``DiagnosticStatus.level`` as an int (a one-byte ``bytes`` in rclpy)."""
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


def status_values(status) -> dict:
    """The status' key/value pairs as a dict of strings."""
    return {kv.key: kv.value for kv in status.values}


class GraphClient:
    """A node spun in a background thread: ``/diagnostics`` by task, parameters, services.

    Parameters
    ----------
    name : str
        The client node's name.
    domain_id : int, optional
        ROS domain of the client's context (default: ``ROS_DOMAIN_ID`` / rclpy's default).
    history : int or None
        How many ``DiagnosticArray`` messages to keep with their arrival time for
        :meth:`statuses` (None: all; 0: only the latest status of each task,
        :meth:`status`).
    """

    def __init__(self, name: str = "graph_client", domain_id: int | None = None, *,
                 history: int | None = 0):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        self.domain_id = domain_id
        self.context = rclpy.Context()
        init_kw = {} if domain_id is None else {"domain_id": int(domain_id)}
        # the caller owns SIGINT/SIGTERM (a tool's own handler, pytest)
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO,
                   **init_kw)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self._latest: dict = {}                 # task -> (level, message, values, arrival)
        self._arrays: deque = deque(maxlen=history)
        self._array_count = 0
        qos = QoSProfile(depth=DIAGNOSTICS_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self.node.create_subscription(DiagnosticArray, wire.DIAGNOSTICS, self._on_diagnostics,
                                      qos)
        self._param_clients: dict = {}
        self._closed = False
        self._thread = threading.Thread(target=self._spin, daemon=True,
                                        name=f"{name} executor")
        self._thread.start()

    # -- the executor thread -----------------------------------------------------------
    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass
        except Exception:                       # noqa: BLE001 - a callback cut off by close()
            if not self._closed and self.context.ok():
                raise

    def close(self) -> None:
        """Stop the executor thread and destroy the node and its context (idempotent)."""
        import rclpy
        if self._closed:
            return
        self._closed = True
        self.executor.shutdown(timeout_sec=2)
        self._thread.join(timeout=5)
        for c in self._param_clients.values():
            try:
                c.destroy()
            except Exception:                   # noqa: BLE001 - best effort at teardown
                pass
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> GraphClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- /diagnostics ------------------------------------------------------------------
    def _on_diagnostics(self, msg) -> None:
        now = time.monotonic()
        with self._lock:
            self._array_count += 1
            if self._arrays.maxlen != 0:
                self._arrays.append((now, msg))
            for s in msg.status:
                self._latest[wire.task_of(s.name)] = (status_level(s), s.message,
                                                      status_values(s), now)

    @property
    def array_count(self) -> int:
        """``DiagnosticArray`` messages received so far."""
        with self._lock:
            return self._array_count

    def status(self, task: str):
        """The latest ``(level, message, values, t_arrival)`` of ``task``, or None."""
        with self._lock:
            return self._latest.get(task)

    def values(self, task: str) -> dict:
        """The latest key/values of ``task`` ({} before its first status)."""
        s = self.status(task)
        return dict(s[2]) if s else {}

    def statuses(self, task: str | None = None, since: float | None = None,
                 tasks: Iterable[str] | None = None) -> list:
        """``[(t_arrival, DiagnosticStatus)]`` in arrival order from the kept history,
        matched by task (all when neither ``task`` nor ``tasks``), from ``since``."""
        want = set(tasks or ()) | ({task} if task else set())
        with self._lock:
            arrays = list(self._arrays)
        return [(t, s) for t, arr in arrays if since is None or t >= since
                for s in arr.status if not want or wire.task_of(s.name) in want]

    def latest(self, task: str, since: float | None = None):
        """The latest ``DiagnosticStatus`` of ``task`` in the kept history, or None."""
        st = self.statuses(task, since)
        return st[-1][1] if st else None

    def describe(self, tasks: Iterable[str] | None = None, n: int = 6) -> str:
        """The last ``n`` statuses of ``tasks`` (all when None), for error messages."""
        st = self.statuses(tasks=tasks)[-n:]
        lines = [f"  [{t:.2f}] {s.name} level={status_level(s)} '{s.message}' "
                 f"{status_values(s)}" for t, s in st]
        return (f"last /diagnostics statuses ({self.array_count} arrays so far):\n"
                + ("\n".join(lines) if lines else "  (none)"))

    # -- parameters and services -------------------------------------------------------
    @staticmethod
    def _result(future, timeout: float, what: str):
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout):
            raise GraphTimeout(f"{what}: no response in {timeout:g} s")
        if future.exception() is not None:
            raise future.exception()
        return future.result()

    def _param_client(self, node_name: str):
        from rclpy.parameter_client import AsyncParameterClient
        c = self._param_clients.get(node_name)
        if c is None:
            c = self._param_clients[node_name] = AsyncParameterClient(self.node, node_name)
        return c

    def wait_for_parameter_services(self, node_name: str, timeout: float = 30.0) -> float:
        """Wait for ``node_name``'s parameter services; the seconds it took."""
        t0 = time.monotonic()
        if not self._param_client(node_name).wait_for_services(timeout_sec=timeout):
            raise GraphTimeout(f"parameter services of {node_name} not available "
                               f"within {timeout:g} s")
        return time.monotonic() - t0

    def set_parameters(self, node_name: str, values: dict, timeout: float = 30.0) -> list:
        """``SetParameters`` on ``node_name`` (e.g. ``/rotor_sim_node``): the
        ``SetParametersResult`` list in the order of ``values``. Lists are typed by their
        elements; pass a one-element list, never an empty one, for an array."""
        from rclpy.parameter import Parameter
        self.wait_for_parameter_services(node_name, timeout)
        params = [Parameter(k, value=v) for k, v in values.items()]
        fut = self._param_client(node_name).set_parameters(params)
        return list(self._result(fut, timeout, f"set_parameters {node_name}").results)

    def get_parameters(self, node_name: str, names: Iterable[str],
                       timeout: float = 30.0) -> dict:
        """``GetParameters`` on ``node_name``: ``{name: python value}``."""
        from rclpy.parameter import parameter_value_to_python
        self.wait_for_parameter_services(node_name, timeout)
        names = list(names)
        fut = self._param_client(node_name).get_parameters(names)
        res = self._result(fut, timeout, f"get_parameters {node_name}")
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}

    def call_trigger(self, service: str, timeout: float = 30.0,
                     wait_service: float | None = None):
        """Call a ``std_srvs/Trigger`` service; the response (``success``, ``message``),
        or None when the service does not appear within ``wait_service`` (default
        ``timeout``) seconds."""
        from std_srvs.srv import Trigger
        cli = self.node.create_client(Trigger, service)
        try:
            if not cli.wait_for_service(timeout_sec=timeout if wait_service is None
                                        else wait_service):
                return None
            return self._result(cli.call_async(Trigger.Request()), timeout,
                                f"call {service}")
        finally:
            self.node.destroy_client(cli)

    # -- the graph ---------------------------------------------------------------------
    def node_names_and_namespaces(self) -> list:
        """``[(name, namespace)]`` of the nodes this client discovers."""
        return list(self.node.get_node_names_and_namespaces())

    def service_names(self) -> list:
        """The service names this client discovers."""
        return [n for n, _ in self.node.get_service_names_and_types()]
