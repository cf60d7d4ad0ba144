"""Cost of the usage computation against the HUMS core's, per revolution (returns figures).

:func:`benchmark_usage` streams ``n_revs`` revolutions of a physics solution (64 samples per
revolution) in chunks of ``chunk_revs``, as the node's processing timer does, through

* the HUMS core's pipeline (:meth:`rotor_hums.core.HumsCore.feed`: revolution cutting,
  harmonic fit of all 30 channels, change-point test, averaging, baseline learning), and
* the usage (:class:`rotor_hums.usage.tracker.UsageTracker`: one flight-condition message
  per revolution to the regime recogniser, the chunk's 12 load channels to the streaming
  rainflow count, Miner damage and exceedances),

timed in the same run, interleaved, the minimum of ``repeat`` passes, in CPU time of the
measuring thread (``time.thread_time``: the machine may be shared). Figures:
``core_us_per_rev``, ``usage_us_per_rev`` and ``usage_to_core``.
"""
from __future__ import annotations

import time

import numpy as np

from rotor_hums.channels import DEFAULT_LAYOUT
from rotor_hums.core import HumsCore
from rotor_hums.hums_config import HumsConfig
from rotor_hums.synthetic import synthetic_stream
from rotor_hums.usage.tracker import UsageTracker
from rotor_sim import wire


def benchmark_usage(n_revs: int = 2000, samples_per_rev: int = 64, chunk_revs: int = 50,
                    solution=None, repeat: int = 3) -> dict:
    """Figures (see the module docstring); ``solution`` defaults to the trimmed baseline
    (μ 0.3, C_T/σ 0.0726)."""
    if solution is None:
        from rotor_sim.api import solve_rotor
        solution = solve_rotor()
    s = synthetic_stream(solution, n_revs, samples_per_rev, rng=0)
    L = DEFAULT_LAYOUT
    names = wire.load_joint_names(L.n_blades)
    loads = s.values[:, [L.index[n] for n in names]]
    step = chunk_revs * samples_per_rev
    rev_stamps = s.stamp_ns[::samples_per_rev]
    mu = np.full(rev_stamps.size, 0.3)
    ct = np.full(rev_stamps.size, 0.0726)
    omega = np.full(rev_stamps.size, float(s.omega))
    core_s = usage_s = np.inf
    revs = 0
    for _ in range(repeat):
        core = HumsCore(HumsConfig())
        t0 = time.thread_time()
        for i in range(0, len(s), step):
            sl = slice(i, i + step)
            core.feed(s.stamp_ns[sl], s.azimuth[sl], s.values[sl], s.omega)
        core_s = min(core_s, time.thread_time() - t0)
        revs = core.revolutions
        tr = UsageTracker(L.n_blades)
        t0 = time.thread_time()
        for r0 in range(0, rev_stamps.size, chunk_revs):
            rs = slice(r0, r0 + chunk_revs)
            tr.add_flight_conditions(rev_stamps[rs], mu[rs], ct[rs], omega[rs])
            sl = slice(r0 * samples_per_rev, (r0 + chunk_revs) * samples_per_rev)
            tr.add_loads(s.stamp_ns[sl], names, loads[sl])
        usage_s = min(usage_s, time.thread_time() - t0)
    core_us = core_s / max(revs, 1) * 1e6
    usage_us = usage_s / rev_stamps.size * 1e6
    return {"n_revs": n_revs, "samples_per_rev": samples_per_rev, "chunk_revs": chunk_revs,
            "core_us_per_rev": core_us, "usage_us_per_rev": usage_us,
            "usage_to_core": usage_us / core_us}


if __name__ == "__main__":
    import json
    print(json.dumps(benchmark_usage(), indent=1))
