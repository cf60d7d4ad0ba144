"""Time samples of a periodic rotor solution: the instrumented rotor's sensor stream.

A :class:`~rotor_sim.api.RotorSolution` holds one revolution of every channel on the
harmonic-balance grid (``sol.psi``, 48 azimuths of blade 1). :class:`PeriodicSynthesis`
turns it into a function of blade-1 azimuth by **harmonic synthesis**: the FFT harmonics
0..23 of each channel plus the (cosine) Nyquist term 24, i.e. the trigonometric interpolant,
which passes exactly through the 48 solution points and whose harmonics 0..23 are the
solution's. Sampling it at ``N >= 48`` points per revolution therefore reproduces the
physics harmonics exactly (no interpolation error, no aliasing into 0..23). Rates are the
analytic time derivative of the synthesis (``d/dt = Omega d/dpsi``), which equals the
solution's own spectral rates (``RotorLoads.tip_*_rate``) at the grid points.

:class:`PeriodicStream` samples it in time, vectorised over blocks of samples:

* a fixed sample clock, ``dt = 2 pi / (samples_per_rev * Omega_0)`` (a DAQ clocked at the
  nominal rate); without drift the samples sit exactly at ``psi_k = 2 pi k / N``;
* optional realism from one seeded :class:`numpy.random.Generator` family
  (:class:`Realism`): Gaussian noise per channel (std in SI) on the measured positions
  (tip flap, lag, twist), the component loads and the hub force and moment (rates and the
  tach signal stay clean); a slow sinusoidal rotor-speed drift
  ``Omega(t) = Omega_0 (1 + d sin(2 pi t / T + phi_0))`` (band ``|Omega/Omega_0 - 1| <= d``,
  ``phi_0`` random from the seed; the azimuth is its exact integral, the signals stay
  functions of azimuth, the rates scale with ``Omega(t)/Omega_0``); random drops of whole
  instants (all channels of a sample) with a given probability;
* :meth:`PeriodicStream.set_solution` queues a new solution; it is switched in at the next
  revolution boundary (azimuth wrap), the azimuth itself running on continuously; the
  newest :data:`SWITCH_HISTORY` switches are kept (:class:`SwitchLog`).
* each block lists the revolution starts it generated (``SampleBlock.revolution_start_*``:
  sample number, rotor speed and solution tag of each revolution's first sample, kept or
  dropped), from which the sim sends its flight condition once per revolution.

Frames and units: everything SI. Hub force and moment are in the solution's hub frame,
which *is* ``rotor_hub`` (non-rotating, x forward, y left, z up; ``psi = 0`` over the tail,
counter-clockwise seen from above; see :mod:`rotor_sim.loads`), so no conversion is done.
Blade channels of blade ``k`` are the values of that blade at the instant blade 1 is at
``psi`` (blade ``k`` sits at ``psi + (k - 1) 2 pi / Nb``).
"""
from __future__ import annotations

import threading
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

TWO_PI = 2.0 * np.pi
#: per-blade displacement channels (RotorLoads attribute, unit)
BLADE_STATE_CHANNELS = ("tip_flap", "tip_lag", "tip_twist")
BLADE_LOAD_CHANNELS = ("pitch_link", "lag_damper", "flap_moment_15")
#: channels that can carry sensor noise, with their SI unit
NOISE_CHANNELS = {
    "tip_flap": "m", "tip_lag": "m", "tip_twist": "rad", "hub_force": "N",
    "hub_moment": "N m", "pitch_link": "N", "lag_damper": "N", "flap_moment_15": "N m",
}
_LOADS_ATTR = {"tip_flap": "tip_flap_m", "tip_lag": "tip_lag_m", "tip_twist": "tip_twist_rad",
               "pitch_link": "pitch_link_n", "lag_damper": "lag_damper_n",
               "flap_moment_15": "flap_moment_15_n_m"}
MIN_SAMPLES_PER_REV = 48
#: solution switches a stream remembers (the newest): a sim re-trimmed every minute for a
#: year must not grow with them; readers want the latest one (the ground-truth status) or
#: the few of one capture, read while it runs
SWITCH_HISTORY = 256


# ------------------------------------------------------------------------------ synthesis
class PeriodicSynthesis:
    """Every channel of a solution as a trigonometric polynomial of blade-1 azimuth."""

    def __init__(self, solution):
        L = solution.loads
        psi = np.asarray(solution.psi, dtype=float)
        n = psi.size
        if n % 2 or not np.allclose(psi, TWO_PI * np.arange(n) / n, atol=1e-12):
            raise ValueError("solution must be on an even, uniform azimuth grid starting at 0")
        self.n_grid = n
        self.n_blades = nb = L.tip_flap_m.shape[0]
        self.omega = float(solution.rotor.rotor_speed_rad_s)
        # rows: blade channels (6 x Nb, blade-major within a channel), hub force 3, moment 3
        self.names = [(c, b) for c in BLADE_STATE_CHANNELS + BLADE_LOAD_CHANNELS
                      for b in range(nb)] + [("hub_force", i) for i in range(3)] \
            + [("hub_moment", i) for i in range(3)]
        rows = [getattr(L, _LOADS_ATTR[c]) for c in BLADE_STATE_CHANNELS + BLADE_LOAD_CHANNELS]
        X = np.concatenate(rows + [L.hub_force_n.T, L.hub_moment_n_m.T], axis=0)   # (C, n)
        if not np.all(np.isfinite(X)):
            raise ValueError("solution has non-finite channel values")
        self.grid_values = X
        F = np.fft.rfft(X, axis=-1) / n                      # (C, n/2 + 1)
        self.n_max = n // 2                                  # Nyquist index (24 for 48)
        k = np.arange(1, self.n_max + 1)
        # x(psi) = a0 + sum_k a_k cos(k psi) + b_k sin(k psi); Nyquist: cosine only, no x2
        a = 2.0 * F[:, 1:].real
        b = -2.0 * F[:, 1:].imag
        a[:, -1] *= 0.5
        b[:, -1] = 0.0
        self.harmonic_numbers = k.astype(float)
        self.a0 = F[:, 0].real.copy()
        self.a, self.b = a, b
        # stacked coefficient matrices for basis [1, cos k psi, sin k psi] and its derivative
        self._coef = np.concatenate([self.a0[None, :], a.T, b.T], axis=0)        # (1+2K, C)
        self._dcoef = np.concatenate([np.zeros((1, X.shape[0])), (b * k).T, (-a * k).T],
                                     axis=0)
        self._tables = {}
        self._index = {}
        for i, key in enumerate(self.names):
            self._index.setdefault(key[0], []).append(i)
        # each channel's rows are contiguous: slices give views
        self._index = {c: slice(r[0], r[-1] + 1) for c, r in self._index.items()}

    def grid_table(self, n_per_rev: int):
        """``evaluate(2 pi j / n, derivative=True)`` for j = 0..n-1, computed once."""
        tab = self._tables.get(n_per_rev)
        if tab is None:
            tab = self.evaluate(TWO_PI * np.arange(n_per_rev) / n_per_rev, derivative=True)
            self._tables[n_per_rev] = tab
        return tab

    def rows(self, channel):
        return self._index[channel]

    def basis(self, psi):
        kp = np.multiply.outer(np.asarray(psi, dtype=float), self.harmonic_numbers)
        return np.concatenate([np.ones(kp.shape[:-1] + (1,)), np.cos(kp), np.sin(kp)], axis=-1)

    def evaluate(self, psi, derivative: bool = False):
        """Values (S, C) at azimuths ``psi`` (S,); ``derivative``: also d/dpsi (S, C)."""
        B = self.basis(psi)
        vals = B @ self._coef
        if derivative:
            return vals, B @ self._dcoef
        return vals

    def channel(self, name, psi):
        """One channel at ``psi``: (S, Nb) for blade channels, (S, 3) for hub force/moment."""
        return self.evaluate(psi)[:, self._index[name]]


# ------------------------------------------------------------------------------ realism
@dataclass(frozen=True)
class Realism:
    """Optional sensor realism (all off by default).

    ``noise``: channel -> Gaussian std in SI (keys of :data:`NOISE_CHANNELS`).
    ``rotor_speed_drift``: amplitude ``d`` of the sinusoidal rotor-speed drift as a
    fraction of Omega (the speed stays within ``Omega_0 (1 +- d)``), period
    ``drift_period_s``. ``drop_probability``: chance that a sample instant is lost.
    ``seed``: seeds the noise, drop and drift-phase generators (independent streams).
    """

    noise: Mapping[str, float] = field(default_factory=dict)
    rotor_speed_drift: float = 0.0
    drift_period_s: float = 60.0
    drop_probability: float = 0.0
    seed: int | None = 0

    def __post_init__(self):
        object.__setattr__(self, "noise", MappingProxyType(dict(self.noise)))
        self.validate()

    def validate(self):
        for k, v in self.noise.items():
            if k not in NOISE_CHANNELS:
                raise ValueError(f"unknown noise channel {k!r}; valid: {', '.join(NOISE_CHANNELS)}")
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f"noise.{k} must be a finite std >= 0 "
                                 f"({NOISE_CHANNELS[k]}), got {v}")
        if not (np.isfinite(self.rotor_speed_drift) and 0.0 <= self.rotor_speed_drift <= 0.05):
            raise ValueError(f"rotor_speed_drift must be a fraction within [0, 0.05], "
                             f"got {self.rotor_speed_drift}")
        if not (np.isfinite(self.drift_period_s) and self.drift_period_s > 0.0):
            raise ValueError(f"drift period must be > 0 s, got {self.drift_period_s}")
        if not (np.isfinite(self.drop_probability) and 0.0 <= self.drop_probability < 1.0):
            raise ValueError(f"drop_probability must be within [0, 1), got {self.drop_probability}")


# ------------------------------------------------------------------------------ samples
@dataclass
class SampleBlock:
    """Consecutive (kept) samples of the stream; arrays over samples first. SI units."""

    index: np.ndarray          # (S,) sample number since the stream started (gaps = drops)
    time_s: np.ndarray         # (S,) seconds since the stream started (index * dt)
    revolution: np.ndarray     # (S,) revolution count of blade 1 (azimuth wraps)
    azimuth: np.ndarray        # (S,) blade-1 azimuth, wrapped to [0, 2 pi)
    omega: np.ndarray          # (S,) rotor speed, rad/s
    tip_flap: np.ndarray       # (S, Nb) m
    tip_lag: np.ndarray        # (S, Nb) m (positive lead)
    tip_twist: np.ndarray      # (S, Nb) rad (nose up)
    tip_flap_rate: np.ndarray  # (S, Nb) m/s
    tip_lag_rate: np.ndarray   # (S, Nb) m/s
    tip_twist_rate: np.ndarray  # (S, Nb) rad/s
    pitch_link: np.ndarray     # (S, Nb) N
    lag_damper: np.ndarray     # (S, Nb) N
    flap_moment_15: np.ndarray  # (S, Nb) N m
    hub_force: np.ndarray      # (S, 3) N, rotor_hub frame
    hub_moment: np.ndarray     # (S, 3) N m, rotor_hub frame
    solution_tag: list         # (S,) tag of the solution each sample came from
    n_generated: int = 0       # samples generated for this block, kept + dropped
    #: (R,) sample numbers of the revolution starts generated in this block (the first
    #: sample of each revolution, kept or dropped)
    revolution_start_index: np.ndarray = field(
        default_factory=lambda: np.zeros(0, np.int64))
    #: (R,) rotor speed at those samples, rad/s (drift included)
    revolution_start_omega: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: (R,) tag of the solution streamed from each revolution start on
    revolution_start_tag: list = field(default_factory=list)

    def __len__(self):
        return int(self.index.size)

    @property
    def n_dropped(self) -> int:
        return self.n_generated - len(self)


@dataclass(frozen=True)
class Switch:
    """A solution change: ``tag`` active from sample ``index`` (start of ``revolution``)."""

    tag: object
    index: int
    revolution: int
    time_s: float


class SwitchLog(Sequence):
    """The stream's solution switches, numbered 0, 1, ... in order, of which the newest
    ``maxlen`` are kept.

    ``len()`` counts every switch ever made, and an index or slice counts from switch 0, so
    ``log[len_before:]`` is what switched in since ``len_before = len(log)``, and
    ``log[-1]`` the latest. A slice leaves out what was dropped; an index of a dropped
    switch raises ``IndexError``.

    Parameters
    ----------
    first : Switch
        Switch 0 (the initial solution).
    maxlen : int
        How many of the newest switches are kept (default :data:`SWITCH_HISTORY`).
    """

    def __init__(self, first: Switch, maxlen: int = SWITCH_HISTORY):
        self._kept: deque = deque([first], maxlen=maxlen)
        self._count = 1

    def append(self, switch: Switch) -> None:
        """Record the next switch (the oldest kept one is dropped when full)."""
        self._kept.append(switch)
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self):
        """The kept switches, oldest first."""
        return iter(list(self._kept))

    def __reversed__(self):
        return iter(list(self._kept)[::-1])

    def __getitem__(self, i):
        dropped = self._count - len(self._kept)
        if isinstance(i, slice):
            return [self._kept[k - dropped] for k in range(*i.indices(self._count))
                    if k >= dropped]
        k = i + self._count if i < 0 else i
        if not dropped <= k < self._count:
            raise IndexError(f"switch {i} is not kept (switches {dropped}..{self._count - 1})")
        return self._kept[k - dropped]


class PeriodicStream:
    """Samples a periodic solution in time, block by block (see the module docstring).

    Thread safety: :meth:`set_solution` may be called from any thread; the sampling methods
    are meant for one (publishing) thread.
    """

    def __init__(self, solution, samples_per_rev: int = 64, realism: Realism = Realism(),
                 tag=None):
        if int(samples_per_rev) != samples_per_rev or samples_per_rev < MIN_SAMPLES_PER_REV:
            raise ValueError(f"samples_per_rev must be an integer >= {MIN_SAMPLES_PER_REV} "
                             f"(the solution's grid), got {samples_per_rev}")
        self.samples_per_rev = int(samples_per_rev)
        self._synth = PeriodicSynthesis(solution)
        self.omega_nominal = self._synth.omega
        self.n_blades = self._synth.n_blades
        self.sample_period_s = TWO_PI / (self.samples_per_rev * self.omega_nominal)
        self.sample_rate_hz = 1.0 / self.sample_period_s
        self.realism = realism
        ss = np.random.SeedSequence(realism.seed)
        s_noise, s_drop, s_drift = ss.spawn(3)
        self._rng_noise = np.random.Generator(np.random.PCG64(s_noise))
        self._rng_drop = np.random.Generator(np.random.PCG64(s_drop))
        self.drift_phase = float(np.random.Generator(np.random.PCG64(s_drift)).uniform(0, TWO_PI))
        self._lock = threading.Lock()
        self._pending = None
        self.active_tag = tag
        self.active_solution = solution
        self.switches = SwitchLog(Switch(tag, 0, 0, 0.0))
        self._next_index = 0
        self._last_rev = -1                  # revolution of the last sample generated
        self.samples_dropped = 0

    # -- configuration -----------------------------------------------------------------
    def set_solution(self, solution, tag=None):
        """Queue ``solution``; it becomes active at the next revolution boundary.

        Raises ValueError (and changes nothing) if the solution is unusable (non-finite,
        different rotor speed or blade count). A later call replaces a still-pending one.
        """
        synth = PeriodicSynthesis(solution)
        if abs(synth.omega - self.omega_nominal) > 1e-9 * self.omega_nominal:
            raise ValueError("a new solution must keep the rotor speed of the stream")
        if synth.n_blades != self.n_blades:
            raise ValueError("a new solution must keep the number of blades")
        with self._lock:
            self._pending = (synth, solution, tag)

    @property
    def pending(self) -> bool:
        return self._pending is not None

    def set_noise(self, noise: Mapping[str, float]):
        """Change the noise levels (takes effect with the next block)."""
        self.realism = Realism(noise, self.realism.rotor_speed_drift, self.realism.drift_period_s,
                               self.realism.drop_probability, self.realism.seed)

    def set_drop_probability(self, p: float):
        self.realism = Realism(self.realism.noise, self.realism.rotor_speed_drift,
                               self.realism.drift_period_s, p, self.realism.seed)

    # -- kinematics --------------------------------------------------------------------
    @property
    def next_index(self) -> int:
        return self._next_index

    def time_of(self, index):
        return np.asarray(index, dtype=float) * self.sample_period_s

    def omega_at(self, t):
        d = self.realism.rotor_speed_drift
        if d == 0.0:
            return np.full(np.shape(t), self.omega_nominal)
        w = TWO_PI / self.realism.drift_period_s
        return self.omega_nominal * (1.0 + d * np.sin(w * np.asarray(t) + self.drift_phase))

    def _azimuth(self, idx):
        """(revolution, wrapped azimuth) of sample numbers ``idx`` (int64 array)."""
        N = self.samples_per_rev
        rev0, j = np.divmod(idx, N)
        within = TWO_PI * j / N
        d = self.realism.rotor_speed_drift
        if d != 0.0:
            T = self.realism.drift_period_s
            t = idx * self.sample_period_s
            within = within + self.omega_nominal * d * T / TWO_PI * (
                np.cos(self.drift_phase) - np.cos(TWO_PI * t / T + self.drift_phase))
        extra = np.floor(within / TWO_PI)
        az = within - extra * TWO_PI
        rev = rev0 + extra.astype(np.int64)
        wrap = az >= TWO_PI                  # rounding guard: keep [0, 2 pi)
        az[wrap] -= TWO_PI
        rev[wrap] += 1
        return rev, az

    def revolution_of(self, index) -> np.ndarray:
        """Revolution count of blade 1 at sample numbers ``index`` ``(S,)`` (drift
        included), as :attr:`SampleBlock.revolution` will carry them."""
        return self._azimuth(np.asarray(index, dtype=np.int64))[0]

    # -- sampling ----------------------------------------------------------------------
    def next_block(self, n_samples: int) -> SampleBlock:
        """The next ``n_samples`` samples of the sample clock (minus dropped ones)."""
        n_samples = int(n_samples)
        idx = np.arange(self._next_index, self._next_index + n_samples, dtype=np.int64)
        self._next_index += n_samples
        rev, az = self._azimuth(idx)
        t = idx * self.sample_period_s
        omega = self.omega_at(t)
        rev_before = self._last_rev
        # a pending solution takes over at the first sample of a new revolution (``split``)
        old_synth, old_tag = self._synth, self.active_tag
        split = n_samples
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None:
            new = np.nonzero(rev > self._last_rev)[0]
            if new.size:
                split = int(new[0])
                self._synth, self.active_solution, self.active_tag = pending
                self.switches.append(Switch(self.active_tag, int(idx[split]), int(rev[split]),
                                            float(t[split])))
            else:                            # no boundary in this block: keep it queued
                with self._lock:
                    if self._pending is None:
                        self._pending = pending
        if n_samples:
            self._last_rev = int(rev[-1])
        tags = [old_tag] * split + [self.active_tag] * (n_samples - split)
        # revolution starts of this block (before the drops): a sample whose revolution is
        # past the one of the sample before it (the first sample of the stream included)
        prev_rev = np.concatenate([[rev_before], rev[:-1]]) if n_samples else rev
        starts = np.flatnonzero(rev > prev_rev)
        start_tags = [tags[i] for i in starts.tolist()]
        # evaluate (at most two solutions per block)
        C = len(self._synth.names)
        vals = np.empty((n_samples, C))
        dvals = np.empty((n_samples, C))
        on_grid = self.realism.rotor_speed_drift == 0.0
        j = idx % self.samples_per_rev
        for syn, lo, hi in ((old_synth, 0, split), (self._synth, split, n_samples)):
            if hi <= lo:
                continue
            if on_grid:                      # exactly the azimuths 2 pi j / N: table look-up
                tv, td = syn.grid_table(self.samples_per_rev)
                vals[lo:hi], dvals[lo:hi] = tv[j[lo:hi]], td[j[lo:hi]]
            else:
                vals[lo:hi], dvals[lo:hi] = syn.evaluate(az[lo:hi], derivative=True)
        rows = self._synth.rows
        out = {c: vals[:, rows(c)] for c in NOISE_CHANNELS}
        scale = omega[:, None]
        rates = {c + "_rate": dvals[:, rows(c)] * scale for c in BLADE_STATE_CHANNELS}
        # realism
        for c, std in self.realism.noise.items():
            if std > 0.0:
                out[c] = out[c] + self._rng_noise.normal(0.0, std, out[c].shape)
        keep: slice | np.ndarray = slice(None)
        p = self.realism.drop_probability
        if p > 0.0:
            keep = mask = self._rng_drop.random(n_samples) >= p
            self.samples_dropped += int(n_samples - mask.sum())
            tags = [g for g, k in zip(tags, mask) if k]
        return SampleBlock(
            index=idx[keep], time_s=t[keep], revolution=rev[keep], azimuth=az[keep],
            omega=omega[keep], **{c: out[c][keep] for c in NOISE_CHANNELS},
            **{c: v[keep] for c, v in rates.items()}, solution_tag=tags,
            n_generated=n_samples, revolution_start_index=idx[starts],
            revolution_start_omega=omega[starts], revolution_start_tag=start_tags)

    def next_revolutions(self, n_revs: int = 1) -> SampleBlock:
        """Samples up to the next ``n_revs`` revolution boundaries (whole revolutions when
        the stream is at a boundary; without drift exactly ``n_revs * samples_per_rev``)."""
        rev_of = lambda i: int(self._azimuth(np.array([i], dtype=np.int64))[0][0])  # noqa: E731
        start = self._next_index
        target = rev_of(start) + int(n_revs)
        if self.realism.rotor_speed_drift == 0.0:
            end = target * self.samples_per_rev
        else:                                 # azimuth is monotonic in the sample number
            lo, step = start, self.samples_per_rev
            hi = start + step
            while rev_of(hi) < target:
                lo, hi, step = hi, hi + 2 * step, 2 * step
            while hi - lo > 1:                # invariant: rev(lo) < target <= rev(hi)
                mid = (lo + hi) // 2
                lo, hi = (mid, hi) if rev_of(mid) < target else (lo, mid)
            end = hi if rev_of(lo) < target else lo
        return self.next_block(max(end - start, 0))
