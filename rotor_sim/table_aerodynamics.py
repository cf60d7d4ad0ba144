"""Section loads from airfoil tables (``ModelOptions(airfoil="c81")``).

The same strip theory as :func:`rotor_sim.aerodynamics.section_load_parts` (forces per unit
span in the blade frame, the pitch-rate 3/4-chord term, the rate-dependent
non-circulatory terms), with the coefficients looked up per station in the blade's C81
tables (:mod:`rotor_sim.airfoil_tables`) instead of the linear law:

* ``Cl, Cd, Cm(alpha, M)`` at the full angle of the relative wind wrapped to
  [-180, 180) deg (the tables hold reversed flow), their compressibility included (no
  further Prandtl-Glauert factor);
* the Mach number from the section's in-plane and normal velocities ``(u_t, u_p)``; the
  radial component is left out (independence principle of yawed flow). Over the swept
  tip the tables are read at the component normal to the swept quarter-chord line,
  ``M cos(Lambda)`` (simple sweep theory for the Mach number; the coefficients act on the
  full dynamic pressure of ``(u_t, u_p)``);
* the aerodynamic centre (quarter chord) per station, ``x_ac`` forward of the elastic
  axis (negative: aft) from the swept tip's quarter-chord line: the lift moment about the
  axis ``x_ac (f_z cos(theta) - f_y sin(theta))`` and the moment about the quarter chord
  ``q c^2 (Cm + tab_cm0 + cm_extra)`` enter the torsion equation;
* with Leishman-Beddoes on, all three coefficients are read at the lagged (circulatory)
  angle ``alpha - alpha_lag``: the moment's circulatory part follows the same deficiency
  as the lift (the attached-flow model's separate moment time constants are not modelled).

A blade's stations between two airfoils blend their coefficients linearly in radius.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .airfoil_tables import AirfoilTable, read_c81
from .baseline import config_dir

#: the folder of :func:`~rotor_sim.baseline.config_dir` holding the tables and their map
AIRFOIL_DIR = "airfoils"
SECTION_MAP = "sections.yaml"


@dataclass(frozen=True)
class SectionMap:
    """The blade's airfoil layout (``config/airfoils/sections.yaml``)."""

    #: (radius over R, airfoil name) rows, radius increasing
    rows: tuple
    tables: dict
    sweep_r_over_r: np.ndarray
    quarter_chord_aft_over_r: np.ndarray
    tab_cm0: float


def load_section_map(folder: Path | None = None) -> SectionMap:
    """Read the section map and its tables (once per process and folder).

    Parameters
    ----------
    folder : Path or None
        The folder holding ``sections.yaml`` and the tables (default ``config/airfoils``).

    Returns
    -------
    SectionMap

    Raises
    ------
    ValueError
        A missing or malformed map (naming the file and its keys), an airfoil without a
        table (naming the tables there), or a bad table (:class:`C81Error`, file and line).
    """
    return _load_section_map(str(folder) if folder is not None
                             else str(config_dir() / AIRFOIL_DIR))


@functools.lru_cache(maxsize=4)
def _load_section_map(folder_name: str) -> SectionMap:
    folder = Path(folder_name)
    path = folder / SECTION_MAP
    try:
        cfg = yaml.safe_load(path.read_text(encoding="utf-8"))
        r_ref = float(cfg["reference_radius_mm"])
        rows = tuple((float(r) / r_ref, str(name)) for r, name in cfg["sections"])
        files = {str(k): str(v) for k, v in cfg["tables"].items()}
        sweep = cfg["swept_tip"]
        tip_r = np.asarray(sweep["r_over_R"], dtype=float)
        tip_aft = np.asarray(sweep["quarter_chord_aft_mm"], dtype=float) / r_ref
        tab_cm0 = float(cfg["tab_cm0"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read the section map ({exc!r}); it needs "
                         "reference_radius_mm, sections, tables, swept_tip and tab_cm0"
                         ) from None
    unknown = sorted({name for _, name in rows} - set(files))
    if unknown:
        raise ValueError(f"{path}: airfoils {unknown} have no table; the tables are "
                         f"{sorted(files)}")
    radii = [r for r, _ in rows]
    if any(b < a for a, b in zip(radii, radii[1:])):
        raise ValueError(f"{path}: the section radii must increase, got {radii}")
    if tip_r.shape != tip_aft.shape or tip_r.size < 2 or np.any(np.diff(tip_r) <= 0.0):
        raise ValueError(f"{path}: swept_tip needs matching r_over_R (increasing) and "
                         "quarter_chord_aft_mm lists of at least two points")
    tables = {name: read_c81(folder / f) for name, f in files.items()}
    return SectionMap(rows, tables, tip_r, tip_aft, tab_cm0)


class SectionPolars:
    """The tables of a rotor's stations, stacked for a vectorised lookup.

    Parameters
    ----------
    section_map : SectionMap
    r_over_r : ndarray, shape ``(Nb, S)``
        Station radii over the blade radius.
    radius_m, chord_m : float, ndarray ``(Nb,)``
        Blade radius and chords.
    """

    def __init__(self, section_map: SectionMap, r_over_r, radius_m, chord_m):
        names = sorted(section_map.tables)
        tables = [section_map.tables[n] for n in names]
        coef = [c for t in tables for c in (t.cl, t.cd, t.cm)]
        # one uniform grid holding every node of every table: bilinear interpolation on it
        # is that of each table, and the cell of a point is one multiplication away
        self.alpha_deg = _uniform_axis(np.unique(np.concatenate([c.alpha_deg for c in coef])))
        self.mach = _uniform_axis(np.unique(np.concatenate([c.mach for c in coef])))
        common = [AirfoilTable(t.name, *(c.resampled(self.alpha_deg, self.mach)
                                         for c in (t.cl, t.cd, t.cm))) for t in tables]
        r = np.asarray(r_over_r, dtype=float)
        # the blends of the airfoils that occur on the stations (most stations are one
        # airfoil), each its own table: one lookup per station, whatever its blend
        weights = self._weights(section_map.rows, names, r)            # (Nb, S, n_airfoils)
        blends, index = np.unique(weights.reshape(-1, len(names)), axis=0,
                                  return_inverse=True)
        per_airfoil = np.stack([np.stack([t.cl.values, t.cd.values, t.cm.values], axis=-1)
                                for t in common])                    # (n_af, n_a, n_m, 3)
        v = np.einsum("ua,aijc->uijc", blends, per_airfoil)          # (n_blends, n_a, n_m, 3)
        # the four corners of the cell whose lower corner is each node, side by side (one
        # gather per lookup): (12, n_blends * n_a * n_m) = f00, f01, f10, f11 x (cl, cd, cm)
        up_a = np.concatenate([v[:, 1:], v[:, -1:]], axis=1)
        up_m = lambda x: np.concatenate([x[:, :, 1:], x[:, :, -1:]], axis=2)  # noqa: E731
        self.corners = np.ascontiguousarray(np.concatenate(
            [v, up_m(v), up_a, up_m(up_a)], axis=-1).reshape(-1, 12).T)
        #: offset of each station's blend in ``corners``, (Nb, 1, S)
        self.offset = (index.reshape(r.shape) * (self.alpha_deg.size * self.mach.size)
                       )[:, None, :]
        aft = np.interp(r, section_map.sweep_r_over_r,
                        section_map.quarter_chord_aft_over_r, left=0.0) * radius_m
        chord = np.asarray(chord_m, dtype=float).reshape(-1, 1)
        #: aerodynamic centre forward of the elastic axis, in chords, (Nb, S)
        self.ac_offset_chords = -aft / chord
        # tan(sweep) of the segment each station lies on (0 off the swept part)
        sr, sa = section_map.sweep_r_over_r, section_map.quarter_chord_aft_over_r
        seg = np.clip(np.searchsorted(sr, r, side="right") - 1, 0, sr.size - 2)
        on = (r >= sr[0]) & (r <= sr[-1])
        slope = np.where(on, (np.diff(sa) / np.diff(sr))[seg], 0.0)
        #: cos of the quarter-chord sweep angle (the table Mach factor), (Nb, 1, S)
        self.mach_factor = (1.0 / np.sqrt(1.0 + slope ** 2))[:, None, :]
        self.tab_cm0 = section_map.tab_cm0

    @staticmethod
    def _weights(rows, names, r):
        """Per-airfoil weights of every station, linear between the map's rows."""
        radii = np.array([rr for rr, _ in rows])
        w = np.zeros((len(names),) + r.shape)
        for k, name in enumerate(names):
            w[k] = np.interp(r, radii, [1.0 if n == name else 0.0 for _, n in rows])
        return np.moveaxis(w / w.sum(axis=0), 0, -1)

    def subset(self, idx) -> SectionPolars:
        """The polars of the blades ``idx`` (0-based)."""
        sub = object.__new__(SectionPolars)
        sub.__dict__.update(self.__dict__)
        sub.offset = self.offset[idx]
        sub.ac_offset_chords = self.ac_offset_chords[idx]
        sub.mach_factor = self.mach_factor[idx]
        return sub

    def coefficients(self, alpha_rad, mach, derivatives=True):
        """(cl, cd, cm) at the stations' angles and (normal) Mach numbers ``(Nb, N, S)``.

        Returns ``(value, d/dalpha per rad, d/dM)``, each of shape ``(3, Nb, N, S)``
        (coefficient first); the derivatives are ``None`` unless ``derivatives``.
        """
        A, M = self.alpha_deg, self.mach
        inv_a = 1.0 / (A[1] - A[0])
        inv_m = 1.0 / (M[1] - M[0])
        x = (np.rad2deg(alpha_rad) - A[0]) * inv_a
        period = 360.0 * inv_a                     # the axes span at least -180..180 deg
        x = x - period * np.floor(x * (1.0 / period))
        i = np.minimum(x.astype(np.intp), A.size - 2)
        t = x - i
        y = (mach - M[0]) * inv_m
        j = np.clip(np.floor(y).astype(np.intp), 0, M.size - 2)
        s_raw = y - j
        s = np.clip(s_raw, 0.0, 1.0)
        c = np.take(self.corners, self.offset + i * M.size + j, axis=1)
        f00, f01, f10, f11 = c[0:3], c[3:6], c[6:9], c[9:12]
        d0, d1 = f01 - f00, f11 - f10
        lo = f00 + s * d0
        hi = f10 + s * d1
        val = lo + t * (hi - lo)
        if not derivatives:
            return val, None, None
        inside = (s_raw >= 0.0) & (s_raw <= 1.0)
        d_a = (hi - lo) * ((180.0 / np.pi) * inv_a)
        d_m = (d0 + t * (d1 - d0)) * (inside * inv_m)
        return val, d_a, d_m


def _uniform_axis(axis, max_size=4001):
    """A uniform axis over ``axis``'s range holding each of its nodes (step: the smallest
    spacing), so bilinear interpolation on it is that on ``axis`` exactly; where the nodes
    do not fall on such a grid, a tenth of the smallest spacing (then within its
    interpolation error)."""
    h = float(np.min(np.diff(axis)))
    k = (axis - axis[0]) / h
    if not np.allclose(k, np.round(k), rtol=0.0, atol=1e-6):
        h /= 10.0
    n = int(round((axis[-1] - axis[0]) / h)) + 1
    if n > max_size:
        raise ValueError(f"a table axis from {axis[0]:g} to {axis[-1]:g} with a smallest "
                         f"spacing of {h:g} needs more than {max_size} nodes")
    return np.linspace(axis[0], axis[-1], n)


def _wrap_pi(alpha):
    return alpha - 2.0 * np.pi * np.floor((alpha + np.pi) * (0.5 / np.pi))


def table_load_parts(u_t, u_p, theta, theta_dot, polars: SectionPolars, chord_m, rho_kg_m3,
                     sound_speed_m_s, alpha_lag=None, jacobian=False, cm_extra=None,
                     alpha_extra=None):
    """:func:`rotor_sim.aerodynamics.section_load_parts` with the coefficients from the
    tables of ``polars`` (see the module text); same inputs, outputs and Jacobian layout.

    Parameters
    ----------
    u_t, u_p, theta, theta_dot : ndarray, shape ``(Nb, N, S)``
        Section velocities (m/s), total pitch (rad) and pitch rate (rad/s).
    polars : SectionPolars
        The tables of the ``Nb x S`` stations.
    chord_m, rho_kg_m3, sound_speed_m_s : float or ndarray
        Chord (m, broadcast to the inputs), density (kg/m^3; may carry the stations'
        quadrature weights), speed of sound (m/s).
    alpha_lag : ndarray or None
        Leishman-Beddoes deficiency (rad) subtracted from the angle of every coefficient.
    jacobian : bool
        Also return the derivatives against (u_t, u_p, theta, theta_dot).
    cm_extra, alpha_extra : ndarray or None
        A bent tab's increments: added to the quarter-chord moment coefficient, and (rad)
        to the angle of the lift lookup only.

    Returns
    -------
    (f_y, f_z, m), dF
        Lead force, up force (N/m) and nose-up moment about the elastic axis (N m/m);
        ``dF`` the 3 x 4 nested tuple of their derivatives, or ``None``.
    """
    c = chord_m
    b = 0.5 * c
    x_ac = polars.ac_offset_chords[:, None, :] * c      # (Nb, 1, S), m, forward positive
    lever = b - x_ac                                   # 3/4 chord aft of the elastic axis
    up3 = u_p - lever * theta_dot
    u2 = u_t * u_t + up3 * up3
    u = np.sqrt(np.maximum(u2, 1e-12))
    inv_u = 1.0 / u
    alpha = _wrap_pi(theta - np.arctan2(up3, u_t))
    if alpha_lag is not None:
        alpha = alpha - alpha_lag
    mach = u * (1.0 / sound_speed_m_s)
    m_tab = mach * polars.mach_factor
    val, d_a, d_m = polars.coefficients(alpha, m_tab, jacobian)
    cl, cd, cm = val
    if alpha_extra is not None:
        v2, da2, dm2 = polars.coefficients(alpha + alpha_extra, m_tab, jacobian)
        cl = v2[0]
    cm_tot = cm + polars.tab_cm0 if cm_extra is None else cm + polars.tab_cm0 + cm_extra
    qc = 0.5 * rho_kg_m3 * c
    qu2 = qc * u2
    lift, drag = qu2 * cl, qu2 * cd
    st, sp = u_t * inv_u, up3 * inv_u
    f_y = -lift * sp - drag * st
    fz_circ = lift * st - drag * sp
    rpb2 = rho_kg_m3 * np.pi * b * b
    rate_t = rpb2 * u_t
    f_z = fz_circ + rate_t * theta_dot
    cth, sth = np.cos(theta), np.sin(theta)
    m = (qu2 * c) * cm_tot - (lever * rate_t) * theta_dot + x_ac * (fz_circ * cth - f_y * sth)
    if not jacobian:
        return (f_y, f_z, m), None
    (cl_a, cd_a, cm_a), (cl_m, cd_m, cm_m) = d_a, d_m
    if alpha_extra is not None:
        cl_a, cl_m = da2[0], dm2[0]
    da_dut, da_dup = sp * inv_u, -st * inv_u
    dm_du = polars.mach_factor * (1.0 / sound_speed_m_s)
    ssu = st * sp * inv_u
    out = []
    for da, du, dst, dsp in ((da_dut, st, sp * sp * inv_u, -ssu),
                             (da_dup, sp, -ssu, st * st * inv_u)):
        dq = (2.0 * qc) * u * du                       # d(q u^2)/dx
        dL = dq * cl + qu2 * (cl_a * da + cl_m * dm_du * du)
        dD = dq * cd + qu2 * (cd_a * da + cd_m * dm_du * du)
        dMc = c * (dq * cm_tot + qu2 * (cm_a * da + cm_m * dm_du * du))
        fy = -dL * sp - lift * dsp - dD * st - drag * dst
        fz = dL * st + lift * dst - dD * sp - drag * dsp
        out.append((fy, fz, dMc + x_ac * (fz * cth - fy * sth)))
    (fy_ut, fz_ut, m_ut), (fy_up, fz_up, m_up) = out
    fy_th = -qu2 * cl_a * sp - qu2 * cd_a * st
    fz_th = qu2 * cl_a * st - qu2 * cd_a * sp
    m_th = (qu2 * c) * cm_a + x_ac * (fz_th * cth - fy_th * sth - fz_circ * sth - f_y * cth)
    fz_ut = fz_ut + rpb2 * theta_dot
    m_ut = m_ut - (rpb2 * lever) * theta_dot
    dF = ((fy_ut, fy_up, fy_th, -lever * fy_up),
          (fz_ut, fz_up, fz_th, -lever * fz_up + rate_t),
          (m_ut, m_up, m_th, -lever * m_up - lever * rate_t))
    return (f_y, f_z, m), dF
