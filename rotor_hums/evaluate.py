"""Scoring the HUMS against recorded bags (``rotor_evaluate``); ROS-free.

**Offline** (:func:`evaluate_bag`): a bag's messages are read as raw CDR in bag-time order
and fed into a :class:`~rotor_hums.core.HumsCore` (baseline learned from the first
``learn_revs`` revolutions, the fault feature map at the default flight condition; the
flight condition topic when the bag has it) in chunks of ``chunk`` sample instants; after
every chunk that completes a revolution the verdict is taken, so the verdict history has
(at least) one entry per revolution.

**Live** (:func:`rotor_hums.ros.live_evaluate.evaluate_live`, the ROS wing): the bag is
replayed with the ROS wing's ``BagReplayer`` (``rate`` x real time, its ``/clock``) into a
:class:`~rotor_hums.ros.hums_node.HumsNode` running in the same process with
``use_sim_time`` on a private ROS domain; its ``/diagnostics`` fault-isolation statuses
are captured and scored the same way.

**Scoring** (:func:`score`). The truth is the sim's own ``rotor_sim: ground truth`` status
recorded in the bag (:func:`rotor_sim.bag_io.ground_truth`: one fault or several, each
with its kind and blades) and is only used here, never by the HUMS. A verdict is its state
and its findings (``Verdict.findings``: each a set of candidate ``kinds`` -- one when the
HUMS is sure, several for an ambiguity group -- on a set of ``blades``), kept in a
:class:`Step` as ``(kinds, blades)`` pairs. A bag is **right** when its final verdict
matches the final truth (:func:`match_findings`): a healthy truth wants state
``healthy`` and no finding; a faulted truth wants a state naming a fault (``fault`` or
``poor_match``) and every true fault ``(kind, blades)`` matched by its own finding with the
same blades whose ``kinds`` contain the true kind, with no finding left over. It is **right,
ambiguous** when a matching finding names more than one kind. The *time to detection* is
the bag time from the fault onset to the first verdict after it from which the verdict is
right and stays so to the end of the bag. A bag whose flight condition changes carries it
on ``/rotor/flight_condition``; the offline feed and the live replay pass it to the HUMS
(bags recorded before that topic existed are fed without it).

The confusion matrix counts final verdicts over ``(kind, blade set)`` labels, ``healthy``
included; the throughput is revolutions processed per second of wall time over all bags
(reading, decoding, fitting, verdicts).
"""
from __future__ import annotations

import itertools
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from rotor_sim import bag_io, wire
from rotor_sim.bag_io import BagError
from rotor_sim.install_paths import share_dirs
from rotor_sim.truth import GroundTruth
from rotor_sim.wire import TASK_DATA, TASK_ISOLATION

from .core import HumsCore
from .hums_config import HumsConfig
from .records import FAULT_STATES, FeatureRecorder, label_text
from .reports import finding_key

HEALTHY = ("healthy", ())
UNKNOWN = ("unknown", ())
#: the HUMS statuses read here, matched by task (``wire.task_of``): any node name, and bags
#: recorded before the rename (``rotor_hums: fault isolation``) read the same
ISOLATION_STATUS = TASK_ISOLATION
DATA_STATUS = TASK_DATA
DEFAULT_CHUNK = 16


def finding_keys(i: int) -> tuple:
    """``(kinds key, blades key, confidence key)`` of finding ``i`` (1-based) on the
    fault-isolation status (:func:`rotor_hums.reports.finding_key`)."""
    return tuple(finding_key(i, f) for f in ("kinds", "blades", "confidence"))


# ------------------------------------------------------------------------------ results
@dataclass
class Step:
    """One verdict in time: bag time (ns), newest revolution, state, label, confidence and
    findings.

    ``findings``: ``((kinds, blades), ...)``, each ``kinds`` a tuple of fault kinds (one:
    sure; several: an ambiguity group) and ``blades`` a sorted tuple of 1-based blades; the
    label is derived from them when not given (:func:`findings_label`).
    """

    t_ns: int
    revolution: int
    state: str
    label: tuple | None = None
    confidence: float = math.nan
    findings: tuple | None = None

    def __post_init__(self):
        if self.findings is None:                 # a label alone: one sure finding
            lab = self.label
            self.findings = () if lab is None or lab in (HEALTHY, UNKNOWN) else \
                tuple(((k,), tuple(sorted(b))) for k, b in _faults_of(lab))
        else:
            self.findings = tuple((tuple(k), tuple(sorted(int(x) for x in b)))
                                  for k, b in self.findings)
        if self.label is None:
            self.label = findings_label(self.state, self.findings)


def _faults_of(label) -> list:
    """``[(kind, blades), ...]`` of a truth or verdict label (one fault or several)."""
    if label in (HEALTHY, UNKNOWN):
        return []
    if len(label) == 2 and isinstance(label[0], str):
        return [(label[0], tuple(label[1]))]
    return [(k, tuple(b)) for k, b in label]


def canonical_label(label) -> tuple:
    """A label with its faults in a fixed order (several faults: sorted by kind, blades),
    so a truth and a verdict naming the same faults in another order compare equal."""
    if label in (HEALTHY, UNKNOWN) or (len(label) == 2 and isinstance(label[0], str)):
        return label
    return tuple(sorted((k, tuple(b)) for k, b in label))


def findings_label(state: str, findings) -> tuple:
    """The label of a verdict: ``('healthy', ())`` when healthy, ``('unknown', ())``
    without findings, ``(kinds, blades)`` for one finding (several kinds joined with
    ``|``), a tuple of those for several."""
    if state == "healthy" and not findings:
        return HEALTHY
    if not findings:
        return UNKNOWN
    labs = tuple(("|".join(k), tuple(b)) for k, b in findings)
    return labs[0] if len(labs) == 1 else canonical_label(labs)


def verdict_findings(v) -> tuple:
    """``((kinds, blades), ...)`` of a :class:`~rotor_hums.monitor.verdict.Verdict`'s findings."""
    return tuple((tuple(f.kinds), tuple(sorted(int(b) for b in f.blades)))
                 for f in (v.findings or ()))


def match_findings(truth_faults, findings) -> tuple:
    """Whether ``findings`` name exactly the true faults (the scoring rule, module
    docstring).

    Parameters
    ----------
    truth_faults : sequence of (str, tuple of int)
        The true ``(kind, blades)`` pairs.
    findings : sequence of (tuple of str, tuple of int)
        ``(kinds, blades)`` of each finding.

    Returns
    -------
    tuple
        ``(right, ambiguous_kinds)``: ``right`` when every true fault has its own finding
        with the same blades whose kinds contain the true kind and no finding is left
        over; ``ambiguous_kinds`` the kinds of the matching findings that name more than
        one (empty when sure or wrong).
    """
    want = [(k, tuple(sorted(b))) for k, b in truth_faults]
    got = [(tuple(k), tuple(sorted(b))) for k, b in findings]
    if len(want) != len(got):
        return False, ()
    for perm in itertools.permutations(got):
        if all(kind in kinds and blades == fb
               for (kind, blades), (kinds, fb) in zip(want, perm)):
            return True, tuple(kinds for kinds, _ in perm if len(kinds) > 1)
    return False, ()


def step_right(step: Step, truth_faults) -> tuple:
    """``(right, ambiguous_kinds)`` of one verdict against the true faults (empty:
    healthy)."""
    if not truth_faults:
        return (step.state == "healthy" and not step.findings), ()
    if step.state not in FAULT_STATES:
        return False, ()
    return match_findings(truth_faults, step.findings)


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
    ambiguous: tuple = ()                      # kinds groups of the right, ambiguous findings
    findings: tuple = ()                       # final verdict's ((kinds, blades), ...)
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
        d["outcome"] = self.outcome
        d["findings"] = [{"kinds": list(k), "blades": list(b)} for k, b in self.findings]
        d["confidence"] = None if math.isnan(self.confidence) else self.confidence
        d["steps"] = [{"t_s": (s.t_ns - self.start_ns) * 1e-9, "revolution": s.revolution,
                       "state": s.state, "verdict": label_text(s.label),
                       "confidence": None if math.isnan(s.confidence) else s.confidence}
                      for s in self.steps]
        return d

    @property
    def outcome(self) -> str:
        """``right``, ``right (ambiguous: a|b, ...)`` or ``wrong``."""
        if not self.ok:
            return "wrong"
        if self.ambiguous:
            return "right (ambiguous: " + ", ".join("|".join(k) for k in self.ambiguous) + ")"
        return "right"


def score(res: BagResult, truth) -> BagResult:
    """Fill ``ok``, ``ambiguous``, the final verdict, time to detection and false alarms
    from ``res.steps`` and the bag's :class:`~rotor_sim.bag_io.GroundTruth` (the rule of
    the module docstring, :func:`step_right`)."""
    steps = res.steps
    if steps:
        last = steps[-1]
        res.verdict, res.state, res.confidence = last.label, last.state, last.confidence
        res.findings = last.findings
    final = truth.final
    want = [(f.kind, tuple(f.blades)) for f in final.faults] if final is not None else []
    res.ok, res.ambiguous = step_right(steps[-1], want) if steps else (False, ())
    res.false_alarms = sum(1 for s in steps if s.findings
                           and (truth.at(s.t_ns) is None or truth.at(s.t_ns).healthy))
    onset = truth.onset_ns
    if onset is not None and res.ok:
        first = None
        for s in reversed(steps):
            if not step_right(s, want)[0] or s.t_ns < onset:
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


#: environment variable naming another dataset directory (bags with metadata.yaml)
DATASET_ENV = "SH60_ROTOR_BAGS"


def default_dataset_dirs() -> list:
    """Where the reference dataset is looked for: ``$SH60_ROTOR_BAGS``, then
    :func:`rotor_sim.install_paths.share_dirs` of ``bags`` (the source tree's ``bags/``, the
    installed ``share/sh60_rotor/bags`` of the ament index and this interpreter)."""
    dirs = [Path(os.environ[DATASET_ENV])] if os.environ.get(DATASET_ENV) else []
    return dirs + [d for d in share_dirs("bags") if d not in dirs]


def default_dataset() -> Path:
    for d in default_dataset_dirs():
        if d.is_dir() and any(d.glob("*/metadata.yaml")):
            return d
    raise BagError("no reference dataset found (looked in "
                   + ", ".join(str(d) for d in default_dataset_dirs()) + "); name the bags "
                   f"or set {DATASET_ENV} to a directory of them")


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
    """What the HUMS scores with: the map ``path`` (.npz), or -- as ``hums_node`` with its
    default ``feature_map_envelope`` -- the feature atlas over the flight envelope
    (:func:`rotor_hums.maps.atlas_build.load_or_build_atlas`: every condition's map from the
    cache, built and cached on first use, minutes)."""
    from .maps.atlas_build import grid_conditions, load_or_build_atlas
    from .maps.cache import cache_path
    from .maps.feature_map import FeatureMap
    if path:
        try:
            return FeatureMap.load(path)
        except (OSError, ValueError, KeyError) as e:
            raise BagError(f"cannot read feature map {path}: {e}") from None
    missing = [c for c in grid_conditions() if not cache_path(*c).is_file()]
    if missing and progress is not None:
        progress(f"building the feature atlas: {len(missing)} flight condition(s) "
                 f"(once; cached in {cache_path(*missing[0]).parent}) ...")
    return load_or_build_atlas()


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


def _check_flight(res: BagResult, truth, config: HumsConfig, on_wire: bool = False):
    """A note when the bag's flight condition differs from the configured one and the
    bag does not carry it on ``/rotor/flight_condition`` (``on_wire``)."""
    seg = truth.final
    if seg is None or on_wire:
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
    flight: list = []
    diag: list = []
    out_f: list = []
    out_v: list = []
    steps = []
    n_msgs = 0

    def flush(final=False):
        try:
            core.add_serialized(tip, loads, hub, flight=flight)
        except (ValueError, IndexError, UnicodeDecodeError, KeyError) as e:
            raise BagError(f"{path}: undecodable rotor message: {e}") from None
        tip.clear()
        loads.clear()
        hub.clear()
        flight.clear()
        batch = core.process(final=final)
        if batch is None or batch.rev.size == 0:
            return
        v = core.evaluate()
        named = v.state in FAULT_STATES           # findings count only when a fault is named
        found = verdict_findings(v) if named else ()
        conf = min((float(f.probability) for f in v.findings), default=math.nan) \
            if named else math.nan
        steps.append(Step(int(core.last_stamp_ns), int(batch.rev[-1]), v.state,
                          confidence=conf, findings=found))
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
            elif t == wire.FLIGHT_CONDITION:
                flight.append(m.msg)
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
    _check_flight(res, truth, config, wire.FLIGHT_CONDITION in info.topics)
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
            if canonical_label(r.truth) not in labels:
                labels.append(canonical_label(r.truth))
        if HEALTHY not in labels:
            labels.insert(0, HEALTHY)
        for r in self.results:
            if canonical_label(r.verdict) not in labels:
                labels.append(canonical_label(r.verdict))
        idx = {lab: i for i, lab in enumerate(labels)}
        m = [[0] * len(labels) for _ in labels]
        for r in self.results:
            m[idx[canonical_label(r.truth)]][idx[canonical_label(r.verdict)]] += 1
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
            f"{r.outcome}")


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
    n_amb = sum(bool(r.ok and r.ambiguous) for r in ev.results)
    n_wrong = len(ev.results) - n_ok
    dets = [r.detection_s for r in ev.results if r.detection_s is not None]
    det = (f"; time to detection mean {sum(dets) / len(dets):.2f} s, max {max(dets):.2f} s"
           if dets else "")
    speed = (f"{ev.revolutions} revolutions in {ev.wall_s:.2f} s wall: "
             f"{ev.revs_per_s:.0f} revolutions/s" if ev.mode == "offline" else
             f"{ev.revolutions} revolutions replayed in {ev.wall_s:.1f} s wall")
    return (f"{ev.mode}: {n_ok}/{len(ev.results)} verdicts right ({n_amb} of them "
            f"ambiguous), {n_wrong} wrong{det}; {speed}")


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
