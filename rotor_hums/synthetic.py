"""Synthetic sample streams from a physics solution, with optional sensor imperfections.

For tests, benchmarks and offline studies without a running sim: the periodic solution of
:func:`rotor_sim.api.solve_rotor` / ``solve_with_faults`` is sampled at the azimuths a
tach would report (trigonometric interpolation, :func:`rotor_hums.channels.sample_solution`),
with Gaussian noise per quantity, dropped, duplicated and jittered samples.
"""
from __future__ import annotations

from dataclasses import dataclass, field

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


#: the sim's noise parameters (``noise.<channel>`` of :mod:`rotor_sim.sim_params`) -> the
#: HUMS layout quantities they apply to (one hub force / moment level for all components)
SIM_NOISE_QUANTITIES = {
    "tip_flap": ("tip_flap",), "tip_lag": ("tip_lag",), "tip_twist": ("tip_twist",),
    "pitch_link": ("pitch_link",), "lag_damper": ("lag_damper",),
    "flap_moment_15": ("flap_moment_15",),
    "hub_force": ("hub_fx", "hub_fy", "hub_fz"), "hub_moment": ("hub_mx", "hub_my", "hub_mz"),
}
#: sensor profiles of the package's ``config/`` directory (name -> params file)
SENSOR_PROFILES = {"noisy_sensors": "params_noisy_sensors.yaml",
                   "dataset_sensors": "params_dataset_sensors.yaml"}


@dataclass(frozen=True)
class SensorProfile:
    """The sensor imperfections of a ``rotor_sim_node`` params file, for the synthesis:
    ``noise`` ``{layout quantity: sigma}`` (SI, 1 sigma per sample), ``drop`` the fraction
    of sample instants lost, ``rotor_speed_drift`` (fraction of Omega; the synthesis keeps
    Omega fixed and reports it only), ``source`` the file name."""

    noise: dict
    drop: float
    rotor_speed_drift: float
    source: str


def sensor_profile(name: str = "noisy_sensors") -> SensorProfile:
    """The :class:`SensorProfile` of ``config/<SENSOR_PROFILES[name]>`` (read from the file,
    so the levels are written once, there)."""
    import yaml

    from rotor_sim.baseline import config_dir
    from rotor_sim.sim_params import params_file_parameters
    if name not in SENSOR_PROFILES:
        raise KeyError(f"unknown sensor profile {name!r}; known: {sorted(SENSOR_PROFILES)}")
    path = config_dir() / SENSOR_PROFILES[name]
    p = params_file_parameters(yaml.safe_load(path.read_text()) or {})
    noise = {}
    for ch, quantities in SIM_NOISE_QUANTITIES.items():
        v = float(p.get(f"noise.{ch}", 0.0))
        for q in quantities:
            noise[q] = v
    return SensorProfile(noise, float(p.get("drop_probability", 0.0)),
                         float(p.get("rotor_speed_drift", 0.0)), path.name)


@dataclass
class ScheduledStream(SampleStream):
    """A :class:`SampleStream` over a schedule of solutions, with the flight condition the
    sim would publish on ``/rotor/flight_condition`` once per revolution (at the first
    sample instant of each blade-1 revolution, dropped or not): ``flight_stamp_ns (R,)``,
    ``flight_advance_ratio (R,)``, ``flight_ct_sigma (R,)``; ``piece (R,)`` the schedule
    index of each revolution. ``next_t0_ns`` / ``next_psi0``: where a continuation starts
    (one sample spacing after the last generated instant)."""

    flight_stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    flight_advance_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))
    flight_ct_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    piece: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    next_t0_ns: int = 0
    next_psi0: float = 0.0


def _flight_of(sol) -> tuple:
    f = getattr(sol, "flight", None)
    if f is None:
        return (np.nan, np.nan)
    return (float(f.advance_ratio), float(f.thrust_coefficient_over_solidity))


def phasor_change(healthy, faulted, n_harmonics: int = 8, samples_per_rev: int = 64,
                  layout: ChannelLayout = DEFAULT_LAYOUT) -> np.ndarray:
    """Amplitudes ``(C, n_harmonics + 1)`` of the change ``faulted - healthy`` of every
    column's harmonics 0..n_harmonics (steady: its value; others: the amplitude of
    ``Re(X e^{i h psi})``)."""
    psi = 2 * np.pi * np.arange(samples_per_rev) / samples_per_rev
    a = sample_solution(faulted, psi, layout) - sample_solution(healthy, psi, layout)
    X = np.fft.rfft(a, axis=0)[:n_harmonics + 1] * (2.0 / samples_per_rev)
    X[0] *= 0.5
    return np.abs(X).T


def relative_phasor_noise(healthy, faulted, fraction: float, **kw) -> np.ndarray:
    """Noise in the style of Ganguli, Chopra & Haas (J. Aircraft 1998), who perturb each
    simulated measurement change by a fraction of itself: per column and harmonic, the
    standard deviation ``fraction x`` the amplitude of the change the fault makes there
    (:func:`phasor_change`), as ``phasor_noise`` of :func:`schedule_stream`."""
    return float(fraction) * phasor_change(healthy, faulted, **kw)


def schedule_stream(schedule, samples_per_rev: int = 64, omega: float = OMEGA_RAD_S,
                    t0_ns: int = 0, psi0: float = 0.0, noise=None, drop: float = 0.0,
                    duplicate: float = 0.0, jitter: float = 0.0, rng=None,
                    layout: ChannelLayout = DEFAULT_LAYOUT,
                    phasor_noise=None) -> ScheduledStream:
    """Samples of a schedule of solutions, contiguous in time and azimuth.

    ``schedule``: ``[(solution, n_revs), ...]``; solution ``i`` streams from the end of
    solution ``i - 1`` for ``n_revs`` blade-1 revolutions, switched at the revolution
    boundary (azimuth wrap) as :meth:`rotor_sim.stream.PeriodicStream.set_solution` does.
    Revolutions are counted from azimuth 0: with ``psi0 > 0`` the first revolution is the
    part from ``psi0`` on. Other arguments as :func:`synthetic_stream`. ``phasor_noise``:
    ``(C, H)`` standard deviations of a random complex harmonic amplitude drawn per
    revolution, column and harmonic 0..H-1 (real for the steady term) and added to that
    revolution's samples (:func:`relative_phasor_noise`). Without jitter the
    samples sit on the grid ``psi0 + 2 pi k / samples_per_rev`` and each solution is
    evaluated once per grid point (cheap for long streams).
    """
    pieces = [(sol, int(n)) for sol, n in schedule]
    if not pieces or any(n < 1 for _, n in pieces):
        raise ValueError("schedule must hold at least one (solution, n_revs >= 1) piece")
    if samples_per_rev < 8:
        raise ValueError(f"samples_per_rev must be >= 8, got {samples_per_rev}")
    psi0 = float(np.mod(psi0, 2 * np.pi))
    rng = np.random.default_rng(rng)
    step = 2 * np.pi / samples_per_rev
    counts = np.array([n for _, n in pieces])
    ends = 2 * np.pi * np.cumsum(counts)                 # unwrapped azimuth of piece ends
    n = int(np.ceil((ends[-1] - psi0) / step - 1e-9))
    k = np.arange(n, dtype=float)
    if jitter:
        k = k + rng.uniform(-jitter, jitter, n) * 0.5
    psi_u = psi0 + step * k
    t = t0_ns + np.round((psi_u - psi0) / omega * 1e9).astype(np.int64)
    which = np.minimum(np.searchsorted(ends, psi_u, side="right"), len(pieces) - 1)
    vals = np.empty((n, layout.n_channels))
    grid = np.mod(psi0 + step * np.arange(samples_per_rev), 2 * np.pi)
    kk = np.arange(n) % samples_per_rev
    for i, (sol, _) in enumerate(pieces):
        rows = np.flatnonzero(which == i)
        if not rows.size:
            continue
        if jitter:
            vals[rows] = sample_solution(sol, np.mod(psi_u[rows], 2 * np.pi), layout)
        else:
            vals[rows] = sample_solution(sol, grid, layout)[kk[rows]]
    sd = noise_vector(noise, layout)
    if sd.any():
        vals += rng.standard_normal(vals.shape) * sd
    rev = np.floor(psi_u / (2 * np.pi)).astype(np.int64)
    if phasor_noise is not None:
        vals += _phasor_noise(np.asarray(phasor_noise, dtype=float), psi_u, rev, rng)
    keep = rng.random(n) >= drop if drop else np.ones(n, bool)
    idx = np.flatnonzero(keep)
    if duplicate:
        dup = idx[rng.random(idx.size) < duplicate]
        idx = np.sort(np.concatenate((idx, dup)), kind="stable")
    # revolution starts: the first instant, then the first instant of every wrap
    starts = np.flatnonzero(np.r_[True, rev[1:] != rev[:-1]])
    fl = np.array([_flight_of(sol) for sol, _ in pieces])       # (P, 2)
    pc = which[starts]
    t_next = t0_ns + int(round(n * step / omega * 1e9))
    return ScheduledStream(t[idx], np.mod(psi_u[idx], 2 * np.pi), vals[idx], float(omega),
                           t[starts], fl[pc, 0], fl[pc, 1], pc, t_next,
                           float(np.mod(psi0 + (n % samples_per_rev) * step, 2 * np.pi)))


def _phasor_noise(sd, psi_u, rev, rng) -> np.ndarray:
    """Samples ``(M, C)`` of per-revolution random harmonics of standard deviations
    ``sd (C, H)`` at the unwrapped azimuths ``psi_u (M,)`` of revolutions ``rev (M,)``."""
    C, H = sd.shape
    r0 = int(rev.min())
    nr = int(rev.max()) - r0 + 1
    eps = (rng.standard_normal((nr, C, H)) + 1j * rng.standard_normal((nr, C, H))) \
        * (sd / np.sqrt(2.0))
    eps[..., 0] = eps[..., 0].real * np.sqrt(2.0)             # the steady term is real
    rot = np.exp(1j * np.multiply.outer(psi_u, np.arange(H)))  # (M, H)
    return np.einsum("mch,mh->mc", eps[rev - r0], rot).real
