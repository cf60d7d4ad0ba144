"""Specific diagnosis over mid-stream onsets: every kind at three magnitudes under five
noise set-ups, judged after a learned baseline (``python -m rotor_hums.study.scenarios``;
the table of ``docs/hums.md``, "Measured").

Each case learns 32 healthy revolutions, then the fault is switched in and 48 faulted
revolutions follow; the verdict after the last is scored (:func:`~.harness.score`):
*specific* (the kind itself on the right blades), *group-included* (a group holding it)
and the size of a group named. The noise set-ups: the dataset sensors, the noisy sensors
(with their drops), the dataset sensors plus 15 % and 30 % harmonic noise relative to the
fault's own change (:func:`~rotor_hums.synthetic.relative_phasor_noise`, the style of
Ganguli, Chopra & Haas), and the dataset sensors with half the samples dropped. Healthy
runs of 400 revolutions per sensor profile count fault verdicts after the learning.
"""
from __future__ import annotations

import numpy as np

from rotor_sim.faults import FAULT_KINDS

from ..core import HumsCore
from ..hums_config import HumsConfig
from ..synthetic import relative_phasor_noise, schedule_stream, sensor_profile
from .harness import fault_magnitude, fault_solution, feed, healthy_solution, score

__all__ = ["FACTORS", "HEALTHY_REVS", "LEARN_REVS", "FAULT_REVS", "noise_setups", "run"]

#: magnitude factors (x default, clipped to the kind's range)
FACTORS = (0.6, 1.0, 1.6)
#: revolutions learned healthy, then faulted, and of a healthy run
LEARN_REVS, FAULT_REVS, HEALTHY_REVS = 32, 48, 400


def noise_setups() -> dict:
    """name -> ``(sensor noise, drop fraction, relative harmonic noise fraction)``."""
    ds, ns = sensor_profile("dataset_sensors"), sensor_profile("noisy_sensors")
    return {"dataset": (ds.noise, 0.0, 0.0), "noisy": (ns.noise, ns.drop, 0.0),
            "dataset+15%": (ds.noise, 0.0, 0.15), "dataset+30%": (ds.noise, 0.0, 0.30),
            "dataset, 50% drops": (ds.noise, 0.5, 0.0)}


def run(fm, seed: int = 11) -> dict:
    """The cases (``kind, factor, setup, score, state, group size``) and the healthy runs'
    ``(setup, verdicts, fault verdicts)``."""
    h = healthy_solution()
    setups = noise_setups()
    cases = []
    for kind, k in FAULT_KINDS.items():
        blades = tuple(k.default_blades) if len(k.default_blades) > 1 else (3,)
        for fac in FACTORS:
            f = fault_solution([(kind, blades, fault_magnitude(kind, fac), None)])
            for name, (noise, drop, rel) in setups.items():
                core = HumsCore(HumsConfig(), feature_map=fm)
                s = schedule_stream([(h, LEARN_REVS), (f, FAULT_REVS)], noise=noise,
                                    drop=drop, rng=np.random.default_rng(seed),
                                    phasor_noise=relative_phasor_noise(h, f, rel) if rel
                                    else None)
                feed(core, s)
                v = core.evaluate()
                groups = [len(x.kinds) for x in v.findings if len(x.kinds) > 1]
                cases.append((kind, fac, name, score(v.findings, [(kind, blades)]), v.state,
                              groups[0] if groups else 0))
    healthy = []
    for name in ("dataset", "noisy"):
        noise, drop, _ = setups[name]
        for rs in range(3):
            core = HumsCore(HumsConfig(), feature_map=fm)
            s = schedule_stream([(h, HEALTHY_REVS)], noise=noise, drop=drop,
                                rng=np.random.default_rng(rs))
            n = [0, 0]
            first = core.config.learn_revs + core.config.average_revs

            def on(r, v, n=n, first=first):
                if r >= first:
                    n[0] += 1
                    n[1] += bool(v.findings)
            feed(core, s, on_verdict=on)
            healthy.append((name, n[0], n[1]))
    return {"cases": cases, "healthy": healthy}


def summary(res: dict) -> str:
    """The figures of ``docs/hums.md`` as text."""
    c = res["cases"]
    n = len(c)
    right = sum(x[3] == "right" for x in c)
    inc = sum(x[3] in ("right", "right_ambiguous") for x in c)
    groups = [x[5] for x in c if x[5]]
    hv = sum(x[1] for x in res["healthy"])
    hf = sum(x[2] for x in res["healthy"])
    return (f"{n} scenarios: specific {right}, group included {inc}, wrong "
            f"{sum(x[3] == 'wrong' for x in c)}, not detected "
            f"{sum(x[3] == 'healthy' for x in c)}; mean group size "
            f"{np.mean(groups) if groups else 0:.2f} ({len(groups)} groups); healthy: "
            f"{hf} fault verdicts of {hv}")


def main() -> None:
    from ..maps.cache import load_or_build
    print(summary(run(load_or_build())))


if __name__ == "__main__":
    main()
