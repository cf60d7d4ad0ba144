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


@dataclass
class HubMeans:
    """What the trim balances: mean hub loads over a revolution and rotor coefficients."""

    force_n: np.ndarray               # (3,) non-rotating hub frame
    moment_n_m: np.ndarray            # (3,)
    thrust_coefficient: float
    lift_moment_coefficients: tuple   # (C_s, C_c)

    @classmethod
    def of(cls, loads: RotorLoads | HubMeans) -> HubMeans:
        if isinstance(loads, HubMeans):
            return loads
        return cls(loads.hub_force_n.mean(axis=0), loads.hub_moment_n_m.mean(axis=0),
                   loads.thrust_coefficient, loads.lift_moment_coefficients)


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
            rank = np.empty(S, dtype=int)
            rank[np.argsort(r, kind="stable")] = np.arange(S)
            # every station inboard (in the stable radial order) with its weight, itself half
            self.cint[b] = np.where(rank[None, :] < rank[:, None], lw[None, :], 0.0)
            self.cint[b][np.arange(S), np.arange(S)] = 0.5 * lw
        self.x15 = 0.15 * model.radius
        self.outboard15 = (model.r > self.x15).astype(float)
        self.w_at15 = np.stack([b.shape_at(self.x15)["w"][0] for b in model.bases])
        self._cint_t = np.ascontiguousarray(self.cint.transpose(0, 2, 1))
        t = lambda P: P.transpose(0, 2, 1)                      # noqa: E731
        # stacked mode shapes: q -> (v, v'), qdot -> (w', v', v), qddot -> (w, v, phi)
        self._shapes_q = np.ascontiguousarray(np.concatenate([t(model.phi_v), t(model.phi_v1)],
                                                             axis=2))
        self._shapes_qd = np.ascontiguousarray(np.concatenate(
            [t(model.phi_w1), t(model.phi_v1), t(model.phi_v)], axis=2))
        self._shapes_qdd = np.ascontiguousarray(np.concatenate(
            [t(model.phi_w), t(model.phi_v), t(model.phi_p)], axis=2))
        # root and tip values: q -> (w at 15 %, tip w, v, phi), qdot -> (tip w, v, phi)
        tips = [model.tip[k] for k in ("w", "v", "phi")]
        self._points_q = np.ascontiguousarray(np.stack([self.w_at15] + tips, axis=2))
        self._points_qd = np.ascontiguousarray(np.stack(tips, axis=2))
        # station sums of the linear terms, for :meth:`hub_means`
        dm = model.dm
        self._dm_phi_w = np.einsum("bs,bsm->bm", dm, model.phi_w)
        self._dm_phi_v = np.einsum("bs,bsm->bm", dm, model.phi_v)
        self._aw_phi_w = np.einsum("bs,bsm->bm", model.aero_w, model.phi_w)
        self._aw_phi_p = np.einsum("bs,bsm->bm", model.aero_w, model.phi_p)
        self._dm_r = np.sum(dm * model.r, axis=1)                     # (Nb,)
        self._dm_cint = np.einsum("bs,bst->bt", dm, self.cint)       # sum_s dm_s cint[s, t]
        self._dm_xi = (dm * model.x_cg)[:, None, :]

    def hub_means(self, resp: PeriodicResponse, op: OperatingPoint,
                  blade_weights=None) -> HubMeans:
        """The mean hub loads and coefficients of :meth:`__call__` (the same sums, the
        terms linear in the response summed over the stations once for all), without the
        blade and component loads: what each trim iteration needs. ``blade_weights``
        ``(Nb,)``: each blade counted that many times (a blade standing for the blades
        whose responses are its own delayed: their means are its means)."""
        m = self.model
        O, R, e = m.omega, m.radius, m.rotor.blades[0].hinge_offset_m
        q, qd, qdd = resp.q, resp.qd, resp.qdd
        kin = m.kinematics_and_loads(q, qd, op, resp.psi, alpha_lag=resp.alpha_lag, forces=False)
        S = m.r.shape[1]
        w1, v1 = kin["w1"], q @ self._shapes_q[..., S:]
        fqd = qd @ self._shapes_qd[..., :2 * S]
        w1d, v1d = fqd[..., :S], fqd[..., S:]
        fqdd = qdd @ self._shapes_qdd[..., [*range(S), *range(2 * S, 3 * S)]]
        wdd, phidd = fqdd[..., :S], fqdd[..., S:]
        fa_y, fa_z, _ = np.moveaxis(kin["airload"], -1, 0)
        m_ww, m_wp, _ = aerodynamics.apparent_mass_coefficients(
            m.chord[:, None, None], op.density_kg_m3, m.ac_offset())
        fa_z = fa_z - m.aero_w[:, None, :] * (m_ww * wdd + m_wp * phidd)
        tdd = phidd + kin["thdd_c"][..., None]
        cx = kin["cos_theta_geo"] * self._dm_xi                       # dm xi cos(theta)
        sx = kin["sin_theta_geo"] * self._dm_xi
        cor = 1.0 if m.coriolis is not None else 0.0
        dot = lambda a, b: np.einsum("bnm,bm->bn", a, b)              # noqa: E731
        # sum_s dm u_fs and sum_s dm ud_fs (foreshortening and its rate)
        dm_u = -0.5 * np.einsum("bns,bs->bn", w1 * w1 + v1 * v1, self._dm_cint)
        dm_ud = -np.einsum("bns,bs->bn", w1 * w1d + v1 * v1d, self._dm_cint)
        Sz = fa_z.sum(-1) - dot(qdd, self._dm_phi_w) - (cx * tdd).sum(-1)
        Sy = (fa_y.sum(-1) - dot(qdd, self._dm_phi_v) + (sx * tdd).sum(-1)
              + (O * O) * (dot(q, self._dm_phi_v) + cx.sum(-1)) - (cor * 2 * O) * dm_ud)
        Sx = ((O * O) * (self._dm_r[:, None] + dm_u) + (cor * 2 * O) * dot(qd, self._dm_phi_v)
              - (w1 * fa_z + v1 * fa_y).sum(-1))
        mom = m.root.moments(q, qd)
        psik = kin["psi_blade"]
        c, s = np.cos(psik), np.sin(psik)
        wb = np.ones(q.shape[0]) if blade_weights is None else np.asarray(blade_weights, float)
        tot = lambda a: float(np.mean(wb @ a))                         # noqa: E731
        force = np.array([tot(-Sx * c + Sy * s), tot(-Sx * s - Sy * c), tot(Sz)])
        moment = np.array([tot((-e * Sz + mom["flap"]) * s), tot((e * Sz - mom["flap"]) * c),
                           tot(e * Sy - mom["lag"])])
        rho, A, vt = op.density_kg_m3, np.pi * R * R, O * R
        norm = rho * A * vt * vt
        lift_r = (fa_z * m.r[:, None, :]).sum(-1)                     # (Nb, N)
        c_s = tot(lift_r * s) / (norm * R)
        c_c = tot(lift_r * c) / (norm * R)
        return HubMeans(force, moment, float(force[2] / norm), (c_s, c_c))

    def __call__(self, resp: PeriodicResponse, op: OperatingPoint) -> RotorLoads:
        m = self.model
        O, R, e = m.omega, m.radius, m.rotor.blades[0].hinge_offset_m
        q, qd, qdd = resp.q, resp.qd, resp.qdd
        kin = m.kinematics_and_loads(q, qd, op, resp.psi, alpha_lag=resp.alpha_lag, forces=False)
        S = m.r.shape[1]
        fq, fqd, fqdd = q @ self._shapes_q, qd @ self._shapes_qd, qdd @ self._shapes_qdd
        w, v = kin["w"], fq[..., :S]
        w1, v1 = kin["w1"], fq[..., S:]
        w1d, v1d, vd = fqd[..., :S], fqd[..., S:2 * S], fqd[..., 2 * S:]
        wdd, vdd, phidd = fqdd[..., :S], fqdd[..., S:2 * S], fqdd[..., 2 * S:]
        fa_y, fa_z, _ = np.moveaxis(kin["airload"], -1, 0)
        # apparent-mass airloads that the solver carries in its mass matrix
        m_ww, m_wp, m_pp = aerodynamics.apparent_mass_coefficients(
            m.chord[:, None, None], op.density_kg_m3, m.ac_offset())
        aw = m.aero_w[:, None, :]
        fa_z = fa_z - aw * (m_ww * wdd + m_wp * phidd)
        dm, xi = m.dm[:, None, :], m.x_cg[:, None, :]
        cth, sth = kin["cos_theta_geo"], kin["sin_theta_geo"]
        tdd = phidd + kin["thdd_c"][..., None]
        r = m.r[:, None, :]
        cor = 1.0 if m.coriolis is not None else 0.0   # keep loads consistent with the model
        n = q.shape[1]
        # foreshortening and its rate, one product: int_e^x (w'^2 + v'^2) and (w' w'_dot + ...)
        fore = np.concatenate([w1 * w1 + v1 * v1, w1 * w1d + v1 * v1d], axis=1) @ self._cint_t
        u_fs, ud_fs = -0.5 * fore[:, :n], -fore[:, n:]
        dmxi_tdd = (dm * xi) * tdd
        f_z = fa_z - dm * wdd - cth * dmxi_tdd
        f_y = (fa_y - dm * vdd + sth * dmxi_tdd
               + (O * O) * dm * (v + xi * cth) - (cor * 2 * O) * dm * ud_fs)
        f_x = ((O * O) * dm * (r + u_fs) + (cor * 2 * O) * dm * vd
               - w1 * fa_z - v1 * fa_y)
        shear = np.stack([f_x.sum(-1), f_y.sum(-1), f_z.sum(-1)], axis=-1)   # (Nb, N, 3)
        # centrifugal force at the offset centre of mass also acts as distributed flap and
        # lag moments (the generalised forces on w' and v' in the modal equations)
        cf_flap = -O * O * dm * r * xi * sth
        cf_lag = -O * O * dm * r * xi * cth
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
        pq, pqd = q @ self._points_q, qd @ self._points_qd          # (Nb, N, 4), (Nb, N, 3)
        w15 = pq[..., :1]
        flap15 = (out15 * ((r - self.x15) * f_z - (w - w15) * f_x)).sum(-1)
        rho, A, vt = op.density_kg_m3, np.pi * R * R, O * R
        norm = rho * A * vt * vt
        ct = hub_f[:, 2].mean() / norm
        lift = fa_z
        c_s = float(np.mean((lift * r * np.sin(psik)[..., None]).sum(axis=(0, 2)))) / (norm * R)
        c_c = float(np.mean((lift * r * np.cos(psik)[..., None]).sum(axis=(0, 2)))) / (norm * R)
        return RotorLoads(
            hub_force_n=hub_f, hub_moment_n_m=hub_m, root_shear_n=shear,
            hinge_moment_fs_n_m=hinge_fs, root_moment_n_m=mom,
            pitch_link_n=-mom["pitch"] / horn, lag_damper_n=-mom["lag"] / arm,
            flap_moment_15_n_m=flap15,
            tip_flap_m=pq[..., 1].copy(), tip_lag_m=pq[..., 2].copy(),
            tip_twist_rad=pq[..., 3].copy(), tip_flap_rate_m_s=pqd[..., 0].copy(),
            tip_lag_rate_m_s=pqd[..., 1].copy(), tip_twist_rate_rad_s=pqd[..., 2].copy(),
            thrust_coefficient=float(ct), lift_moment_coefficients=(c_s, c_c),
            torque_n_m=float(-hub_m[:, 2].mean()),
        )
