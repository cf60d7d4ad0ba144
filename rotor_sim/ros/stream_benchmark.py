"""Speed figures of the sim stream for the project benchmark.

Wall-clock rates depend on whatever else runs on the machine; the ``*_per_cpu_s`` figures
(per CPU second of the publishing thread) compare sim and bare publisher robustly.

* :func:`sim_real_time_factor` -- ``rotor_sim_node`` in simulated time, flat out
  (``real_time_factor`` 0), at ``samples_per_rev``: achieved real-time factor and
  instants (= 3 messages + its share of /clock) per second;
* :func:`bare_publisher_rate` -- the typed-publisher floor: the node's own
  :class:`~rotor_sim.ros.encoder.MessageEncoder` publishing the same three messages
  (same topics, QoS and sizes) of blocks synthesised and encoded beforehand, so only
  filling the messages and rclpy's ``publish`` are timed: the platform's limit for this
  stream, as instants per second and as the real-time factor it would allow;
* :func:`stream_synthesis_rate` -- the ROS-free sampling alone (samples per second).

Each returns a plain dict of numbers; nothing is printed or asserted.
"""
from __future__ import annotations

import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from .. import wire
from ..stream import PeriodicStream
from .encoder import MessageEncoder, SimPublishers
from .rotor_sim_node import DATA_QOS, RotorSimNode, baseline_solution
from .runtime import private_domain_id

__all__ = ["bare_publisher_rate", "sim_real_time_factor", "stream_benchmark",
           "stream_synthesis_rate"]


def _rclpy_context(domain_id=None):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[], domain_id=private_domain_id() if domain_id is None
               else domain_id)
    return ctx


def sim_real_time_factor(duration_s: float = 5.0, samples_per_rev: int = 64,
                         warmup_s: float = 1.0, parameters: dict | None = None,
                         spin: bool = True, domain_id: int | None = None) -> dict:
    """Run the sim node flat out in simulated time; measure over ``duration_s`` wall (s).

    ``domain_id``: ROS domain (default: :func:`private_domain_id`, so nothing else on the
    machine subscribes); ``spin``: serve the node from an executor meanwhile, as deployed.
    """
    ctx = _rclpy_context(domain_id)
    params = dict(publish_clock=True, real_time_factor=0.0, samples_per_rev=samples_per_rev)
    params.update(parameters or {})
    node = RotorSimNode(params, context=ctx)
    ex = None
    try:
        if spin:                       # as deployed: an executor serves parameters meanwhile
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            threading.Thread(target=ex.spin, daemon=True).start()
        time.sleep(warmup_s)
        n0, k0, t0 = node.samples_published, node.stream.next_index, time.perf_counter()
        c0 = node.publish_cpu_s
        time.sleep(duration_s)
        n1, k1, t1 = node.samples_published, node.stream.next_index, time.perf_counter()
        c1 = node.publish_cpu_s
        dt = node.stream.sample_period_s
        wall = t1 - t0
        return {"real_time_factor": (k1 - k0) * dt / wall,
                "instants_per_s": (n1 - n0) / wall,
                "instants_per_cpu_s": (n1 - n0) / max(c1 - c0, 1e-9),
                "messages_per_s": 3 * (n1 - n0) / wall,
                "samples_per_rev": samples_per_rev, "sample_rate_hz": 1.0 / dt,
                "wall_s": wall}
    finally:
        if ex is not None:
            ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def bare_publisher_rate(n_instants: int = 50_000, samples_per_rev: int = 64,
                        domain_id: int | None = None) -> dict:
    """Publish the three messages of ``n_instants`` instants as fast as rclpy can, through
    the node's encoder (its topics, QoS and messages; private domain by default).

    The baseline stream is sampled and encoded (in blocks of four revolutions, the node's
    flat-out block) before the clock starts; the timed part is
    :meth:`MessageEncoder.publish` into DDS publishers, without ``/clock``.
    """
    st = PeriodicStream(baseline_solution(), samples_per_rev)
    enc = MessageEncoder(st.n_blades, st.sample_period_s, st.samples_per_rev, 0, clock=False)
    blocks, left = [], int(n_instants)
    while left > 0:
        n = min(left, 4 * st.samples_per_rev)
        k0 = st.next_index
        blocks.append(enc.encode(st.next_block(n), k0, n))
        left -= n
    ctx = _rclpy_context(domain_id)
    node = Node("bare_publisher_benchmark", context=ctx)
    try:
        pubs = SimPublishers(
            wrench=node.create_publisher(type(enc.wrench), wire.HUB_WRENCH, DATA_QOS).publish,
            tip=node.create_publisher(type(enc.tip), wire.TIP_STATE, DATA_QOS).publish,
            loads=node.create_publisher(type(enc.loads), wire.BLADE_LOADS, DATA_QOS).publish,
            diagnostics=lambda msg: None)
        t0, c0 = time.perf_counter(), time.thread_time()
        for b in blocks:
            enc.publish(b, pubs)
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
        rate = n_instants / wall
        return {"instants_per_s": rate, "instants_per_cpu_s": n_instants / cpu,
                "messages_per_s": 3 * rate,
                "equivalent_real_time_factor": rate * st.sample_period_s,
                "wall_s": wall}
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def stream_synthesis_rate(n_revs: int = 2000, samples_per_rev: int = 64) -> dict:
    """ROS-free: samples per second of :class:`~rotor_sim.stream.PeriodicStream`."""
    st = PeriodicStream(baseline_solution(), samples_per_rev)
    t0 = time.perf_counter()
    for _ in range(n_revs):
        st.next_block(samples_per_rev)
    wall = time.perf_counter() - t0
    return {"samples_per_s": n_revs * samples_per_rev / wall,
            "real_time_factor": n_revs * samples_per_rev * st.sample_period_s / wall}


def stream_benchmark(duration_s: float = 3.0, samples_per_rev: int = 64,
                     repeats: int = 3, domain_id: int | None = None) -> dict:
    """Sim and bare publisher measured alternately ``repeats`` times (the machine may be
    shared: the best of each is reported) and their ratio."""
    sims, bares = [], []
    for _ in range(repeats):
        bares.append(bare_publisher_rate(n_instants=int(40_000 * duration_s / 3.0) or 1000,
                                         samples_per_rev=samples_per_rev, domain_id=domain_id))
        sims.append(sim_real_time_factor(duration_s, samples_per_rev, warmup_s=0.5,
                                         domain_id=domain_id))
    sim = max(sims, key=lambda r: r["instants_per_s"])
    bare = max(bares, key=lambda r: r["instants_per_s"])
    return {"sim": sim, "bare_publisher": bare,
            "synthesis": stream_synthesis_rate(samples_per_rev=samples_per_rev),
            "sim_over_bare": sim["instants_per_s"] / bare["instants_per_s"],
            # per CPU second of the publishing thread: insensitive to other load
            "sim_over_bare_cpu": (max(r["instants_per_cpu_s"] for r in sims)
                                  / max(r["instants_per_cpu_s"] for r in bares)),
            "all_sim_instants_per_s": [r["instants_per_s"] for r in sims],
            "all_bare_instants_per_s": [r["instants_per_s"] for r in bares]}
