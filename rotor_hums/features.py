"""Features a healthy rotor cannot produce at any flight condition.

The HUMS decides on two kinds of quantity that are *zero for identical blades at every
flight condition*, so a change of speed, weight, density or rotor speed cancels by
construction:

* **blade-to-blade dissimilarity**: per blade channel (tip flap, lag, twist, pitch link,
  lag damper, 15 % flap moment) and harmonic, each blade's own-azimuth phasor minus the
  rotor mean ``e_k = z_k - (1/Nb) sum_j z_j``. Identical blades in a periodic state
  respond identically on their own azimuth, so ``e_k = 0`` whatever the condition;
* **the hub's non-N_b/rev harmonics** (``n mod Nb != 0``: 1, 2, 3, 5, 6, 7/rev for the
  four-blade rotor): the fixed-frame hub loads of identical blades hold only the steady and
  the ``k Nb``/rev terms (the blade sum filters every other harmonic), so these are zero too.

What is left out is the rotor's *common mode*: the blade mean of every blade channel and
the steady, 4/rev and 8/rev hub loads. Those move with the flight condition (``mu + 0.001``
moves the steady torque by 0.6 x its Table 2 bound) and are not used for detection or
isolation; none of the twelve faults needs them, since each sits on one blade or on two
(track split) and so changes the dissimilarity.

Why ``e_k`` (deviation from the mean of all blades) and not the deviation from the mean of
the *others* ``d_k = Nb/(Nb-1) e_k``: the ``e_k`` of white noise with per-blade variance
``sigma^2`` have the covariance ``sigma^2 (I - J/Nb)``, a projection, so whitening ``e_k`` by
the per-blade ``sigma`` gives an exact chi-square with ``Nb - 1`` degrees of freedom per
channel and harmonic, and a likelihood without a pseudo-inverse. The isolation's
probabilities rest on that.

Arrays keep the ``(C, H)`` layout of :class:`~rotor_hums.channels.ChannelLayout`; entries
that are not features (the common mode) are NaN after :meth:`InvariantFeatures.transform`
with ``masked=True``, which every consumer already treats as "not measured".
"""
from __future__ import annotations

from functools import cached_property

import numpy as np

from .channels import DEFAULT_LAYOUT, ChannelLayout

__all__ = ["InvariantFeatures", "features_of"]


class InvariantFeatures:
    """The flight-condition-invariant feature transform for one layout and ``H`` harmonics.

    Parameters
    ----------
    layout : ChannelLayout
        Channel layout (``C`` columns).
    n_harmonics_plus_one : int
        ``H``, harmonics 0..H-1 per revolution.
    """

    def __init__(self, layout: ChannelLayout = DEFAULT_LAYOUT, n_harmonics_plus_one: int = 9):
        self.layout = layout
        self.H = int(n_harmonics_plus_one)
        nb = layout.n_blades
        blade = layout.blade
        #: column indices ``(Nb, Q)``: blade k's column of blade quantity q
        self.blade_columns = np.array([np.flatnonzero(blade == k) for k in range(1, nb + 1)])
        self.hub_columns = np.flatnonzero(blade == 0)

    @cached_property
    def mask(self) -> np.ndarray:
        """``(C, H)`` bool: True where an entry is a feature (module docstring)."""
        m = np.zeros((self.layout.n_channels, self.H), dtype=bool)
        m[self.blade_columns.ravel(), :] = True
        n = np.arange(self.H)
        m[np.ix_(self.hub_columns, np.flatnonzero(n % self.layout.n_blades != 0))] = True
        return m

    @property
    def n_features(self) -> int:
        """Complex feature entries (steady terms count once, as they are real)."""
        return int(self.mask.sum())

    @property
    def degrees_of_freedom(self) -> int:
        """Real degrees of freedom of the features' noise: per blade channel and harmonic
        ``Nb - 1`` (the deviations sum to zero), two for complex entries, one for steady."""
        nb = self.layout.n_blades
        q = self.blade_columns.shape[1]
        blade = q * (nb - 1) * (2 * (self.H - 1) + 1)
        hub = len(self.hub_columns) * 2 * int(np.sum(np.arange(self.H) % nb != 0))
        return int(blade + hub)

    @cached_property
    def _contiguous(self) -> bool:
        """Whether the blade columns are the first ``Nb Q`` columns, blade-major, and the hub
        columns the rest (the :class:`~rotor_hums.channels.ChannelLayout` order): the
        transform is then a reshape and a mean, no fancy indexing (the HUMS core's
        change-point test transforms every batch)."""
        bc = self.blade_columns
        return bool(np.array_equal(bc, np.arange(bc.size).reshape(bc.shape))
                    and np.array_equal(self.hub_columns,
                                       np.arange(bc.size, self.layout.n_channels)))

    @cached_property
    def _fill(self) -> tuple:
        """``(zero mask (C, H) float, NaN mask (C, H) complex)`` of the non-features."""
        m = self.mask
        return m.astype(float), np.where(m, 0.0, np.nan).astype(complex)

    def transform(self, Z, masked: bool = True) -> np.ndarray:
        """Features of phasors ``Z (..., C, H)`` complex, same shape.

        Blade columns become the deviation from the rotor mean; hub columns keep their
        non-N_b/rev harmonics. With ``masked`` the other entries are NaN, else 0.
        NaN phasors of one blade make that channel's deviations NaN for every blade (the
        mean is unknown).
        """
        Z = np.asarray(Z, dtype=complex)
        bc = self.blade_columns
        nb, q = bc.shape
        if self._contiguous:
            out = np.array(Z, copy=True)
            zb = out[..., :nb * q, :].reshape(Z.shape[:-2] + (nb, q, Z.shape[-1]))
            zb -= zb.mean(axis=-3, keepdims=True)             # in place, through the view
            # the only non-features: the hub's k Nb/rev harmonics (the last columns)
            out[..., nb * q:, ::nb] = np.nan if masked else 0.0
            return out
        else:
            out = np.empty(Z.shape, dtype=complex)
            zb = Z[..., bc, :]
            out[..., bc, :] = zb - zb.mean(axis=-3, keepdims=True)
            out[..., self.hub_columns, :] = Z[..., self.hub_columns, :]
        zero, nan = self._fill
        out *= zero
        if masked:
            out += nan
        return out

    def noise(self, sigma) -> np.ndarray:
        """Per-blade noise ``(C, H)`` to whiten the features with (module docstring): the
        RMS over the blades of ``sigma (C, H)`` per blade channel and harmonic (the exact
        chi-square needs one value per channel); hub entries as they are; NaN where masked."""
        s = np.nan_to_num(np.asarray(sigma, dtype=float), nan=0.0)
        out = np.array(s, dtype=float)
        bc = self.blade_columns
        out[bc, :] = np.sqrt(np.mean(s[bc, :] ** 2, axis=0, keepdims=True))
        out[~self.mask] = np.nan
        return out


_CACHE: dict = {}


def features_of(layout: ChannelLayout, H: int) -> InvariantFeatures:
    """The (shared) :class:`InvariantFeatures` of a layout and ``H``."""
    key = (layout.n_blades, int(H))
    f = _CACHE.get(key)
    if f is None:
        f = _CACHE[key] = InvariantFeatures(layout, H)
    return f
