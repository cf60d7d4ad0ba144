"""Multi-process ROS graph harness for the tests.

The nodes run as the *installed console scripts* (``<venv>/bin/rotor_sim_node``,
``<venv>/bin/hums_node``), each its own OS process in its own process group, on a private
ROS domain handed out by ``domain_coordinator`` with localhost-only discovery. The test
process talks to them only the way any third process would: a client node in its own
rclpy ``Context`` (a ``SingleThreadedExecutor`` spun in a thread) that records
``/diagnostics`` and calls the standard parameter services and std_srvs ``Trigger``.

* :func:`reserve_domain` -- a ROS domain id (1..100) reserved for this test session
  through ``domain_coordinator`` (non-overlapping with every other coordinator user on the
  machine: parallel pytest sessions, other checkouts); an environment variable may pin it.
* :func:`graph_env` -- the environment of a node process (domain, localhost discovery,
  unbuffered output, one BLAS thread).
* :class:`NodeProcess` -- one console script as a process: stdout/stderr to files (quoted
  in failure messages), signals, a measured exit, process-group cleanup.
* :class:`GraphClient` -- the third process's view: ``/diagnostics`` by task
  (:func:`rotor_sim.wire.task_of`, never the full status name), ``SetParameters`` /
  ``GetParameters``, ``Trigger``.
* :func:`wait_for` -- poll a predicate with a generous hang-detecting timeout; returns
  the value and the measured time (no wall-clock bound is asserted on it).
* :data:`TIMINGS` -- measured durations, written to ``graph_timings.json`` under pytest's
  base temp dir and printed in the terminal summary by ``conftest.py``.

No rclpy import at module level: ``conftest.py`` imports this module for the domain ids.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from rotor_sim.ros.graph_client import GraphClient as _ProductGraphClient

# the status readers the tests use beside the client
from rotor_sim.ros.graph_client import status_level as level_of  # noqa: F401
from rotor_sim.ros.graph_client import status_values  # noqa: F401

#: measured durations and outcomes of the multi-process tests: {key: value}
TIMINGS: dict = {}
_TIMINGS_LOCK = threading.Lock()


def record(key: str, value) -> None:
    """Record a measured figure (seconds, exit codes, counts) for the report."""
    with _TIMINGS_LOCK:
        TIMINGS[key] = value


# ------------------------------------------------------------------------ ROS domains
_RESERVED: dict = {}           # key -> (domain_coordinator context manager, id)
_RESERVED_LOCK = threading.Lock()


#: busy loops of :func:`busy_loops` by default: one per core of the 2-core machines the
#: project runs on, the load under which an audit found the regime and shutdown defects
BUSY_LOOPS = 2


@contextlib.contextmanager
def busy_loops(n: int = BUSY_LOOPS):
    """``n`` processes spinning ``python -c "while True: pass"`` for the ``with`` block (a
    loaded machine), each in its own session, killed at the end."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"],
                              stdin=subprocess.DEVNULL, start_new_session=True)
             for _ in range(n)]
    try:
        yield procs
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for p in procs:
            p.wait(timeout=30)


def reserve_domain(key: str, env: str | None = None) -> int:
    """A ROS domain id reserved for ``key`` for the rest of the session (1..100).

    ``env``: an environment variable that pins the id when set (a developer's override).
    The same ``key`` gives the same id; different keys, different ids; other processes
    using ``domain_coordinator`` (parallel pytest sessions) never get an id held here.
    """
    if env and os.environ.get(env, "").strip():
        return int(os.environ[env])
    with _RESERVED_LOCK:
        if key not in _RESERVED:
            import domain_coordinator
            cm = domain_coordinator.domain_id()
            _RESERVED[key] = (cm, cm.__enter__())
        return _RESERVED[key][1]


def release_domain(key: str) -> None:
    """Give the id of ``key`` back (other sessions may take it from now on)."""
    with _RESERVED_LOCK:
        entry = _RESERVED.pop(key, None)
    if entry is not None:
        try:
            entry[0].__exit__(None, None, None)
        except Exception:                       # noqa: BLE001
            pass


def release_domains() -> None:
    """Give every reserved id back (end of the session)."""
    with _RESERVED_LOCK:
        for cm, _ in _RESERVED.values():
            try:
                cm.__exit__(None, None, None)
            except Exception:                   # noqa: BLE001 - best effort at exit
                pass
        _RESERVED.clear()


def reserved_domains() -> dict:
    return {k: v[1] for k, v in _RESERVED.items()}


#: discovery limited to this host (Jazzy; ROS_LOCALHOST_ONLY is its deprecated form)
LOCALHOST_DISCOVERY = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def graph_env(domain_id: int, **extra) -> dict:
    """Environment of a node process on ``domain_id`` (localhost discovery only)."""
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)         # deprecated in Jazzy; warns next to the range
    env.update(LOCALHOST_DISCOVERY)
    env.update(ROS_DOMAIN_ID=str(int(domain_id)), PYTHONUNBUFFERED="1",
               RCUTILS_LOGGING_BUFFERED_STREAM="0", OPENBLAS_NUM_THREADS="1",
               MPLBACKEND="Agg")
    env.update({k: str(v) for k, v in extra.items()})
    return env


# ------------------------------------------------------------------------ processes
def executable(name: str) -> str:
    """The installed console script ``name`` (``sys.prefix/bin`` first, then ``PATH``)."""
    p = Path(sys.prefix) / "bin" / name
    if p.is_file() and os.access(p, os.X_OK):
        return str(p)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f"console script {name!r} not installed in {sys.prefix}/bin "
                                "nor on PATH (pip install -e . ?)")
    return found


class NodeProcess:
    """One installed console script as its own OS process (own process group).

    ``NodeProcess('hums_node', ['--ros-args', '-p', 'x:=1'], env, log_dir)``; output goes
    to ``<log_dir>/<label>.out`` / ``.err``; :meth:`tail` quotes them for failure messages.
    """

    def __init__(self, exe: str, args=(), *, env: dict, log_dir, label: str | None = None):
        self.exe = exe
        self.label = label or exe
        log_dir = Path(log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        self.out_path = log_dir / f"{self.label}.out"
        self.err_path = log_dir / f"{self.label}.err"
        self.argv = [executable(exe), *map(str, args)]
        self._out = open(self.out_path, "wb")
        self._err = open(self.err_path, "wb")
        self.t_start = time.monotonic()
        self.proc = subprocess.Popen(self.argv, stdout=self._out, stderr=self._err, env=env,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.pid = self.proc.pid
        self.t_signal: float | None = None
        self.signals_sent: list = []

    # -- state ---------------------------------------------------------------------------
    def running(self) -> bool:
        return self.proc.poll() is None

    @property
    def returncode(self):
        return self.proc.poll()

    def since_start(self) -> float:
        return time.monotonic() - self.t_start

    def stdout(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return self.out_path.read_text(errors="replace")

    def stderr(self) -> str:
        if not self._err.closed:
            self._err.flush()
        return self.err_path.read_text(errors="replace")

    def tail(self, n: int = 25) -> str:
        """Last lines of both streams, for an assertion message."""
        def last(text):
            lines = text.splitlines()[-n:]
            return "\n    ".join(lines) if lines else "(empty)"
        rc = self.proc.poll()
        return (f"--- {self.label} (pid {self.pid}, "
                f"{'running' if rc is None else f'exit {rc}'}, argv {' '.join(self.argv)})\n"
                f"  stdout:\n    {last(self.stdout())}\n  stderr:\n    {last(self.stderr())}")

    # -- signals and exit ----------------------------------------------------------------
    def send(self, sig: int) -> bool:
        """Send ``sig`` to the node's process (as ``kill`` and ``ros2 launch`` do); False when
        it has already exited. The first signal starts the exit clock."""
        if self.proc.poll() is not None:
            return False
        try:
            os.kill(self.pid, sig)
        except ProcessLookupError:
            return False
        if self.t_signal is None:
            self.t_signal = time.monotonic()
        self.signals_sent.append(signal.Signals(sig).name)
        return True

    def wait_exit(self, timeout: float = 10.0):
        """``(returncode, seconds from the first signal)``; ``(None, timeout)`` on a hang
        (the process is then killed, so the test fails instead of hanging)."""
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            return None, float(timeout)
        t0 = self.t_signal if self.t_signal is not None else self.t_start
        return rc, time.monotonic() - t0

    def kill(self) -> None:
        """SIGKILL the whole process group (the node and any child it started)."""
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass

    def stop(self, timeout: float = 10.0):
        """SIGINT, wait, SIGKILL the group if needed; close the log files."""
        rc = self.proc.poll()
        if rc is None:
            self.send(signal.SIGINT)
            rc, _ = self.wait_exit(timeout)
        else:
            # the node is gone; reap anything left in its group
            try:
                os.killpg(self.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        self.close()
        return rc

    def close(self):
        for f in (self._out, self._err):
            if not f.closed:
                f.close()


def wait_for(predicate, timeout: float, what: str, *, poll: float = 0.05, describe=None):
    """Poll ``predicate()`` until it returns a truthy value; ``(value, seconds)``.

    ``timeout`` is a hang detector, not a performance bound: on expiry an AssertionError
    names ``what`` and appends ``describe()`` (process logs, last statuses).
    """
    t0 = time.monotonic()
    while True:
        v = predicate()
        if v:
            return v, time.monotonic() - t0
        if time.monotonic() - t0 > timeout:
            extra = ""
            if describe is not None:
                try:
                    extra = "\n" + describe()
                except Exception as exc:        # noqa: BLE001 - the message must still come
                    extra = f"\n(describe failed: {exc!r})"
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}{extra}")
        time.sleep(poll)


# ------------------------------------------------------------------------ client node
class GraphClient(_ProductGraphClient):
    """The test's third process: the product's graph client on ``domain_id``, keeping
    every ``/diagnostics`` array with its monotonic arrival time."""

    def __init__(self, domain_id: int, name: str = "graph_test_client"):
        super().__init__(name, domain_id, history=None)

    def node_names(self) -> list:
        return self.node.get_node_names()


class FlightConditionListener:
    """``/rotor/flight_condition`` as a third process sees it, on the client's node (spun by
    its executor thread): ``(stamp_ns, frame_id, mu, C_T/sigma, omega_rad_s)`` records."""

    def __init__(self, client: GraphClient):
        from geometry_msgs.msg import Vector3Stamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from rotor_sim import wire
        self.lock = threading.Lock()
        self.msgs: list = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        client.node.create_subscription(Vector3Stamped, wire.FLIGHT_CONDITION, self._cb, qos)

    def _cb(self, m):
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        with self.lock:
            self.msgs.append((stamp, m.header.frame_id, m.vector.x, m.vector.y, m.vector.z))

    def snapshot(self) -> list:
        with self.lock:
            return list(self.msgs)


@contextlib.contextmanager
def sim_and_hums(domain_id: int, log_dir, client_name: str, feature_map_cache_dir):
    """``rotor_sim_node`` (dataset sensors) and ``hums_node`` (the session's atlas) as
    processes with a :class:`GraphClient`: yields ``(client, sim, hums)``, stops them."""
    from rotor_sim.baseline import config_dir
    env = graph_env(domain_id)
    client = GraphClient(domain_id, name=client_name)
    sensors = config_dir() / "params_dataset_sensors.yaml"
    sim = NodeProcess("rotor_sim_node", ["--ros-args", "--params-file", str(sensors)],
                      env=env, log_dir=log_dir)
    hums = NodeProcess("hums_node", ["--ros-args", "-p",
                                     f"feature_map_cache_dir:={feature_map_cache_dir}"],
                       env=env, log_dir=log_dir)
    try:
        yield client, sim, hums
    finally:
        for p in (hums, sim):
            p.stop(timeout=10.0)
        client.close()


def wait_isolation(client: GraphClient, procs, pred, timeout: float, what: str,
                   since: float | None = None):
    """The first isolation status (after ``since``) for which ``pred`` holds, while every
    process of ``procs`` runs; the failure message shows the last statuses and logs."""
    from rotor_sim import wire

    def describe():
        return client.describe((wire.TASK_ISOLATION, wire.TASK_DATA)) + "\n" + "\n".join(
            p.tail() for p in procs)

    def check():
        for p in procs:
            assert p.running(), f"{p.label} exited\n{p.tail()}"
        s = client.latest(wire.TASK_ISOLATION, since)
        return s if s is not None and pred(s) else None
    return wait_for(check, timeout, what, describe=describe)
