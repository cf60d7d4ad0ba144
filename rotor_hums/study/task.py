"""One study task: the rotor of a :class:`~rotor_hums.study.spec.Task` (re-trimmed with its
fault, at its flight condition) streamed through the HUMS core with its sensor profile,
to a small flat record (a dict of plain values: one Parquet row).

Runs anywhere the package is installed (a Dask worker included): the physics solutions
and the feature map are cached per process (:mod:`rotor_hums.hums_study`), so a worker
solves each distinct rotor once.
"""
from __future__ import annotations

import functools
import time
from dataclasses import asdict

from rotor_sim.faults import FAULT_KINDS

from .spec import Task

#: the record's columns beyond the task's fields (the store's schema)
RESULT_COLUMNS = ("task_id", "magnitude", "unit", "state", "level", "outcome", "detected",
                  "named", "confidence", "cpu_s")


@functools.cache
def _feature_map(atlas: bool):
    from ..hums_study import study_feature_map
    return study_feature_map(atlas=atlas)


def run_task(task: Task, atlas: bool = False) -> dict:
    """The record of one task (module docstring).

    ``outcome`` is :func:`rotor_hums.hums_study.verdict_outcome` ('right',
    'right_ambiguous', 'healthy', 'wrong', 'poor_match'); for a healthy rotor 'healthy' is
    right and anything named is a false alarm. ``detected``: the verdict names something.
    """
    from ..hums_study import fault_solution, healthy_solution, run_case
    from ..synthetic import sensor_profile
    t0 = time.process_time()
    mu, ct = float(task.advance_ratio), float(task.ct_sigma)
    if task.kind is None:
        sol, truth, magnitude, unit = healthy_solution(mu, ct), [], 0.0, ""
    else:
        k = FAULT_KINDS[task.kind]
        lo, hi = k.magnitude_range
        magnitude = float(min(max(task.magnitude_factor * k.default_magnitude, lo), hi))
        blades = (tuple(k.default_blades) if len(k.default_blades) > 1
                  else (int(task.blade),))
        if len(blades) > 1 and task.blade % 2 == 0:     # track split: the other pair
            blades = (2, 4)
        sol = fault_solution([(task.kind, blades, magnitude, task.location)], mu, ct)
        truth, unit = [(task.kind, blades)], k.unit
    prof = sensor_profile(task.noise)
    _, v = run_case(_feature_map(atlas), sol, noise=prof.noise, seed=int(task.seed),
                    average_revs=int(task.average_revs), drop=prof.drop)
    from ..hums_study import verdict_outcome
    outcome = verdict_outcome(v, truth) if truth else (
        "healthy" if not v.findings and v.level == 0 else "false_alarm")
    rec = {**asdict(task), "task_id": task.id, "magnitude": magnitude, "unit": unit,
           "state": v.state, "level": int(v.level), "outcome": outcome,
           "detected": bool(v.findings),
           "named": " & ".join("|".join(f.kinds) + ":" + "+".join(map(str, f.blades))
                               for f in v.findings),
           "confidence": float(min((f.probability for f in v.findings), default=float("nan"))),
           "cpu_s": time.process_time() - t0}
    return rec
