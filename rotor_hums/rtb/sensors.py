"""RTB sensors: cockpit 1/rev vibration and blade track from the hub loads and blade tips.

A fielded H-60 RTB system measures, per regime, two cockpit accelerometers (A left, B right)
combined as *vertical* (A+B) and *roll* (A-B) 1/rev velocity phasors in in/s (ips), and an
optical tracker's blade height and lead/lag per blade in inches. The physics gives hub loads
(:class:`rotor_sim.loads.RotorLoads`, non-rotating hub frame x forward, y left, z up) and
tip displacements; this module is the transfer between the two.

**Phasor convention** (defined here once for the RTB, the HUMS's own,
:mod:`rotor_hums.harmonic_fit`): a 1/rev signal is ``x(psi) ~ Re(c exp(i psi))`` with
``psi`` the blade-1 azimuth (the tach; ``psi = 0`` over the tail, counter-clockwise seen from
above), i.e. ``c = a_1 - i b_1`` for ``x = a_1 cos psi + b_1 sin psi``.

**Fuselage transfer: a lumped mass.** The paper (Ganguli, Chopra and Haas, J. Aircraft 1998,
"Simulation of Helicopter Rotor-System Structural Damage, Blade Mistracking, Friction, and
Freeplay", J. Aircraft 35(4), 1998; its section "Indicators of
Rotor-System Damage", the paragraph before Table 2):
"Typically, a 1/rev fuselage response of 0.15 inch per second (ips), equivalent to about
170 lb, is representative of a well-balanced rotor" and "Moments below 2500 lb-in. are
representative of a well-tracked and balanced rotor". A rigid fuselage of mass ``m`` under a
1/rev force ``F`` vibrates at ``v = F / (m Omega)``, so :data:`IPS_PER_LB` implies
``m = 170 lb / (0.15 in/s Omega)`` = :func:`implied_lumped_mass_kg` (7,340 kg at the
SH-60's Omega = 27.0 rad/s, i.e. 16,200 lb: the aircraft's 16,500 lb gross weight, a
consistency check of the paper's equivalence, not an input).

* ``vertical`` (A+B) = :data:`IPS_PER_LB` x the 1/rev hub vertical force ``F_z`` (lb).
  Assumption: only the vertical force drives the vertical channel (the 1/rev hub pitching
  moment's contribution at the cockpit, forward of the c.g., is left out: it needs the
  fuselage pitch inertia and the accelerometer station, neither of which has a source here).
* ``roll`` (A-B) = :data:`IPS_PER_LB_IN` x the 1/rev rolling moment about the c.g.,
  ``M_roll = M_x - h F_y`` (lb-in; ``h`` = hub height above the c.g. of the aircraft
  configuration, the lateral hub force acting on that arm), with the paper's moment
  equivalence ``0.15 ips ~ 2500 lb-in`` (the same "well tracked and balanced" level as
  ``0.15 ips ~ 170 lb``). Sign: positive ``M_x`` (right side down, x forward).

**Track and lead/lag**: the steady (0/rev) tip flap and tip lag displacement of each blade
relative to the blade mean, in inches (a tracker measures the spread between blades; the
mean is the collective's, not a track-and-balance quantity). Lead positive as
``rotor_sim``'s tip lag.
"""
from __future__ import annotations

import functools

import numpy as np

from rotor_sim import units

from ..harmonic_fit import FitSettings, fit_revolution

__all__ = ["VIBRATION_CHANNELS", "IPS_PER_LB", "IPS_PER_LB_IN", "IPS_M_S", "FIT_SETTINGS",
           "implied_lumped_mass_kg", "hub_height_above_cg_m", "one_per_rev", "steady",
           "regime_measurement", "measure_solution"]

#: the two cockpit vibration channels, in this order (vertical A+B, roll A-B)
VIBRATION_CHANNELS = ("vertical", "roll")
#: fuselage 1/rev velocity per 1/rev hub force, in/s per lb: the paper's "0.15 ips,
#: equivalent to about 170 lb" (see the module docstring)
IPS_PER_LB = 0.15 / 170.0
#: fuselage 1/rev (roll) velocity per 1/rev moment, in/s per lb-in: the paper's moment level
#: of a well tracked and balanced rotor, 2500 lb-in, taken as equivalent to the same 0.15 ips
IPS_PER_LB_IN = 0.15 / 2500.0
#: in/s per m/s
IPS_M_S = 1.0 / units.IN_M
#: the harmonic fit of one revolution: 1/rev reported; 8 harmonics fitted as guards so the
#: strong 4/rev (and 8/rev) hub content of an unevenly sampled revolution does not leak into
#: the 1/rev (the HUMS's fit, :func:`rotor_hums.harmonic_fit.fit_revolution`)
FIT_SETTINGS = FitSettings(n_harmonics=1, n_fit=8)


def implied_lumped_mass_kg(rotor_speed_rad_s: float) -> float:
    """Fuselage mass implied by :data:`IPS_PER_LB`: ``m = F / (v Omega)``, kg."""
    if not (np.isfinite(rotor_speed_rad_s) and rotor_speed_rad_s > 0):
        raise ValueError(f"rotor_speed_rad_s must be finite and > 0, got {rotor_speed_rad_s}")
    return units.LBF_N / (IPS_PER_LB * units.IN_M * rotor_speed_rad_s)


@functools.cache
def hub_height_above_cg_m() -> float:
    """Hub height above the c.g. of the configured aircraft
    (:func:`rotor_sim.baseline.baseline_aircraft`), m: the arm of the lateral hub force in
    the roll channel."""
    from rotor_sim.baseline import baseline_aircraft  # yaml: only when needed
    return float(baseline_aircraft().hub_height_above_cg_m)


def _samples(psi_rad, values, name: str, axis_len: int | None = None) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if v.ndim == 0 or v.shape[-1] != axis_len:
        raise ValueError(f"{name} shape {v.shape}: last axis must be the {axis_len} samples "
                         "of psi_rad")
    return v


def _fit(psi_rad, values: np.ndarray, name: str) -> np.ndarray:
    """Phasors (C, 2) of harmonics 0 and 1 of ``values (C, S)``; ValueError when unfit."""
    psi = np.mod(np.asarray(psi_rad, dtype=float), 2.0 * np.pi)
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name} has non-finite samples")
    z = fit_revolution(psi, values.T, FIT_SETTINGS)
    if not np.all(np.isfinite(z)):
        raise ValueError(f"{name}: too few samples or too large an azimuth gap for the fit "
                         f"(at least {FIT_SETTINGS.min_samples} samples, no gap above "
                         f"{FIT_SETTINGS.max_gap_deg:g} deg)")
    return z


def _check_psi(psi_rad) -> np.ndarray:
    psi = np.asarray(psi_rad, dtype=float)
    if psi.ndim != 1 or psi.size == 0 or not np.all(np.isfinite(psi)):
        raise ValueError(f"psi_rad must be a finite 1-D array of azimuths (rad), got shape "
                         f"{psi.shape}")
    return psi


def one_per_rev(psi_rad, values) -> np.ndarray:
    """1/rev phasor ``c`` of ``values``, ``x(psi) ~ Re(c exp(i psi))`` (module docstring).

    Parameters
    ----------
    psi_rad : array_like (S,)
        blade-1 azimuth of each sample, rad (any revolution; taken modulo 2 pi).
    values : array_like (..., S)
        samples, any unit.

    Returns
    -------
    complex ndarray (...,)
        the least-squares 1/rev phasor (harmonics 0..8 fitted), in the unit of ``values``.
    """
    psi = _check_psi(psi_rad)
    v = _samples(psi, values, "values", psi.size)
    flat = v.reshape(-1, psi.size)
    return _fit(psi, flat, "values")[:, 1].reshape(v.shape[:-1])


def steady(psi_rad, values) -> np.ndarray:
    """Steady (0/rev) part of ``values (..., S)`` by the same fit, real ``(...,)``."""
    psi = _check_psi(psi_rad)
    v = _samples(psi, values, "values", psi.size)
    flat = v.reshape(-1, psi.size)
    return _fit(psi, flat, "values")[:, 0].real.reshape(v.shape[:-1])


def regime_measurement(psi_rad, hub_force_n, hub_moment_n_m, tip_flap_m, tip_lag_m,
                       hub_height_m: float | None = None) \
        -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the RTB system measures in one regime, from the sampled physics.

    Parameters
    ----------
    psi_rad : array_like (S,)
        blade-1 azimuth of every sample, rad.
    hub_force_n, hub_moment_n_m : array_like (S, 3)
        hub force (N) and moment (N m), non-rotating hub frame (x forward, y left, z up).
    tip_flap_m, tip_lag_m : array_like (B, S)
        tip flap (up) and lag (lead positive) displacement of each blade, m, sampled at the
        same instants.
    hub_height_m : float or None
        hub height above the c.g., m (None: :func:`hub_height_above_cg_m`).

    Returns
    -------
    vibration_ips : complex ndarray (V,)
        1/rev phasors of :data:`VIBRATION_CHANNELS`, in/s.
    track_in : ndarray (B,)
        steady tip height relative to the blade mean, in.
    lead_lag_in : ndarray (B,)
        steady tip lead/lag relative to the blade mean, in.

    Raises
    ------
    ValueError
        on shapes that do not match, non-finite samples, or samples too few or too unevenly
        spread over the azimuth for the fit.
    """
    psi = _check_psi(psi_rad)
    s = psi.size
    f = np.asarray(hub_force_n, dtype=float)
    m = np.asarray(hub_moment_n_m, dtype=float)
    for name, a in (("hub_force_n", f), ("hub_moment_n_m", m)):
        if a.shape != (s, 3):
            raise ValueError(f"{name} shape {a.shape} != (samples {s}, 3)")
    flap = np.atleast_2d(np.asarray(tip_flap_m, dtype=float))
    lag = np.atleast_2d(np.asarray(tip_lag_m, dtype=float))
    if flap.ndim != 2 or flap.shape[1] != s or flap.shape[0] < 2:
        raise ValueError(f"tip_flap_m shape {flap.shape} != (blades >= 2, samples {s})")
    if lag.shape != flap.shape:
        raise ValueError(f"tip_lag_m shape {lag.shape} != tip_flap_m shape {flap.shape}")
    h = hub_height_above_cg_m() if hub_height_m is None else float(hub_height_m)
    if not np.isfinite(h):
        raise ValueError(f"hub_height_m must be finite, got {hub_height_m}")
    roll_n_m = m[:, 0] - h * f[:, 1]
    hub = _fit(psi, np.stack([f[:, 2], roll_n_m]), "hub loads")[:, 1]
    vibration = np.array([IPS_PER_LB * hub[0] / units.LBF_N,
                          IPS_PER_LB_IN * hub[1] / units.LBF_IN_NM])
    tips = _fit(psi, np.concatenate([flap, lag]), "blade tips")[:, 0].real / units.IN_M
    nb = flap.shape[0]
    track, lead_lag = tips[:nb], tips[nb:]
    return vibration, track - track.mean(), lead_lag - lead_lag.mean()


def measure_solution(solution) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`regime_measurement` of a solved rotor (a :class:`rotor_sim.api.RotorSolution`,
    or anything with its ``psi`` and ``channel(name)``), from the channels the sim streams
    (``hub_f*``, ``hub_m*``, ``blade_<k>/tip_flap``, ``blade_<k>/tip_lag``)."""
    psi = np.asarray(solution.psi, dtype=float)
    force = np.stack([solution.channel(n) for n in ("hub_fx", "hub_fy", "hub_fz")], axis=1)
    moment = np.stack([solution.channel(n) for n in ("hub_mx", "hub_my", "hub_mz")], axis=1)
    return regime_measurement(psi, force, moment, solution.channel("tip_flap"),
                              solution.channel("tip_lag"))
