"""Averaging of per-revolution phasors over a window of revolutions.

Complex phasors are averaged (not magnitudes and phases separately), so the mean of a
steady harmonic is unbiased by noise and its phase is the phase of the mean. The scatter
between revolutions gives the noise of the mean, used to whiten the changes in fault
isolation.

Shapes: ``W`` window length (revolutions), ``C`` channels, ``H`` harmonics. NaN phasors
(a channel without enough samples in one revolution) are left out entry by entry.
"""
from __future__ import annotations

import numpy as np


def average_phasors(Z):
    """NaN-aware mean of ``Z (R, C, H)``: ``(mean (C, H), std_error (C, H), count (C, H))``.

    ``std_error`` is the standard deviation of the complex mean,
    ``sqrt(sum |z - mean|^2 / (n (n - 1)))`` (NaN for n < 2).
    """
    Z = np.asarray(Z)
    R = Z.shape[0]
    if Z.dtype == complex and R > 1:
        # the common case, all finite: sums over the (real, imaginary) float pairs of the
        # complex layout, no masks (a NaN or inf anywhere makes a sum non-finite)
        f = np.ascontiguousarray(Z).view(np.float64)
        total = f.sum(axis=0)
        if np.isfinite(total).all():
            mean_f = total / R
            d = f - mean_f
            d *= d
            dev = (d[..., 0::2] + d[..., 1::2]).sum(axis=0)
            return (mean_f.view(complex), np.sqrt(dev / (R * (R - 1))),
                    np.full(dev.shape, R))
    ok = ~np.isnan(Z)
    n = ok.sum(axis=0)
    Zs = np.where(ok, Z, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = Zs.sum(axis=0) / n
        dev = np.where(ok, np.abs(Z - mean) ** 2, 0.0).sum(axis=0)
        se = np.sqrt(dev / (n * (n - 1)))
    mean = np.where(n > 0, mean, np.nan + 0j)
    se = np.where(n > 1, se, np.nan)
    return mean, se, n


class PhasorWindow:
    """Ring buffer of the last ``length`` revolutions' phasors, ``(W, C, H)`` complex."""

    def __init__(self, length: int, n_channels: int, n_harmonics: int):
        if length < 1:
            raise ValueError(f"window length must be >= 1, got {length}")
        self.length = int(length)
        self._buf = np.full((self.length, n_channels, n_harmonics), np.nan, dtype=complex)
        self._rev = np.full(self.length, -1, dtype=np.int64)
        self._next = 0
        self.count = 0            # revolutions currently held (<= length)
        self.total = 0            # revolutions ever pushed

    def push(self, Z, rev=None) -> None:
        """Add revolutions ``Z (R, C, H)`` (oldest first)."""
        Z = np.asarray(Z)
        R = Z.shape[0]
        if R == 0:
            return
        if R > self.length:
            Z = Z[-self.length:]
            rev = None if rev is None else np.asarray(rev)[-self.length:]
        k = Z.shape[0]
        if k == self.length:                 # a whole window: stored in order from slot 0
            self._buf[:] = Z
            self._rev[:] = -1 if rev is None else rev
            self._next = 0
        else:
            idx = (self._next + np.arange(k)) % self.length
            self._buf[idx] = Z
            self._rev[idx] = -1 if rev is None else rev
            self._next = int((self._next + k) % self.length)
        self.count = min(self.length, self.count + k)
        self.total += R

    def reset(self) -> None:
        self._buf[:] = np.nan
        self._rev[:] = -1
        self._next = 0
        self.count = 0

    @property
    def full(self) -> bool:
        return self.count >= self.length

    def contents(self) -> np.ndarray:
        """Held revolutions, oldest first, ``(count, C, H)``."""
        if self._next == 0 and self.count == self.length:
            return self._buf.copy()          # already oldest first
        idx = (self._next - self.count + np.arange(self.count)) % self.length
        return self._buf[idx]

    def revolutions(self) -> np.ndarray:
        """Numbers of the held revolutions, oldest first, ``(count,)`` (-1: not given)."""
        idx = (self._next - self.count + np.arange(self.count)) % self.length
        return self._rev[idx].copy()

    def keep_last(self, n: int) -> None:
        """Forget all but the ``n`` newest revolutions (a restart at a change point inside
        the window)."""
        n = max(0, min(int(n), self.count))
        Z, rev = self.contents()[self.count - n:], self.revolutions()[self.count - n:]
        self.reset()
        self.push(Z, rev)
        self.total -= n                      # not pushed twice

    def mean(self):
        """``(mean, std_error, count)`` of the held revolutions (see :func:`average_phasors`)."""
        return average_phasors(self.contents())
