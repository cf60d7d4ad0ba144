"""Live evaluation: the bags replayed over rclpy into an in-process ``hums_node`` and
its ``/diagnostics`` scored (the ROS half of :mod:`rotor_hums.evaluate`; offline scoring,
results and reports live there). The replay sends the sim's data topics the bag holds
(:data:`rotor_sim.wire.DATA_TOPICS`: the sample streams and, when recorded, the flight
condition); the verdict's findings are read from the fault-isolation status
(:data:`rotor_hums.reports.FINDINGS_KEY`, :func:`rotor_hums.evaluate.finding_keys`; a
status without them gives one sure finding from ``fault_kind`` / ``fault_blades``)."""
from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from rotor_sim import bag_io
from rotor_sim.bag_io import BagError
from rotor_sim.ros.replayer import BagReplayer
from rotor_sim.ros.runtime import private_domain_id
from rotor_sim.wire import DATA_TOPICS, FLIGHT_CONDITION, TASK_DATA, TASK_ISOLATION, task_of

from ..evaluate import (
    BagResult,
    Evaluation,
    Step,
    _check_flight,
    _config_dict,
    bag_name,
    finding_keys,
    score,
)
from ..hums_config import HumsConfig
from ..records import FAULT_STATES
from ..reports import FINDINGS_KEY
from .hums_node import HumsNode


def default_domain_id() -> int:
    """A private ROS domain (other sessions publish the same topics on domain 0):
    ``$SH60_EVALUATE_ROS_DOMAIN`` or one reserved through domain_coordinator."""
    return private_domain_id("SH60_EVALUATE_ROS_DOMAIN")


class _Listener:
    """Captures the HUMS statuses from ``/diagnostics`` (callbacks in the executor thread)."""

    def __init__(self, context, node_name):
        self.node = Node(node_name, context=context)
        self.lock = threading.Lock()
        self.steps: list = []
        self.data: dict = {}
        self.last_rx_mono = 0.0
        self.count = 0
        self.node.create_subscription(DiagnosticArray, bag_io.DIAGNOSTICS, self._cb,
                                      QoSProfile(depth=1000,
                                                 reliability=ReliabilityPolicy.RELIABLE))

    def _cb(self, msg):
        t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            for s in msg.status:
                task = task_of(s.name)
                if task == TASK_ISOLATION:
                    kv = {x.key: x.value for x in s.values}
                    self.steps.append((t, kv, s.message))
                elif task == TASK_DATA:
                    self.data = {x.key: x.value for x in s.values}
            self.count += 1
            self.last_rx_mono = time.monotonic()


def _blades(text: str) -> tuple:
    return tuple(sorted(int(b) for b in text.split(",") if b.strip()))


def findings_from_status(kv: dict) -> tuple:
    """``(((kinds, blades), ...), confidence)`` of a fault-isolation status's values:
    the ``findings`` keys (:func:`rotor_hums.evaluate.finding_keys`), else one sure
    finding from ``fault_kind`` / ``fault_blades`` (statuses without findings); the
    confidence the lowest of the findings' (NaN when none is given)."""
    out, confs = [], []
    try:
        n = int(kv.get(FINDINGS_KEY, ""))
    except ValueError:
        n = None
    if n is not None:
        for i in range(1, n + 1):
            k_key, b_key, c_key = finding_keys(i)
            kinds = tuple(k for k in kv.get(k_key, "").split(",") if k.strip())
            if kinds:
                out.append((kinds, _blades(kv.get(b_key, ""))))
                confs.append(kv.get(c_key))
    elif kv.get("fault_kind"):
        out.append(((kv["fault_kind"],), _blades(kv.get("fault_blades", ""))))
        confs.append(kv.get("fault_confidence"))
    vals = []
    for c in confs:
        try:
            vals.append(float(c))
        except (TypeError, ValueError):
            pass
    return tuple(out), (min(vals) if vals and len(vals) == len(confs) else math.nan)


def _step_from_status(t, kv, rev_hint: int) -> Step:
    state = kv.get("state", "waiting")
    found, conf = findings_from_status(kv) if state in FAULT_STATES else ((), math.nan)
    return Step(int(t), rev_hint, state, confidence=conf, findings=found)


def _wait(cond, timeout_s, poll_s=0.02) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(poll_s)
    return bool(cond())


def evaluate_live(paths, feature_map_path, config: HumsConfig | None = None, *,
                  rate: float = 4.0, domain_id: int | None = None, publish_rate: float = 10.0,
                  feature_log_for=None, on_result=None, settle_timeout_s: float = 20.0,
                  log=None) -> Evaluation:
    """Replay each bag into an in-process :class:`~rotor_hums.ros.hums_node.HumsNode` and score
    its ``/diagnostics`` (see :mod:`rotor_hums.evaluate`).

    ``feature_map_path``: the map ``.npz`` the node loads at start, or a loaded
    :class:`~rotor_hums.maps.feature_map.FeatureMap` / :class:`~rotor_hums.maps.atlas.FeatureAtlas`
    installed in the node (no build in the loop);
    ``publish_rate``: the node's ``/diagnostics`` rate in Hz of bag time (the resolution
    of the time to detection); ``feature_log_for(name)``: the node's ``feature_log`` path
    for a bag ('' = off). A SingleThreadedExecutor spins the node and the listener in a
    background thread while the replay publishes from the calling thread.
    """
    config = config or HumsConfig()
    if not (rate > 0 and math.isfinite(rate)):
        raise BagError(f"--rate must be a finite number > 0 for live mode, got {rate}")
    dom = default_domain_id() if domain_id is None else int(domain_id)
    # validate every bag (and its truth) before starting ROS
    truths = {}
    for p in paths:
        truths[str(p)] = bag_io.ground_truth(p)
    map_given = isinstance(feature_map_path, (str, os.PathLike))
    map_param = str(feature_map_path) if map_given else "none"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[], domain_id=dom)
    try:                                  # the node's start-up INFO lines are noise here
        rclpy.logging.set_logger_level("hums_node", rclpy.logging.LoggingSeverity.WARN)
    except Exception:                     # noqa: BLE001 - cosmetic
        pass
    results = []
    try:
        for k, p in enumerate(paths):
            name = bag_name(p)
            truth = truths[str(p)]
            t0 = time.perf_counter()
            flog = feature_log_for(name) if feature_log_for else ""
            params = [Parameter("use_sim_time", value=True),
                      Parameter("average_revs", value=int(config.average_revs)),
                      Parameter("learn_revs", value=int(config.learn_revs)),
                      Parameter("baseline", value=config.baseline),
                      Parameter("advance_ratio", value=float(config.advance_ratio)),
                      Parameter("thrust_coefficient_over_solidity",
                                value=float(config.thrust_coefficient_over_solidity)),
                      Parameter("feature_map", value=map_param),
                      Parameter("publish_rate", value=float(publish_rate)),
                      Parameter("feature_log", value=str(flog or ""))]
            hums = HumsNode(context=ctx, parameter_overrides=params,
                            enable_rosout=False, start_parameter_services=False)
            if not map_given:
                hums.core.set_feature_map(feature_map_path)
            lis = _Listener(ctx, f"rotor_evaluate_listener_{k}")
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(hums)
            ex.add_node(lis.node)
            th = threading.Thread(target=ex.spin, daemon=True, name="rotor_evaluate executor")
            th.start()
            rep = None
            try:
                if hums.core.map_state != "ready":
                    raise BagError(f"feature map {map_param}: {hums.core.map_state} "
                                   f"{hums.core.map_error}".strip())
                info = bag_io.bag_info(p, require_rotor_topics=True)
                topics = [t for t in DATA_TOPICS if t in info.topics]
                rep = BagReplayer(p, context=ctx, rate=rate, topics=topics,
                                  node_name=f"rotor_evaluate_replay_{k}")
                if not rep.wait_for_subscribers(15.0):
                    raise BagError("the HUMS node did not subscribe to the replayed topics "
                                   "within 15 s (ROS discovery)")
                _wait(lambda h=hums: h.pub.get_subscription_count() > 0, 5.0)
                time.sleep(0.3)
                stats = rep.run()
                sent = dict(stats.per_topic)
                bufs = {bag_io.TIP_STATE: hums.core.tach, bag_io.BLADE_LOADS: hums.core.loads,
                        bag_io.HUB_WRENCH: hums.core.hub}

                def received(bufs=bufs, sent=sent):
                    return {t: bufs[t].total + bufs[t].overflow for t in sent if t in bufs}

                def raw_pending(h=hums):
                    return h._raw is not None and any(len(x) for x in h._raw)
                # all data in (or no progress for 2 s), then one publish after it
                last, last_change = None, time.monotonic()
                while True:
                    rx = received()
                    if rx != last:
                        last, last_change = rx, time.monotonic()
                    if all(rx.get(t, 0) >= n for t, n in sent.items() if t in bufs) \
                            and not raw_pending():
                        break
                    if time.monotonic() - last_change > 2.0 or \
                            time.monotonic() - t0 > settle_timeout_s + stats.wall_span_s:
                        break
                    time.sleep(0.02)
                mark = time.monotonic()
                _wait(lambda lis=lis, mark=mark: lis.last_rx_mono > mark + 0.05,
                      5.0 + 2.0 / publish_rate)
                rx = received()
            finally:
                ex.shutdown(timeout_sec=2.0)
                th.join(5.0)
                for n in (lis.node, hums):
                    try:
                        n.destroy_node()
                    except Exception:               # noqa: BLE001 - best effort
                        pass
                if rep is not None:
                    rep.destroy()
            with lis.lock:
                raw_steps = list(lis.steps)
                data = dict(lis.data)
            steps = [_step_from_status(t, kv, -1) for t, kv, _ in raw_steps]
            res = BagResult(name, str(Path(p)), "live", truth.label, truth.onset_ns,
                            truth.onset_revolution, info.start_ns, steps=steps)
            # revolutions of each step: from bag time (the truth's revolution clock)
            _revolutions_from_time(res, truth, hums)
            res.revolutions = int(data.get("revolutions_processed", hums.core.revolutions))
            res.skipped = int(data.get("revolutions_skipped", sum(hums.core.skipped.values())))
            res.message = raw_steps[-1][2] if raw_steps else "no fault-isolation status received"
            res.messages = sum(sent.values())
            lost = {t: sent[t] - rx.get(t, 0) for t in sent if t in bufs and rx.get(t, 0) < sent[t]}
            res.replay = {"requested_rate": rate, "achieved_rate": stats.achieved_rate,
                          "sent": sent, "received": rx, "statuses": len(raw_steps)}
            if lost:
                res.notes.append("HUMS missed messages: " + ", ".join(
                    f"{t} {n}" for t, n in lost.items()) + " (lower --rate)")
            _check_flight(res, truth, config, FLIGHT_CONDITION in info.topics)
            score(res, truth)
            res.wall_s = time.perf_counter() - t0
            results.append(res)
            if on_result:
                on_result(res)
    finally:
        rclpy.try_shutdown(context=ctx)
    ev = Evaluation(results, "live", dict(_config_dict(config), rate=rate,
                                          publish_rate=publish_rate, domain_id=dom))
    return ev


def _revolutions_from_time(res: BagResult, truth, hums) -> None:
    """Newest revolution of each live step, from its stamp and the rotor speed (the
    statuses carry no revolution number): the one completed last before the stamp."""
    w = hums.core.rotor_speed_rad_s
    if not (w and math.isfinite(w) and w > 0):
        return
    period_ns = 2 * math.pi / w * 1e9
    for s in res.steps:
        s.revolution = int(round((s.t_ns - res.start_ns) / period_ns)) - 1
