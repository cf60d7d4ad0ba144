"""Blade and hub loads by force summation; component loads.

The distributed aerodynamic and inertial (d'Alembert) loads of every station are summed
over the span to the hinge: root shears, and hinge moments as a consistency check (the
flap hinge carries no moment, the lag hinge only the damper's). Hub forces and moments in
the non-rotating hub frame (x forward, y left, z up; ``psi = 0`` over the tail, rotation
counter-clockwise seen from above) are the sums over blades of the root shears applied at
the hinge offset plus the moments the root elements transmit.

Component loads: pitch-link force (root torsion moment over the horn arm), lag-damper
force (damper moment over its arm), flap bending moment at 15 % span by force summation;
:func:`steady_vibratory` gives the paper's Eqs. (7)-(8).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import aerodynamics
from .response import PeriodicResponse
from .rotor_model import OperatingPoint, RotorModel


@dataclass
class RotorLoads:
    """Loads over one revolution; arrays over (blade, azimuth) or (azimuth,)."""

    hub_force_n: np.ndarray          # (N, 3) non-rotating hub frame
    hub_moment_n_m: np.ndarray       # (N, 3)
    root_shear_n: np.ndarray         # (Nb, N, 3) rotating frame (radial, lead, up)
    hinge_moment_fs_n_m: np.ndarray  # (Nb, N, 2) force-summation (flap, lag) hinge moments
    root_moment_n_m: dict            # root-element moments on the blade, (Nb, N) each
    pitch_link_n: np.ndarray         # (Nb, N)
    lag_damper_n: np.ndarray         # (Nb, N)
    flap_moment_15_n_m: np.ndarray   # (Nb, N)
    tip_flap_m: np.ndarray           # (Nb, N)
    tip_lag_m: np.ndarray
    tip_twist_rad: np.ndarray
    tip_flap_rate_m_s: np.ndarray
    tip_lag_rate_m_s: np.ndarray
    tip_twist_rate_rad_s: np.ndarray
    thrust_coefficient: float
    lift_moment_coefficients: tuple   # (C_s, C_c) first-moment lift loadings (Pitt-Peters)
    torque_n_m: float                 # shaft torque required (mean)


def steady_vibratory(x, axis=-1):
    """Paper Eqs. (7)-(8): ``((max + min)/2, (max - min)/2)`` over a revolution."""
    hi, lo = np.max(x, axis=axis), np.min(x, axis=axis)
    return 0.5 * (hi + lo), 0.5 * (hi - lo)


class ForceSummation:
    """Precomputed station integration operators of a :class:`RotorModel`."""

    def __init__(self, model: RotorModel):
        self.model = model
        nb, S = model.r.shape
        self.cint = np.zeros((nb, S, S))       # int_e^x g ds = cint @ g
        for b in range(nb):
            r, lw = model.r[b], model.length_w[b]
            order = np.argsort(r, kind="stable")
            for k, s in enumerate(order):
                inboard = order[:k]
                self.cint[b, s, inboard] = lw[inboard]
                self.cint[b, s, s] = 0.5 * lw[s]
        self.x15 = 0.15 * model.radius
        self.outboard15 = (model.r > self.x15).astype(float)
        self.w_at15 = np.stack([b.shape_at(self.x15)["w"][0] for b in model.bases])

    def __call__(self, resp: PeriodicResponse, op: OperatingPoint) -> RotorLoads:
        m = self.model
        O, R, e = m.omega, m.radius, m.rotor.blades[0].hinge_offset_m
        q, qd, qdd = resp.q, resp.qd, resp.qdd
        kin = m.kinematics_and_loads(q, qd, op, resp.psi, alpha_lag=resp.alpha_lag)
        E = lambda a, P: np.einsum("bnm,bsm->bns", a, P)            # noqa: E731
        w, v = kin["w"], E(q, m.phi_v)
        w1, v1 = kin["w1"], E(q, m.phi_v1)
        w1d, v1d = E(qd, m.phi_w1), E(qd, m.phi_v1)
        vd = E(qd, m.phi_v)
        wdd, vdd, phidd = E(qdd, m.phi_w), E(qdd, m.phi_v), E(qdd, m.phi_p)
        Fa = kin["airload"].copy()
        # apparent-mass airloads that the solver carries in its mass matrix
        m_ww, m_wp, m_pp = aerodynamics.apparent_mass_coefficients(m.chord[:, None, None],
                                                                   op.density_kg_m3)
        aw = m.aero_w[:, None, :]
        Fa[..., 1] -= aw * (m_ww * wdd + m_wp * phidd)
        Fa[..., 2] -= aw * (m_wp * wdd + m_pp * phidd)
        dm, xi = m.dm[:, None, :], m.x_cg[:, None, :]
        th = kin["theta_geo"]
        tdd = phidd + kin["thdd_c"][..., None]
        r = m.r[:, None, :]
        cor = 1.0 if m.coriolis is not None else 0.0   # keep loads consistent with the model
        u_fs = -0.5 * np.einsum("bst,bnt->bns", self.cint, w1 * w1 + v1 * v1)
        ud_fs = -np.einsum("bst,bnt->bns", self.cint, w1 * w1d + v1 * v1d)
        f_z = Fa[..., 1] - dm * (wdd + xi * np.cos(th) * tdd)
        f_y = (Fa[..., 0] - dm * (vdd - xi * np.sin(th) * tdd)
               + O * O * dm * (v + xi * np.cos(th)) - cor * 2 * O * dm * ud_fs)
        f_x = (O * O * dm * (r + u_fs) + cor * 2 * O * dm * vd
               - w1 * Fa[..., 1] - v1 * Fa[..., 0])
        shear = np.stack([f_x.sum(-1), f_y.sum(-1), f_z.sum(-1)], axis=-1)   # (Nb, N, 3)
        # centrifugal force at the offset centre of mass also acts as distributed flap and
        # lag moments (the generalised forces on w' and v' in the modal equations)
        cf_flap = -O * O * dm * r * xi * np.sin(th)
        cf_lag = -O * O * dm * r * xi * np.cos(th)
        f_x_lin = O * O * dm * r + cor * 2 * O * dm * vd   # first order, as in the modal equations
        hinge_fs = np.stack([((r - e) * f_z - w * f_x_lin + cf_flap).sum(-1),
                             ((r - e) * f_y - v * f_x_lin + cf_lag).sum(-1)], axis=-1)
        mom = m.root.moments(q, qd)
        # hub frame: e_r = -(cos, sin), e_t = (sin, -cos), flap axis n_f = e_r x z = (-sin, cos)
        psik = kin["psi_blade"]
        c, s = np.cos(psik), np.sin(psik)
        Sx, Sy, Sz = shear[..., 0], shear[..., 1], shear[..., 2]
        Fx = -Sx * c + Sy * s
        Fy = -Sx * s - Sy * c
        Fz = Sz
        # moments: e e_r x F plus moments transmitted by the root elements (reaction of the
        # moment they exert on the blade); the pitch moment goes to the swashplate, not the hub
        Mx = -e * Sz * s + mom["flap"] * s
        My = e * Sz * c - mom["flap"] * c
        Mz = e * Sy - mom["lag"]
        hub_f = np.stack([Fx.sum(0), Fy.sum(0), Fz.sum(0)], axis=-1)
        hub_m = np.stack([Mx.sum(0), My.sum(0), Mz.sum(0)], axis=-1)
        blades = m.rotor.blades
        horn = np.array([b.pitch_horn_arm_m for b in blades])[:, None]
        arm = np.array([b.lag_damper_arm_m for b in blades])[:, None]
        out15 = self.outboard15[:, None, :]
        w15 = np.einsum("bnm,bm->bn", q, self.w_at15)[..., None]
        flap15 = (out15 * ((r - self.x15) * f_z - (w - w15) * f_x)).sum(-1)
        rho, A, vt = op.density_kg_m3, np.pi * R * R, O * R
        norm = rho * A * vt * vt
        ct = hub_f[:, 2].mean() / norm
        lift = Fa[..., 1]
        c_s = float(np.mean((lift * r * np.sin(psik)[..., None]).sum(axis=(0, 2)))) / (norm * R)
        c_c = float(np.mean((lift * r * np.cos(psik)[..., None]).sum(axis=(0, 2)))) / (norm * R)
        tip = lambda a, k: np.einsum("bnm,bm->bn", a, m.tip[k])       # noqa: E731
        return RotorLoads(
            hub_force_n=hub_f, hub_moment_n_m=hub_m, root_shear_n=shear,
            hinge_moment_fs_n_m=hinge_fs, root_moment_n_m=mom,
            pitch_link_n=-mom["pitch"] / horn, lag_damper_n=-mom["lag"] / arm,
            flap_moment_15_n_m=flap15,
            tip_flap_m=tip(q, "w"), tip_lag_m=tip(q, "v"), tip_twist_rad=tip(q, "phi"),
            tip_flap_rate_m_s=tip(qd, "w"), tip_lag_rate_m_s=tip(qd, "v"),
            tip_twist_rate_rad_s=tip(qd, "phi"),
            thrust_coefficient=float(ct), lift_moment_coefficients=(c_s, c_c),
            torque_n_m=float(-hub_m[:, 2].mean()),
        )
