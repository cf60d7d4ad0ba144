"""Blade-element (strip theory) section aerodynamics.

Per section: lift ``Cl = a * alpha / sqrt(1 - M^2)`` (Prandtl-Glauert), drag
``Cd = cd0 + cd2 alpha^2``, ``Cm = cm0`` about the aerodynamic centre (the quarter chord),
evaluated with the full angle of the relative wind so reversed flow on the retreating side
is handled (the lift then acts downwards for a nose-up section). The aerodynamic centre
lies ``x_ac = Airfoil.ac_offset_chords * c`` forward of the elastic axis (default 0: the
axis at the quarter chord). The moment about the elastic axis is the moment about the
a.c. plus the moment of the circulatory force acting there,
``m = M_ac + x_ac (f_z cos(theta) - f_y sin(theta))`` (the force component normal to the
chord times its arm; ``~ M_ac + x_ac L`` at small angles). The pitch-rate term enters the
angle of attack at the 3/4 chord, ``b - x_ac`` aft of the axis; non-circulatory (apparent
mass) lift and moment follow Theodorsen's thin-airfoil terms for an axis ``a`` semichords
aft of mid-chord, ``a = -1/2 + x_ac / b`` (Theodorsen 1935, NACA Rep. 496; Bisplinghoff,
Ashley & Halfman, *Aeroelasticity*, Eq. 5-308; Leishman, *Principles of Helicopter
Aerodynamics*, 2nd ed., Sec. 8.6): with the plunge ``h`` down and ``V`` the speed,
``L_nc = pi rho b^2 (h'' + V alpha' - b a alpha'')`` and
``M_nc = pi rho b^2 (b a h'' - V b (1/2 - a) alpha' - b^2 (1/8 + a^2) alpha'')``.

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
#: below this decay over one period, 1 - exp(-sum b beta^2 ds), the periodic start of a lag
#: state is summed with expm1 weights (the plain ratio would lose digits to cancellation)
LB_WEAK_DECAY = 0.1


def _wrap_half_pi(alpha):
    """Map an angle to [-pi/2, pi/2]: the airfoil seen from whichever edge faces the wind.

    ``alpha - pi * round(alpha / pi)``: the nearest multiple of pi removed (one rounding
    instead of a floating ``mod`` and two selects, which were 14 % of a residual).
    """
    return alpha - np.pi * np.rint(alpha * (1.0 / np.pi))


def flap_effectiveness(chord_fraction):
    """Thin-airfoil (Glauert) derivatives of a plain trailing-edge flap or tab.

    With the hinge at ``x/c = 1 - E`` (``E = chord_fraction``) and ``cos(theta_h) = 2E - 1``
    (chordwise variable ``x/c = (1 - cos(theta)) / 2``)::

        dCl/ddelta     = 2 (pi - theta_h + sin(theta_h))
        dCm_c/4/ddelta = -(1/2) sin(theta_h) (1 - cos(theta_h))

    for a deflection ``delta`` positive with the trailing edge *down* (more lift, nose-down
    moment about the quarter chord). Abbott & von Doenhoff, *Theory of Wing Sections*
    (1959), sec. 8.6; e.g. ``E = 0.1``: 2.49 and -0.54 per rad (lift effectiveness 0.40).
    (Written with ``cos(t) = 1 - 2E``, i.e. ``t = pi - theta_h``, the moment is
    ``-(1/2) sin(t) (1 + cos(t))``.)

    Parameters
    ----------
    chord_fraction : float or array_like
        Flap chord over the section chord, in (0, 1].

    Returns
    -------
    dcl_per_rad, dcm_per_rad : float or ndarray
        Lift and quarter-chord moment coefficient per radian of deflection.
    """
    e = np.asarray(chord_fraction, dtype=float)
    if np.any(~np.isfinite(e)) or np.any(e <= 0.0) or np.any(e > 1.0):
        raise ValueError(f"chord_fraction must be within (0, 1], got {chord_fraction!r}")
    cos_h = 2.0 * e - 1.0
    th = np.arccos(cos_h)
    sin_h = np.sin(th)
    return 2.0 * (np.pi - th + sin_h), -0.5 * sin_h * (1.0 - cos_h)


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
                       sound_speed_m_s, alpha_lag=None, jacobian=False, cm_extra=None,
                       alpha_extra=None):
    """:func:`section_loads` as separate arrays (no stacking, for the vectorised solvers).

    Returns ``((f_y, f_z, m), dF)``: ``dF`` is ``None`` or the 3 x 4 nested tuple of the
    derivatives of (f_y, f_z, m) against (u_t, u_p, theta, theta_dot); the arrays broadcast
    to the inputs' common shape (a derivative that is identically zero is the scalar 0.0).

    Per-section increments (a bent trim tab, :func:`flap_effectiveness`), broadcastable to
    the inputs, ``None`` = none (the arithmetic is then exactly that without them):
    ``cm_extra`` is added to ``cm0`` (quarter-chord moment coefficient); ``alpha_extra``
    (rad) is added to the angle of the *lift* only, ``Cl = a (alpha + alpha_extra)`` -- the
    camber's lift increment ``dCl / a`` (the drag keeps the geometric angle: the tab's
    profile-drag change is neglected).
    """
    c = chord_m
    b = 0.5 * c
    x_ac = airfoil.ac_offset_chords * c           # a.c. forward of the elastic axis (m)
    shifted = airfoil.ac_offset_chords != 0.0
    lever = b - x_ac if shifted else b            # 3/4 chord aft of the elastic axis (m)
    up3 = u_p - lever * theta_dot                 # 3/4-chord downwash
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
    alpha_l = alpha if alpha_extra is None else alpha + alpha_extra
    lift = dL_da * alpha_l
    cd = airfoil.cd0 + airfoil.cd2_per_rad2 * alpha * alpha
    drag = qu2 * cd
    st, sp = u_t * inv_u, up3 * inv_u
    f_y = -lift * sp - drag * st
    rpb2 = rho_kg_m3 * np.pi * b * b
    rate_t = rpb2 * u_t
    fz_circ = lift * st - drag * sp
    f_z = fz_circ + rate_t * theta_dot
    cm_c = qc * c * airfoil.cm0 if cm_extra is None else qc * c * (airfoil.cm0 + cm_extra)
    m = cm_c * u2 - (lever * rate_t) * theta_dot
    if shifted:
        cth, sth = np.cos(theta), np.sin(theta)
        # circulatory force at the a.c.: its chord-normal component times the arm x_ac
        m = m + x_ac * (fz_circ * cth - f_y * sth)
    if not jacobian:
        return (f_y, f_z, m), None
    # derivatives of alpha and u against (u_t, up3); theta -> alpha is 1
    da_dut = sp * inv_u
    da_dup = -st * inv_u
    dbeta_inv_du = np.where(mach > MACH_CAP, 0.0,
                            m_eff * (1.0 / sound_speed_m_s) * beta_inv ** 3)
    dL_du = (qc * a) * alpha_l * (2 * u * beta_inv + u2 * dbeta_inv_du)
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
    m_ut = (2 * cm_c) * u_t - (rpb2 * lever) * theta_dot
    m_th = 0.0
    if shifted:
        # fz_ut, fz_up, fz_th are still the circulatory parts here
        m_ut = m_ut + x_ac * (fz_ut * cth - fy_ut * sth)
        m_up = m_up + x_ac * (fz_up * cth - fy_up * sth)
        m_th = x_ac * (fz_th * cth - fy_th * sth - fz_circ * sth - f_y * cth)
    fz_ut = fz_ut + rpb2 * theta_dot
    # theta_dot acts through up3 = u_p - lever theta_dot, plus the explicit rate terms
    dF = ((fy_ut, fy_up, fy_th, -lever * fy_up),
          (fz_ut, fz_up, fz_th, -lever * fz_up + rate_t),
          (m_ut, m_up, m_th, -lever * m_up - lever * rate_t))
    return (f_y, f_z, m), dF


def apparent_mass_coefficients(chord_m, rho_kg_m3, ac_offset_chords=0.0):
    """Per-length added-mass coefficients of a section about its elastic axis.

    Returns ``(m_ww, m_wp, m_pp)``: non-circulatory ``f_z = -m_ww w'' - m_wp phi''`` and
    ``m = -m_wp w'' - m_pp phi''`` (``w`` up, ``phi`` nose up). Thin-airfoil theory
    (Theodorsen) with the axis ``a = -1/2 + 2 ac_offset_chords`` semichords aft of
    mid-chord: ``m_ww = pi rho b^2``, ``m_wp = pi rho b^3 a``,
    ``m_pp = pi rho b^4 (1/8 + a^2)``; ``ac_offset_chords = 0`` (axis at the quarter
    chord, ``a = -1/2``) gives ``m_wp = -pi rho b^3 / 2``, ``m_pp = 3/8 pi rho b^4``.
    """
    b = 0.5 * chord_m
    a = -0.5 + 2.0 * ac_offset_chords
    rpb2 = rho_kg_m3 * np.pi * b * b
    return rpb2, rpb2 * a * b, rpb2 * (0.125 + a * a) * b * b


def angle_of_attack(u_t, u_p, theta, theta_dot, chord_m, ac_offset_chords=0.0):
    """Quasi-steady 3/4-chord angle of attack (rad), wrapped to (-pi/2, pi/2].

    The 3/4 chord lies ``(1/2 - ac_offset_chords) c`` aft of the elastic axis, about which
    ``theta_dot`` turns the section (see :func:`section_load_parts`).
    """
    shifted = np.ndim(ac_offset_chords) or ac_offset_chords != 0.0
    lever = (0.5 - ac_offset_chords) * chord_m if shifted else 0.5 * chord_m
    return _wrap_half_pi(theta - np.arctan2(u_p - lever * theta_dot, u_t))


def _affine_prefix(a, b):
    """Inclusive prefix compositions of the affine maps ``x -> a_n x + b_n`` along axis -2.

    Parameters
    ----------
    a, b : ndarray, shape ``(..., n_time, n_stations)``
        Factors (in [0, 1]) and offsets of the maps, in time order. Both are overwritten.

    Returns
    -------
    p, c : ndarray, shape ``(..., n_time, n_stations)``
        ``p_n = a_n a_{n-1} ... a_0`` and
        ``c_n = b_n + a_n b_{n-1} + a_n a_{n-1} b_{n-2} + ... + a_n ... a_1 b_0``, so the
        recurrence ``x_n = a_n x_{n-1} + b_n`` gives ``x_n = p_n x_{-1} + c_n``.

    Notes
    -----
    A Hillis-Steele parallel-prefix scan: ``ceil(log2 n_time)`` vectorised steps, each
    composing every element with the one ``2^k`` steps earlier,
    ``(a, b) o (a', b') = (a a', a b' + b)``. Only products of factors in [0, 1] and sums
    appear (no division, no growth), so it is as stable as the sequential recurrence.
    """
    n = a.shape[-2]
    s = 1
    while s < n:
        b[..., s:, :] += a[..., s:, :] * b[..., :-s, :]
        a[..., s:, :] = a[..., s:, :] * a[..., :-s, :]
        s *= 2
    return a, b


def leishman_beddoes_lag(alpha, speed_m_s, chord_m, dt_s, mach):
    """Circulatory deficiency ``X + Y`` of the Leishman-Beddoes attached-flow model.

    The exact periodic solution of the discrete (Duhamel, mid-point) recurrence, per lag
    state ``j`` (``A_j, b_j`` = ``LB_A, LB_B``) and station::

        d_n = exp(-b_j beta_n^2 ds_n),    ds_n = 2 |V_n| dt / c   (semichords)
        x_n = d_n x_{n-1} + A_j (alpha_n - alpha_{n-1}) sqrt(d_n),
        x_{-1} = x_{N-1},  alpha_{-1} = alpha_{N-1}               (one period)

    with ``beta^2 = 1 - min(M, MACH_CAP)^2``; the lag is ``x^(1) + x^(2)``.

    Parameters
    ----------
    alpha : array_like, shape ``(..., n_time, n_stations)``
        Angle of attack (rad) over one period, time along axis -2 at the uniform step
        ``dt_s``. Unwrapped: the increments are taken as they are.
    speed_m_s : array_like, broadcastable to ``alpha``
        Section speed (m/s); its magnitude sets the reduced time.
    chord_m : float or array_like, broadcastable to ``alpha``
        Chord (m), positive.
    dt_s : float
        Time step (s), positive.
    mach : array_like, broadcastable to ``alpha``
        Section Mach number (-); held at ``MACH_CAP`` above it.

    Returns
    -------
    ndarray, shape of ``alpha``
        The deficiency ``X + Y`` (rad); the circulatory angle is ``alpha - (X + Y)``.

    Notes
    -----
    No loop over time: ``x_n = p_n x_{-1} + c_n`` with ``p, c`` the prefix compositions
    of the affine maps (:func:`_affine_prefix`, exact and stable), and the periodic start
    the fixed point of the whole period's map, ``x_{-1} = c_{N-1} / (1 - p_{N-1})``. Where
    a period holds little decay (``1 - p_{N-1} < LB_WEAK_DECAY``) the numerator is summed
    as ``A_j sum_k expm1(-(E_{N-1} - E_k + e_k / 2)) (alpha_k - alpha_{k-1})``
    (``e_n = b_j beta_n^2 ds_n``, ``E_n = e_0 + ... + e_n``; the ``-1`` terms add
    ``A_j sum_k (alpha_k - alpha_{k-1}) = 0``), which keeps the ratio accurate. A station
    whose speed is zero all period (no decay at all) has no unique periodic state; it gets
    the limit of vanishing uniform decay, ``x_n = A_j (alpha_n - mean(alpha))`` (the
    circulatory angle is the mean angle).
    """
    alpha = np.asarray(alpha, dtype=float)
    if alpha.ndim < 2:
        raise ValueError("alpha must have shape (..., n_time, n_stations), "
                         f"not {alpha.shape}")
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be a positive time step (s), not {dt_s!r}")
    if np.any(np.asarray(chord_m) <= 0.0):
        raise ValueError("chord_m must be positive")
    beta2 = 1.0 - np.minimum(mach, MACH_CAP) ** 2
    g = np.broadcast_to(beta2 * (2.0 * dt_s) * np.abs(speed_m_s) / chord_m, alpha.shape)
    expand = (-1,) + (1,) * alpha.ndim
    A = np.asarray(LB_A).reshape(expand)              # (2, 1, ..., 1): lag states first
    e = np.asarray(LB_B).reshape(expand) * g          # decay exponents, (2, ..., N, S)
    da = alpha - np.roll(alpha, 1, axis=-2)           # cyclic increments
    decay = np.exp(-e)
    p, c = _affine_prefix(decay, A * da * np.sqrt(decay))
    den = -np.expm1(-np.sum(e, axis=-2))              # 1 - p_{N-1}, (2, ..., S)
    x_start = c[..., -1, :] / np.maximum(den, LB_WEAK_DECAY)
    weak = den < LB_WEAK_DECAY
    if np.any(weak):
        e_w = np.moveaxis(e, -2, -1)[weak]            # (n_weak, N)
        da_w = np.moveaxis(np.broadcast_to(da, e.shape), -2, -1)[weak]
        after = np.cumsum(e_w[:, ::-1], axis=1)[:, ::-1] - 0.5 * e_w   # E_{N-1} - E_k + e_k/2
        num = np.sum(np.expm1(-np.maximum(after, 0.0)) * da_w, axis=1)
        den_w = den[weak]
        no_decay = alpha[..., -1, :] - np.mean(alpha, axis=-2)
        x_start[weak] = np.broadcast_to(A[..., 0, :], weak.shape)[weak] * np.where(
            den_w > 0.0, num / np.where(den_w > 0.0, den_w, 1.0),
            np.broadcast_to(no_decay, weak.shape)[weak])
    return np.sum(p * x_start[..., None, :] + c, axis=0)
