"""The change-point test of the HUMS averaging window (``rotor_hums.core`` docstring).

Each clean revolution is tested against the window it would join: its whitened chi-square
against the window mean (the revolution-to-revolution variance of the window, floored by
the channel's pooled value, the learned baseline's and the isolation's noise floor) is
within ``change_sigma`` standard deviations of its expectation, or no entry moved by more
than the isolation's detection threshold. :class:`ChangePointTest` holds the per-channel
scale and the caches; :class:`rotor_hums.core.HumsCore` owns one.
"""
from __future__ import annotations

import numpy as np

from .averaging import average_phasors

__all__ = ["SPLIT_T", "ChangePointTest", "pooled_sigma", "split_point"]

#: the split statistic (:func:`split_point`, a standard normal per split under one rotor
#: state) above which a window holds two rotor states: the largest of ``W - 1`` correlated
#: splits exceeds 4.5 with probability below ``(W - 1) 6.8e-6`` (Bonferroni; 5e-5 for the
#: default 8 revolutions), so a steady fault restarts its window about once in 2e4 verdicts
SPLIT_T = 4.5


def pooled_sigma(se) -> np.ndarray:
    """Noise of phasor means ``(C, H)``: per entry, but never below the channel's pooled
    value (white noise gives harmonics 1..N equal complex variance and the steady term a
    quarter of it), which steadies a scatter estimated from a few revolutions."""
    se = np.asarray(se, dtype=float)
    if not np.isfinite(se).all():
        se = np.nan_to_num(se, nan=0.0)
    if se.shape[1] < 2:
        return se
    pooled = np.sqrt(np.mean(se[:, 1:] ** 2, axis=1))
    floor = np.repeat(pooled[:, None], se.shape[1], axis=1)
    floor[:, 0] *= 0.5
    return np.maximum(se, floor)


class ChangePointTest:
    """The test for one channel layout: ``scale (C,)`` is the layout's per-channel scale
    (:attr:`rotor_hums.channels.ChannelLayout.scale`, the Table 2 bounds in SI)."""

    def __init__(self, scale, mask=None):
        self.scale = np.asarray(scale, dtype=float)
        #: ``(C, H)`` bool: the entries tested (the invariant features of
        #: :mod:`rotor_hums.features`); the others must be passed as 0 (None: all)
        self.mask = None if mask is None else np.asarray(mask, dtype=bool)
        self._bvar = None
        self._fvar = None
        self._poolw = None

    def scatter_var(self, ref, baseline, isolation, stats=None) -> np.ndarray:
        """Revolution-to-revolution variance ``(C, H)`` (complex, E|z - mean|^2): from
        ``ref (R, C, H)`` pooled per channel, never below the learned baseline's, plus the
        isolation's noise floor squared. ``stats``: ``average_phasors(ref)`` if known."""
        var = np.zeros(ref.shape[1:])
        if ref.shape[0] >= 2:
            _, se, n = average_phasors(ref) if stats is None else stats
            var = pooled_sigma(se) ** 2 * np.maximum(n, 1)
        return (np.maximum(var, self.baseline_var(baseline))
                + self.floor_var(isolation.noise_floor))

    def baseline_var(self, baseline):
        """The learned baseline's revolution variance ``(C, H)`` (0 without one); cached
        per baseline object."""
        b = baseline
        if b is None or b.n_revolutions <= 1:
            return 0.0
        cached = self._bvar
        if cached is None or cached[0] is not b:
            cached = (b, pooled_sigma(b.std_error) ** 2 * b.n_revolutions)
            self._bvar = cached
        return cached[1]

    def floor_var(self, noise_floor: float):
        """The isolation's noise floor squared per channel ``(C, 1)``; cached per value."""
        nf = noise_floor
        cached = self._fvar
        if cached is None or cached[0] != nf:
            cached = (nf, (nf * self.scale[:, None]) ** 2)
            self._fvar = cached
        return cached[1]

    def agree(self, Zb, ref, baseline, isolation, change_sigma: float) -> np.ndarray:
        """Which revolutions ``Zb (k, C, H)`` fit the mean of ``ref (R, C, H)``: their
        whitened chi-square is within ``change_sigma`` standard deviations of its
        expectation, or no entry moved by more than the isolation's ``detection_threshold``
        (a change the isolation could not see is no reason to restart); ``(k,)`` bool."""
        R = ref.shape[0]
        k = Zb.shape[0]
        if R > 1 and Zb.dtype == complex and ref.dtype == complex:
            within = self._agree_finite(Zb, ref, baseline, isolation, change_sigma)
            if within is not None:
                return within
        stats = average_phasors(ref) if R > 1 else None
        m = ref[0] if stats is None else stats[0]
        var = self.scatter_var(ref, baseline, isolation, stats) * (1.0 + 1.0 / R)
        thr = isolation.detection_threshold * self.scale[:, None]
        if np.isfinite(m).all() and Zb.dtype == complex:
            # |d|^2 from the (real, imaginary) pairs of the complex memory layout, and the
            # chi-square as one matrix-vector product: no complex abs, no masks
            d = np.ascontiguousarray(Zb).view(np.float64) - m.view(np.float64)
            d *= d                                                 # (k, C, 2H)
            w = np.repeat(1.0 / var, 2, axis=1).ravel()            # real and imaginary
            chi = d.reshape(k, -1) @ w
            if np.isfinite(chi).all():                             # no NaN phasor
                E = self._entries(var)
                within = chi <= E + change_sigma * np.sqrt(2.0 * E)
                if within.all():
                    return within
                d2 = d[..., 0::2] + d[..., 1::2]                   # |d|^2 (k, C, H)
                return within | ~(d2 > thr ** 2).any(axis=(1, 2))
        d = Zb - m
        ok = np.isfinite(d)
        if self.mask is not None:
            ok &= self.mask
        ad = np.where(ok, np.abs(np.where(ok, d, 0)), 0.0)
        E = ok.sum(axis=(1, 2))
        chi = (ad ** 2 / var).sum(axis=(1, 2))
        within = chi <= E + change_sigma * np.sqrt(2.0 * E)
        material = (ad > thr).any(axis=(1, 2))
        return within | ~material | (E == 0)

    def _entries(self, var) -> float:
        """Complex entries the chi-square sums (its expectation)."""
        return float(var.size if self.mask is None else self.mask.sum())

    def _pool_weights(self, H: int) -> np.ndarray:
        """``[1/4, 1, 1, ...] (H,)``: :func:`pooled_sigma`'s floor, squared (cached)."""
        w = self._poolw
        if w is None or w.size != H:
            w = self._poolw = np.ones(H)
            w[0] = 0.25
        return w

    def _agree_finite(self, Zb, ref, baseline, isolation, change_sigma: float):
        """:meth:`agree` when the window ``ref (R >= 2, C, H)`` and the revolutions are all
        finite (None otherwise): the same arithmetic as :func:`average_phasors`,
        :func:`pooled_sigma` and :meth:`scatter_var` in that case, fused on the (real,
        imaginary) float pairs of the complex layout, without their general-case masks and
        copies."""
        R, C, H = ref.shape
        k = Zb.shape[0]
        f = np.ascontiguousarray(ref).view(np.float64)         # (R, C, 2H)
        mean_f = f.sum(axis=0)
        mean_f /= R
        d = f - mean_f
        d *= d
        # revolution variance |z - mean|^2 / (R - 1) = se^2 R, floored by pooled_sigma
        # (squared: the channel's mean over harmonics 1.., a quarter of it for the steady
        # term), the learned baseline's and the noise floor; (1 + 1/R): of the difference
        # of a revolution and the mean
        var = (d[..., 0::2] + d[..., 1::2]).sum(axis=0)
        var /= R - 1
        if H > 1:
            pooled = var[:, 1:].sum(axis=1)
            pooled /= H - 1
            var = np.maximum(var, np.multiply.outer(pooled, self._pool_weights(H)), out=var)
        var = np.maximum(var, self.baseline_var(baseline), out=var)
        var += self.floor_var(isolation.noise_floor)
        var *= 1.0 + 1.0 / R
        d = np.ascontiguousarray(Zb).view(np.float64) - mean_f  # (k, C, 2H)
        d *= d
        w = np.empty((C, H, 2))                                 # 1/var, real and imaginary
        np.divide(1.0, var[..., None], out=w)
        chi = d.reshape(k, -1) @ w.ravel()
        if not np.isfinite(chi.sum()):     # a non-finite phasor (of the window or tested)
            return None
        E = self._entries(var)
        within = chi <= E + change_sigma * np.sqrt(2.0 * E)
        if within.all():
            return within
        thr = isolation.detection_threshold * self.scale[:, None]
        d2 = d[..., 0::2] + d[..., 1::2]                       # |d|^2 (k, C, H)
        return within | ~(d2 > thr ** 2).any(axis=(1, 2))


def split_point(d, var, direction) -> tuple:
    """Where a window of revolutions changes along a direction: the maximum-likelihood split
    of a step in the mean.

    Parameters
    ----------
    d : ndarray, complex, (R, E)
        Each revolution's change against the baseline (features; NaN entries ignored).
    var : ndarray, (E,)
        One revolution's noise variance per entry (complex, E|n|^2).
    direction : ndarray, complex, (E,)
        The change looked for (the explanation's fitted signature).

    Returns
    -------
    (k, t) : the first revolution of the later state (1 .. R - 1; 0 when no split can be
        made) and the split's statistic: each revolution projected on the matched filter of
        ``direction`` (unit variance), the later mean minus the earlier over its standard
        deviation, largest in magnitude over the splits (standard normal per split when the
        window holds one state: the two-sample z test of a CUSUM change point).
    """
    d = np.asarray(d, dtype=complex)
    R = d.shape[0]
    f = np.asarray(direction, dtype=complex)
    v = np.asarray(var, dtype=float)
    ok = np.isfinite(f) & np.isfinite(v) & (v > 0) & np.isfinite(d).all(axis=0)
    if R < 2 or not ok.any():
        return 0, 0.0
    g = np.conj(f[ok]) / v[ok]
    norm = float(np.sqrt(np.sum(np.abs(f[ok]) ** 2 / v[ok])))
    if not norm > 0:
        return 0, 0.0
    # Re(g . n) has variance norm^2 / 2 for complex noise of variance v per entry
    s = np.sqrt(2.0) * (d[:, ok] @ g).real / norm                 # (R,) unit variance
    k = np.arange(1, R)
    c = np.cumsum(s)
    before = c[:-1] / k
    after = (c[-1] - c[:-1]) / (R - k)
    t = (after - before) / np.sqrt(1.0 / k + 1.0 / (R - k))
    i = int(np.argmax(np.abs(t)))
    return int(k[i]), float(t[i])
