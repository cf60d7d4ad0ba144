"""A study design and its expansion into tasks (no Dask, no ROS).

A :class:`StudySpec` is declarative: ``factors`` maps a task field to a list of values;
``design='grid'`` takes their product, ``design='random'`` draws ``n_random`` tasks with
one value per factor each (seeded by ``seed``), ``design='points'`` lists its design
points as dicts in ``points`` (an adaptive study's second stage: sizes chosen per kind).
Every task gets ``seeds`` noise seeds.
Fields and their defaults are :data:`TASK_FIELDS`; a value outside them is refused with
the valid names. :func:`expand` is deterministic: the same spec gives the same tasks in
the same order, each with a stable id (a hash of its fields) that the store uses to skip
finished tasks on a re-run. A task's noise seed is a hash of its design point and the
spec's ``seed``, not of its position in the design, so a point keeps its seed (and id)
when the other factors' lists change.

Three kinds of task: a *detection* task (``flight_revs`` 0) learns a baseline, streams the
rotor with its fault and scores the one verdict after ``average_revs``; a *healthy
flight* (``kind`` None, ``flight_revs`` > 0) learns a baseline and then flies
``flight_revs`` revolutions of the profile ``flight_profile``
(:data:`rotor_hums.study.flights.FLIGHT_PROFILES`), one verdict per non-overlapping
averaging window, counting the alarms (the false-alarm studies); a *usage flight*
(``mission`` set: an installed mission's name or a mission file) flies the mission as the
sim does, healthy (``kind`` None), with its own fault events (``kind``
:data:`MISSION_FAULTS`) or with one fault present from the start (``kind``, ``blade``,
``magnitude_factor``), through the usage tracker (:mod:`rotor_hums.study.usage_task`).
"""
from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from rotor_sim.faults import FAULT_KINDS
from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA

#: a task's fields and defaults: the fault (kind None = healthy; magnitude as a multiple
#: of the kind's default, clipped to its range; blade 1-based; location x/R, None the
#: kind's default), the flight condition, the sensor profile
#: (rotor_hums.synthetic.SENSOR_PROFILES) and a factor on its noise sigmas, the averaging
#: length (revolutions), the healthy flight (revolutions, profile) and the noise seed
TASK_FIELDS = {
    "kind": None,
    "magnitude_factor": 1.0,
    "blade": 1,
    "location": None,
    "advance_ratio": DEFAULT_ADVANCE_RATIO,
    "ct_sigma": DEFAULT_CT_SIGMA,
    "noise": "dataset_sensors",
    "noise_scale": 1.0,
    "average_revs": 8,
    "flight_revs": 0,
    "flight_profile": "steady",
    "seed": 0,
    "mission": "",
}
#: the ``kind`` of a usage task that flies its mission's own fault events (at their times)
MISSION_FAULTS = "mission"
#: fields added after studies were committed: left out of a task's id while at their
#: default, so the ids (and the stores keyed on them) of the tasks before them stay
LATER_FIELDS = ("mission",)
DESIGNS = ("grid", "random", "points")


@dataclass(frozen=True)
class Task:
    """One study point (fields of :data:`TASK_FIELDS`)."""

    kind: str | None = None
    magnitude_factor: float = 1.0
    blade: int = 1
    location: float | None = None
    advance_ratio: float = DEFAULT_ADVANCE_RATIO
    ct_sigma: float = DEFAULT_CT_SIGMA
    noise: str = "dataset_sensors"
    noise_scale: float = 1.0
    average_revs: int = 8
    flight_revs: int = 0
    flight_profile: str = "steady"
    seed: int = 0
    mission: str = ""

    @property
    def id(self) -> str:
        """Stable id: SHA-256 (16 hex) of the fields as canonical JSON (a field of
        :data:`LATER_FIELDS` at its default left out)."""
        d = asdict(self)
        for k in LATER_FIELDS:
            if d[k] == TASK_FIELDS[k]:
                del d[k]
        return _digest(d)

    @property
    def physics_key(self) -> tuple:
        """What the rotor solution depends on (tasks sharing it share one solve: the
        runner sends them to the same worker)."""
        return (self.kind, self.magnitude_factor, self.blade, self.location,
                self.advance_ratio, self.ct_sigma, self.flight_profile, self.flight_revs > 0,
                self.mission)


def resolve_mission(name: str):
    """The :class:`~rotor_sim.mission.Mission` of an installed name or a mission file
    (``ValueError`` naming the installed missions, or the file's problem)."""
    from pathlib import Path

    from rotor_sim.mission import installed_missions, load_mission

    from ..usage.regimes import REGIME_NAMES
    if str(name) not in installed_missions() and not Path(str(name)).is_file():
        raise ValueError(f"unknown mission {name!r}; valid: "
                         + ", ".join(installed_missions()) + " or a mission file")
    return load_mission(str(name), regime_names=REGIME_NAMES)


def _digest(d: dict) -> str:
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class StudySpec:
    """A study: ``name``, ``design`` ('grid' | 'random' | 'points'), ``factors``
    ``{field: [values]}``, ``seeds`` per point, ``n_random`` points of a random design,
    ``seed`` of its draws (and of every task's noise seed), ``points`` the design points
    ``[{field: value}, ...]`` of a 'points' design."""

    name: str
    design: str = "grid"
    factors: dict = field(default_factory=dict)
    seeds: int = 1
    n_random: int = 0
    seed: int = 0
    points: list = field(default_factory=list)

    def validate(self) -> None:
        """``ValueError`` naming the problem and the valid choices."""
        if self.design not in DESIGNS:
            raise ValueError(f"design must be one of {', '.join(DESIGNS)}, got {self.design!r}")
        if self.design == "points":
            if not self.points:
                raise ValueError("a points design needs a non-empty list of points")
            if self.factors:
                raise ValueError("a points design lists its points, not factors")
            keys = [json.dumps(p, sort_keys=True) for p in self.points]
            if len(set(keys)) != len(keys):
                raise ValueError("a points design lists a point twice")
            for k in sorted({k for p in self.points for k in p}):
                StudySpec("check", factors={k: list({repr(p[k]): p[k] for p in self.points
                                                     if k in p}.values())}).validate()
        elif self.points:
            raise ValueError(f"points are for design 'points', not {self.design!r}")
        unknown = sorted(set(self.factors) - set(TASK_FIELDS) - {"seed"})
        if unknown:
            raise ValueError(f"unknown study factor(s) {', '.join(unknown)}; valid: "
                             + ", ".join(k for k in TASK_FIELDS if k != "seed"))
        if "seed" in self.factors:
            raise ValueError("'seed' is not a factor: set seeds (noise seeds per point)")
        for k, vals in self.factors.items():
            if not isinstance(vals, (list, tuple)) or not vals:
                raise ValueError(f"factor {k} needs a non-empty list of values")
            if len(set(map(repr, vals))) != len(vals):
                raise ValueError(f"factor {k} lists a value twice: {list(vals)}")
        from ..synthetic import SENSOR_PROFILES
        from .flights import FLIGHT_PROFILES
        choices: dict[str, dict] = {"noise": SENSOR_PROFILES,
                                    "flight_profile": FLIGHT_PROFILES}
        for k, valid in choices.items():
            bad = [v for v in self.factors.get(k, []) if v not in valid]
            if bad:
                raise ValueError(f"unknown {k} {bad[0]!r}; valid: {', '.join(valid)}")
        positive = ("noise_scale", "average_revs", "magnitude_factor")
        for k in positive:
            bad = [v for v in self.factors.get(k, []) if not float(v) > 0]
            if bad:
                raise ValueError(f"{k} must be > 0, got {bad[0]!r}")
        bad = [v for v in self.factors.get("blade", []) if int(v) not in (1, 2, 3, 4)]
        if bad:
            raise ValueError(f"blade must be one of 1, 2, 3, 4, got {bad[0]!r}")
        if any(int(v) < 0 for v in self.factors.get("flight_revs", [])):
            raise ValueError("flight_revs must be >= 0 (0: a detection task)")
        for kind in self.factors.get("kind", []):
            if kind is not None and kind != MISSION_FAULTS and kind not in FAULT_KINDS:
                raise ValueError(f"unknown fault kind {kind!r}; valid: None (healthy), "
                                 f"{MISSION_FAULTS} (a mission's own faults), "
                                 + ", ".join(FAULT_KINDS))
        for m in self.factors.get("mission", []):
            if m:
                resolve_mission(m)
        if self.seeds < 1:
            raise ValueError(f"seeds must be >= 1, got {self.seeds}")
        if self.design == "random" and self.n_random < 1:
            raise ValueError("a random design needs n_random >= 1")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> StudySpec:
        s = cls(**d)
        s.validate()
        return s


def expand(spec: StudySpec) -> list[Task]:
    """The tasks of ``spec`` (module docstring), ``seeds`` per design point."""
    spec.validate()
    names = list(spec.factors)
    if spec.design == "points":
        points = [dict(p) for p in spec.points]
    elif spec.design == "grid":
        points = [dict(zip(names, combo))
                  for combo in itertools.product(*(spec.factors[n] for n in names))]
    else:
        rng = np.random.default_rng(spec.seed)
        points = [{n: spec.factors[n][int(rng.integers(len(spec.factors[n])))]
                   for n in names} for _ in range(spec.n_random)]
    tasks = []
    for i, p in enumerate(points):
        # a random design may draw a point twice: its draws are told apart by their index
        tag = {**p, "spec_seed": spec.seed, **({"draw": i} if spec.design == "random" else {})}
        base = int(_digest(tag), 16) % 2**40
        if p.get("kind") == MISSION_FAULTS and not p.get("mission"):
            raise ValueError(f"kind {MISSION_FAULTS!r} (a mission's own fault events) needs "
                             f"a mission; got the point {p}")
        for s in range(spec.seeds):
            tasks.append(Task(**{**p, "seed": base + s}))
    return tasks


def applied_fault(task: Task):
    """The fault a task applies: ``(faults for fault_solution, truth [(kind, blades)],
    magnitude, unit)`` (the kind's default magnitude times the task's factor, clipped to
    the kind's range; a two-blade kind on its pair, the other pair for an even blade)."""
    assert task.kind is not None
    k = FAULT_KINDS[task.kind]
    lo, hi = k.magnitude_range
    magnitude = float(min(max(task.magnitude_factor * k.default_magnitude, lo), hi))
    blades = tuple(k.default_blades) if len(k.default_blades) > 1 else (int(task.blade),)
    if len(blades) > 1 and task.blade % 2 == 0:         # track split: the other pair
        blades = (2, 4)
    return [(task.kind, blades, magnitude, task.location)], [(task.kind, blades)], \
        magnitude, k.unit
