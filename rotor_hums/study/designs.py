"""The standard studies of ``rotor_study``: the two-stage POD design, the false-alarm
flights and the sweep's grid from ``field=v1,v2`` strings.

**POD, two stages** (MIL-HDBK-1823A asks for sizes spanning the transition from "never
found" to "always found"; where that lies is not known before, and for these faults it
ranges over five decades, from 0.004 x default for a track split to 2 x for a torsion
crack under noisy sensors). A *pilot* runs each kind at :data:`PILOT_FACTORS` (x its
default, up to :func:`max_factor`) with few seeds; the *refined* stage puts
``refined_sizes`` log-spaced sizes over the pilot's first transition, widened by
:data:`BRACKET_WIDEN` each way, with more seeds; a *zoom* stage (``rotor_study pod
--stages 3``, the default) does the same over the first transition of everything so far,
not widened: the HUMS's detection threshold is sharp (a90 / a50 is 1.1-1.3 for most
kinds: the averaged test statistic has little spread at the threshold), so a grid must be
fine there for hits and misses to overlap at all. Every stage's records are hit/miss data
for the fit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotor_sim.faults import FAULT_KINDS

from .spec import StudySpec

#: the pilot's sizes, x each kind's default: 1e-5 to 4 in 18 steps of 2.13 x
PILOT_FACTORS = tuple(float(f"{f:.4g}") for f in np.geomspace(1e-5, 4.0, 18))
#: the largest factor a pilot tries (x default; less when the kind's range ends first)
PILOT_MAX_FACTOR = 4.0
#: the refined range: the pilot's last all-miss and first mostly-hit sizes, widened by
#: this factor each way
BRACKET_WIDEN = 1.5
#: the pilot's hit fraction that marks "found"
BRACKET_HIT = 0.5
#: the noise levels the POD is quoted at (the two sensor profiles of config/)
POD_NOISES = ("dataset_sensors", "noisy_sensors")
#: outcomes that count as a hit when the POD is of correct isolation
RIGHT = ("right", "right_ambiguous")


@dataclass(frozen=True)
class Effort:
    """How much a study runs: pilot seeds, refined sizes and seeds, blades, flight
    revolutions and seeds of the false-alarm flights."""

    pilot_seeds: int
    refined_sizes: int
    refined_seeds: int
    blades: tuple
    flight_revs: int
    flight_seeds: int


#: ``--quick`` (minutes on two cores) and the full study
QUICK = Effort(2, 8, 4, (1,), 800, 2)
FULL = Effort(3, 16, 12, (1, 2, 3, 4), 20_000, 4)


def effort(quick: bool) -> Effort:
    return QUICK if quick else FULL


def resolve_kinds(names) -> list[str]:
    """``['all']`` or kind names -> kind names (``ValueError`` naming the valid ones)."""
    names = list(names)
    if names in (["all"], []):
        return list(FAULT_KINDS)
    bad = [k for k in names if k not in FAULT_KINDS]
    if bad:
        raise ValueError(f"unknown fault kind(s) {', '.join(bad)}; valid: all, "
                         + ", ".join(FAULT_KINDS))
    return names


def max_factor(kind: str) -> float:
    """The largest pilot factor of ``kind``: :data:`PILOT_MAX_FACTOR`, or the top of its
    magnitude range over its default."""
    k = FAULT_KINDS[kind]
    return float(min(PILOT_MAX_FACTOR, k.magnitude_range[1] / k.default_magnitude))


def pilot_spec(kinds, noises=POD_NOISES, quick: bool = False, seed: int = 0) -> StudySpec:
    """The POD's first stage (module docstring)."""
    e = effort(quick)
    pts = []
    for kind in resolve_kinds(kinds):
        top = max_factor(kind)
        fs = sorted({min(f, top) for f in PILOT_FACTORS})
        pts += [{"kind": kind, "magnitude_factor": f, "noise": nz, "blade": b}
                for f in fs for nz in noises for b in e.blades]
    return StudySpec("pod-pilot", design="points", points=pts, seeds=e.pilot_seeds, seed=seed)


def bracket(factors, hit_fraction, top: float,
            widen: float = BRACKET_WIDEN) -> tuple[float, float]:
    """The next stage's factor range from the ``hit_fraction`` per factor so far: the
    last size below the first found (:data:`BRACKET_HIT`) and that one, each widened by
    ``widen`` (module docstring); near the top when nothing was found, below the smallest
    when everything was."""
    f = np.asarray(factors, float)
    r = np.asarray(hit_fraction, float)
    o = np.argsort(f)
    f, r = f[o], r[o]
    found = np.flatnonzero(r >= BRACKET_HIT)
    if not found.size:
        return (f[-1] / BRACKET_WIDEN ** 3, min(f[-1], top))
    i = int(found[0])
    lo = f[i - 1] / widen if i > 0 else f[0] / BRACKET_WIDEN ** 3
    return (float(lo), float(min(f[i] * widen, top)))


def refined_spec(records, kinds, noises=POD_NOISES, quick: bool = False,
                 seed: int = 0, stage: int = 2) -> StudySpec:
    """The POD's stage ``stage`` (2: refined, 3 and on: zoom) from the records of the
    stages before (a DataFrame)."""
    e = effort(quick)
    widen = BRACKET_WIDEN if stage == 2 else 1.0
    pts = []
    for kind in resolve_kinds(kinds):
        for nz in noises:
            d = records[(records.kind == kind) & (records.noise == nz)]
            if d.empty:
                raise ValueError(f"the earlier stages have no records of {kind} at {nz}")
            g = d.assign(hit=d.outcome.isin(RIGHT)).groupby("magnitude_factor").hit.mean()
            lo, hi = bracket(g.index.to_numpy(), g.to_numpy(), max_factor(kind), widen)
            fs = np.geomspace(lo, hi, e.refined_sizes)
            pts += [{"kind": kind, "magnitude_factor": float(f"{f:.5g}"), "noise": nz,
                     "blade": b} for f in fs for b in e.blades]
    return StudySpec(f"pod-stage{stage}", design="points", points=pts, seeds=e.refined_seeds,
                     seed=seed + stage)


def false_alarm_spec(noises=POD_NOISES, scales=(1.0, 2.0, 4.0),
                     profiles=("steady", "mu_ramps"), quick: bool = False,
                     seed: int = 0) -> StudySpec:
    """Healthy flights: every profile x noise x scale, ``flight_seeds`` flights of
    ``flight_revs`` revolutions each."""
    e = effort(quick)
    return StudySpec("false-alarms", factors={
        "kind": [None], "noise": list(noises), "noise_scale": [float(s) for s in scales],
        "flight_profile": list(profiles), "flight_revs": [e.flight_revs]},
        seeds=e.flight_seeds, seed=seed)


def parse_factor(text: str) -> tuple[str, list]:
    """``'field=v1,v2'`` -> ``(field, [values])``, each value typed as the field's default
    (``none`` -> None; kinds, profiles and noise names as strings)."""
    from .spec import TASK_FIELDS
    name, sep, vals = text.partition("=")
    name = name.strip()
    if not sep or not vals.strip():
        raise ValueError(f"expected field=v1,v2,... got {text!r}")
    if name not in TASK_FIELDS or name == "seed":
        raise ValueError(f"unknown study factor {name!r}; valid: "
                         + ", ".join(k for k in TASK_FIELDS if k != "seed"))
    default = TASK_FIELDS[name]
    out: list = []
    for v in (x.strip() for x in vals.split(",")):
        if v.lower() in ("none", "healthy"):
            out.append(None)
        elif name in ("blade", "average_revs", "flight_revs"):
            out.append(int(v))
        elif isinstance(default, float) or name == "location":
            out.append(float(v))
        else:
            out.append(v)
    return name, out


#: the usage study's missions with ``--quick`` (the short check flight) and without
#: (every installed mission: rotor_sim.mission.installed_missions)
USAGE_QUICK_MISSIONS = ("cruise_check",)
#: the usage study's fault choices by default: healthy, and the missions' own events
USAGE_FAULTS = ("none", "mission")
#: noise seeds per (mission, fault) with ``--quick`` and without
USAGE_SEEDS = {True: 1, False: 2}
#: the sensor profile of the usage flights (the dataset's sensors)
USAGE_NOISE = "dataset_sensors"


def parse_usage_fault(text: str) -> dict:
    """A usage fault choice -> its task fields: ``none`` (healthy), ``mission`` (the
    mission's own fault events), ``<kind>`` or ``<kind>@<blade>`` (present from the start,
    the kind's default magnitude; ``ValueError`` naming the valid choices)."""
    from .spec import MISSION_FAULTS
    t = text.strip()
    if t.lower() in ("none", "healthy"):
        return {}
    if t == MISSION_FAULTS:
        return {"kind": MISSION_FAULTS}
    kind, sep, blade = t.partition("@")
    if kind not in FAULT_KINDS:
        raise ValueError(f"unknown usage fault {t!r}; valid: none, {MISSION_FAULTS}, "
                         "<kind>[@<blade>] with kind one of " + ", ".join(FAULT_KINDS))
    if not sep:
        return {"kind": kind}
    if blade not in ("1", "2", "3", "4"):
        raise ValueError(f"usage fault {t!r}: blade must be one of 1, 2, 3, 4, got {blade!r}")
    return {"kind": kind, "blade": int(blade)}


def usage_spec(missions=None, faults=USAGE_FAULTS, noise: str = USAGE_NOISE,
               seeds: int | None = None, quick: bool = False, seed: int = 0) -> StudySpec:
    """The usage study: every mission (names or files; default by ``quick``) x fault
    choice (:func:`parse_usage_fault`), ``seeds`` noise seeds each."""
    from rotor_sim.mission import installed_missions

    from .spec import resolve_mission
    if missions is None:
        missions = list(USAGE_QUICK_MISSIONS if quick else installed_missions())
    missions = [str(m) for m in missions]
    if not missions:
        raise ValueError("a usage study needs at least one mission; valid: "
                         + ", ".join(installed_missions()))
    for m in missions:
        resolve_mission(m)
    choices = [parse_usage_fault(f) for f in faults]
    pts = [{"mission": m, "noise": noise, **c} for m in missions for c in choices]
    return StudySpec("usage", design="points", points=pts,
                     seeds=USAGE_SEEDS[bool(quick)] if seeds is None else int(seeds),
                     seed=seed)
