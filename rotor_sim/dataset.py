"""The reference bag dataset: scenarios, their node parameters, manifest (no ROS imports).

One scenario per bag: the healthy rotor and each of the twelve fault kinds, at the
default flight condition (mu 0.3, C_T/sigma 0.0726), and two extended scenarios
(:data:`FLIGHT_RAMP`: the healthy rotor through flight-condition changes;
:data:`TWO_FAULTS`: two faults at once), all seen through the sensors of
``config/params_dataset_sensors.yaml``: modest noise on every channel (the realistic
levels of ``config/params_noisy_sensors.yaml`` x 0.15, so that the three small cracks are
detectable and isolable within the bag's 32 faulted revolutions), +-0.2 % rotor-speed
drift, 1 % dropped sample instants. A fault bag streams the healthy rotor for
``healthy_revs`` revolutions; the fault is then set through the node's ``faults``
parameter and switched in by the node at the boundary of revolution ``healthy_revs``, and
``fault_revs`` faulted revolutions follow. The fault's blade(s) and magnitude come from
``config/fault_<kind>.yaml`` (paper magnitudes; blades spread over 1-4). Each scenario has
its own fixed seed. A scenario's timeline is :meth:`Scenario.timeline`: the parameter
changes (faults, flight condition) and the revolution whose first sample streams each.

* ``healthy_flight_ramp``: the healthy rotor, ``healthy_revs`` revolutions at mu 0.30 /
  C_T/sigma 0.0726, then a ramp set through ``advance_ratio`` and
  ``thrust_coefficient_over_solidity`` at revolution boundaries: mu +0.005 and C_T/sigma
  +0.00074 every 2 revolutions up to mu 0.35 / C_T/sigma 0.080 (10 steps, 20
  revolutions), then a step of mu to 0.25 (C_T/sigma stays 0.080) held for 16 revolutions.
* ``two_faults``: ``chordwise_imbalance`` on blade 2 and ``friction_pitch_control`` on
  blade 4 at the paper magnitudes (``config/scenario_two_faults.yaml``), switched in
  together (one ``faults`` change) after the healthy revolutions.
* ``torsion_crack_off_grid``: the torsion crack of ``config/fault_torsion_crack.yaml`` at
  mu 0.22 / C_T/sigma 0.065 (:data:`OFF_GRID_FLIGHT`, set at start-up), between the feature
  atlas's grid nodes, so the HUMS judges with interpolated signatures.
* ``stiffness_defect_mu_ramp``: the stiffness defect of
  ``config/fault_stiffness_defect.yaml`` switched in at the default condition, then mu
  stepped 0.31 ... 0.36 every 2 revolutions from 4 revolutions after the onset
  (:data:`FAULT_RAMP_ADVANCE_RATIOS`), the last held 16 revolutions.

:mod:`rotor_sim.ros.capture` streams a scenario through the real :class:`RotorSimNode` code
(its own block publishing into serialising sinks, in simulated time, flat out) and
:mod:`rotor_sim.cli.make_dataset` writes the bags and this module's manifest.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .bag_io import RECORD_TOPICS
from .baseline import config_dir
from .faults import FAULT_KINDS
from .flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA
from .sim_params import params_file_parameters
from .wire import FLIGHT_CONDITION, FLIGHT_CONDITION_TYPE, SIM_NODE

#: stamp of sample 0 of every bag: 2026-01-01T00:00:00Z (fixed, for determinism)
EPOCH_NS = 1_767_225_600 * 1_000_000_000
HEALTHY_REVS = 16
FAULT_REVS = 32
SEED_BASE = 1
NOISE_FILE = "params_dataset_sensors.yaml"
#: why the dataset's sensors are quieter than params_noisy_sensors.yaml (for the README)
NOISE_RATIONALE = (
    "the realistic levels of `config/params_noisy_sensors.yaml` (tip 1 mm, hub 50 N, ...) "
    "scaled by 0.15: the three cracks change the tip response by ~0.25 mm and the loads by "
    "a few N, below that noise for the 32 faulted revolutions a bag holds (the HUMS calls "
    "them healthy); at these levels every scenario is detectable and isolable, kind and "
    "blade, by `rotor_evaluate` (HUMS defaults: 8-revolution averages, baseline learned "
    "from the first 16)")
HEALTHY = "healthy"
DATASET_FORMAT = 2
#: the extended scenarios
FLIGHT_RAMP = "healthy_flight_ramp"
TWO_FAULTS = "two_faults"
#: the two-fault scenario's parameters (also a params file to run the sim with)
TWO_FAULTS_FILE = "scenario_two_faults.yaml"
#: the flight ramp: from the default condition (DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA)
#: to RAMP_END in RAMP_STEPS equal steps of both, one every RAMP_STEP_REVS revolutions ...
RAMP_END = (0.35, 0.080)
RAMP_STEPS = 10
RAMP_STEP_REVS = 2
#: ... then the step: mu to STEP_ADVANCE_RATIO (C_T/sigma kept), held STEP_HOLD_REVS
STEP_ADVANCE_RATIO = 0.25
STEP_HOLD_REVS = 16
#: a fault off the feature atlas's grid nodes (mu 0.1 / 0.2 / 0.3 / 0.4 by C_T/sigma 0.06 /
#: 0.0726 / 0.09): the flight condition the node starts at
OFF_GRID = "torsion_crack_off_grid"
OFF_GRID_KIND = "torsion_crack"
OFF_GRID_FLIGHT = {"advance_ratio": 0.22, "thrust_coefficient_over_solidity": 0.065}
#: a fault during a mu ramp: mu set to each value, one every FAULT_RAMP_STEP_REVS revolutions
#: from FAULT_RAMP_START_REVS after the onset (C_T/sigma kept), the last held STEP_HOLD_REVS
FAULT_RAMP = "stiffness_defect_mu_ramp"
FAULT_RAMP_KIND = "stiffness_defect"
FAULT_RAMP_ADVANCE_RATIOS = (0.31, 0.32, 0.33, 0.34, 0.35, 0.36)
FAULT_RAMP_START_REVS = 4
FAULT_RAMP_STEP_REVS = 2
#: the scenarios streamed at more than the default flight condition (README, tests)
EXTENDED = (FLIGHT_RAMP, TWO_FAULTS, OFF_GRID, FAULT_RAMP)


@dataclass(frozen=True)
class Scenario:
    """One bag.

    Attributes
    ----------
    name : str
    kind : str or None
        The single fault kind; None for a healthy rotor or several faults (``kinds``).
    settings : dict
        The faults' own node parameters (``<kind>.blade`` / ``track_split.blades``,
        ``.magnitude``, ``.location``), set at start-up with the faults inactive.
    seed : int
    kinds : tuple of str
        Fault kinds switched in together (several faults); empty for one or none.
    flight_changes : tuple of (int, dict)
        ``(revolutions after the healthy start, {parameter: value})``: flight-condition
        changes, in order.
    tail_revs : int or None
        Revolutions after the last change (None: the dataset's ``fault_revs``).
    start_flight : dict
        Flight-condition parameters set at start-up (``advance_ratio``,
        ``thrust_coefficient_over_solidity``); empty: the default condition.
    description : str
        What the bag shows, for the manifest and README.
    """

    name: str
    kind: str | None
    settings: dict = field(default_factory=dict)
    seed: int = SEED_BASE
    kinds: tuple = ()
    flight_changes: tuple = ()
    tail_revs: int | None = None
    start_flight: dict = field(default_factory=dict)
    description: str = ""

    @property
    def fault_kinds(self) -> tuple:
        """Every fault kind switched in (empty: healthy throughout)."""
        return tuple(self.kinds) or ((self.kind,) if self.kind else ())

    def blades_of(self, kind: str) -> tuple:
        """The blade(s) of one of its faults (1-based)."""
        default = FAULT_KINDS[kind].default_blades
        if kind == "track_split":
            return tuple(self.settings.get("track_split.blades", default))
        return (int(self.settings.get(f"{kind}.blade", default[0])),)

    def magnitude_of(self, kind: str) -> float:
        """The magnitude of one of its faults, in the kind's unit."""
        return float(self.settings.get(f"{kind}.magnitude",
                                       FAULT_KINDS[kind].default_magnitude))

    @property
    def blades(self) -> tuple:
        """The faulted blades (several faults: all of them, sorted)."""
        return tuple(sorted({b for k in self.fault_kinds for b in self.blades_of(k)}))

    @property
    def magnitude(self):
        """The single fault's magnitude (None: healthy or several faults)."""
        return self.magnitude_of(self.kind) if self.kind else None

    @property
    def unit(self) -> str:
        return FAULT_KINDS[self.kind].unit if self.kind else ""

    @property
    def fault_label(self) -> str:
        """``healthy``, the kind, or the kinds joined with `` & ``."""
        return " & ".join(self.fault_kinds) or HEALTHY

    def faults(self) -> list:
        """One ``{kind, blades, magnitude, unit}`` per fault, in ``faults`` order."""
        return [{"kind": k, "blades": list(self.blades_of(k)),
                 "magnitude": self.magnitude_of(k), "unit": FAULT_KINDS[k].unit}
                for k in self.fault_kinds]

    def timeline(self, healthy_revs: int = HEALTHY_REVS, fault_revs: int = FAULT_REVS):
        """The scenario's parameter changes and length.

        Parameters
        ----------
        healthy_revs, fault_revs : int
            Revolutions before the first change and (default) after the last.

        Returns
        -------
        changes : list of (int, dict)
            ``(revolution, {parameter: value})``, revolutions increasing: the faults
            (``faults``) at ``healthy_revs``, the flight changes after it.
        total_revs : int
            Revolutions recorded.
        """
        changes = []
        if self.fault_kinds:
            changes.append((int(healthy_revs), {"faults": list(self.fault_kinds)}))
        for off, params in self.flight_changes:
            changes.append((int(healthy_revs) + int(off), dict(params)))
        if not changes:
            return [], int(healthy_revs) + int(fault_revs)
        tail = int(fault_revs) if self.tail_revs is None else int(self.tail_revs)
        return changes, changes[-1][0] + tail


def flight_ramp_changes() -> tuple:
    """The flight changes of :data:`FLIGHT_RAMP`: ``((revolutions after the healthy start,
    {advance_ratio, thrust_coefficient_over_solidity}), ...)`` (see the module docstring);
    values rounded to 1e-6 so they read as written (0.315, not 0.31500000000000006)."""
    mu0, ct0 = DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA
    mu1, ct1 = RAMP_END
    out = []
    for k in range(1, RAMP_STEPS + 1):
        out.append(((k - 1) * RAMP_STEP_REVS, {
            "advance_ratio": round(mu0 + (mu1 - mu0) * k / RAMP_STEPS, 6),
            "thrust_coefficient_over_solidity": round(ct0 + (ct1 - ct0) * k / RAMP_STEPS, 6)}))
    out.append((RAMP_STEPS * RAMP_STEP_REVS, {"advance_ratio": STEP_ADVANCE_RATIO}))
    return tuple(out)


def _ros_parameters(path: Path) -> dict:
    params = params_file_parameters(yaml.safe_load(path.read_text()) or {})
    if not params:
        raise ValueError(f"{path}: no ros__parameters section for {SIM_NODE}")
    return params


def sensor_parameters(cfg: Path | None = None) -> dict:
    """The noisy-sensor settings (noise.*, drift, drops) without the seed."""
    p = _ros_parameters((cfg or config_dir()) / NOISE_FILE)
    p.pop("seed", None)
    return p


def _fault_settings(params: dict, kinds) -> dict:
    return {k: v for k, v in params.items() if any(k.startswith(f + ".") for f in kinds)}


def scenarios(cfg: Path | None = None, seed_base: int = SEED_BASE) -> list[Scenario]:
    """Healthy first, then the fault kinds in Table 1 order (``FAULT_KINDS``), then
    :data:`FLIGHT_RAMP`, :data:`TWO_FAULTS`, :data:`OFF_GRID` and :data:`FAULT_RAMP`; seeds
    ``seed_base + i`` in that order."""
    cfg = cfg or config_dir()
    out = [Scenario(HEALTHY, None, {}, seed_base,
                    description="the healthy rotor at the default flight condition")]
    for i, kind in enumerate(FAULT_KINDS, start=1):
        p = _ros_parameters(cfg / f"fault_{kind}.yaml")
        out.append(Scenario(kind, kind, _fault_settings(p, [kind]), seed_base + i,
                            description=f"{kind} switched in after the healthy revolutions"))
    i = len(FAULT_KINDS) + 1
    ramp = flight_ramp_changes()
    mu1, ct1 = RAMP_END
    out.append(Scenario(
        FLIGHT_RAMP, None, {}, seed_base + i, flight_changes=ramp, tail_revs=STEP_HOLD_REVS,
        description=(
            f"the healthy rotor through flight-condition changes set by parameters at "
            f"revolution boundaries: mu {DEFAULT_ADVANCE_RATIO:g} -> {mu1:g} and C_T/sigma "
            f"{DEFAULT_CT_SIGMA:g} -> {ct1:g} in {RAMP_STEPS} steps, one every "
            f"{RAMP_STEP_REVS} revolutions, then mu stepped to {STEP_ADVANCE_RATIO:g} "
            f"(C_T/sigma {ct1:g}) for {STEP_HOLD_REVS} revolutions")))
    p = _ros_parameters(cfg / TWO_FAULTS_FILE)
    kinds = tuple(p.get("faults") or ())
    if len(kinds) < 2:
        raise ValueError(f"{cfg / TWO_FAULTS_FILE}: faults must list two kinds, got {kinds}")
    two = Scenario(TWO_FAULTS, None, _fault_settings(p, kinds), seed_base + i + 1,
                   kinds=kinds)
    out.append(dataclasses.replace(two, description="; ".join(
        f"{f['kind']} on blade {','.join(map(str, f['blades']))} ({f['magnitude']:g} "
        f"{f['unit']})" for f in two.faults()) + ", switched in together after the healthy "
        "revolutions"))
    i += 2
    p = _ros_parameters(cfg / f"fault_{OFF_GRID_KIND}.yaml")
    mu, ct = OFF_GRID_FLIGHT["advance_ratio"], OFF_GRID_FLIGHT["thrust_coefficient_over_solidity"]
    out.append(Scenario(
        OFF_GRID, OFF_GRID_KIND, _fault_settings(p, [OFF_GRID_KIND]), seed_base + i,
        start_flight=dict(OFF_GRID_FLIGHT),
        description=(f"{OFF_GRID_KIND} switched in after the healthy revolutions, all at mu "
                     f"{mu:g} / C_T/sigma {ct:g}, between the feature atlas's grid nodes")))
    p = _ros_parameters(cfg / f"fault_{FAULT_RAMP_KIND}.yaml")
    steps = tuple((FAULT_RAMP_START_REVS + k * FAULT_RAMP_STEP_REVS, {"advance_ratio": mu})
                  for k, mu in enumerate(FAULT_RAMP_ADVANCE_RATIOS))
    out.append(Scenario(
        FAULT_RAMP, FAULT_RAMP_KIND, _fault_settings(p, [FAULT_RAMP_KIND]), seed_base + i + 1,
        flight_changes=steps, tail_revs=STEP_HOLD_REVS,
        description=(
            f"{FAULT_RAMP_KIND} switched in at the default condition, then mu stepped "
            f"{FAULT_RAMP_ADVANCE_RATIOS[0]:g} ... {FAULT_RAMP_ADVANCE_RATIOS[-1]:g} every "
            f"{FAULT_RAMP_STEP_REVS} revolutions from {FAULT_RAMP_START_REVS} revolutions "
            f"after the onset (C_T/sigma kept), the last held {STEP_HOLD_REVS} revolutions")))
    return out


def scenario(name: str, cfg: Path | None = None, seed_base: int = SEED_BASE) -> Scenario:
    for s in scenarios(cfg, seed_base):
        if s.name == name:
            return s
    raise ValueError(f"unknown scenario {name!r}; valid: "
                     + ", ".join(s.name for s in scenarios(cfg, seed_base)))


def node_parameters(s: Scenario, cfg: Path | None = None) -> dict:
    """Start-up parameters of the sim for ``s``: sensors, the faults' settings (not yet
    active), its start-up flight condition (none: the default), the seed, simulated time
    flat out."""
    p = sensor_parameters(cfg)
    p.update(s.settings)
    p.update(s.start_flight)
    p.update({"seed": int(s.seed), "publish_clock": True, "real_time_factor": 0.0})
    return p


# ------------------------------------------------------------------------------ manifest
def _topic_order(topic: str):
    order = list(RECORD_TOPICS)
    return (order.index(topic), topic) if topic in order else (len(order), topic)


def manifest_entry(s: Scenario, bag_dir: Path, info, truth, healthy_revs: int, fault_revs: int,
                   samples_per_rev: int) -> dict:
    """One bag's manifest record (``info``: bag_io.BagInfo, ``truth``: GroundTruth)."""
    changes, total = s.timeline(healthy_revs, fault_revs)
    onset = truth.onset_revolution
    return {
        "bag": bag_dir.name,
        "scenario": s.name,
        "description": s.description,
        "fault": s.fault_label,
        "blades": list(s.blades),
        "magnitude": s.magnitude,
        "unit": s.unit,
        "faults": s.faults(),
        "settings": dict(s.settings),
        "seed": s.seed,
        "revolutions": total,
        "healthy_revolutions": total if onset is None else onset,
        "fault_revolutions": 0 if onset is None else total - onset,
        "fault_onset_revolution": onset,
        "fault_onset_ns": truth.onset_ns,
        "schedule": [{"revolution": r, "parameters": p} for r, p in changes],
        "flight_conditions": [
            {"revolution": g.start_revolution, "advance_ratio": g.advance_ratio,
             "thrust_coefficient_over_solidity": g.thrust_coefficient_over_solidity}
            for g in truth.segments],
        "samples_per_rev": samples_per_rev,
        "start_ns": info.start_ns,
        "end_ns": info.end_ns,
        "duration_s": round(info.duration_s, 6),
        "storage": info.storage,
        "files": list(info.files),
        "size_bytes": info.size_bytes,
        "message_count": info.message_count,
        "topics": {t: {"type": ts.msgtype, "count": ts.count, "qos": ts.qos}
                   for t, ts in sorted(info.topics.items(), key=lambda kv: _topic_order(kv[0]))},
        "ground_truth": truth.to_dict(),
    }


def write_manifest(out_dir: Path, entries: list, settings: dict) -> tuple[Path, Path]:
    """``manifest.json`` and ``README.md`` of the dataset in ``out_dir``."""
    out_dir = Path(out_dir)
    doc = {"format": DATASET_FORMAT, "generator": "rotor_make_dataset", "settings": settings,
           "bags": entries,
           "total_size_bytes": sum(e["size_bytes"] for e in entries)}
    jpath = out_dir / "manifest.json"
    jpath.write_text(json.dumps(doc, indent=1, sort_keys=False) + "\n")
    rpath = out_dir / "README.md"
    rpath.write_text(readme_text(doc))
    return jpath, rpath


def readme_text(doc: dict) -> str:
    st = doc["settings"]
    entries = doc["bags"]
    topics = []
    for e in entries:
        for t in e["topics"]:
            if t not in topics:
                topics.append(t)
    total = doc["total_size_bytes"]
    extended = [e for e in entries if e["scenario"] in EXTENDED]
    default_flight = (st["advance_ratio"], st["thrust_coefficient_over_solidity"])
    other_flight = [e["bag"] for e in entries if any(
        (f["advance_ratio"], f["thrust_coefficient_over_solidity"]) != default_flight
        for f in e["flight_conditions"])]
    lines = [
        "# bags/ — reference rosbag2 dataset",
        "",
        "Generated by `rotor_make_dataset` (do not edit by hand; regenerate with",
        f"`rotor_make_dataset --output bags --force`). {len(entries)} bags, "
        f"{total / 1e6:.2f} MB in total; machine-readable manifest: `manifest.json`.",
        "",
        "* Format: rosbag2 version 9, "
        f"{st['storage']} storage ({st['compression']} chunk compression), standard "
        "common_interfaces types only: `ros2 bag play bags/<bag>` works on a ROS 2 install.",
        "* Flight condition (every bag but "
        + ", ".join(f"`{b}`" for b in other_flight) + "): advance ratio "
        f"{st['advance_ratio']}, C_T/sigma "
        f"{st['thrust_coefficient_over_solidity']}; {st['samples_per_rev']} samples/rev "
        f"({st['sample_rate_hz']:.2f} Hz, rotor speed {st['rotor_speed_rad_s']:.4f} rad/s).",
        f"* Sensors: `config/{NOISE_FILE}` (noise std: "
        + ", ".join(f"{k.split('.', 1)[1]} {v:g}" for k, v in st["sensors"].items()
                    if k.startswith("noise.")) + "; rotor-speed drift "
        f"{st['sensors'].get('rotor_speed_drift', 0):g} of Omega, drop probability "
        f"{st['sensors'].get('drop_probability', 0):g}); one fixed seed per bag. Noise level: "
        + NOISE_RATIONALE + ".",
        f"* Timeline: healthy for {st['healthy_revolutions']} revolutions, then the fault is "
        "set through the sim's `faults` parameter and switched in by the node at the "
        f"start of revolution {st['healthy_revolutions']}, then {st['fault_revolutions']} "
        "faulted revolutions (the healthy bag: "
        f"{st['healthy_revolutions'] + st['fault_revolutions']} healthy revolutions). Fault "
        "settings (blade, magnitude) from `config/fault_<kind>.yaml`."
        + (" Extended scenarios (each change set through the sim's parameters and switched "
           "in at a revolution boundary; `schedule` in `manifest.json`):" if extended else ""),
    ]
    for e in extended:
        lines.append(f"  * `{e['bag']}`: {e.get('description', '')}.")
    lines += [
        f"* Flight condition on the wire: `{FLIGHT_CONDITION}` (`{FLIGHT_CONDITION_TYPE}`), "
        "once per revolution, stamped with the revolution's first sample: x advance ratio, "
        "y C_T/sigma of the configuration streamed, z rotor speed (rad/s, drift included).",
        f"* Time: simulated; sample 0 is stamped {st['epoch_ns']} ns "
        "(2026-01-01T00:00:00Z). Bag time = `header.stamp` (`/clock`: its value).",
        "* Ground truth: the sim's own `rotor_sim: ground truth` status on `/diagnostics` "
        "(read it with `rotor_sim.bag_io.ground_truth(path)`). The wall-clock measurements "
        "in the sim's solver/stream statuses (solve times, achieved real-time factor) are "
        "recorded as `n/a`, and payloads are stored in canonical CDR (zeroed alignment "
        "padding, which rclpy leaves uninitialised), so regenerating a bag twice gives "
        "byte-identical files. Against the committed bags, another machine's BLAS or a "
        "change of the trim's iteration path moves the values within the trim's "
        "tolerance (about 1e-7 relative; `test/test_bags.py` bounds it at 1e-6): the "
        "same messages, stamps and truth, floats differing in their last digits.",
        "* Scoring: `rotor_evaluate` (offline, the messages fed into the HUMS core) and "
        "`rotor_evaluate --live` (replayed into a running `hums_node`) must name every "
        "scenario right, kind and blade(s); CI runs the offline check "
        "(`test/test_evaluate.py`).",
        "* Generated by driving `RotorSimNode`'s own publishing loop in simulated time with "
        "capturing publishers (no DDS transport): the messages are exactly what the node "
        "publishes.",
        "",
        "| bag | fault | blade(s) | magnitude | seed | onset rev | duration s | "
        + " | ".join(f"`{t}`" for t in topics) + " | size kB |",
        "|---|---|---|---|---|---|---|" + "---|" * len(topics) + "---|",
    ]
    for e in entries:
        counts = " | ".join(str(e["topics"].get(t, {}).get("count", 0)) for t in topics)
        faults = e.get("faults") or []
        blades = "; ".join(",".join(str(b) for b in f["blades"]) for f in faults) or "–"
        mag = "; ".join(f"{f['magnitude']:g} {f['unit']}" for f in faults) or "–"
        onset = "–" if e["fault_onset_revolution"] is None else str(e["fault_onset_revolution"])
        lines.append(f"| `{e['bag']}` | {e['fault']} | {blades} | {mag} | "
                     f"{e['seed']} | {onset} | {e['duration_s']:.3f} | {counts} | "
                     f"{e['size_bytes'] / 1e3:.0f} |")
    lines += ["", "Topic types and offered QoS (stored in each bag's metadata):", ""]
    first = entries[0]["topics"] if entries else {}
    for t in topics:
        ti = next((e["topics"][t] for e in entries if t in e["topics"]), first.get(t))
        if ti is not None:
            lines.append(f"* `{t}`: `{ti['type']}`, {ti['qos']}")
    lines.append("")
    return "\n".join(lines)
