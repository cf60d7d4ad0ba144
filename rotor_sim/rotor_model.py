"""The assembled rotor: modal models of every blade stacked for vectorised evaluation.

Blades may differ (faults), so each has its own mesh; their station arrays are padded to
a common length with empty stations (no mass, no aerodynamic weight) so every quantity is
an array over ``(blade, station[, mode])``.

:meth:`RotorModel.kinematics_and_loads` is the single place where the blade motion is
turned into section velocities, airloads and inertial forcing; the harmonic-balance
solver, the time-marching solver and the force-summation loads all call it.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from . import aerodynamics
from .baseline import RotorDefinition
from .inflow import INFLOW_MODELS
from .root_elements import RootElements
from .structure import BladeStructure, ModalBasis, same_structure

#: section coefficient models: the paper's linear law (:class:`~rotor_sim.blade.Airfoil`) or
#: the blade's C81 airfoil tables with the swept tip (:mod:`rotor_sim.table_aerodynamics`)
AIRFOIL_MODELS = ("linear", "c81")

#: operating points whose state-independent terms a model keeps (the trim Jacobian's eight
#: perturbed points and the current one)
OP_CACHE_SIZE = 10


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
    airfoil: str = "linear"           # one of AIRFOIL_MODELS
    coriolis: bool = True             # flap-lag Coriolis coupling
    #: time marching carries the Pitt-Peters inflow as three ODE states
    #: (:func:`~rotor_sim.transient_march.march_transient`); needs ``inflow='pitt_peters'``, whose
    #: static form (the dynamic model's static limit) the trim and harmonic balance use
    dynamic_inflow: bool = False

    def validate(self):
        if self.inflow not in INFLOW_MODELS:
            raise ValueError(f"inflow must be one of {INFLOW_MODELS}, not {self.inflow!r}")
        if self.dynamic_inflow and self.inflow != "pitt_peters":
            raise ValueError("dynamic_inflow needs inflow='pitt_peters' (its static limit), "
                             f"not {self.inflow!r}")
        if self.aero not in ("quasi_steady", "leishman_beddoes"):
            raise ValueError("aero must be 'quasi_steady' or 'leishman_beddoes', "
                             f"not {self.aero!r}")
        if self.airfoil not in AIRFOIL_MODELS:
            raise ValueError(f"airfoil must be one of {AIRFOIL_MODELS}, not {self.airfoil!r}")
        if self.n_time % 4 or self.n_time < 16:
            raise ValueError("n_time must be a multiple of 4 and at least 16")


@dataclass
class OperatingPoint:
    """Everything a periodic solve needs besides the blades (SI, angles in rad)."""

    mu_x: float                # in-plane advance ratio (hub plane)
    mu_z: float                # free-stream inflow ratio through the disc (down positive)
    inflow: np.ndarray         # [lambda_0, lambda_c, lambda_s] induced; (3,) or (3, N)
    theta0: float
    theta1c: float
    theta1s: float
    density_kg_m3: float
    #: time derivatives of (theta0, theta1c, theta1s) (rad/s, rad/s^2): controls that change
    #: in time (:func:`~rotor_sim.transient_march.march_transient`); zero in a periodic solve
    control_rates: tuple = (0.0, 0.0, 0.0)
    control_accelerations: tuple = (0.0, 0.0, 0.0)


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
                 density_kg_m3: float = 1.225, reuse: RotorModel | None = None):
        """``reuse``: a model (same rotor speed and options) whose blade structures, modes
        and Coriolis tensors are taken over for every blade of the same structural
        definition (:func:`~rotor_sim.structure.same_structure`), e.g. the undamaged blades
        of a faulted rotor."""
        options.validate()
        self.rotor, self.options = rotor, options
        self.omega = rotor.rotor_speed_rad_s
        self.radius = rotor.radius_m
        self.nb = rotor.number_of_blades
        #: blades of the whole rotor and each modelled blade's place among them (a
        #: :meth:`blade_subset` keeps its blades' azimuths)
        self.blades_total = self.nb
        self.azimuth_index = np.arange(self.nb)
        self.density = density_kg_m3
        # blades with the same structural definition share one FE model and modal basis:
        # the other blades of this rotor first, then those of ``reuse``
        donors = [] if reuse is None or reuse.options != options or reuse.omega != self.omega \
            else list(zip(reuse.rotor.blades, reuse.structures, reuse.bases))
        self._coriolis_known = {} if reuse is None or reuse.coriolis is None else \
            {id(basis): reuse.coriolis[b] for b, basis in enumerate(reuse.bases)}
        self.structures: list[BladeStructure] = []
        self.bases: list[ModalBasis] = []
        for blade in rotor.blades:
            own = list(zip(rotor.blades, self.structures, self.bases))
            match = next(((st, ba) for bl, st, ba in own + donors if same_structure(bl, blade)),
                         None)
            if match is None:
                st = BladeStructure(blade, self.omega, options.n_elements)
                match = (st, st.modal_basis(options.n_flap, options.n_lag, options.n_torsion))
            self.structures.append(match[0])
            self.bases.append(match[1])
        self._stack()
        del self._coriolis_known              # keyed by id(): valid while building only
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
        self._stack_polars()
        self._stack_trim_tabs(blades, st)
        self.phi_w = _pad([b.w for b in bases])                             # (Nb, S, nm)
        self.phi_w1 = _pad([b.w1 for b in bases])
        self.phi_v = _pad([b.v for b in bases])
        self.phi_v1 = _pad([b.v1 for b in bases])
        self.phi_p = _pad([b.phi for b in bases])
        self.freq = np.stack([b.frequencies_rad_s for b in bases])          # (Nb, nm)
        self.K = np.stack([np.diag(f ** 2) for f in self.freq])
        self.C = np.stack([b.damping for b in bases])
        # apparent mass (constant added-mass matrix) over the aerodynamic span
        m_ww, m_wp, m_pp = aerodynamics.apparent_mass_coefficients(
            self.chord[:, None], rho, self.ac_offset(azimuth_axis=False))
        aw = self.aero_w
        quad = lambda c, A, B: (A * c[..., None]).transpose(0, 2, 1) @ B  # noqa: E731
        self.M_nc = (quad(aw * m_ww, self.phi_w, self.phi_w)
                     + quad(aw * m_wp, self.phi_w, self.phi_p)
                     + quad(aw * m_wp, self.phi_p, self.phi_w)
                     + quad(aw * m_pp, self.phi_p, self.phi_p))
        self.M = np.eye(self.n_modes)[None] + self.M_nc
        self.tip = {k: np.stack([getattr(b, "tip_" + k) for b in bases]) for k in ("w", "v", "phi")}
        self.root_slope_flap = np.stack([b.root_flap_slope for b in bases])
        self.root_slope_lag = np.stack([b.root_lag_slope for b in bases])
        self.root_twist = np.stack([b.root_twist for b in bases])
        self.coriolis = self._coriolis_tensor() if self.options.coriolis else None
        self._stack_operators()
        self._op_cache: dict = {}

    def _stack_polars(self):
        """The airfoil tables of every station (``polars``, ``None`` with the linear law)
        and the stations' aerodynamic-centre offsets (``ac_stations``: the airfoil's one
        value with the linear law, else ``(Nb, S)`` from the swept tip)."""
        self.polars = None
        self.ac_stations = self.airfoil.ac_offset_chords
        if self.options.airfoil == "c81":
            from .table_aerodynamics import SectionPolars, load_section_map
            self.polars = SectionPolars(load_section_map(), self.r / self.radius,
                                        self.radius, self.chord)
            self.ac_stations = self.polars.ac_offset_chords

    def ac_offset(self, azimuth_axis=True):
        """Aerodynamic centre forward of the elastic axis (chords): a float, or per station
        ``(Nb, 1, S)`` (``azimuth_axis``) or ``(Nb, S)``."""
        ac = self.ac_stations
        if np.ndim(ac) == 0 or not azimuth_axis:
            return ac
        return ac[:, None, :]

    def section_load_parts(self, u_t, u_p, theta, theta_dot, rho, jacobian=False,
                           alpha_lag=None):
        """Section airloads ``((f_y, f_z, m), dF)`` of the model's section law (linear
        :func:`~rotor_sim.aerodynamics.section_load_parts` or the tables'
        :func:`~rotor_sim.table_aerodynamics.table_load_parts`) with the trim tabs."""
        chord = self.chord[:, None, None]
        if self.polars is None:
            return aerodynamics.section_load_parts(
                u_t, u_p, theta, theta_dot, self.airfoil, chord, rho,
                self.rotor.speed_of_sound_m_s, alpha_lag=alpha_lag, jacobian=jacobian,
                cm_extra=self.tab_cm, alpha_extra=self.tab_alpha)
        from .table_aerodynamics import table_load_parts
        return table_load_parts(u_t, u_p, theta, theta_dot, self.polars, chord, rho,
                                self.rotor.speed_of_sound_m_s, alpha_lag=alpha_lag,
                                jacobian=jacobian, cm_extra=self.tab_cm,
                                alpha_extra=self.tab_alpha)

    def _stack_trim_tabs(self, blades, stations):
        """Per-station section increments of the blades' trim tabs, ``(Nb, 1, S)`` each
        (broadcast over azimuth): ``tab_cm`` (quarter-chord moment coefficient) and
        ``tab_alpha`` (lift-angle increment, rad: ``dCl / a``); both ``None`` when no blade
        carries a bent tab (the airloads are then computed exactly as without tabs).

        Each station stands for its quadrature cell: the Gauss weights of a station sorted
        by radius tile the span from the hinge, so the cell of a station is
        ``[e + W_before, e + W_before + weight]`` and the tab's share of it is the overlap
        over the weight -- the tab's span integral is exact wherever its ends fall (the tab
        ends are not mesh nodes: a tab must not remesh the blade)."""
        self.tab_cm = self.tab_alpha = None
        if not any(t.deflection_rad != 0.0 for b in blades for t in b.trim_tabs):
            return
        a = self.airfoil.lift_slope_per_rad
        cms, alphas = [], []
        for blade, s in zip(blades, stations):
            lw = s.length_weight_m
            order = np.argsort(s.radius_m, kind="stable")
            lo = np.empty_like(lw)
            lo[order] = blade.hinge_offset_m + np.cumsum(lw[order]) - lw[order]
            hi = lo + lw
            cm, al = np.zeros_like(lw), np.zeros_like(lw)
            for tab in blade.trim_tabs:
                if tab.deflection_rad == 0.0:
                    continue
                share = np.clip(np.minimum(hi, tab.r_end_m) - np.maximum(lo, tab.r_start_m),
                                0.0, None) / np.where(lw > 0, lw, 1.0)
                dcl, dcm = aerodynamics.flap_effectiveness(tab.chord_fraction)
                down = -tab.deflection_rad           # flap theory: trailing edge down > 0
                cm += share * (dcm * down)
                al += share * (dcl * down / a)
            cms.append(cm)
            alphas.append(al)
        self.tab_cm = _pad(cms)[:, None, :]
        self.tab_alpha = _pad(alphas)[:, None, :]

    def _stack_operators(self):
        """State-independent products of the mode shapes for the vectorised evaluation.

        Projections and generalised forces are a handful of batched matrix products over
        stacked mode shapes (BLAS) instead of one ``einsum`` per field; the Jacobian's
        station sums ``sum_s c_s phi_a(s) phi_b(s)^T`` are one product with the stacked
        outer products ``phi_a phi_b^T`` of every (force, displacement) pair.
        """
        nm = self.n_modes
        # propeller moment -Omega^2 I_prop (sin(2 theta) / 2 - cos(2 theta_ref) phi)
        self._prop_coef = -self.omega ** 2 * self.di_prop[:, None, :]
        self._cos_two_ref = np.cos(2 * self.theta_ref[:, None, :])
        t = lambda P: P.transpose(0, 2, 1)                              # noqa: E731
        # displacement fields of q: (w, w', phi); of qdot: (w, v, phi) -> (Nb, nm, 3 S)
        self._shapes_q = np.ascontiguousarray(np.concatenate(
            [t(self.phi_w), t(self.phi_w1), t(self.phi_p)], axis=2))
        self._shapes_qd = np.ascontiguousarray(np.concatenate(
            [t(self.phi_w), t(self.phi_v), t(self.phi_p)], axis=2))
        # generalised force of per-station (lead force, up force, moment): (Nb, 3 S, nm)
        self._proj_aero = np.ascontiguousarray(
            np.concatenate([self.phi_v, self.phi_w, self.phi_p], axis=1))
        # ... and of the state-independent inertial forcing (f_w, f_v, f_w1, f_v1, m_p)
        self._proj_inertial = np.ascontiguousarray(np.concatenate(
            [self.phi_w, self.phi_v, self.phi_w1, self.phi_v1, self.phi_p], axis=1))
        outer = lambda A, B: (A[..., :, None] * B[..., None, :]).reshape(  # noqa: E731
            A.shape[0], A.shape[1], nm * nm)
        force = (self.phi_v, self.phi_w, self.phi_p)        # row of dF: f_y, f_z, m
        # dQ/dq: (force o) x (w' [times u_r], phi) for o = f_y, f_z, m; the propeller-moment
        # term rides on (m, phi) (its coefficient is added there)
        self._outer_q = np.ascontiguousarray(np.concatenate(
            [outer(F, D) for D in (self.phi_w1, self.phi_p) for F in force], axis=1))
        # dQ/dqdot: (force o) x (v [u_t], w [u_p], phi [theta_dot])
        self._outer_qd = np.ascontiguousarray(np.concatenate(
            [outer(F, D) for D in (self.phi_v, self.phi_w, self.phi_p) for F in force], axis=1))
        if self.coriolis is not None:
            G = self.coriolis                                          # (Nb, i, j, k)
            self._cor_force = np.ascontiguousarray(G.transpose(0, 2, 3, 1).reshape(
                self.nb, nm * nm, nm))                                  # [(j, k), i]
            self._cor_dq = np.ascontiguousarray(G.transpose(0, 3, 1, 2).reshape(
                self.nb, nm, nm * nm))                                  # [k, (i, j)]
            self._cor_dqd = np.ascontiguousarray(G.transpose(0, 2, 1, 3).reshape(
                self.nb, nm, nm * nm))                                  # [j, (i, k)]

    def _coriolis_tensor(self):
        """G[b,i,j,k]: Coriolis generalised force Q_i = sum_jk G_ijk q_j qdot_k.

        Lag force from foreshortening velocity ``f_v = 2 m Omega int_e^x (w' w'_dot + v' v'_dot)``
        and the tension from the radial Coriolis force ``2 m Omega v_dot`` acting on the
        bending slopes.
        """
        O = self.omega
        out = []
        for b in range(self.nb):
            if id(self.bases[b]) in self._coriolis_known:   # a shared modal basis
                out.append(self._coriolis_known[id(self.bases[b])])
                continue
            s = self.bases[b].stations
            n = s.radius_m.size
            w1, v1, v = self.phi_w1[b, :n], self.phi_v1[b, :n], self.phi_v[b, :n]
            lw = s.length_weight_m
            prod = w1[:, :, None] * w1[:, None, :] + v1[:, :, None] * v1[:, None, :]   # (S, j, k)
            order = np.argsort(s.radius_m)
            cum = np.zeros_like(prod)
            inboard = _cumulative_inboard(prod[order].reshape(n, -1), lw[order])
            cum[order] = inboard.reshape(prod[order].shape)
            nm = v.shape[1]
            A = ((v * s.mass_kg[:, None]).T @ cum.reshape(n, nm * nm)).reshape(nm, nm, nm)
            # H_k(x) = int_x^R m phi_v,k ; tension from radial Coriolis 2 Omega H_k qdot_k
            mv = s.mass_kg[:, None] * v
            tot = mv.sum(axis=0)
            cin = np.zeros_like(mv)
            cin[order] = np.cumsum(mv[order], axis=0) - 0.5 * mv[order]
            H = tot[None, :] - cin
            B = -(prod.reshape(n, nm * nm).T @ (H * lw[:, None])).reshape(nm, nm, nm)
            out.append(2.0 * O * (A + B))
            self._coriolis_known[id(self.bases[b])] = out[-1]
        return np.stack(out)

    # ---------------------------------------------------------------------------------
    def _per_blade_arrays(self):
        return {k: v for k, v in vars(self).items()
                if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == self.nb
                and k != "azimuth_index"}

    def blade_classes(self) -> list:
        """Blades with the same equations of motion, as lists of 0-based indices in blade
        order (the classes ordered by their first blade): same structure, modes,
        aerodynamics, pitch setting and root elements. At fixed inflow the blades do not
        interact, so a blade's periodic response is that of the first of its class delayed
        by their azimuth difference; the harmonic-balance grid holds the delay exactly when
        ``n_time`` is a multiple of the number of blades (else every blade is its own
        class)."""
        if self.options.n_time % self.blades_total:
            return [[b] for b in range(self.nb)]
        arrays = list(self._per_blade_arrays().values()) + list(self.tip.values())
        root = [tuple(nl for i, nl in self.root.items if i == b) for b in range(self.nb)]
        classes: list = []
        for b in range(self.nb):
            for c in classes:
                a = c[0]
                if root[a] == root[b] and all(np.array_equal(x[a], x[b]) for x in arrays):
                    c.append(b)
                    break
            else:
                classes.append([b])
        return classes

    @property
    def identical_blades(self) -> bool:
        """Whether all blades form one class of :meth:`blade_classes`."""
        return self.nb > 1 and len(self.blade_classes()) == 1

    def blade_subset(self, blades) -> RotorModel:
        """A model of the blades ``blades`` (0-based indices) only, each at its own azimuth,
        e.g. one blade of each of the :meth:`blade_classes`. Rotor-level values (the
        solidity, the azimuth spacing) stay the whole rotor's."""
        idx = np.asarray(blades, dtype=int)
        sub = copy.copy(self)
        for k, v in self._per_blade_arrays().items():
            setattr(sub, k, np.ascontiguousarray(v[idx]))
        sub.azimuth_index = self.azimuth_index[idx]
        sub.tip = {k: np.ascontiguousarray(v[idx]) for k, v in self.tip.items()}
        sub.structures = [self.structures[i] for i in idx]
        sub.bases = [self.bases[i] for i in idx]
        sub.rotor = self.rotor.with_blades([self.rotor.blades[i] for i in idx])
        sub.nb = int(idx.size)
        if self.polars is not None:
            sub.polars = self.polars.subset(idx)
        sub._op_cache = {}
        sub.__dict__.pop("_hb_linear_jacobian", None)
        sub.root = RootElements(sub.rotor.blades, sub)
        return sub

    def azimuths(self, psi):
        """Azimuth of every blade, ``(Nb, N)``, for blade-1 azimuths ``psi (N,)``."""
        return psi[None, :] + 2 * np.pi * self.azimuth_index[:, None] / self.blades_total

    def _op_terms(self, op: OperatingPoint, psi):
        """Everything of the evaluation that depends on the operating point and the azimuths
        only (commanded pitch, inflow, free-stream velocities, the inertial forcing and its
        generalised force), cached for the last :data:`OP_CACHE_SIZE` ``(op, psi)``: a
        periodic solve evaluates the same point many times, a trim Jacobian the eight
        perturbed points twice. Keyed on every value they depend on; the arrays are
        read-only (shared between calls). An inflow ``op.inflow`` of shape ``(3, N)`` holds
        one inflow state per sample (time marching with dynamic inflow)."""
        psi = np.asarray(psi, dtype=float)
        rates = tuple(float(v) for v in op.control_rates)
        accels = tuple(float(v) for v in op.control_accelerations)
        key = (float(op.mu_x), float(op.mu_z), np.asarray(op.inflow, float).tobytes(),
               float(op.theta0), float(op.theta1c), float(op.theta1s),
               float(op.density_kg_m3), psi.tobytes(), rates, accels)
        cache = self._op_cache
        if key in cache:
            cache[key] = cache.pop(key)                # most recently used last
            return cache[key]
        O, R = self.omega, self.radius
        psik = self.azimuths(psi)                                   # (Nb, N)
        sk, ck = np.sin(psik), np.cos(psik)
        th_c = op.theta0 + op.theta1c * ck + op.theta1s * sk + self.pitch_offset[:, None]
        thd_c = O * (-op.theta1c * sk + op.theta1s * ck)
        thdd_c = -O * O * (op.theta1c * ck + op.theta1s * sk)
        if any(rates) or any(accels):
            # theta = theta0(t) + theta1c(t) cos(psi) + theta1s(t) sin(psi), psi = Omega t
            (r0, rc, rs), (a0, ac, as_) = rates, accels
            thd_c = thd_c + r0 + rc * ck + rs * sk
            thdd_c = thdd_c + a0 + ac * ck + as_ * sk + 2 * O * (-rc * sk + rs * ck)
        r = self.r[:, None, :]
        rr = r / R
        inflow = np.asarray(op.inflow, dtype=float)
        # one state for all samples (3,), or one per sample (3, N) -> (N, 1) each
        lam0, lamc, lams = inflow if inflow.ndim == 1 else inflow[..., None]
        lam = op.mu_z + lam0 + rr * (lamc * ck[..., None] + lams * sk[..., None])
        u_r = (op.mu_x * O * R) * ck[..., None]
        u_t0 = O * r + (op.mu_x * O * R) * sk[..., None]
        u_p0 = lam * O * R
        theta_geo = th_c[..., None] + self.twist[:, None, :]
        chord = self.chord[:, None, None]
        m_ww, m_wp, m_pp = aerodynamics.apparent_mass_coefficients(
            chord, op.density_kg_m3, self.ac_offset())
        aw = self.aero_w[:, None, :]
        tdd = thdd_c[..., None]
        # commanded pitch acceleration: apparent mass of the section (f_z, m)
        am_z, am_m = (m_wp * tdd) * aw, (m_pp * tdd) * aw
        # inertial forcing not contained in the modal stiffness (SI, per station)
        O2 = O * O
        dm = self.dm[:, None, :]
        xi = self.x_cg[:, None, :]
        cg, sg = np.cos(theta_geo), np.sin(theta_geo)
        f_w = -dm * xi * cg * tdd - am_z
        f_v = dm * xi * sg * tdd + O2 * dm * xi * cg
        f_w1 = -O2 * dm * r * xi * sg
        f_v1 = -O2 * dm * r * xi * cg
        m_p = -self.di_polar[:, None, :] * tdd - am_m
        forcing = np.concatenate([f_w, f_v, f_w1, f_v1, m_p], axis=-1)
        terms = dict(rho_w=op.density_kg_m3 * aw, psi_blade=psik, thd_c=thd_c, thdd_c=thdd_c,
                     lam=lam, u_r=u_r, u_t0=u_t0, u_p0=u_p0, theta_geo=theta_geo, cos_theta_geo=cg,
                     sin_theta_geo=sg,
                     theta_dot0=thd_c[..., None], am_z=am_z, am_m=am_m,
                     Q0=forcing @ self._proj_inertial)
        for v in terms.values():
            v.flags.writeable = False
        cache[key] = terms
        while len(cache) > OP_CACHE_SIZE:
            cache.pop(next(iter(cache)))              # least recently used
        return terms

    def kinematics_and_loads(self, q, qd, op: OperatingPoint, psi, qdd=None,
                             jacobian=False, alpha_lag=None, forces=True):
        """Section kinematics, airloads and modal forcing.

        ``q``, ``qd`` (and ``qdd``): modal coordinates and rates ``(Nb, N, nm)`` at
        blade-1 azimuths ``psi (N,)``. Returns a dict with section quantities ``(Nb, N, S)``
        and the generalised force ``Q (Nb, N, nm)`` (aero + inertial forcing + Coriolis
        + root elements); with ``jacobian=True`` also ``dQ_dq`` and ``dQ_dqd``
        ``(Nb, N, nm, nm)``; with ``forces=False`` the section quantities only (no ``Q``).
        """
        if not forces:
            if jacobian:
                raise ValueError("jacobian=True needs forces=True")
            return self._section_quantities(q, qd, op, psi, alpha_lag)
        return self._evaluate(q, qd, op, psi, jacobian, alpha_lag, full=True)

    def _section_inputs(self, q, qd, op, psi):
        """The operating-point terms and the section kinematics of the state: the
        displacement fields by one batched product per state vector, ``(Nb, N, S)`` each."""
        S = self.r.shape[1]
        c = self._op_terms(op, psi)
        fq = q @ self._shapes_q
        fqd = qd @ self._shapes_qd
        w1, phi = fq[..., S:2 * S], fq[..., 2 * S:]
        wd, vd, phid = fqd[..., :S], fqd[..., S:2 * S], fqd[..., 2 * S:]
        u_r = c["u_r"]
        kin = dict(w=fq[..., :S], w1=w1, phi=phi, u_r=u_r, u_t=c["u_t0"] + vd,
                   u_p=c["u_p0"] + u_r * w1 + wd, theta=c["theta_geo"] + phi,
                   theta_dot=c["theta_dot0"] + phid)
        return c, kin

    @staticmethod
    def _section_output(c, kin, airload):
        """The section quantities of :meth:`kinematics_and_loads` (``airload (Nb, N, S, 3)``)."""
        return dict(psi_blade=c["psi_blade"], theta_geo=c["theta_geo"],
                    cos_theta_geo=c["cos_theta_geo"], sin_theta_geo=c["sin_theta_geo"],
                    thdd_c=c["thdd_c"], airload=airload, lam=c["lam"], **kin)

    def _section_quantities(self, q, qd, op, psi, alpha_lag):
        """The section part of :meth:`_evaluate` (kinematics and airloads, no projection)."""
        c, kin = self._section_inputs(q, qd, op, psi)
        F, _ = self.section_load_parts(kin["u_t"], kin["u_p"], kin["theta"],
                                       kin["theta_dot"], c["rho_w"], alpha_lag=alpha_lag)
        rows = np.stack([F[0], F[1] - c["am_z"], F[2] - c["am_m"]], axis=2)
        return self._section_output(c, kin, rows.transpose(0, 1, 3, 2))

    def generalised_forces(self, q, qd, op: OperatingPoint, psi, jacobian=False,
                           alpha_lag=None):
        """The generalised force only (what the solvers need): ``Q (Nb, N, nm)``, or with
        ``jacobian=True`` the tuple ``(Q, dQ_dq, dQ_dqd)``. Same values as
        :meth:`kinematics_and_loads`, without assembling the section quantities."""
        out = self._evaluate(q, qd, op, psi, jacobian, alpha_lag, full=False)
        return (out["Q"], out["dQ_dq"], out["dQ_dqd"]) if jacobian else out["Q"]

    def _evaluate(self, q, qd, op, psi, jacobian, alpha_lag, full):
        nb, n, nm = q.shape
        S = self.r.shape[1]
        c, kin = self._section_inputs(q, qd, op, psi)
        u_r, phi, theta = kin["u_r"], kin["phi"], kin["theta"]
        # the section loads are linear in the density: with the density times the
        # aerodynamic weight of each station they come out already weighted (and their
        # derivatives too)
        F, dF = self.section_load_parts(kin["u_t"], kin["u_p"], theta, kin["theta_dot"],
                                        c["rho_w"], jacobian=jacobian, alpha_lag=alpha_lag)
        # station loads (lead force, up force, moment), with the state-dependent part of the
        # propeller moment on the moment row
        loads = np.empty((nb, n, 3, S))
        loads[:, :, 0] = F[0]
        loads[:, :, 1] = F[1]
        m_prop = self._prop_coef * (0.5 * np.sin(2 * theta) - self._cos_two_ref * phi)
        np.add(F[2], m_prop, out=loads[:, :, 2])
        Fa_m = F[2] if full else None
        Q = loads.reshape(nb, n, 3 * S) @ self._proj_aero + c["Q0"]
        if self.coriolis is not None:
            qq = (q[..., :, None] * qd[..., None, :]).reshape(nb, n, nm * nm)
            Q = Q + qq @ self._cor_force
        out = {}
        if full:
            # (Nb, N, S, 3) view of contiguous rows (lead force, up force, moment)
            rows = np.stack([loads[:, :, 0], loads[:, :, 1] - c["am_z"], Fa_m - c["am_m"]],
                            axis=2)
            out = self._section_output(c, kin, rows.transpose(0, 1, 3, 2))
        linear_root = self.root.is_linear
        if not jacobian:
            out["Q"] = Q if linear_root else Q + self.root.forces(q, qd)
            return out
        # chain rule: inputs (u_t, u_p, theta, theta_dot) against q and qdot, summed over the
        # stations as one product with the stacked shape outer products
        dprop = self._prop_coef * (np.cos(2 * theta) - self._cos_two_ref)
        cq = np.empty((nb, n, 6, S))
        cqd = np.empty((nb, n, 9, S))
        for o in range(3):
            row = dF[o]
            np.multiply(row[1], u_r, out=cq[:, :, o])               # u_p = ... + u_r w'
            cq[:, :, 3 + o] = row[2]                                # theta = ... + phi
            cqd[:, :, o] = row[0]                                   # u_t = ... + v_dot
            cqd[:, :, 3 + o] = row[1]                               # u_p = ... + w_dot
            cqd[:, :, 6 + o] = row[3]                               # theta_dot = ... + phi_dot
        cq[:, :, 5] += dprop                                        # (m, phi): dm/dtheta = 0
        dQ_dq = cq.reshape(nb, n, 6 * S) @ self._outer_q            # (Nb, N, nm * nm)
        dQ_dqd = cqd.reshape(nb, n, 9 * S) @ self._outer_qd
        if self.coriolis is not None:
            dQ_dq += qd @ self._cor_dq
            dQ_dqd += q @ self._cor_dqd
        dQ_dq = dQ_dq.reshape(nb, n, nm, nm)
        dQ_dqd = dQ_dqd.reshape(nb, n, nm, nm)
        if not linear_root:
            Qr, dQr_dq, dQr_dqd = self.root.forces(q, qd, jacobian=True)
            Q = Q + Qr
            dQ_dq = dQ_dq + dQr_dq
            dQ_dqd = dQ_dqd + dQr_dqd
        out["Q"], out["dQ_dq"], out["dQ_dqd"] = Q, dQ_dq, dQ_dqd
        return out
