"""The HUMS channel layout: which measured signal sits in which column, its kind and scale.

The HUMS works on one flat table of ``C = 6 Nb + 6`` channels (30 for the SH-60):

* columns ``6 (k-1) + j`` (k = 1..Nb, j over :data:`rotor_sim.api.BLADE_CHANNELS`):
  ``blade_<k>/tip_flap``, ``tip_lag`` (m), ``tip_twist`` (rad), ``pitch_link`` (N),
  ``lag_damper`` (N), ``flap_moment_15`` (N m) — the names of the JointState streams;
* the last six: ``hub_fx``, ``hub_fy``, ``hub_fz`` (N), ``hub_mx``, ``hub_my``, ``hub_mz``
  (N m) of the WrenchStamped stream, non-rotating hub frame.

Blade columns are analysed against the blade's *own* azimuth ``psi_k = psi + 2 pi (k-1)/Nb``
(``psi`` = blade-1 azimuth, the tach), hub columns against ``psi``; see
:mod:`rotor_hums.harmonic_fit`.

:func:`sample_solution` evaluates a :class:`rotor_sim.api.RotorSolution` on arbitrary
azimuths in this layout (trigonometric interpolation of the 48-point periodic solution).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rotor_sim.api import BLADE_CHANNELS, CHANNEL_KIND, HUB_CHANNELS
from rotor_sim.change_classes import thresholds_si
from rotor_sim.harmonics import harmonics

# joint names of the three streams: the wire contract (re-exported for the HUMS modules)
from rotor_sim.wire import AZIMUTH_JOINT, HUB_FIELDS, LOAD_CHANNELS, TIP_CHANNELS  # noqa: F401

from .harmonic_fit import mag_phase_to_phasors, own_azimuth_factors


@dataclass(frozen=True)
class ChannelLayout:
    """Column layout of the HUMS channel table for an ``n_blades`` rotor."""

    n_blades: int = 4

    @cached_property
    def names(self) -> tuple:
        """Column names, ``(C,)``."""
        out = [f"blade_{k}/{ch}" for k in range(1, self.n_blades + 1) for ch in BLADE_CHANNELS]
        return tuple(out + list(HUB_CHANNELS))

    @property
    def n_channels(self) -> int:
        return len(self.names)

    @cached_property
    def index(self) -> dict:
        """Column name -> column index."""
        return {n: i for i, n in enumerate(self.names)}

    @cached_property
    def blade(self) -> np.ndarray:
        """1-based blade of each column, 0 for hub columns, ``(C,)`` int."""
        b = [k for k in range(1, self.n_blades + 1) for _ in BLADE_CHANNELS]
        return np.array(b + [0] * len(HUB_CHANNELS))

    @cached_property
    def quantity(self) -> tuple:
        """rotor_sim channel name of each column (``tip_flap``, ``hub_fx``...), ``(C,)``."""
        return tuple(n.split("/")[-1] for n in self.names)

    @cached_property
    def kind(self) -> tuple:
        """Physical kind of each column (length/angle/force/moment), ``(C,)``."""
        return tuple(CHANNEL_KIND[q] for q in self.quantity)

    @cached_property
    def thresholds(self) -> np.ndarray:
        """Table 2 (moderate, significant) magnitude thresholds in SI, ``(C, 2)``.

        Component loads (pitch link, lag damper, flap moment at 15 % R) are not in Table 2;
        they take the thresholds of their physical kind (:data:`rotor_sim.api.CHANNEL_KIND`:
        forces like the hub forces, 170/340 lb; moments like the hub moments,
        2500/5000 lb-in).
        """
        return np.array([thresholds_si(k) for k in self.kind])

    @cached_property
    def scale(self) -> np.ndarray:
        """The Table 2 'negligible' bound of each column, the HUMS's unit of change, ``(C,)``."""
        return self.thresholds[:, 0].copy()

    @cached_property
    def azimuth_offset(self) -> np.ndarray:
        """Own-azimuth offset ``2 pi (k-1)/Nb`` of each column (0 for the hub), ``(C,)`` rad."""
        return np.where(self.blade > 0, 2 * np.pi * (self.blade - 1) / self.n_blades, 0.0)

    def columns(self, quantity: str) -> np.ndarray:
        """Column indices of one quantity: ``(Nb,)`` for a blade channel, ``(1,)`` for the hub."""
        return np.array([i for i, q in enumerate(self.quantity) if q == quantity])

    def joint_columns(self, names, channels=TIP_CHANNELS + LOAD_CHANNELS) -> tuple:
        """Map JointState ``names`` to columns: ``(src, dst)`` index arrays.

        ``src`` indexes the message arrays, ``dst`` the layout; joints that are not HUMS
        channels (``rotor/azimuth``, unknown names) are left out.
        """
        src, dst = [], []
        for i, n in enumerate(names):
            j = self.index.get(n)
            if j is not None and self.quantity[j] in channels:
                src.append(i)
                dst.append(j)
        return np.array(src, dtype=np.intp), np.array(dst, dtype=np.intp)

    @cached_property
    def hub_columns(self) -> np.ndarray:
        """Columns of hub_fx..hub_mz in :data:`HUB_FIELDS` order, ``(6,)``."""
        return np.array([self.index[h] for h in HUB_CHANNELS])


DEFAULT_LAYOUT = ChannelLayout(4)


def _fourier_coefficients(x):
    """Complex coefficients ``c_n`` (n = 0..N/2) with ``x(psi) = Re sum c_n e^{i n psi}``."""
    x = np.asarray(x, dtype=float)
    n = x.shape[-1]
    X = np.fft.rfft(x, axis=-1) / n
    X[..., 1:] *= 2.0
    if n % 2 == 0:
        X[..., -1] *= 0.5       # Nyquist term counted once
    return X


def solution_table(sol, layout: ChannelLayout = DEFAULT_LAYOUT):
    """The solution's channels on its own azimuth grid: ``(psi (N,), values (N, C))``.

    ``psi`` is blade-1 azimuth; blade channels are the solution's blade rows as they are
    (``sol.channel`` is already sampled on blade-1 azimuth).
    """
    psi = np.asarray(sol.psi, dtype=float)
    vals = np.empty((psi.size, layout.n_channels))
    for ch in BLADE_CHANNELS:
        vals[:, layout.columns(ch)] = np.asarray(sol.channel(ch))[: layout.n_blades].T
    for ch in HUB_CHANNELS:
        vals[:, layout.index[ch]] = sol.channel(ch)
    return psi, vals


def sample_solution(sol, psi, layout: ChannelLayout = DEFAULT_LAYOUT) -> np.ndarray:
    """Channels of a :class:`~rotor_sim.api.RotorSolution` at blade-1 azimuths ``psi``.

    Band-limited (trigonometric) interpolation of the periodic solution, so the harmonics
    of the result equal the solution's for any sampling. Returns ``(N, C)`` in SI.
    """
    grid, vals = solution_table(sol, layout)
    if not np.allclose(grid, 2 * np.pi * np.arange(grid.size) / grid.size):
        raise ValueError("solution azimuth grid must be equally spaced from 0")
    c = _fourier_coefficients(vals.T)                     # (C, N/2+1)
    n = np.arange(c.shape[-1])
    e = np.exp(1j * np.outer(np.asarray(psi, dtype=float), n))   # (M, N/2+1)
    return (e @ c.T).real


def solution_phasors(sol, layout: ChannelLayout = DEFAULT_LAYOUT, n_harmonics: int = 8):
    """Own-azimuth phasors of a :class:`~rotor_sim.api.RotorSolution`, ``(C, H)`` complex.

    From ``rotor_sim.harmonics`` (blade-1 reference, FFT of the 48-point solution), blade
    columns rotated to their own azimuth: ``z(own) = z(ref) e^{-i n 2 pi (k-1)/Nb}``.
    """
    _, vals = solution_table(sol, layout)
    mag, phase = harmonics(vals.T, n_harmonics)
    return mag_phase_to_phasors(mag, phase) * own_azimuth_factors(layout.azimuth_offset,
                                                                   n_harmonics)
