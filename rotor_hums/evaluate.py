"""Scoring the HUMS against recorded bags (``rotor_evaluate``); ROS-free.

**Offline** (:func:`evaluate_bag`): a bag's messages are read as raw CDR in bag-time order
and fed into a :class:`~rotor_hums.core.HumsCore` (baseline learned from the first
``learn_revs`` revolutions, the fault feature map at the default flight condition) in
chunks of ``chunk`` sample instants; after every chunk that completes a revolution the
verdict is taken, so the verdict history has (at least) one entry per revolution.

**Live** (:func:`rotor_hums.ros.live_evaluate.evaluate_live`, the ROS wing): the bag is
replayed with the ROS wing's ``BagReplayer`` (``rate`` x real time, its ``/clock``) into a
:class:`~rotor_hums.ros.hums_node.HumsNode` running in the same process with
``use_sim_time`` on a private ROS domain; its ``/diagnostics`` fault-isolation statuses
are captured and scored the same way.

**Scoring** (:func:`score`). The truth is the sim's own ``rotor_sim: ground truth`` status
recorded in the bag (:func:`rotor_sim.bag_io.ground_truth`) and is only used here, never by
the HUMS. A verdict is a label ``(kind, blades)``: ``('healthy', ())``, the best fault
hypothesis of a ``fault`` or ``poor_match`` state, or ``('unknown', ())`` while the monitor
learns or averages. A bag is right when its final verdict is the truth's label with state
``healthy`` / ``fault`` (a poor match is wrong for a single fault). The *time to
detection* is the bag time from the fault onset to the first verdict after it from which
the verdict is the right kind and blades and stays so to the end of the bag.

The confusion matrix counts final verdicts over ``(kind, blade set)`` labels, ``healthy``
included; the throughput is revolutions processed per second of wall time over all bags
(reading, decoding, fitting, verdicts).
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from rotor_sim import bag_io
from rotor_sim.bag_io import BagError
from rotor_sim.truth import GroundTruth
from rotor_sim.wire import TASK_DATA, TASK_ISOLATION

from .core import HumsConfig, HumsCore
from .records import FAULT_STATES, FeatureRecorder, label_text, verdict_label

HEALTHY = ("healthy", ())
UNKNOWN = ("unknown", ())
#: the HUMS statuses read here, matched by task (``wire.task_of``): any node name, and bags
#: recorded before the rename (``rotor_hums: fault isolation``) read the same
ISOLATION_STATUS = TASK_ISOLATION
DATA_STATUS = TASK_DATA
DEFAULT_CHUNK = 16


# ------------------------------------------------------------------------------ results
@dataclass
class Step:
    """One verdict in time: bag time (ns), newest revolution, state, label, confidence."""

    t_ns: int
    revolution: int
    state: str
    label: tuple
    confidence: float = math.nan


@dataclass
class BagResult:
    name: str
    path: str
    mode: str                                  # offline | live
    truth: tuple                               # final truth label
    onset_ns: int | None
    onset_revolution: int | None
    start_ns: int
    verdict: tuple = UNKNOWN                   # final verdict label
    state: str = "waiting"
    confidence: float = math.nan
    message: str = ""
    detection_s: float | None = None           # bag s after onset; None: never / healthy
    detection_revs: int | None = None          # revolutions after onset (incl. the first)
    false_alarms: int = 0                      # fault verdicts while the truth was healthy
    revolutions: int = 0
    skipped: int = 0
    ok: bool = False
    wall_s: float = 0.0
    messages: int = 0
    steps: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    replay: dict = field(default_factory=dict)  # live: rates, per-topic sent/received

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in (
            "name", "path", "mode", "onset_ns", "onset_revolution", "state", "confidence",
            "message", "detection_s", "detection_revs", "false_alarms", "revolutions",
            "skipped", "ok", "wall_s", "messages", "notes", "replay")}
        d["truth"] = label_text(self.truth)
        d["verdict"] = label_text(self.verdict)
        d["confidence"] = None if math.isnan(self.confidence) else self.confidence
        d["steps"] = [{"t_s": (s.t_ns - self.start_ns) * 1e-9, "revolution": s.revolution,
                       "state": s.state, "verdict": label_text(s.label),
                       "confidence": None if math.isnan(s.confidence) else s.confidence}
                      for s in self.steps]
        return d


def _single(label) -> bool:
    return len(label) == 2 and isinstance(label[0], str)


def score(res: BagResult, truth) -> BagResult:
    """Fill ``ok``, the final verdict, time to detection and false alarms from
    ``res.steps`` and the bag's :class:`~rotor_sim.bag_io.GroundTruth`."""
    steps = res.steps
    if steps:
        last = steps[-1]
        res.verdict, res.state, res.confidence = last.label, last.state, last.confidence
    want = truth.label
    if want == HEALTHY:
        res.ok = res.state == "healthy"
    elif _single(want):
        res.ok = res.state == "fault" and res.verdict == want
    else:                                     # several faults at once: a poor match or one of them
        res.ok = res.state == "poor_match" or res.verdict in want
    res.false_alarms = sum(1 for s in steps if s.label not in (HEALTHY, UNKNOWN)
                           and (truth.at(s.t_ns) is None or truth.at(s.t_ns).healthy))
    onset = truth.onset_ns
    if onset is not None and res.ok:
        first = None
        for s in reversed(steps):
            right = (s.state == "fault" and s.label == want) if _single(want) else \
                (s.state == "poor_match" or s.label in want)
            if not right or s.t_ns < onset:
                break
            first = s
        if first is not None:
            res.detection_s = (first.t_ns - onset) * 1e-9
            if truth.onset_revolution is not None:
                res.detection_revs = first.revolution - truth.onset_revolution + 1
    return res


# ------------------------------------------------------------------------------ inputs
def _bag_dirs_in(d: Path) -> list:
    """Bags of a dataset directory, in manifest order when there is one."""
    found = {p.parent.name: p.parent for p in d.glob("*/metadata.yaml")}
    order = []
    man = d / "manifest.json"
    if man.is_file():
        try:
            order = [e["bag"] for e in json.loads(man.read_text()).get("bags", [])]
        except (ValueError, KeyError, TypeError, AttributeError):
            order = []
    names = [n for n in order if n in found] + sorted(n for n in found if n not in order)
    return [found[n] for n in names]


def default_dataset_dirs() -> list:
    """Where the reference dataset is looked for: the source tree's ``bags/``, then
    ``<prefix>/share/sh60_rotor/bags`` of ``AMENT_PREFIX_PATH`` and this interpreter."""
    dirs = [Path(__file__).resolve().parents[1] / "bags"]
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    for p in prefixes:
        dirs.append(Path(p) / "share" / bag_io.PACKAGE / "bags")
    here = Path(__file__).resolve().parent        # colcon: <prefix>/lib/pythonX.Y/site-packages
    if len(here.parents) > 3:
        dirs.append(here.parents[3] / "share" / bag_io.PACKAGE / "bags")
    out = []
    for d in dirs:
        if d not in out:
            out.append(d)
    return out


def default_dataset() -> Path:
    for d in default_dataset_dirs():
        if d.is_dir() and any(d.glob("*/metadata.yaml")):
            return d
    raise BagError("no reference dataset found (looked in "
                   + ", ".join(str(d) for d in default_dataset_dirs()) + "); name the bags")


def expand_inputs(paths) -> list:
    """Bag paths from the command line: bags, dataset directories (all their bags)."""
    if not paths:
        paths = [default_dataset()]
    out = []
    for p in map(Path, paths):
        if p.is_dir() and not (p / "metadata.yaml").is_file() and any(p.glob("*/metadata.yaml")):
            out.extend(_bag_dirs_in(p))
        else:
            out.append(p)
    return out


def bag_name(path) -> str:
    p = Path(path)
    return p.parent.name if p.is_file() else p.name


# ------------------------------------------------------------------------------ offline
def load_feature_map(path=None, progress=None):
    """The fault feature map: ``path`` (.npz) or the cached one at the default flight
    condition (built and cached on first use, ~20-40 s)."""
    from .feature_map import FeatureMap
    from .feature_map_build import cache_path, load_or_build
    if path:
        try:
            return FeatureMap.load(path)
        except (OSError, ValueError, KeyError) as e:
            raise BagError(f"cannot read feature map {path}: {e}") from None
    cfg = HumsConfig()
    p = cache_path(cfg.advance_ratio, cfg.thrust_coefficient_over_solidity)
    if not p.is_file() and progress is not None:
        progress(f"building the fault feature map (once; cached in {p.parent}) ...")
    return load_or_build(cfg.advance_ratio, cfg.thrust_coefficient_over_solidity)


def _decode_truth(diag_msgs, path) -> GroundTruth:
    arrays = []
    for m in diag_msgs:
        try:
            arrays.append(bag_io.deserialize_cdr(m.msg, m.msgtype))
        except ValueError as e:
            raise BagError(f"{path}: corrupt {m.msgtype} message at t={m.t_ns} ns: {e}") from None
    truth = bag_io.truth_from_diagnostics(arrays)
    if not truth.segments:
        raise BagError(f"{path}: no '{bag_io.TRUTH_STATUS}' status on {bag_io.DIAGNOSTICS}: "
                       "no ground truth to score against (not recorded from rotor_sim_node)")
    return truth


def _check_flight(res: BagResult, truth, config: HumsConfig):
    seg = truth.final
    if seg is None:
        return
    mu, ct = seg.advance_ratio, seg.thrust_coefficient_over_solidity
    if (math.isfinite(mu) and abs(mu - config.advance_ratio) > 1e-6) or \
            (math.isfinite(ct) and abs(ct - config.thrust_coefficient_over_solidity) > 1e-6):
        res.notes.append(f"flight condition mu {mu:g}, C_T/sigma {ct:g} differs from the "
                         f"feature map's ({config.advance_ratio:g}, "
                         f"{config.thrust_coefficient_over_solidity:g})")


def evaluate_bag(path, feature_map, config: HumsConfig | None = None, *, chunk: int = DEFAULT_CHUNK,
                 features=None, verdicts=None) -> BagResult:
    """Offline evaluation of one bag (see the module docstring).

    ``features(msg, truth)`` / ``verdicts(msg, truth)``: optional sinks of the
    HarmonicFeatures (one per revolution) and HumsVerdict (one per verdict step) records.
    Raises :class:`BagError` (one line) for a bad bag or one without ground truth.
    """
    config = config or HumsConfig()
    t0 = time.perf_counter()
    core = HumsCore(config, feature_map=feature_map)
    rec = FeatureRecorder(core) if (features or verdicts) else None
    tip: list = []
    loads: list = []
    hub: list = []
    diag: list = []
    out_f: list = []
    out_v: list = []
    steps = []
    n_msgs = 0

    def flush(final=False):
        try:
            core.add_serialized(tip, loads, hub)
        except (ValueError, IndexError, UnicodeDecodeError, KeyError) as e:
            raise BagError(f"{path}: undecodable rotor message: {e}") from None
        tip.clear()
        loads.clear()
        hub.clear()
        batch = core.process(final=final)
        if batch is None or batch.rev.size == 0:
            return
        v = core.evaluate()
        label = verdict_label(v.state, v.isolation)
        conf = (v.isolation.best.probability if v.state in FAULT_STATES and v.isolation
                and v.isolation.best else math.nan)
        steps.append(Step(int(core.last_stamp_ns), int(batch.rev[-1]), v.state, label, conf))
        if rec is not None:
            out_f.extend(rec.features(batch))
            out_v.append(rec.verdict(v))

    with bag_io.BagReader(path) as r:
        info = r.info
        assert info is not None                     # set by opening the reader
        for m in r.messages(raw=True):
            n_msgs += 1
            t = m.topic
            if t == bag_io.TIP_STATE:
                tip.append(m.msg)
                if len(tip) >= chunk:
                    flush()
            elif t == bag_io.BLADE_LOADS:
                loads.append(m.msg)
            elif t == bag_io.HUB_WRENCH:
                hub.append(m.msg)
            elif t == bag_io.DIAGNOSTICS:
                diag.append(m)
        flush(final=True)
    truth = _decode_truth(diag, info.path)
    res = BagResult(bag_name(path), str(info.path), "offline", truth.label, truth.onset_ns,
                    truth.onset_revolution, info.start_ns, steps=steps, messages=n_msgs)
    res.revolutions = core.revolutions
    res.skipped = sum(core.skipped.values())
    res.message = core.evaluate().message
    if core.map_state != "ready":
        res.notes.append(f"feature map {core.map_state}")
    _check_flight(res, truth, config)
    score(res, truth)
    for msg in out_f:
        features(msg, truth)
    for msg in out_v:
        verdicts(msg, truth)
    res.wall_s = time.perf_counter() - t0
    return res


# ------------------------------------------------------------------------------ report
@dataclass
class Evaluation:
    results: list
    mode: str
    config: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return bool(self.results) and all(r.ok for r in self.results)

    @property
    def revolutions(self) -> int:
        return sum(r.revolutions for r in self.results)

    @property
    def wall_s(self) -> float:
        return sum(r.wall_s for r in self.results)

    @property
    def revs_per_s(self) -> float:
        return self.revolutions / self.wall_s if self.wall_s > 0 else math.nan

    def confusion(self):
        """``(labels, matrix)``: rows truth, columns final verdict; labels are the truth
        labels (healthy first, then in order of appearance) and then any other verdict."""
        labels = []
        for r in sorted(self.results, key=lambda r: r.truth != HEALTHY):
            if r.truth not in labels:
                labels.append(r.truth)
        if HEALTHY not in labels:
            labels.insert(0, HEALTHY)
        for r in self.results:
            if r.verdict not in labels:
                labels.append(r.verdict)
        idx = {lab: i for i, lab in enumerate(labels)}
        m = [[0] * len(labels) for _ in labels]
        for r in self.results:
            m[idx[r.truth]][idx[r.verdict]] += 1
        return labels, m

    def to_dict(self) -> dict:
        labels, m = self.confusion()
        return {"mode": self.mode, "ok": self.ok, "config": self.config,
                "revolutions": self.revolutions, "wall_s": self.wall_s,
                "revolutions_per_s": self.revs_per_s,
                "confusion": {"labels": [label_text(x) for x in labels], "matrix": m},
                "bags": [r.to_dict() for r in self.results]}


def _fmt_conf(c) -> str:
    return "   –  " if c is None or (isinstance(c, float) and math.isnan(c)) else f"{c:6.3f}"


def result_line(r: BagResult, width: int = 24) -> str:
    if r.truth == HEALTHY:
        det = "–"
    elif r.detection_s is None:
        det = "never"
    else:
        det = f"{r.detection_s:5.2f} s ({r.detection_revs} revs)"
    state = "" if r.state in ("fault", "healthy") else f" [{r.state}]"
    fa = f", {r.false_alarms} false alarm(s)" if r.false_alarms else ""
    return (f"{r.name:<{width}} truth {label_text(r.truth):<{width}} verdict "
            f"{label_text(r.verdict) + state:<{width}} conf {_fmt_conf(r.confidence)}  "
            f"detect {det:<17} {r.revolutions:3d} revs ({r.skipped} skipped{fa})  "
            f"{'ok' if r.ok else 'WRONG'}")


def confusion_lines(ev: Evaluation) -> list:
    labels, m = ev.confusion()
    names = [label_text(x) for x in labels]
    w = max(len(n) for n in names) + 4
    head = " " * w + " ".join(f"{i:>3d}" for i in range(len(labels)))
    lines = ["confusion matrix (rows: truth, columns: final verdict; '.' = 0)", head]
    for i, n in enumerate(names):
        cells = " ".join(f"{v:>3d}" if v else "  ." for v in m[i])
        lines.append(f"{i:>2d} {n:<{w - 3}}" + cells)
    return lines


def summary_line(ev: Evaluation) -> str:
    n_ok = sum(r.ok for r in ev.results)
    dets = [r.detection_s for r in ev.results if r.detection_s is not None]
    det = (f"; time to detection mean {sum(dets) / len(dets):.2f} s, max {max(dets):.2f} s"
           if dets else "")
    speed = (f"{ev.revolutions} revolutions in {ev.wall_s:.2f} s wall: "
             f"{ev.revs_per_s:.0f} revolutions/s" if ev.mode == "offline" else
             f"{ev.revolutions} revolutions replayed in {ev.wall_s:.1f} s wall")
    return (f"{ev.mode}: {n_ok}/{len(ev.results)} verdicts right{det}; {speed}")


# ------------------------------------------------------------------------------ dataset
def evaluate_offline(paths, feature_map, config: HumsConfig | None = None, *,
                     chunk: int = DEFAULT_CHUNK, features=None, verdicts=None,
                     on_result=None) -> Evaluation:
    """:func:`evaluate_bag` over ``paths``; ``features(name, msg, truth)``,
    ``verdicts(name, msg, truth)`` receive the records, ``on_result(BagResult)`` each
    result as it is ready."""
    config = config or HumsConfig()
    results = []
    for p in paths:
        name = bag_name(p)
        f = (lambda msg, truth, n=name: features(n, msg, truth)) if features else None
        v = (lambda msg, truth, n=name: verdicts(n, msg, truth)) if verdicts else None
        r = evaluate_bag(p, feature_map, config, chunk=chunk, features=f, verdicts=v)
        results.append(r)
        if on_result:
            on_result(r)
    return Evaluation(results, "offline", _config_dict(config))


def _config_dict(config: HumsConfig) -> dict:
    return {"average_revs": config.average_revs, "learn_revs": config.learn_revs,
            "baseline": config.baseline, "advance_ratio": config.advance_ratio,
            "thrust_coefficient_over_solidity": config.thrust_coefficient_over_solidity}


def dataset_throughput(paths=None, feature_map=None) -> dict:
    """Offline evaluation throughput over the dataset (for the benchmark):
    ``{'bags', 'revolutions', 'wall_s', 'revolutions_per_s', 'right'}``."""
    paths = expand_inputs(paths or [])
    fm = feature_map or load_feature_map()
    ev = evaluate_offline(paths, fm)
    return {"bags": len(ev.results), "revolutions": ev.revolutions, "wall_s": ev.wall_s,
            "revolutions_per_s": ev.revs_per_s, "right": sum(r.ok for r in ev.results)}
