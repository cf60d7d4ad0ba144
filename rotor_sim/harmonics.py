"""Harmonic analysis of periodic signals sampled over one revolution.

Convention: ``x(psi) = A_0 + sum_n A_n cos(n psi - phase_n)``, psi the azimuth of
blade 1 (so phases are referenced to blade 1 at psi = 0). ``A_n >= 0``; phases in rad in
(-pi, pi]. Works along the last axis of any array.
"""
from __future__ import annotations

import numpy as np

MAX_HARMONIC = 8


def harmonics(x, n_max: int = MAX_HARMONIC):
    """Magnitudes and phases of harmonics 0..n_max of equally spaced samples (last axis).

    Returns ``(magnitude, phase)`` each of shape ``x.shape[:-1] + (n_max + 1,)``.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[-1]
    if n < 2 * n_max + 1:
        raise ValueError(f"need at least {2 * n_max + 1} samples per revolution for "
                         f"harmonics up to {n_max}, got {n}")
    X = np.fft.rfft(x, axis=-1)[..., : n_max + 1] / n
    X[..., 1:] *= 2.0
    mag = np.abs(X)
    # x = Re(X e^{i n psi}) = |X| cos(n psi + arg X)  ->  phase = -arg X
    phase = -np.angle(X)
    phase[..., 0] = np.where(X[..., 0].real >= 0, 0.0, np.pi)
    mag[..., 0] = np.abs(X[..., 0].real)
    return mag, phase


def signed_mean(x):
    """The steady (0/rev) part with its sign."""
    return np.mean(np.asarray(x, dtype=float), axis=-1)


def synthesise(mag, phase, psi):
    """Inverse of :func:`harmonics` on azimuths ``psi``."""
    n = np.arange(mag.shape[-1])
    return np.sum(mag[..., None, :] * np.cos(n * np.asarray(psi)[:, None] - phase[..., None, :]),
                  axis=-1)
