"""HUMS ingest figures: serialised messages in one process, and the sim and the HUMS as two.

* :func:`serialized_ingest` -- revolutions/s of :meth:`HumsCore.add_serialized` on
  rclpy-serialised messages (for :mod:`rotor_bench.hums_core`).
* :func:`separate_process_run` -- the installed ``rotor_sim_node`` and ``hums_node`` as two
  OS processes on a private ROS domain: does the HUMS keep up with the sim at a given
  real-time factor? Reads both nodes' statuses on ``/diagnostics`` the way any third
  process would and compares the revolutions the sim published with those the HUMS
  processed and skipped (``skipped_never_arrived``: lost in a queue or by falling behind).
* :func:`ceiling` -- the highest real-time factor of a list at which nothing is skipped.
* :func:`bare_pair_run` / :func:`bare_pair_ceiling` -- the platform floor of that figure:
  a bare publisher of the sim's pre-serialised messages, paced like the sim, and a bare
  subscriber that only takes and counts them, as two processes with the same topics and
  QoS; its ceiling (no message lost) bounds what any sim + HUMS pair can reach here, so the
  benchmark prints ``ceiling / bare_pair_ceiling``.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from rotor_hums.core import HumsCore
from rotor_hums.hums_config import HumsConfig
from rotor_sim import wire
from rotor_sim.ros.graph_client import GraphClient
from rotor_sim.wire import HUB_FRAME


def serialized_ingest(s, tip_names, load_names, ti, li, hi, m, step):
    """Revolutions/s of :meth:`HumsCore.add_serialized` on rclpy-serialised messages of
    the samples ``s`` (``m`` instants, batches of ``step``)."""
    tip, loads, hub = [], [], []
    for j in range(m):
        sec, ns = divmod(int(s.stamp_ns[j]), 1_000_000_000)
        a = JointState()
        a.header.stamp.sec, a.header.stamp.nanosec = sec, ns
        a.name = tip_names
        a.position = [float(s.azimuth[j])] + [float(x) for x in s.values[j, ti]]
        a.velocity = [s.omega] + [0.0] * len(ti)
        b = JointState()
        b.header.stamp = a.header.stamp
        b.name = load_names
        b.effort = [float(x) for x in s.values[j, li]]
        w = WrenchStamped()
        w.header.stamp = a.header.stamp
        w.header.frame_id = HUB_FRAME
        f = [float(x) for x in s.values[j, hi]]
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = f[:3]
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = f[3:]
        tip.append(serialize_message(a))
        loads.append(serialize_message(b))
        hub.append(serialize_message(w))
    core = HumsCore(HumsConfig())
    t0 = time.perf_counter()
    for i in range(0, m, step):
        core.add_serialized(tip[i:i + step], loads[i:i + step], hub[i:i + step])
        core.process()
    return core.revolutions / (time.perf_counter() - t0)


# ----------------------------------------------------------------------- two processes
def _console_script(name: str) -> str:
    p = Path(sys.prefix) / "bin" / name
    return str(p) if p.is_file() else name


def _env(domain_id: int) -> dict:
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1")
    return env


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process (Linux /proc); NaN when gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _num(values: dict, key: str, default=float("nan")) -> float:
    try:
        return float(values[key])
    except (KeyError, TypeError, ValueError):
        return default


def _wait(pred, timeout_s: float, poll_s: float = 0.1) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(poll_s)
    return bool(pred())


def _start(exe: str, params: dict, env: dict, log_dir: Path, argv0=None) -> subprocess.Popen:
    args = [*(argv0 or [_console_script(exe)]), "--ros-args"]
    for k, v in params.items():
        v = str(v).lower() if isinstance(v, bool) else v
        args += ["-p", f"{k}:={v}"]
    out = open(log_dir / f"{exe}.out", "wb")
    err = open(log_dir / f"{exe}.err", "wb")
    return subprocess.Popen(args, stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env,
                            start_new_session=True)


def _stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> int | None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
    return proc.returncode


def separate_process_run(real_time_factor: float = 100.0, duration_s: float = 60.0, *,
                         domain_id: int | None = None, hums_parameters: dict | None = None,
                         sim_parameters: dict | None = None, log_dir=None,
                         start_timeout_s: float = 60.0, warm_up_s: float = 5.0,
                         drain_s: float = 5.0, sim_command=None,
                         hums_command=None) -> dict:
    """Run ``rotor_sim_node`` and ``hums_node`` as two processes for ``duration_s`` wall
    seconds of streaming and report whether the HUMS kept up.

    The HUMS starts first (so it sees the stream from its first sample; the sim's default
    ``feature_map``-free HUMS settings here: ``feature_map:=none``, ``use_sim_time:=true``
    as a deployment at this rate would run); the sim then streams at
    ``real_time_factor``; after ``duration_s`` the sim is stopped and the HUMS given
    ``drain_s`` to process what it holds. ``domain_id`` defaults to a private one
    (:func:`rotor_sim.ros.runtime.private_domain_id`). ``sim_command`` / ``hums_command``:
    a node's command line before ``--ros-args`` (default the installed console scripts;
    e.g. an old checkout's, to compare).

    Counts are differences between a snapshot ``warm_up_s`` after the first message (the
    start, with discovery matching one topic before another, is not the steady state) and
    the end, after the drain.

    Returns
    -------
    dict
        ``real_time_factor`` (target) and ``real_time_factor_achieved`` (the sim's),
        ``sim_revolutions`` (revolutions published in the interval),
        ``revolutions_processed``, ``revolutions_skipped`` (every reason),
        ``skipped_never_arrived``, ``revolutions_excluded``, ``samples_published`` /
        ``samples_received``, ``buffer_overflow``, ``kept_up`` (nothing skipped, and
        processed within 1 % of what was published, or within the revolutions of two
        seconds of stream time: each node's counts come once per second of stream time),
        the CPU seconds of each process (``sim_cpu_s``, ``hums_cpu_s``) over the interval,
        ``wall_s``, and the last data status of the HUMS and stream status of the sim.
    """
    from rotor_sim.ros import runtime

    domain = runtime.private_domain_id() if domain_id is None else int(domain_id)
    env = _env(domain)
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="hums_ingest_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    hp = {"use_sim_time": True, "feature_map": "none", **(hums_parameters or {})}
    sp = {"real_time_factor": float(real_time_factor), **(sim_parameters or {})}
    listener = GraphClient("hums_ingest_benchmark", domain)
    hums = sim = None
    try:
        hums = _start("hums_node", hp, env, log_dir, hums_command)
        if not _wait(lambda: bool(listener.values(wire.TASK_DATA)), start_timeout_s):
            raise RuntimeError(f"hums_node published no data status in {start_timeout_s:g} s"
                               f" (logs in {log_dir})")
        sim = _start("rotor_sim_node", sp, env, log_dir, sim_command)
        if not _wait(lambda: _num(listener.values(wire.TASK_STREAM),
                                  "samples_published", 0) > 0, start_timeout_s):
            raise RuntimeError(f"rotor_sim_node published nothing in {start_timeout_s:g} s "
                               f"(logs in {log_dir})")
        # the start (discovery matching one topic before another) is not the steady state
        # measured: counts are taken from a snapshot after warm_up_s
        time.sleep(warm_up_s)
        data0, stream0 = listener.values(wire.TASK_DATA), listener.values(wire.TASK_STREAM)
        c_sim, c_hums, t0 = _cpu_s(sim.pid), _cpu_s(hums.pid), time.monotonic()
        time.sleep(duration_s)
        c_sim, c_hums = _cpu_s(sim.pid) - c_sim, _cpu_s(hums.pid) - c_hums
        wall = time.monotonic() - t0
        _stop(sim)
        stream = listener.values(wire.TASK_STREAM)
        # the HUMS holds the last revolutions until it has processed them
        time.sleep(drain_s)
        data = listener.values(wire.TASK_DATA)
    finally:
        for p in (sim, hums):
            if p is not None:
                _stop(p)
        listener.close()
    def delta(key, now, then):
        return int(_num(now, key, 0) - _num(then, key, 0))

    spr = _num(stream, "samples_per_rev", 64) or 64
    sim_revs = int(delta("samples_published", stream, stream0) // spr)
    processed = delta("revolutions_processed", data, data0)
    skipped = delta("revolutions_skipped", data, data0)
    out = {"real_time_factor": float(real_time_factor),
           "real_time_factor_achieved": _num(stream, "real_time_factor_achieved"),
           "duration_s": duration_s, "wall_s": wall,
           "sim_revolutions": sim_revs, "revolutions_processed": processed,
           "revolutions_skipped": skipped,
           "skipped_never_arrived": delta("skipped_never_arrived", data, data0),
           "revolutions_excluded": delta("revolutions_excluded", data, data0),
           "samples_published": delta("samples_published", stream, stream0),
           "samples_received": delta("samples_received", data, data0),
           "buffer_overflow": delta("buffer_overflow", data, data0),
           "skipped_total_since_start": int(_num(data, "revolutions_skipped", 0)),
           "sim_cpu_s": c_sim, "hums_cpu_s": c_hums, "log_dir": str(log_dir),
           "hums_data_status": data, "sim_stream_status": stream}
    # the two nodes publish their counts once per second of stream time each, so the
    # snapshots of the two may be up to two such periods apart
    tol = 2 + 2 * _num(data, "rotor_speed_rad_s", 27.0) / (2 * math.pi)
    out["kept_up"] = skipped == 0 and abs(sim_revs - processed) <= max(tol, 0.01 * sim_revs)
    return out


def ceiling(factors=(25.0, 50.0, 100.0, 150.0, 200.0, 300.0), duration_s: float = 30.0,
            **kwargs) -> dict:
    """Run :func:`separate_process_run` at each real-time factor (ascending) until the
    HUMS no longer keeps up; returns ``{"ceiling": highest factor kept up (0 if none),
    "runs": [results]}``."""
    return sweep_ceiling(separate_process_run, factors, duration_s, **kwargs)


def sweep_ceiling(run, factors, duration_s: float, **kwargs) -> dict:
    """``run(factor, duration_s, **kwargs)`` at each real-time factor (ascending) until its
    result is not ``kept_up``; ``{"ceiling": highest factor kept up (0 if none), "runs":
    [results]}``."""
    runs, best = [], 0.0
    for f in sorted(factors):
        r = run(f, duration_s, **kwargs)
        runs.append(r)
        if not r["kept_up"]:
            break
        best = f
    return {"ceiling": best, "runs": runs}


# ------------------------------------------------------------------- the platform floor
#: wall seconds the bare publisher waits after its subscriber matched (the reliable reader
#: side of the handshake may lag the writer's match; nothing is lost to discovery)
_BARE_SETTLE_S = 1.0
#: samples per revolution of the bare pair (the sim's default)
_BARE_SAMPLES_PER_REV = 64


def _bare_publisher_child(domain_id: int, real_time_factor: float, duration_s: float,
                          match_timeout_s: float = 30.0) -> dict:
    """The publishing half of :func:`bare_pair_run` (run in its own process): the sim's
    three data messages and ``/clock`` as pre-serialised CDR bytes (a cycle of 16
    revolutions serialised beforehand, republished), paced like the sim's publishing
    thread: blocks of a quarter revolution, each due when its first sample is."""
    import rclpy
    from rosgraph_msgs.msg import Clock

    from rotor_sim.ros.encoder import MessageEncoder, SimPublishers
    from rotor_sim.ros.qos import DATA_QOS
    from rotor_sim.sim_baselines import stream_baseline
    from rotor_sim.stream import PeriodicStream

    st = PeriodicStream(stream_baseline(), _BARE_SAMPLES_PER_REV)
    enc = MessageEncoder(st.n_blades, st.sample_period_s, st.samples_per_rev, 0, clock=True)
    tick, dt = enc.tick, st.sample_period_s
    cycle = []
    for _ in range(16 * st.samples_per_rev // tick):
        k0 = st.next_index
        cycle.append(enc.serialize(enc.encode(st.next_block(tick), k0, tick)))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[], domain_id=domain_id)
    node = rclpy.create_node("bare_pair_publisher", context=ctx, enable_rosout=False,
                             start_parameter_services=False)
    try:
        data = [node.create_publisher(JointState if t != wire.HUB_WRENCH else WrenchStamped,
                                      t, DATA_QOS)
                for t in (wire.HUB_WRENCH, wire.TIP_STATE, wire.BLADE_LOADS)]
        clock = node.create_publisher(Clock, wire.CLOCK, wire.STATUS_QOS_DEPTH)
        pubs = SimPublishers(wrench=data[0].publish, tip=data[1].publish,
                             loads=data[2].publish, diagnostics=lambda msg: None,
                             clock=clock.publish, serialized=True)
        if not _wait(lambda: all(p.get_subscription_count() > 0 for p in data),
                     match_timeout_s, 0.05):
            raise RuntimeError(f"no subscriber matched in {match_timeout_s:g} s")
        time.sleep(_BARE_SETTLE_S)
        period = tick * dt / real_time_factor          # wall s per block
        n_blocks = max(1, int(duration_s / period))
        w0, c0 = time.monotonic(), time.process_time()
        late = 0
        for i in range(n_blocks):
            delay = w0 + i * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                late += 1
            MessageEncoder.publish_serialized(cycle[i % len(cycle)], pubs)
        wall, cpu = time.monotonic() - w0, time.process_time() - c0
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    instants = n_blocks * tick
    return {"instants_published": instants, "messages_published": 3 * instants,
            "wall_s": wall, "cpu_s": cpu,
            "real_time_factor_achieved": instants * dt / wall, "blocks_late": late}


def _bare_subscriber_child(domain_id: int, idle_s: float = 3.0,
                           timeout_s: float = 600.0, take_s: float = 0.02) -> dict:
    """The receiving half of :func:`bare_pair_run` (its own process): raw subscriptions of
    the three data topics on a node no executor spins, every queued message taken in one
    loop each ``take_s`` (the HUMS intake, :meth:`HumsNode._take_all`), only counted. Ends
    ``idle_s`` after the last message; CPU from its first to its last message."""
    import rclpy

    from rotor_sim.ros.qos import DATA_QOS

    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[], domain_id=domain_id)
    node = rclpy.create_node("bare_pair_subscriber", context=ctx, enable_rosout=False,
                             start_parameter_services=False)
    counts = [0, 0, 0]
    try:
        subs = [(node.create_subscription(typ, t, _unused, DATA_QOS, raw=True), typ)
                for typ, t in ((WrenchStamped, wire.HUB_WRENCH), (JointState, wire.TIP_STATE),
                               (JointState, wire.BLADE_LOADS))]
        print("READY", flush=True)
        t_end = time.monotonic() + timeout_s
        first = last = None
        c_first = c_last = 0.0
        while time.monotonic() < t_end:
            n = 0
            for i, (sub, typ) in enumerate(subs):
                take = sub.handle.take_message
                with sub.handle:
                    while take(typ, True) is not None:
                        counts[i] += 1
                        n += 1
            now = time.monotonic()
            if n:
                if first is None:
                    first, c_first = now, time.process_time()
                last, c_last = now, time.process_time()
            elif last is not None and now - last > idle_s:
                break
            time.sleep(take_s)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    wall = (last - first) if first is not None else 0.0
    return {"messages_received": sum(counts), "received_per_topic": counts,
            "wall_s": wall, "cpu_s": c_last - c_first}


def _unused(_msg) -> None:
    """Callback of the bare subscriber's subscriptions (never spun: messages are taken)."""


def _child(code: str, env: dict, log_dir: Path, name: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=open(log_dir / f"{name}.err", "wb"),
                            stdin=subprocess.DEVNULL, env=env, text=True,
                            start_new_session=True)


def _result(proc: subprocess.Popen, timeout_s: float) -> dict:
    import json
    out, _ = proc.communicate(timeout=timeout_s)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"bare pair child failed (exit {proc.returncode}): {out[-500:]}")
    return json.loads(lines[-1])


def bare_pair_run(real_time_factor: float = 100.0, duration_s: float = 20.0, *,
                  domain_id: int | None = None, log_dir=None, start_timeout_s: float = 60.0,
                  idle_s: float = 3.0) -> dict:
    """The platform floor of :func:`separate_process_run`: a bare publisher and a bare
    subscriber as two OS processes on a private ROS domain, same topics and QoS (reliable,
    keep-last ``wire.DATA_QOS_DEPTH``), same pre-serialised messages and pacing as the sim
    at ``real_time_factor`` for ``duration_s`` wall seconds; the subscriber only takes
    and counts (the HUMS intake without any decoding or processing).

    Returns
    -------
    dict
        ``real_time_factor`` (target), ``real_time_factor_achieved`` (the publisher's),
        ``messages_published``, ``messages_received``, ``messages_lost``, ``kept_up``
        (nothing lost and the pace held within 2 %), ``publisher_cpu_s`` /
        ``subscriber_cpu_s`` and ``publisher_cores`` / ``subscriber_cores`` (CPU s per
        wall s of each process while the stream ran), ``wall_s``.
    """
    from rotor_sim.ros import runtime

    domain = runtime.private_domain_id() if domain_id is None else int(domain_id)
    env = _env(domain)
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="bare_pair_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    mod = __name__
    sub = _child(f"import json; from {mod} import _bare_subscriber_child as f; "
                 f"print(json.dumps(f({domain}, {float(idle_s)!r})), flush=True)",
                 env, log_dir, "bare_subscriber")
    pub = None
    try:
        assert sub.stdout is not None
        if sub.stdout.readline().strip() != "READY":
            raise RuntimeError(f"bare subscriber did not start (logs in {log_dir})")
        pub = _child(f"import json; from {mod} import _bare_publisher_child as f; "
                     f"print(json.dumps(f({domain}, {float(real_time_factor)!r}, "
                     f"{float(duration_s)!r})), flush=True)", env, log_dir, "bare_publisher")
        p = _result(pub, start_timeout_s + duration_s + 30)
        s = _result(sub, idle_s + 30)
    finally:
        for proc in (pub, sub):
            if proc is not None and proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)
    lost = p["messages_published"] - s["messages_received"]
    return {"real_time_factor": float(real_time_factor),
            "real_time_factor_achieved": p["real_time_factor_achieved"],
            "duration_s": duration_s, "wall_s": p["wall_s"],
            "messages_published": p["messages_published"],
            "messages_received": s["messages_received"], "messages_lost": lost,
            "received_per_topic": s["received_per_topic"],
            "kept_up": lost == 0 and p["real_time_factor_achieved"]
            >= 0.98 * real_time_factor,
            "publisher_cpu_s": p["cpu_s"], "subscriber_cpu_s": s["cpu_s"],
            "publisher_cores": p["cpu_s"] / max(p["wall_s"], 1e-9),
            "subscriber_cores": s["cpu_s"] / max(s["wall_s"], 1e-9),
            "publisher_blocks_late": p["blocks_late"], "log_dir": str(log_dir)}


def bare_pair_ceiling(factors=(50.0, 100.0, 200.0, 300.0, 500.0), duration_s: float = 20.0,
                      **kwargs) -> dict:
    """:func:`bare_pair_run` at each real-time factor (ascending) until the pair no longer
    keeps up; ``{"ceiling": highest factor kept up (0 if none), "runs": [results]}``."""
    return sweep_ceiling(bare_pair_run, factors, duration_s, **kwargs)
