"""Harmonic analysis convention x = A0 + sum A_n cos(n psi - phase_n), and Eqs. (7)-(8)."""
from __future__ import annotations

import numpy as np
import pytest

from rotor_sim.harmonics import MAX_HARMONIC, harmonics, signed_mean, synthesise
from rotor_sim.loads import steady_vibratory


def _signal(psi, a0, amps, phases):
    x = np.full_like(psi, a0)
    for n, (a, p) in enumerate(zip(amps, phases), start=1):
        x = x + a * np.cos(n * psi - p)
    return x


@pytest.mark.parametrize("n_samples", [17, 48, 96, 101])
def test_recovers_magnitudes_and_phases(n_samples):
    rng = np.random.default_rng(n_samples)
    psi = 2 * np.pi * np.arange(n_samples) / n_samples
    a0 = 2.5
    amps = rng.uniform(0.1, 3.0, MAX_HARMONIC)
    phases = rng.uniform(-np.pi + 1e-3, np.pi, MAX_HARMONIC)
    mag, ph = harmonics(_signal(psi, a0, amps, phases))
    assert mag.shape == ph.shape == (MAX_HARMONIC + 1,)
    assert mag[0] == pytest.approx(a0, rel=1e-12)
    assert ph[0] == 0.0
    np.testing.assert_allclose(mag[1:], amps, rtol=1e-11)
    # phase difference wrapped to (-pi, pi]
    dphi = np.angle(np.exp(1j * (ph[1:] - phases)))
    np.testing.assert_allclose(dphi, 0.0, atol=1e-11)
    assert np.all(ph > -np.pi) and np.all(ph <= np.pi)


def test_phase_convention_examples():
    psi = 2 * np.pi * np.arange(48) / 48
    # pure sin(psi) = cos(psi - pi/2): phase +pi/2; -cos(2 psi) = cos(2 psi - pi): phase pi
    mag, ph = harmonics(np.sin(psi) - np.cos(2 * psi), 4)
    assert mag[1] == pytest.approx(1.0) and ph[1] == pytest.approx(np.pi / 2)
    assert mag[2] == pytest.approx(1.0) and abs(ph[2]) == pytest.approx(np.pi)
    np.testing.assert_allclose(mag[[0, 3, 4]], 0.0, atol=1e-14)


def test_negative_steady_part_has_phase_pi():
    psi = 2 * np.pi * np.arange(32) / 32
    x = -1.75 + 0.3 * np.cos(3 * psi)
    mag, ph = harmonics(x)
    assert mag[0] == pytest.approx(1.75) and ph[0] == pytest.approx(np.pi)
    assert mag[0] * np.cos(ph[0]) == pytest.approx(signed_mean(x))
    assert signed_mean(x) == pytest.approx(-1.75)


def test_works_along_last_axis_and_roundtrips():
    psi = 2 * np.pi * np.arange(40) / 40
    x = np.stack([_signal(psi, 1.0, [1, 0, 0.5], [0.3, 0, -2.0]),
                  _signal(psi, -2.0, [0, 2, 0], [0, 1.0, 0])])
    mag, ph = harmonics(x, 5)
    assert mag.shape == (2, 6)
    np.testing.assert_allclose(synthesise(mag, ph, psi), x, atol=1e-12)


@pytest.mark.parametrize("n_max, n_samples", [(8, 16), (4, 8), (1, 2)])
def test_too_few_samples_raise(n_max, n_samples):
    with pytest.raises(ValueError, match=str(2 * n_max + 1)):
        harmonics(np.zeros(n_samples), n_max)
    harmonics(np.zeros(2 * n_max + 1), n_max)        # the minimum works


def test_steady_vibratory_known_signal():
    psi = 2 * np.pi * np.arange(360) / 360
    x = 3.0 + 2.0 * np.cos(psi - 0.5)       # max 5, min 1 (reached at psi = 0.5 + k pi)
    s, v = steady_vibratory(x)
    assert s == pytest.approx(3.0, abs=1e-3) and v == pytest.approx(2.0, abs=1e-3)
    # exactly sampled extremes, along an axis
    y = np.array([[1.0, 7.0, -3.0, 2.0], [0.0, 0.0, 0.0, 4.0]])
    s, v = steady_vibratory(y)
    np.testing.assert_allclose(s, [2.0, 2.0])
    np.testing.assert_allclose(v, [5.0, 2.0])
    s0, v0 = steady_vibratory(y, axis=0)
    np.testing.assert_allclose(s0, [0.5, 3.5, -1.5, 3.0])
    np.testing.assert_allclose(v0, [0.5, 3.5, 1.5, 1.0])


def test_steady_vibratory_differs_from_mean_for_asymmetric_signal():
    """(max+min)/2 is not the mean: a half-wave rectified cosine has mean 1/pi, steady 1/2."""
    psi = 2 * np.pi * np.arange(720) / 720
    x = np.maximum(np.cos(psi), 0.0)
    s, v = steady_vibratory(x)
    assert s == pytest.approx(0.5) and v == pytest.approx(0.5)
    assert signed_mean(x) == pytest.approx(1 / np.pi, rel=1e-3)
