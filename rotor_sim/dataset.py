"""The reference bag dataset: scenarios, their node parameters, manifest (no ROS imports).

One scenario per bag: the healthy rotor and each of the twelve fault kinds, at the
default flight condition (mu 0.3, C_T/sigma 0.0726), seen through the sensors of
``config/params_dataset_sensors.yaml``: modest noise on every channel (the realistic
levels of ``config/params_noisy_sensors.yaml`` x 0.15, so that the three small cracks are
detectable and isolable within the bag's 32 faulted revolutions), +-0.2 % rotor-speed
drift, 1 % dropped sample instants. A fault bag streams the healthy rotor for
``healthy_revs`` revolutions; the fault is then set through the node's ``faults``
parameter and switched in by the node at the boundary of revolution ``healthy_revs``, and
``fault_revs`` faulted revolutions follow. The fault's blade(s) and magnitude come from
``config/fault_<kind>.yaml`` (paper magnitudes; blades spread over 1-4). Each scenario has
its own fixed seed.

:mod:`rotor_sim.ros.capture` streams a scenario through the real :class:`RotorSimNode` code
(its own block publishing into serialising sinks, in simulated time, flat out) and
:mod:`rotor_sim.cli.make_dataset` writes the bags and this module's manifest.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .bag_io import RECORD_TOPICS
from .baseline import config_dir
from .faults import FAULT_KINDS
from .sim_params import params_file_parameters
from .wire import SIM_NODE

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
DATASET_FORMAT = 1


@dataclass(frozen=True)
class Scenario:
    """One bag: ``kind`` None for the healthy rotor; ``settings`` the fault's own node
    parameters (``<kind>.blade`` / ``track_split.blades``, ``.magnitude``, ``.location``)."""

    name: str
    kind: str | None
    settings: dict = field(default_factory=dict)
    seed: int = SEED_BASE

    @property
    def blades(self) -> tuple:
        if self.kind is None:
            return ()
        default = FAULT_KINDS[self.kind].default_blades
        if self.kind == "track_split":
            return tuple(self.settings.get("track_split.blades", default))
        return (int(self.settings.get(f"{self.kind}.blade", default[0])),)

    @property
    def magnitude(self):
        if self.kind is None:
            return None
        return float(self.settings.get(f"{self.kind}.magnitude",
                                       FAULT_KINDS[self.kind].default_magnitude))

    @property
    def unit(self) -> str:
        return FAULT_KINDS[self.kind].unit if self.kind else ""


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


def scenarios(cfg: Path | None = None, seed_base: int = SEED_BASE) -> list[Scenario]:
    """Healthy first, then the fault kinds in Table 1 order (``FAULT_KINDS``)."""
    cfg = cfg or config_dir()
    out = [Scenario(HEALTHY, None, {}, seed_base)]
    for i, kind in enumerate(FAULT_KINDS, start=1):
        p = _ros_parameters(cfg / f"fault_{kind}.yaml")
        settings = {k: v for k, v in p.items() if k.startswith(kind + ".")}
        out.append(Scenario(kind, kind, settings, seed_base + i))
    return out


def scenario(name: str, cfg: Path | None = None, seed_base: int = SEED_BASE) -> Scenario:
    for s in scenarios(cfg, seed_base):
        if s.name == name:
            return s
    raise ValueError(f"unknown scenario {name!r}; valid: "
                     + ", ".join(s.name for s in scenarios(cfg, seed_base)))


def node_parameters(s: Scenario, cfg: Path | None = None) -> dict:
    """Start-up parameters of the sim for ``s``: sensors, the fault's settings (not yet
    active), the seed, simulated time flat out."""
    p = sensor_parameters(cfg)
    p.update(s.settings)
    p.update({"seed": int(s.seed), "publish_clock": True, "real_time_factor": 0.0})
    return p


# ------------------------------------------------------------------------------ manifest
def _topic_order(topic: str):
    order = list(RECORD_TOPICS)
    return (order.index(topic), topic) if topic in order else (len(order), topic)


def manifest_entry(s: Scenario, bag_dir: Path, info, truth, healthy_revs: int, fault_revs: int,
                   samples_per_rev: int) -> dict:
    """One bag's manifest record (``info``: bag_io.BagInfo, ``truth``: GroundTruth)."""
    return {
        "bag": bag_dir.name,
        "scenario": s.name,
        "fault": s.kind or HEALTHY,
        "blades": list(s.blades),
        "magnitude": s.magnitude,
        "unit": s.unit,
        "settings": dict(s.settings),
        "seed": s.seed,
        "healthy_revolutions": healthy_revs if s.kind else healthy_revs + fault_revs,
        "fault_revolutions": fault_revs if s.kind else 0,
        "fault_onset_revolution": truth.onset_revolution,
        "fault_onset_ns": truth.onset_ns,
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


def _fmt_mag(e) -> str:
    return "" if e["magnitude"] is None else f"{e['magnitude']:g} {e['unit']}"


def readme_text(doc: dict) -> str:
    st = doc["settings"]
    entries = doc["bags"]
    topics = []
    for e in entries:
        for t in e["topics"]:
            if t not in topics:
                topics.append(t)
    total = doc["total_size_bytes"]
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
        f"* Flight condition: advance ratio {st['advance_ratio']}, C_T/sigma "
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
        "settings (blade, magnitude) from `config/fault_<kind>.yaml`.",
        f"* Time: simulated; sample 0 is stamped {st['epoch_ns']} ns "
        "(2026-01-01T00:00:00Z). Bag time = `header.stamp` (`/clock`: its value).",
        "* Ground truth: the sim's own `rotor_sim: ground truth` status on `/diagnostics` "
        "(read it with `rotor_sim.bag_io.ground_truth(path)`). The wall-clock measurements "
        "in the sim's solver/stream statuses (solve times, achieved real-time factor) are "
        "recorded as `n/a`, and payloads are stored in canonical CDR (zeroed alignment "
        "padding, which rclpy leaves uninitialised), so regenerating gives byte-identical "
        "bags.",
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
        blades = ",".join(str(b) for b in e["blades"]) or "–"
        onset = "–" if e["fault_onset_revolution"] is None else str(e["fault_onset_revolution"])
        lines.append(f"| `{e['bag']}` | {e['fault']} | {blades} | {_fmt_mag(e) or '–'} | "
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
