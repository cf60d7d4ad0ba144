"""Per-revolution harmonic fit on the azimuth tags: least squares, batched, NaN-aware.

Model of one channel over one revolution (``psi`` the blade-1 azimuth of each sample)::

    x(psi) = a_0 + sum_{n=1..N} a_n cos(n psi) + b_n sin(n psi)
           = Re sum_n z_n e^{i n psi},   z_0 = a_0,  z_n = a_n - i b_n = A_n e^{-i phi_n}

i.e. ``x = A_0 + sum A_n cos(n psi - phi_n)``, the convention of
:mod:`rotor_sim.harmonics`. The phasor ``z_n`` (complex) is what the HUMS averages and
differences. Fitting the azimuth tags (not FFT bins) makes dropped, duplicated and unevenly
spaced samples harmless: the least-squares solution is exact for a signal band-limited to
the fitted harmonics whatever the sampling, provided the design matrix has full rank
(enforced by a minimum sample count and a largest azimuth gap).

**Own azimuth.** Blade columns are reported against the blade's own azimuth
``psi_k = psi + 2 pi (k-1)/Nb``, so identical blades have identical harmonics and the
phasors of blade k are ``z_n(own) = z_n(blade-1 ref) e^{-i n 2 pi (k-1)/Nb}``, i.e.
``phi_n(own) = phi_n(ref) + n 2 pi (k-1)/Nb``. (rotor_sim's ``sol.harmonics`` uses the
blade-1 reference for every blade.) The fit itself is done once against ``psi`` for all
channels (one least-squares problem with ``C`` right-hand sides) and rotated afterwards.

Shapes: ``N`` samples in a revolution, ``C`` channels, ``P = 2 n_fit + 1`` basis
functions, ``H = n_harmonics + 1`` reported harmonics, ``R`` revolutions.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

TWO_PI = 2.0 * np.pi


def design_matrix(psi, n_fit: int) -> np.ndarray:
    """``[1, cos psi, sin psi, ..., cos n_fit psi, sin n_fit psi]``: ``psi.shape + (P,)``."""
    psi = np.asarray(psi, dtype=float)
    n = np.arange(1, n_fit + 1)
    arg = psi[..., None] * n
    out = np.empty(psi.shape + (2 * n_fit + 1,))
    out[..., 0] = 1.0
    out[..., 1::2] = np.cos(arg)
    out[..., 2::2] = np.sin(arg)
    return out


def coefficients_to_phasors(beta, n_harmonics: int) -> np.ndarray:
    """Least-squares coefficients ``(..., P, C)`` -> phasors ``(..., C, H)`` (complex)."""
    beta = np.asarray(beta)
    z = np.empty(beta.shape[:-2] + (beta.shape[-1], n_harmonics + 1), dtype=complex)
    z[..., 0] = beta[..., 0, :]
    a = beta[..., 1:2 * n_harmonics + 1:2, :]
    b = beta[..., 2:2 * n_harmonics + 2:2, :]
    z[..., 1:] = np.swapaxes(a - 1j * b, -1, -2)
    return z


def own_azimuth_factors(azimuth_offset, n_harmonics: int) -> np.ndarray:
    """``e^{-i n offset_c}``: multiply blade-1-referenced phasors to get own-azimuth ones.

    ``azimuth_offset`` ``(C,)`` rad (``2 pi (k-1)/Nb`` for blade k, 0 for hub columns);
    returns ``(C, H)`` complex.
    """
    n = np.arange(n_harmonics + 1)
    return np.exp(-1j * np.outer(np.asarray(azimuth_offset, dtype=float), n))


def phasors_to_mag_phase(z):
    """Phasors -> ``(magnitude, phase)`` in :mod:`rotor_sim.harmonics` form.

    The steady term keeps its sign through ``phase_0`` in {0, pi}; phases in (-pi, pi].
    """
    z = np.asarray(z)
    mag = np.abs(z)
    phase = -np.angle(z)
    mag[..., 0] = np.abs(z[..., 0].real)
    phase[..., 0] = np.where(z[..., 0].real >= 0, 0.0, np.pi)
    return mag, phase


def mag_phase_to_phasors(mag, phase) -> np.ndarray:
    """Inverse of :func:`phasors_to_mag_phase` (``rotor_sim.harmonics`` output -> phasors)."""
    z = np.asarray(mag) * np.exp(-1j * np.asarray(phase))
    z[..., 0] = z[..., 0].real
    return z


def max_azimuth_gap(psi) -> float:
    """Largest azimuth gap (rad) of sorted samples in [0, 2 pi), wrap-around included."""
    psi = np.asarray(psi, dtype=float)
    if psi.size == 0:
        return TWO_PI
    inner = np.max(np.diff(psi)) if psi.size > 1 else 0.0
    return float(max(inner, psi[0] + TWO_PI - psi[-1]))


@dataclass
class FitSettings:
    """What a revolution must offer to be fitted.

    ``n_harmonics``: harmonics reported (0..8). ``n_fit``: harmonics in the model (>=
    ``n_harmonics``; extra guard harmonics keep content above 8/rev from leaking into the
    reported ones when samples are uneven). A revolution (or one channel of it) needs at
    least ``2 n_fit + 1 + margin`` finite samples and no azimuth gap above ``max_gap_deg``.
    """

    n_harmonics: int = 8
    n_fit: int = 8
    margin: int = 8
    max_gap_deg: float = 40.0

    def __post_init__(self):
        if self.n_fit < self.n_harmonics:
            raise ValueError(f"n_fit ({self.n_fit}) must be >= n_harmonics ({self.n_harmonics})")

    @property
    def n_basis(self) -> int:
        return 2 * self.n_fit + 1

    @property
    def min_samples(self) -> int:
        return self.n_basis + self.margin

    @property
    def max_gap_rad(self) -> float:
        return np.deg2rad(self.max_gap_deg)


def fit_revolution(psi, values, settings: FitSettings = FitSettings(), azimuth_offset=None):
    """Harmonics of one revolution: ``psi (N,)`` rad in [0, 2 pi), ``values (N, C)``.

    NaN samples are left out channel by channel. Returns phasors ``(C, H)`` (NaN rows for
    channels without enough samples) — own-azimuth if ``azimuth_offset (C,)`` is given.
    """
    psi = np.asarray(psi, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    order = np.argsort(psi, kind="stable")
    psi, values = psi[order], values[order]
    H = settings.n_harmonics + 1
    out = np.full((values.shape[1], H), np.nan, dtype=complex)
    finite = np.isfinite(values)
    masks, group = np.unique(finite.T, axis=0, return_inverse=True)
    group = np.asarray(group).ravel()
    for g, mask in enumerate(masks):
        cols = np.flatnonzero(group == g)
        p = psi[mask]
        if p.size < settings.min_samples or max_azimuth_gap(p) > settings.max_gap_rad:
            continue
        A = design_matrix(p, settings.n_fit)
        beta = np.linalg.lstsq(A, values[mask][:, cols], rcond=None)[0]
        out[cols] = coefficients_to_phasors(beta, settings.n_harmonics)
    if azimuth_offset is not None:
        out *= own_azimuth_factors(azimuth_offset, settings.n_harmonics)
    return out


@dataclass
class FitResult:
    """Fitted revolutions of one batch.

    ``phasors (R, C, H)`` complex (own azimuth; NaN where a channel lacked samples),
    ``rev (R,)`` revolution numbers, ``stamp_ns (R,)`` / ``stamp_end_ns (R,)`` stamps of
    each revolution's first / last sample, ``n_samples (R,)``; ``skipped`` revolution
    numbers rejected as a whole, with ``skip_reason`` ('samples' or 'gap'); ``complete``
    when nothing was rejected or left out (the grid fast path).
    """

    phasors: np.ndarray
    rev: np.ndarray
    stamp_ns: np.ndarray
    n_samples: np.ndarray
    skipped: list = field(default_factory=list)
    skip_reason: list = field(default_factory=list)
    channel_fits_dropped: int = 0
    stamp_end_ns: np.ndarray | None = None
    #: every revolution of the batch fitted on every channel from finite samples
    complete: bool = False


class RevolutionFitter:
    """Batched least-squares fits of many revolutions, with cached pseudo-inverses.

    Revolutions with the same number of samples are stacked. In the common case (a steady
    stream: every revolution sampled at the same azimuths) the pseudo-inverse of the
    design matrix is computed once and all revolutions and channels are fitted with a
    single matrix product; other all-finite revolutions go through batched normal
    equations; revolutions with NaN samples are fitted one by one, per group of channels
    with the same finite samples.

    A batch that is entirely the common case (every revolution ``n`` samples on one cached
    grid, all values finite) skips the bookkeeping: one product of the ``(R, C, n)`` view
    of the samples with the grid's phasor operator writes the complex phasors directly
    (:meth:`fit_parts`); anything else takes the general path above.
    """

    GRID_TOL_RAD = 1e-9
    MAX_GRIDS_PER_COUNT = 8

    def __init__(self, settings: FitSettings = FitSettings(), azimuth_offset=None):
        self.settings = settings
        self.azimuth_offset = azimuth_offset
        self._rot = (None if azimuth_offset is None
                     else own_azimuth_factors(azimuth_offset, settings.n_harmonics))
        self._grids: dict[int, list] = {}        # n -> [(grid (n,), pinv (P, n))]
        #: the cached ``[grid (n,), pinv (P, n), W (n, 2 H)]`` a batch last matched (None
        #: before): the grid a fast path expects the next batch on
        self.last_grid: list | None = None

    def _pinv(self, grid):
        return np.linalg.pinv(design_matrix(grid, self.settings.n_fit))

    def _phasor_operator(self, pinv) -> np.ndarray:
        """``pinv (P, n)`` -> ``W (n, 2 H)``: ``x (n,) @ W`` is the phasors ``(H,)`` as
        interleaved (real, imaginary) floats, i.e. the memory layout of a complex array,
        so one real matrix product writes the complex result in place (no conversion)."""
        H = self.settings.n_harmonics + 1
        W = np.zeros((pinv.shape[1], 2 * H))
        W[:, 0] = pinv[0]
        W[:, 2::2] = pinv[1:2 * H - 1:2].T                 # a_n
        W[:, 3::2] = -pinv[2:2 * H:2].T                    # -b_n
        return W

    def _grid_operator(self, Psi):
        """The cached ``W`` of :meth:`_phasor_operator` whose grid every row of
        ``Psi (R, n)`` matches (within :attr:`GRID_TOL_RAD`); None when there is none."""
        grids = self._grids.setdefault(Psi.shape[1], [])
        for entry in grids:
            if np.abs(Psi - entry[0]).max() < self.GRID_TOL_RAD:
                if len(entry) == 2:                        # W made on first use
                    entry.append(self._phasor_operator(entry[1]))
                self.last_grid = entry
                return entry[2]
        first = Psi[0]
        if (len(grids) < self.MAX_GRIDS_PER_COUNT and np.all(np.diff(first) > 0)
                and max_azimuth_gap(first) <= self.settings.max_gap_rad
                and np.abs(Psi - first).max() < self.GRID_TOL_RAD):
            # every revolution on one new grid that :meth:`fit` would accept (a steady
            # tach's first batch): keep it
            first = first.copy()
            pinv = self._pinv(first)
            grids.append([first, pinv, self._phasor_operator(pinv)])
            self.last_grid = grids[-1]
            return grids[-1][2]
        return None

    def fit_parts(self, parts) -> FitResult | None:
        """The common case in one matrix product per part: each part ``(psi, values,
        offsets, rev, stamp_ns)`` (as :meth:`fit` takes them; ``stamp_ns`` may be None)
        holds ``R`` revolutions of ``n`` samples back to back, every one on a cached
        azimuth grid. Returns one FitResult for all parts (``complete`` when every value was
        finite; channels without any finite sample NaN, revolutions with a partly NaN
        channel fitted by :func:`fit_revolution`), or None when the parts are not like that
        (:meth:`fit` then fits them the general way)."""
        s = self.settings
        plan = []
        for psi, values, offsets, _, _ in parts:
            R = offsets.size - 1
            if R < 1 or values.ndim != 2 or values.dtype != np.float64:
                return None
            n = int(offsets[1] - offsets[0])
            lo, hi = int(offsets[0]), int(offsets[-1])
            if n < s.min_samples or hi - lo != n * R:
                return None
            if R > 1 and not (np.diff(offsets) == n).all():
                return None
            W = self._grid_operator(np.asarray(psi[lo:hi], dtype=float).reshape(R, n))
            if W is None:
                return None
            plan.append((R, n, lo, hi, W))
        if not plan:
            return None
        return self.fit_planned(parts, plan)

    def fit_planned(self, parts, plan) -> FitResult:
        """The products of :meth:`fit_parts`: ``plan`` holds per part ``(R, n, lo, hi, W)``
        (revolutions, samples per revolution, row range, phasor operator of its grid)."""
        s = self.settings
        H = s.n_harmonics + 1
        C = parts[0][1].shape[1]
        total = sum(q[0] for q in plan)
        Z = np.empty((total, C, H), dtype=complex)
        st0 = np.zeros(total, dtype=np.int64)
        st1 = np.zeros(total, dtype=np.int64)
        counts = np.empty(total, dtype=np.intp)
        a = 0
        with np.errstate(invalid="ignore", over="ignore"):   # NaN input: checked below
            for (R, n, lo, hi, W), (_, values, _, _, stamp_ns) in zip(plan, parts):
                Y = values[lo:hi].reshape(R, n, C)
                np.matmul(Y.transpose(0, 2, 1), W, out=Z[a:a + R].view(np.float64))
                if stamp_ns is not None:
                    st0[a:a + R] = stamp_ns[lo:hi:n]
                    st1[a:a + R] = stamp_ns[lo + n - 1:hi:n]
                counts[a:a + R] = n
                a += R
        # a NaN or inf sample makes its channel's steady term non-finite (every weight of
        # the mean is nonzero). A channel with no finite sample in a revolution (a stream
        # that is absent) is correctly NaN; a revolution with a channel partly NaN is fitted
        # again by the NaN-aware least squares
        # (a finite sum of the steady terms: all finite, the common case, in one reduction)
        complete = bool(np.isfinite(Z[:, :, 0].real.sum()))
        dropped = 0
        if not complete:
            ok = np.isfinite(Z[:, :, 0].real)
            complete = bool(ok.all())
        if not complete:
            a = 0
            for (R, n, lo, hi, _), (psi, values, _, _, _) in zip(plan, parts):
                Y = values[lo:hi].reshape(R, n, C)
                for r in np.flatnonzero(~ok[a:a + R].all(axis=1)):
                    if np.isnan(Y[r][:, ~ok[a + r]]).all():
                        Z[a + r, ~ok[a + r]] = np.nan       # inf: NaN as lstsq leaves it
                    else:
                        sl = slice(lo + r * n, lo + (r + 1) * n)
                        Z[a + r] = fit_revolution(psi[sl], values[sl], s)
                    dropped += int(np.isnan(Z[a + r, :, 0]).sum())
                a += R
        if self._rot is not None:
            Z *= self._rot
        rev = parts[0][3] if len(parts) == 1 else np.concatenate([q[3] for q in parts])
        return FitResult(Z, np.asarray(rev), st0, counts, [], [], dropped, st1,
                         complete=complete)

    def _fit_equal_count(self, Psi, Y):
        """``Psi (G, n)``, ``Y (G, n, C)`` all finite -> coefficients ``(G, P, C)``."""
        G, n = Psi.shape
        C = Y.shape[-1]
        P = self.settings.n_basis
        beta = np.empty((G, P, C))
        todo = np.ones(G, dtype=bool)
        grids = self._grids.setdefault(n, [])
        for g in range(len(grids) + 1):
            if g == len(grids):
                if not todo.any() or len(grids) >= self.MAX_GRIDS_PER_COUNT:
                    break
                # a new grid: the first revolution not fitted yet, and whichever share it
                first = Psi[np.flatnonzero(todo)[0]].copy()
                pinv = self._pinv(first)
                grids.append([first, pinv, self._phasor_operator(pinv)])
                self.last_grid = grids[-1]
            grid, pinv = grids[g][0], grids[g][1]
            hit = todo & (np.max(np.abs(Psi - grid), axis=1) < self.GRID_TOL_RAD)
            if hit.any():
                k = int(hit.sum())
                Yt = np.moveaxis(Y[hit], 1, 0).reshape(n, k * C)
                beta[hit] = np.moveaxis((pinv @ Yt).reshape(P, k, C), 0, 1)
                todo &= ~hit
        if todo.any():                       # off every grid kept: normal equations
            A = design_matrix(Psi[todo], self.settings.n_fit)          # (g, n, P)
            At = np.swapaxes(A, 1, 2)
            beta[todo] = np.linalg.solve(At @ A, At @ Y[todo])
        return beta

    def fit(self, psi, values, offsets, rev=None, stamp_ns=None) -> FitResult:
        """Fit revolutions stored back to back.

        ``psi (M,)`` azimuth within the revolution, rad in [0, 2 pi), increasing inside each
        revolution; ``values (M, C)``; ``offsets (R+1,)`` start of each revolution in the
        sample arrays; ``rev (R,)`` revolution numbers and ``stamp_ns (M,)`` optional.
        """
        s = self.settings
        psi = np.asarray(psi, dtype=float)
        values = np.asarray(values, dtype=float)
        offsets = np.asarray(offsets, dtype=np.intp)
        R = offsets.size - 1
        C = values.shape[1]
        rev = np.arange(R) if rev is None else np.asarray(rev)
        if R and psi.size:
            on_grid = self.fit_parts([(psi, values, offsets, rev, stamp_ns)])
            if on_grid is not None:
                return on_grid
        counts = np.diff(offsets)
        # largest azimuth gap of each revolution, wrap-around included (vectorised)
        gap = np.full(R, TWO_PI)
        nonempty = counts > 0
        if psi.size:
            d = np.diff(psi, prepend=psi[0])
            d[offsets[:-1][nonempty]] = 0.0                 # no gap across revolutions
            inner = np.maximum.reduceat(d, offsets[:-1][nonempty]) if nonempty.any() else d[:0]
            first = psi[offsets[:-1][nonempty]]
            last = psi[offsets[1:][nonempty] - 1]
            gap[nonempty] = np.maximum(inner, first + TWO_PI - last)
        ok = (counts >= s.min_samples) & (gap <= s.max_gap_rad)
        skipped = [int(r) for r in rev[~ok]]
        reason = ["samples" if c < s.min_samples else "gap" for c in counts[~ok]]
        good = np.flatnonzero(ok)
        if values.size:
            row_finite = np.isfinite(values).all(axis=1)
            rev_finite = np.logical_and.reduceat(row_finite, offsets[:-1][nonempty]) \
                if nonempty.any() else np.zeros(0, bool)
            finite = np.zeros(R, dtype=bool)
            finite[nonempty] = rev_finite
        else:
            finite = np.zeros(R, dtype=bool)
        H = s.n_harmonics + 1
        Z = np.empty((good.size, C, H), dtype=complex)
        pos = {int(r): i for i, r in enumerate(good)}
        dropped = 0
        fast = good[finite[good]]
        for n in np.unique(counts[fast]):
            idx = fast[counts[fast] == n]
            take = offsets[idx, None] + np.arange(n)
            beta = self._fit_equal_count(psi[take], values[take])
            Z[[pos[int(r)] for r in idx]] = coefficients_to_phasors(beta, s.n_harmonics)
        for r in good[~finite[good]]:
            sl = slice(offsets[r], offsets[r + 1])
            z = fit_revolution(psi[sl], values[sl], s)
            dropped += int(np.isnan(z[:, 0]).sum())
            Z[pos[int(r)]] = z
        if self._rot is not None:
            Z *= self._rot
        if stamp_ns is not None:
            st = np.asarray(stamp_ns)[offsets[good]]
            st_end = np.asarray(stamp_ns)[offsets[good + 1] - 1]
        else:
            st = st_end = np.zeros(good.size, dtype=np.int64)
        return FitResult(Z, rev[good], st, counts[good], skipped, reason, dropped, st_end)
