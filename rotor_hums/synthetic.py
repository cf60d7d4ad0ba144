"""Synthetic sample streams from a physics solution, with optional sensor imperfections.

For tests, benchmarks and offline studies without a running sim: the periodic solution of
:func:`rotor_sim.api.solve_rotor` / ``solve_with_faults`` is sampled at the azimuths a
tach would report (trigonometric interpolation, :func:`rotor_hums.channels.sample_solution`),
with Gaussian noise per quantity, dropped, duplicated and jittered samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .channels import DEFAULT_LAYOUT, ChannelLayout, sample_solution

OMEGA_RAD_S = 27.05
#: noise levels (1 sigma, SI) the HUMS tests use: tip 1 mm, twist 0.01 deg, hub 20 N /
#: 20 N m, component loads 20 N / 20 N m
TEST_NOISE = {"tip_flap": 1e-3, "tip_lag": 1e-3, "tip_twist": np.deg2rad(0.01),
              "pitch_link": 20.0, "lag_damper": 20.0, "flap_moment_15": 20.0,
              "hub_fx": 20.0, "hub_fy": 20.0, "hub_fz": 20.0,
              "hub_mx": 20.0, "hub_my": 20.0, "hub_mz": 20.0}


@dataclass
class SampleStream:
    """``stamp_ns (M,)``, blade-1 ``azimuth (M,)`` wrapped to [0, 2 pi), ``values (M, C)``,
    rotor speed ``omega`` rad/s; in arrival order (duplicates included)."""

    stamp_ns: np.ndarray
    azimuth: np.ndarray
    values: np.ndarray
    omega: float

    def __len__(self):
        return self.stamp_ns.size


def noise_vector(noise, layout: ChannelLayout = DEFAULT_LAYOUT) -> np.ndarray:
    """Per-column standard deviations ``(C,)`` from a ``{quantity: sigma}`` dict."""
    noise = noise or {}
    unknown = set(noise) - set(layout.quantity)
    if unknown:
        raise KeyError(f"unknown noise quantities {sorted(unknown)}; valid: "
                       f"{sorted(set(layout.quantity))}")
    return np.array([float(noise.get(q, 0.0)) for q in layout.quantity])


def synthetic_stream(sol, n_revs: int, samples_per_rev: int = 64, omega: float = OMEGA_RAD_S,
                     t0_ns: int = 0, psi0: float = 0.0, noise=None, drop: float = 0.0,
                     duplicate: float = 0.0, jitter: float = 0.0, rng=None,
                     layout: ChannelLayout = DEFAULT_LAYOUT) -> SampleStream:
    """``n_revs`` revolutions of ``sol`` sampled ``samples_per_rev`` times per revolution.

    ``psi0``: azimuth of the first sample (rad); ``noise``: ``{quantity: sigma}`` (SI);
    ``drop``/``duplicate``: fraction of samples removed / sent twice; ``jitter``: sample
    times jittered by up to this fraction of the spacing (uneven sampling).
    """
    rng = np.random.default_rng(rng)
    n = int(n_revs * samples_per_rev)
    k = np.arange(n, dtype=float)
    if jitter:
        k = k + rng.uniform(-jitter, jitter, n) * 0.5
    psi_u = psi0 + 2 * np.pi * k / samples_per_rev
    t = t0_ns + np.round((psi_u - psi0) / omega * 1e9).astype(np.int64)
    vals = sample_solution(sol, np.mod(psi_u, 2 * np.pi), layout)
    sd = noise_vector(noise, layout)
    if sd.any():
        vals = vals + rng.standard_normal(vals.shape) * sd
    keep = rng.random(n) >= drop if drop else np.ones(n, bool)
    idx = np.flatnonzero(keep)
    if duplicate:
        dup = idx[rng.random(idx.size) < duplicate]
        idx = np.sort(np.concatenate((idx, dup)), kind="stable")
    return SampleStream(t[idx], np.mod(psi_u[idx], 2 * np.pi), vals[idx], float(omega))
