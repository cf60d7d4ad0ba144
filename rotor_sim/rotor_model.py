"""The assembled rotor: modal models of every blade stacked for vectorised evaluation.

Blades may differ (faults), so each has its own mesh; their station arrays are padded to
a common length with empty stations (no mass, no aerodynamic weight) so every quantity is
an array over ``(blade, station[, mode])``.

:meth:`RotorModel.kinematics_and_loads` is the single place where the blade motion is
turned into section velocities, airloads and inertial forcing; the harmonic-balance
solver, the time-marching solver and the force-summation loads all call it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import aerodynamics
from .baseline import RotorDefinition
from .inflow import INFLOW_MODELS
from .root_elements import RootElements
from .structure import BladeStructure, ModalBasis


@dataclass(frozen=True)
class ModelOptions:
    """Numerical and modelling options of the rotor analysis."""

    n_elements: int = 20
    n_flap: int = 4
    n_lag: int = 2
    n_torsion: int = 1
    n_time: int = 48                  # azimuth samples per revolution (harmonic balance grid)
    inflow: str = "drees"             # 'uniform' | 'drees' | 'pitt_peters'
    aero: str = "quasi_steady"        # 'quasi_steady' | 'leishman_beddoes'
    coriolis: bool = True             # flap-lag Coriolis coupling

    def validate(self):
        if self.inflow not in INFLOW_MODELS:
            raise ValueError(f"inflow must be one of {INFLOW_MODELS}, not {self.inflow!r}")
        if self.aero not in ("quasi_steady", "leishman_beddoes"):
            raise ValueError("aero must be 'quasi_steady' or 'leishman_beddoes', "
                             f"not {self.aero!r}")
        if self.n_time % 4 or self.n_time < 16:
            raise ValueError("n_time must be a multiple of 4 and at least 16")


@dataclass
class OperatingPoint:
    """Everything a periodic solve needs besides the blades (SI, angles in rad)."""

    mu_x: float                # in-plane advance ratio (hub plane)
    mu_z: float                # free-stream inflow ratio through the disc (down positive)
    inflow: np.ndarray         # [lambda_0, lambda_c, lambda_s] induced
    theta0: float
    theta1c: float
    theta1s: float
    density_kg_m3: float


def _pad(arrs, fill=0.0):
    n = max(a.shape[0] for a in arrs)
    out = []
    for a in arrs:
        pad = [(0, n - a.shape[0])] + [(0, 0)] * (a.ndim - 1)
        out.append(np.pad(a, pad, constant_values=fill))
    return np.stack(out)


def _cumulative_inboard(values, weights):
    """int_e^x f ds at each station for stations sorted by radius (midpoint rule inside)."""
    c = np.cumsum(values * weights[..., None], axis=0)
    return c - 0.5 * values * weights[..., None]


class RotorModel:
    """Stacked modal models of all blades of ``rotor`` (vectorised over blades)."""

    def __init__(self, rotor: RotorDefinition, options: ModelOptions = ModelOptions(),
                 density_kg_m3: float = 1.225):
        options.validate()
        self.rotor, self.options = rotor, options
        self.omega = rotor.rotor_speed_rad_s
        self.radius = rotor.radius_m
        self.nb = rotor.number_of_blades
        self.density = density_kg_m3
        self.structures = [BladeStructure(b, self.omega, options.n_elements) for b in rotor.blades]
        self.bases: list[ModalBasis] = [
            s.modal_basis(options.n_flap, options.n_lag, options.n_torsion)
            for s in self.structures]
        self._stack()
        self.root = RootElements(rotor.blades, self)

    # ---------------------------------------------------------------------------------
    def _stack(self):
        bases, blades, rho = self.bases, self.rotor.blades, self.density
        st = [b.stations for b in bases]
        self.n_modes = bases[0].frequencies_rad_s.size
        self.kinds = bases[0].kinds
        pad = lambda name: _pad([getattr(s, name) for s in st])  # noqa: E731
        self.r = _pad([s.radius_m for s in st], fill=self.radius)          # (Nb, S)
        self.dm = pad("mass_kg")
        self.di_polar = pad("i_polar_kg_m2")
        self.di_prop = pad("i_prop_kg_m2")
        self.x_cg = pad("cg_offset_m")
        self.twist = _pad([s.twist_rad for s in st])
        self.length_w = pad("length_weight_m")
        cut = np.array([b.root_cutout_m for b in blades])[:, None]
        self.aero_w = np.where(self.r >= cut, self.length_w, 0.0)
        self.chord = np.array([b.chord_m for b in blades])                  # (Nb,)
        self.theta_ref = self.twist + np.array([b.reference_pitch_rad for b in blades])[:, None]
        self.pitch_offset = np.array([b.pitch_offset_rad for b in blades])
        if len({b.airfoil for b in blades}) != 1:
            raise ValueError("all blades must share one airfoil (section coefficients)")
        self.airfoil = blades[0].airfoil
        self.phi_w = _pad([b.w for b in bases])                             # (Nb, S, nm)
        self.phi_w1 = _pad([b.w1 for b in bases])
        self.phi_v = _pad([b.v for b in bases])
        self.phi_v1 = _pad([b.v1 for b in bases])
        self.phi_p = _pad([b.phi for b in bases])
        self.freq = np.stack([b.frequencies_rad_s for b in bases])          # (Nb, nm)
        self.K = np.stack([np.diag(f ** 2) for f in self.freq])
        self.C = np.stack([b.damping for b in bases])
        # apparent mass (constant added-mass matrix) over the aerodynamic span
        m_ww, m_wp, m_pp = aerodynamics.apparent_mass_coefficients(self.chord[:, None], rho)
        aw = self.aero_w
        self.M_nc = (np.einsum("bs,bsi,bsj->bij", aw * m_ww, self.phi_w, self.phi_w)
                     + np.einsum("bs,bsi,bsj->bij", aw * m_wp, self.phi_w, self.phi_p)
                     + np.einsum("bs,bsi,bsj->bij", aw * m_wp, self.phi_p, self.phi_w)
                     + np.einsum("bs,bsi,bsj->bij", aw * m_pp, self.phi_p, self.phi_p))
        self.M = np.eye(self.n_modes)[None] + self.M_nc
        self.tip = {k: np.stack([getattr(b, "tip_" + k) for b in bases]) for k in ("w", "v", "phi")}
        self.root_slope_flap = np.stack([b.root_flap_slope for b in bases])
        self.root_slope_lag = np.stack([b.root_lag_slope for b in bases])
        self.root_twist = np.stack([b.root_twist for b in bases])
        self.coriolis = self._coriolis_tensor() if self.options.coriolis else None

    def _coriolis_tensor(self):
        """G[b,i,j,k]: Coriolis generalised force Q_i = sum_jk G_ijk q_j qdot_k.

        Lag force from foreshortening velocity ``f_v = 2 m Omega int_e^x (w' w'_dot + v' v'_dot)``
        and the tension from the radial Coriolis force ``2 m Omega v_dot`` acting on the
        bending slopes.
        """
        O = self.omega
        out = []
        for b in range(self.nb):
            s = self.bases[b].stations
            n = s.radius_m.size
            w1, v1, v = self.phi_w1[b, :n], self.phi_v1[b, :n], self.phi_v[b, :n]
            lw = s.length_weight_m
            prod = w1[:, :, None] * w1[:, None, :] + v1[:, :, None] * v1[:, None, :]   # (S, j, k)
            order = np.argsort(s.radius_m)
            cum = np.zeros_like(prod)
            inboard = _cumulative_inboard(prod[order].reshape(n, -1), lw[order])
            cum[order] = inboard.reshape(prod[order].shape)
            A = np.einsum("s,si,sjk->ijk", s.mass_kg, v, cum)
            # H_k(x) = int_x^R m phi_v,k ; tension from radial Coriolis 2 Omega H_k qdot_k
            mv = s.mass_kg[:, None] * v
            tot = mv.sum(axis=0)
            cin = np.zeros_like(mv)
            cin[order] = np.cumsum(mv[order], axis=0) - 0.5 * mv[order]
            H = tot[None, :] - cin
            B = -np.einsum("s,sk,sij->ijk", lw, H, prod)
            out.append(2.0 * O * (A + B))
        return np.stack(out)

    # ---------------------------------------------------------------------------------
    def azimuths(self, psi):
        """Azimuth of every blade, ``(Nb, N)``, for blade-1 azimuths ``psi (N,)``."""
        return psi[None, :] + 2 * np.pi * np.arange(self.nb)[:, None] / self.nb

    def kinematics_and_loads(self, q, qd, op: OperatingPoint, psi, qdd=None,
                             jacobian=False, alpha_lag=None):
        """Section kinematics, airloads and modal forcing.

        ``q``, ``qd`` (and ``qdd``): modal coordinates and rates ``(Nb, N, nm)`` at
        blade-1 azimuths ``psi (N,)``. Returns a dict with section quantities ``(Nb, N, S)``
        and the generalised force ``Q (Nb, N, nm)`` (aero + inertial forcing + Coriolis
        + root elements); with ``jacobian=True`` also ``dQ_dq`` and ``dQ_dqd``
        ``(Nb, N, nm, nm)``.
        """
        O, R = self.omega, self.radius
        af = self.airfoil
        psik = self.azimuths(psi)                                   # (Nb, N)
        sk, ck = np.sin(psik), np.cos(psik)
        th_c = op.theta0 + op.theta1c * ck + op.theta1s * sk + self.pitch_offset[:, None]
        thd_c = O * (-op.theta1c * sk + op.theta1s * ck)
        thdd_c = -O * O * (op.theta1c * ck + op.theta1s * sk)
        e = lambda a, P: np.einsum("bnm,bsm->bns", a, P)             # noqa: E731
        w, w1, phi = e(q, self.phi_w), e(q, self.phi_w1), e(q, self.phi_p)
        wd, vd, phid = e(qd, self.phi_w), e(qd, self.phi_v), e(qd, self.phi_p)
        r = self.r[:, None, :]
        rr = r / R
        lam0, lamc, lams = op.inflow
        lam = op.mu_z + lam0 + rr * (lamc * ck[..., None] + lams * sk[..., None])
        u_r = (op.mu_x * O * R) * ck[..., None]
        u_t = O * r + (op.mu_x * O * R) * sk[..., None] + vd
        u_p = lam * O * R + u_r * w1 + wd
        theta_geo = th_c[..., None] + self.twist[:, None, :]
        theta = theta_geo + phi
        theta_dot = thd_c[..., None] + phid
        chord = self.chord[:, None, None]
        res = aerodynamics.section_loads(u_t, u_p, theta, theta_dot, af, chord, op.density_kg_m3,
                                         self.rotor.speed_of_sound_m_s, alpha_lag=alpha_lag,
                                         jacobian=jacobian)
        F, dF = (res if jacobian else (res, None))
        aw = self.aero_w[:, None, :, None]
        Fa = F * aw                                                  # per-station airload
        # commanded pitch acceleration: apparent mass of the section
        m_ww, m_wp, m_pp = aerodynamics.apparent_mass_coefficients(chord, op.density_kg_m3)
        Fa[..., 1] -= (m_wp * thdd_c[..., None]) * self.aero_w[:, None, :]
        Fa[..., 2] -= (m_pp * thdd_c[..., None]) * self.aero_w[:, None, :]
        # inertial forcing not contained in the modal stiffness (SI, per station)
        O2 = O * O
        dm = self.dm[:, None, :]
        xi = self.x_cg[:, None, :]
        cg, sg = np.cos(theta_geo), np.sin(theta_geo)
        f_w = -dm * xi * cg * thdd_c[..., None]
        f_v = dm * xi * sg * thdd_c[..., None] + O2 * dm * xi * cg
        f_w1 = -O2 * dm * r * xi * sg
        f_v1 = -O2 * dm * r * xi * cg
        ip = self.di_prop[:, None, :]
        two_ref = 2 * self.theta_ref[:, None, :]
        m_p = (-self.di_polar[:, None, :] * thdd_c[..., None]
               - O2 * ip * (0.5 * np.sin(2 * theta) - np.cos(two_ref) * phi))
        P = lambda f, S: np.einsum("bns,bsm->bnm", f, S)              # noqa: E731
        Q = (P(Fa[..., 0], self.phi_v) + P(Fa[..., 1], self.phi_w) + P(Fa[..., 2], self.phi_p)
             + P(f_w, self.phi_w) + P(f_v, self.phi_v) + P(f_w1, self.phi_w1)
             + P(f_v1, self.phi_v1) + P(m_p, self.phi_p))
        if self.coriolis is not None:
            Q = Q + np.einsum("bijk,bnj,bnk->bni", self.coriolis, q, qd)
        Qr = self.root.forces(q, qd, jacobian=jacobian)
        out = dict(psi_blade=psik, theta=theta, theta_geo=theta_geo, theta_dot=theta_dot,
                   thdd_c=thdd_c, u_t=u_t, u_p=u_p, u_r=u_r, w=w, w1=w1, phi=phi,
                   airload=Fa, lam=lam)
        if not jacobian:
            out["Q"] = Q + Qr
            return out
        Qr, dQr_dq, dQr_dqd = Qr
        out["Q"] = Q + Qr
        # chain rule: inputs (u_t, u_p, theta, theta_dot) against q and qdot
        T = dF * aw[..., None]                                       # (Nb,N,S,3,4)
        proj = np.stack([self.phi_v, self.phi_w, self.phi_p], axis=2)  # (Nb,S,3,nm)
        a_q = (T[..., 1][..., None] * (u_r[..., None, None] * self.phi_w1[:, None, :, None, :])
               + T[..., 2][..., None] * self.phi_p[:, None, :, None, :])
        a_qd = (T[..., 0][..., None] * self.phi_v[:, None, :, None, :]
                + T[..., 1][..., None] * self.phi_w[:, None, :, None, :]
                + T[..., 3][..., None] * self.phi_p[:, None, :, None, :])
        dQ_dq = np.einsum("bsoi,bnsoj->bnij", proj, a_q)
        dQ_dqd = np.einsum("bsoi,bnsoj->bnij", proj, a_qd)
        dprop = -O2 * ip * (np.cos(2 * theta) - np.cos(two_ref))
        dQ_dq = dQ_dq + np.einsum("bns,bsi,bsj->bnij", dprop, self.phi_p, self.phi_p)
        if self.coriolis is not None:
            dQ_dq = dQ_dq + np.einsum("bijk,bnk->bnij", self.coriolis, qd)
            dQ_dqd = dQ_dqd + np.einsum("bijk,bnj->bnik", self.coriolis, q)
        out["dQ_dq"] = dQ_dq + dQr_dq
        out["dQ_dqd"] = dQ_dqd + dQr_dqd
        return out
