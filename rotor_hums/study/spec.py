"""A study design and its expansion into tasks (no Dask, no ROS).

A :class:`StudySpec` is declarative: ``factors`` maps a task field to a list of values;
``design='grid'`` takes their product, ``design='random'`` draws ``n_random`` tasks with
one value per factor each (seeded by ``seed``). Every task gets ``seeds`` noise seeds.
Fields and their defaults are :data:`TASK_FIELDS`; a value outside them is refused with
the valid names. :func:`expand` is deterministic: the same spec gives the same tasks in
the same order, each with a stable id (a hash of its fields) that the store uses to skip
finished tasks on a re-run.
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
#: of the kind's default; blade 1-based), the flight condition, the sensor profile
#: (rotor_hums.synthetic.SENSOR_PROFILES), the averaging length and the noise seed
TASK_FIELDS = {
    "kind": None,
    "magnitude_factor": 1.0,
    "blade": 1,
    "location": None,
    "advance_ratio": DEFAULT_ADVANCE_RATIO,
    "ct_sigma": DEFAULT_CT_SIGMA,
    "noise": "dataset_sensors",
    "average_revs": 8,
    "seed": 0,
}
DESIGNS = ("grid", "random")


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
    average_revs: int = 8
    seed: int = 0

    @property
    def id(self) -> str:
        """Stable id: SHA-256 (16 hex) of the fields as canonical JSON."""
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class StudySpec:
    """A study: ``name``, ``design`` ('grid' | 'random'), ``factors`` ``{field: [values]}``,
    ``seeds`` per point, ``n_random`` points of a random design, ``seed`` of its draws."""

    name: str
    design: str = "grid"
    factors: dict = field(default_factory=dict)
    seeds: int = 1
    n_random: int = 0
    seed: int = 0

    def validate(self) -> None:
        """``ValueError`` naming the problem and the valid choices."""
        if self.design not in DESIGNS:
            raise ValueError(f"design must be one of {', '.join(DESIGNS)}, got {self.design!r}")
        unknown = sorted(set(self.factors) - set(TASK_FIELDS) - {"seed"})
        if unknown:
            raise ValueError(f"unknown study factor(s) {', '.join(unknown)}; valid: "
                             + ", ".join(k for k in TASK_FIELDS if k != "seed"))
        if "seed" in self.factors:
            raise ValueError("'seed' is not a factor: set seeds (noise seeds per point)")
        for k, vals in self.factors.items():
            if not isinstance(vals, (list, tuple)) or not vals:
                raise ValueError(f"factor {k} needs a non-empty list of values")
        for kind in self.factors.get("kind", []):
            if kind is not None and kind not in FAULT_KINDS:
                raise ValueError(f"unknown fault kind {kind!r}; valid: None (healthy), "
                                 + ", ".join(FAULT_KINDS))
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
    if spec.design == "grid":
        points = [dict(zip(names, combo))
                  for combo in itertools.product(*(spec.factors[n] for n in names))]
    else:
        rng = np.random.default_rng(spec.seed)
        points = [{n: spec.factors[n][int(rng.integers(len(spec.factors[n])))]
                   for n in names} for _ in range(spec.n_random)]
    tasks = []
    for i, p in enumerate(points):
        for s in range(spec.seeds):
            tasks.append(Task(**{**p, "seed": int(spec.seed * 1_000_003 + i * spec.seeds + s)}))
    return tasks
