"""Blade-element (strip theory) section aerodynamics.

Per section: lift ``Cl = a * alpha / sqrt(1 - M^2)`` (Prandtl-Glauert), drag
``Cd = cd0 + cd2 alpha^2``, ``Cm = cm0`` about the quarter chord (which is the elastic
axis here), evaluated with the full angle of the relative wind so reversed flow on the
retreating side is handled (the lift then acts downwards for a nose-up section). The
pitch-rate (3/4-chord) term enters the angle of attack; non-circulatory (apparent mass)
lift and moment follow thin-airfoil theory with the axis at the quarter chord.

Optional: a Leishman-Beddoes attached-flow indicial model, which lags the circulatory
angle of attack with the two-term exponential deficiency functions (A1=0.3, b1=0.14,
A2=0.7, b2=0.53, time constants scaled by 1 - M^2), applied along the azimuth axis of a
periodic history.

Velocities (m/s), per section: ``u_t`` towards the leading edge in the rotor plane,
``u_p`` downwards through the rotor plane; ``theta`` total geometric pitch (rad),
``theta_dot`` its rate (rad/s). Forces are per unit span in the blade frame: ``f_y``
in the direction of rotation (lead), ``f_z`` up, ``m`` nose-up moment about the axis.
"""
from __future__ import annotations

import numpy as np

from .blade import Airfoil

MACH_CAP = 0.9          # Prandtl-Glauert factor is held above this Mach number
LB_A = (0.3, 0.7)
LB_B = (0.14, 0.53)


def _wrap_half_pi(alpha):
    """Map an angle to [-pi/2, pi/2]: the airfoil seen from whichever edge faces the wind.

    ``alpha - pi * round(alpha / pi)``: the nearest multiple of pi removed (one rounding
    instead of a floating ``mod`` and two selects, which were 14 % of a residual).
    """
    return alpha - np.pi * np.rint(alpha * (1.0 / np.pi))


def section_loads(u_t, u_p, theta, theta_dot, airfoil: Airfoil, chord_m, rho_kg_m3,
                  sound_speed_m_s, alpha_lag=None, jacobian=False):
    """Circulatory + rate-dependent non-circulatory section loads.

    All inputs broadcast to a common shape ``(...)``. Returns ``F`` of shape ``(..., 3)``
    = (f_y, f_z, m) and, with ``jacobian=True``, ``dF`` of shape ``(..., 3, 4)``: the
    derivatives against (u_t, u_p, theta, theta_dot). ``alpha_lag`` (same shape), if given,
    is subtracted from the circulatory angle (indicial deficiency); its own dependence on
    the inputs is left out of the Jacobian (quasi-steady Jacobian).
    The acceleration-dependent apparent-mass terms are *not* included here; they are
    a constant added-mass matrix (see :func:`apparent_mass_coefficients`).
    """
    F, dF = section_load_parts(u_t, u_p, theta, theta_dot, airfoil, chord_m, rho_kg_m3,
                               sound_speed_m_s, alpha_lag, jacobian)
    F = np.stack(np.broadcast_arrays(*F), axis=-1)
    if not jacobian:
        return F
    return F, np.stack([np.stack(np.broadcast_arrays(*row), axis=-1) for row in dF], axis=-2)


def section_load_parts(u_t, u_p, theta, theta_dot, airfoil: Airfoil, chord_m, rho_kg_m3,
                       sound_speed_m_s, alpha_lag=None, jacobian=False):
    """:func:`section_loads` as separate arrays (no stacking, for the vectorised solvers).

    Returns ``((f_y, f_z, m), dF)``: ``dF`` is ``None`` or the 3 x 4 nested tuple of the
    derivatives of (f_y, f_z, m) against (u_t, u_p, theta, theta_dot); the arrays broadcast
    to the inputs' common shape (a derivative that is identically zero is the scalar 0.0).
    """
    c = chord_m
    b = 0.5 * c
    up3 = u_p - b * theta_dot                     # 3/4-chord downwash
    u2 = u_t * u_t + up3 * up3
    u = np.sqrt(np.maximum(u2, 1e-12))
    inv_u = 1.0 / u
    phi_in = np.arctan2(up3, u_t)
    alpha = _wrap_half_pi(theta - phi_in)
    if alpha_lag is not None:
        alpha = alpha - alpha_lag
    mach = u * (1.0 / sound_speed_m_s)
    m_eff = np.minimum(mach, MACH_CAP)
    beta_inv = 1.0 / np.sqrt(1.0 - m_eff * m_eff)
    qc = 0.5 * rho_kg_m3 * c
    a = airfoil.lift_slope_per_rad
    qu2 = qc * u2
    dL_da = qu2 * (a * beta_inv)
    lift = dL_da * alpha
    cd = airfoil.cd0 + airfoil.cd2_per_rad2 * alpha * alpha
    drag = qu2 * cd
    st, sp = u_t * inv_u, up3 * inv_u
    f_y = -lift * sp - drag * st
    rpb2 = rho_kg_m3 * np.pi * b * b
    rate_t = rpb2 * u_t
    f_z = lift * st - drag * sp + rate_t * theta_dot
    cm_c = qc * c * airfoil.cm0
    m = cm_c * u2 - (b * rate_t) * theta_dot
    if not jacobian:
        return (f_y, f_z, m), None
    # derivatives of alpha and u against (u_t, up3); theta -> alpha is 1
    da_dut = sp * inv_u
    da_dup = -st * inv_u
    dbeta_inv_du = np.where(mach > MACH_CAP, 0.0,
                            m_eff * (1.0 / sound_speed_m_s) * beta_inv ** 3)
    dL_du = (qc * a) * alpha * (2 * u * beta_inv + u2 * dbeta_inv_du)
    dD_da = qu2 * (2 * airfoil.cd2_per_rad2) * alpha
    dD_du = (2 * qc) * u * cd
    ssu = st * sp * inv_u
    dst_dut, dst_dup = sp * sp * inv_u, -ssu
    dsp_dut, dsp_dup = -ssu, st * st * inv_u
    out = []
    for da, du, dst, dsp in ((da_dut, st, dst_dut, dsp_dut), (da_dup, sp, dst_dup, dsp_dup)):
        dL = dL_da * da + dL_du * du
        dD = dD_da * da + dD_du * du
        out.append((-dL * sp - lift * dsp - dD * st - drag * dst,
                    dL * st + lift * dst - dD * sp - drag * dsp))
    (fy_ut, fz_ut), (fy_up, fz_up) = out
    fy_th = -dL_da * sp - dD_da * st
    fz_th = dL_da * st - dD_da * sp
    m_up = (2 * cm_c) * up3
    m_ut = (2 * cm_c) * u_t - (rpb2 * b) * theta_dot
    fz_ut = fz_ut + rpb2 * theta_dot
    # theta_dot acts through up3 = u_p - b theta_dot, plus the explicit rate terms
    dF = ((fy_ut, fy_up, fy_th, -b * fy_up),
          (fz_ut, fz_up, fz_th, -b * fz_up + rate_t),
          (m_ut, m_up, 0.0, -b * m_up - b * rate_t))
    return (f_y, f_z, m), dF


def apparent_mass_coefficients(chord_m, rho_kg_m3):
    """Per-length added-mass coefficients of a section with its axis at the quarter chord.

    Returns ``(m_ww, m_wp, m_pp)``: non-circulatory ``f_z = -m_ww w'' - m_wp phi''`` and
    ``m = -m_wp w'' - m_pp phi''`` (thin-airfoil theory, a = -1/2).
    """
    b = 0.5 * chord_m
    rpb2 = rho_kg_m3 * np.pi * b * b
    return rpb2, -rpb2 * 0.5 * b, rpb2 * 0.375 * b * b


def angle_of_attack(u_t, u_p, theta, theta_dot, chord_m):
    """Quasi-steady 3/4-chord angle of attack (rad), wrapped to (-pi/2, pi/2]."""
    return _wrap_half_pi(theta - np.arctan2(u_p - 0.5 * chord_m * theta_dot, u_t))


def leishman_beddoes_lag(alpha, speed_m_s, chord_m, dt_s, mach, n_passes=3):
    """Circulatory deficiency ``X + Y`` of the Leishman-Beddoes attached-flow model.

    ``alpha``, ``speed_m_s``, ``mach``: arrays ``(..., n_time, n_stations)`` holding one
    period (time along axis -2, uniform step ``dt_s``). The recursive (Duhamel) update
    runs ``n_passes`` periods so the returned deficiency is periodic.
    """
    beta2 = 1.0 - np.minimum(mach, MACH_CAP) ** 2
    ds = 2.0 * np.abs(speed_m_s) * dt_s / chord_m
    n_t = alpha.shape[-2]
    x = [np.zeros(alpha.shape[:-2] + alpha.shape[-1:]) for _ in LB_A]
    out = np.zeros_like(alpha)
    prev = alpha[..., -1, :]
    for p in range(n_passes):
        for n in range(n_t):
            a_n = alpha[..., n, :]
            da = a_n - prev
            lag = 0.0
            for j, (A, B) in enumerate(zip(LB_A, LB_B)):
                decay = np.exp(-B * beta2[..., n, :] * ds[..., n, :])
                x[j] = x[j] * decay + A * da * np.sqrt(decay)
                lag = lag + x[j]
            if p == n_passes - 1:
                out[..., n, :] = lag
            prev = a_n
    return out
