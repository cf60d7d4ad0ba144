"""How far apart the fault kinds' signatures are at the noise the HUMS measures: the
separation table of ``docs/hums.md`` (``python -m rotor_hums.study.separation``).

For kind A (default magnitude, default location, blade 1 or a two-blade kind's default pair)
the change it makes in the invariant features (:mod:`rotor_hums.features`) is explained by
every hypothesis of the feature map (:class:`~rotor_hums.isolation.Isolator`, magnitude and
location free); the **separation** of B from A is ``d = sqrt(r_B - r_A)``, ``r`` the
whitened residual of the best hypothesis of A on its blades and of B on any: the whitened
distance from A's signature to the nearest point of B's paths (two-blade kinds on their
default pair). Whitening as the isolation's, by the noise of an ``average_revs`` window
against a learned baseline of ``learn_revs`` revolutions of a sensor profile (measured by
running the HUMS core on a healthy stream), with the noise floor.

The posterior odds of A over B are ``exp(d^2)`` without noise and the noise moves ``d^2``
by ``sqrt(2) d`` (one standard deviation), so A is named over B at ``credibility`` 0.9
(odds 9) with a two-sigma margin when ``d^2 - 2 sqrt(2) d >= ln 9``: ``d >=``
:data:`SEPARABLE_DISTANCE`. Below it the pair is inseparable at that noise and a group is
the honest answer.
"""
from __future__ import annotations

import numpy as np

from rotor_sim.faults import FAULT_KINDS

from ..channels import DEFAULT_LAYOUT, solution_phasors
from ..core import HumsCore
from ..features import features_of
from ..hums_config import HumsConfig
from ..isolation import Isolator
from ..isolation_types import FAULT_FAMILIES, SEPARABLE_DISTANCE
from ..synthetic import schedule_stream, sensor_profile
from .harness import fault_solution, feed, healthy_solution

__all__ = ["SENSOR_SETS", "SEPARABLE_DISTANCE", "separation_rows", "window_noise"]

#: the sensor sets of the table: none (the sim's default, noiseless), the config profiles
SENSOR_SETS = ("none", "dataset_sensors", "noisy_sensors")


def window_noise(profile: str, fm, seed: int = 0, **config) -> np.ndarray:
    """The noise ``(C, H)`` of the change the HUMS measures under a sensor profile (the
    verdict's ``sigma``: window and learned baseline), 0 for 'none'."""
    core = HumsCore(HumsConfig(**config), feature_map=fm)
    if profile == "none":
        return np.zeros(fm.baseline.shape)
    p = sensor_profile(profile)
    n = core.config.learn_revs + core.config.average_revs + 4
    s = schedule_stream([(healthy_solution(), n)], noise=p.noise,
                        rng=np.random.default_rng(seed))
    feed(core, s)
    v = core.evaluate()
    if v.sigma is None:
        raise RuntimeError(f"no verdict after {n} healthy revolutions: {v.message}")
    return np.nan_to_num(v.sigma)


def blades_of(kind: str) -> tuple:
    """The blades of the table's case: blade 1, or a two-blade kind's default pair."""
    b = tuple(FAULT_KINDS[kind].default_blades)
    return b if len(b) > 1 else (1,)


def signature(kind: str, layout=DEFAULT_LAYOUT) -> np.ndarray:
    """The feature change ``(C, H)`` of ``kind`` at its default magnitude and location on
    :func:`blades_of` ``kind``."""
    F = features_of(layout, 9)
    h = solution_phasors(healthy_solution(), layout)
    f = solution_phasors(fault_solution([(kind, blades_of(kind), None, None)]), layout)
    return F.transform(f) - F.transform(h)


def separation_rows(fm, profiles=SENSOR_SETS) -> list:
    """Rows ``(family, A, B, largest change of A x Table 2 bound, d per profile...)`` for
    every ordered pair of kinds in each family of
    :data:`~rotor_hums.isolation_types.FAULT_FAMILIES`."""
    iso = Isolator(fm)
    kinds = np.array([c.kind for c in iso.hypotheses])
    blades = [c.blades for c in iso.hypotheses]
    noise = {p: window_noise(p, fm) for p in profiles}
    scale = DEFAULT_LAYOUT.scale[:, None]
    rows = []
    for fam, members in FAULT_FAMILIES.items():
        for a in members:
            sig = signature(a)
            largest = float(np.nanmax(np.abs(np.nan_to_num(sig)) / scale))
            dist = {}
            for p in profiles:
                r, *_ = iso.residuals(sig, noise[p])
                own = np.array([q == blades_of(a) for q in blades])
                ra = float(np.min(r[own & (kinds == a)]))
                for b in members:
                    if b != a:
                        rb = float(np.min(r[kinds == b]))        # any blades
                        dist[(b, p)] = float(np.sqrt(max(rb - ra, 0.0)))
            for b in members:
                if b != a:
                    rows.append((fam, a, b, largest, *[dist[(b, p)] for p in profiles]))
    return rows


def markdown(rows, profiles=SENSOR_SETS) -> str:
    """The table as Markdown (inseparable pairs, ``d <`` :data:`SEPARABLE_DISTANCE`, in
    bold)."""
    head = ["family", "kind A", "kind B", "A's largest change (x Table 2)",
            *[f"d, {p}" for p in profiles]]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for fam, a, b, big, *ds in rows:
        cells = [f"**{d:.2g}**" if d < SEPARABLE_DISTANCE else f"{d:.3g}" for d in ds]
        out.append(f"| {fam} | {a} | {b} | {big:.3g} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main() -> None:
    from ..maps.cache import load_or_build
    rows = separation_rows(load_or_build())
    print(markdown(rows))


if __name__ == "__main__":
    main()
