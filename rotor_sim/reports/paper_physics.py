"""The per-blade physics behind the paper comparison's explanations
(:mod:`rotor_sim.paper_comparison`, rendered by :mod:`rotor_sim.paper_comparison_markdown`).

The fixed-frame hub load is the sum over the blades of each blade's contribution
(:func:`blade_hub_contributions`), so a damaged blade moves the n/rev hub loads by no more
than its own n/rev contribution change plus what re-trim changes on the others
(:func:`blade_bound`); the tip's response to a local stiffness loss is the change of the
blade's compliance (:func:`torsion_compliance_change` and its flap and lag kin); a nonlinear
root element's extra moment is :func:`root_element_facts`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import units
from ..api import CHANNEL_KIND, HUB_CHANNELS, RotorSolution
from ..change_classes import CLASS_NAMES, classify, thresholds_si
from ..fault_study import FaultCase, FaultStudy

__all__ = ["BladeBound", "HUB_INDEX", "NONLINEAR_DOF", "RootElementFacts", "blade_bound",
           "blade_hub_contributions", "elastic_steady_tip", "flap_compliance_change",
           "frequency_changes", "hub_1p", "lag_compliance_change", "phasors",
           "root_element_facts", "rotating_sidebands",
           "torsion_compliance_change"]

#: hub channel -> index in :func:`blade_hub_contributions`' last axis
HUB_INDEX = {ch: i for i, ch in enumerate(HUB_CHANNELS)}


def _model(sol: RotorSolution):
    if sol.model is None:
        raise ValueError("this solution carries no rotor model (blade azimuths unknown)")
    return sol.model


def blade_hub_contributions(sol: RotorSolution) -> np.ndarray:
    """Each blade's contribution to the hub loads, ``(Nb, N, 6)`` (N, N m) in the order of
    :data:`~rotor_sim.api.HUB_CHANNELS`, from its rotating-frame root shear and root-element
    moments exactly as :class:`~rotor_sim.loads.ForceSummation` sums them: the blades'
    contributions add up to the solution's hub loads."""
    L = sol.loads
    psik = _model(sol).azimuths(sol.psi)
    c, s = np.cos(psik), np.sin(psik)
    sx, sy, sz = np.moveaxis(L.root_shear_n, -1, 0)
    e = sol.rotor.blades[0].hinge_offset_m
    flap, lag = L.root_moment_n_m["flap"], L.root_moment_n_m["lag"]
    return np.stack([-sx * c + sy * s, -sx * s - sy * c, sz,
                     (flap - e * sz) * s, (e * sz - flap) * c, e * sy - lag], axis=-1)


def phasors(x, harmonic: int):
    """Complex n/rev phasor ``X`` (``x = Re(X e^{inψ})``, :mod:`rotor_sim.harmonics`'
    amplitude convention) along the last axis."""
    x = np.asarray(x, dtype=float)
    X = np.fft.rfft(x, axis=-1)[..., harmonic] / x.shape[-1]
    return X if harmonic == 0 else 2.0 * X


@dataclass(frozen=True)
class BladeBound:
    """The blade-sum bound of one fault's n/rev change of one hub channel (SI).

    ``hub_change``: |A_n|(damaged) − |A_n|(baseline) of the hub channel (what Table 2
    grades); ``hub_phasor_change``: |ΔX_n| of the hub; ``damaged_change``: |ΔX_n| of the
    damaged blade(s)' own contributions, summed; ``others_change``: the same of the other
    blades (re-trim); ``baseline_per_blade``: |X_n| of one blade's contribution in the
    undamaged rotor. |hub_change| ≤ hub_phasor_change ≤ damaged_change + others_change.
    """

    fault: str
    channel: str
    harmonic: int
    hub_change: float
    hub_phasor_change: float
    damaged_change: float
    others_change: float
    baseline_per_blade: float

    @property
    def bound(self) -> float:
        return self.damaged_change + self.others_change


def blade_bound(study: FaultStudy, case: FaultCase, channel: str,
                harmonic: int = 4) -> BladeBound:
    """:class:`BladeBound` of ``case`` for a hub ``channel`` at ``harmonic``."""
    k = HUB_INDEX[channel]
    base = blade_hub_contributions(study.baseline)[..., k]
    dmg = blade_hub_contributions(case.solution)[..., k]
    dx = phasors(dmg, harmonic) - phasors(base, harmonic)            # (Nb,)
    hit = np.zeros(dx.size, bool)
    hit[np.asarray(case.spec.blades) - 1] = True
    hub_b, hub_d = phasors(base.sum(0), harmonic), phasors(dmg.sum(0), harmonic)
    return BladeBound(case.spec.kind, channel, harmonic,
                      float(case.changes[channel].delta_mag[harmonic]),
                      float(abs(hub_d - hub_b)), float(np.abs(dx[hit]).sum()),
                      float(np.abs(dx[~hit]).sum()), float(np.abs(phasors(base[0], harmonic))))


def rotating_sidebands(study: FaultStudy, case: FaultCase, harmonic: int = 4) -> dict:
    """The damaged blade's own rotating-frame loads that make its ``harmonic``/rev in-plane
    hub loads: |ΔX| at ``harmonic ± 1`` of its radial and lead shear, and its flap moment at
    the hinge (``e·S_z − M_flap``), SI. ``{name: (change at n−1, change at n+1)}``."""
    b = case.damaged_blade - 1
    e = study.baseline.rotor.blades[0].hinge_offset_m

    def series(sol):
        L = sol.loads
        return {"radial shear": L.root_shear_n[b, :, 0], "lead shear": L.root_shear_n[b, :, 1],
                "hinge flap moment": e * L.root_shear_n[b, :, 2] - L.root_moment_n_m["flap"][b]}

    sb, sd = series(study.baseline), series(case.solution)
    return {k: tuple(float(abs(phasors(sd[k], n) - phasors(sb[k], n)))
                     for n in (harmonic - 1, harmonic + 1)) for k in sb}


def torsion_compliance_change(blade, n_points: int = 20001,
                              with_pitch_link: bool = False) -> float:
    """Relative change of the blade's torsional compliance ``∫ dx / GJ(x)`` from the hinge
    to the tip (the tip twist per unit tip torque) caused by its stiffness changes:
    ``C(damaged) / C(undamaged) − 1``; ``with_pitch_link`` adds the pitch-link spring's
    compliance ``1 / K_φ`` in series."""
    series = 1.0 / blade.pitch_link_stiffness_n_m_rad if with_pitch_link else 0.0
    return _compliance_change(blade, lambda x: np.ones_like(x), 2, n_points, series)


def flap_compliance_change(blade, n_points: int = 20001) -> float:
    """Relative change of the cantilever flap compliance ``∫ (R − x)² / EI_flap dx`` from
    the hinge (the elastic tip deflection per unit tip force) from the stiffness changes."""
    R = blade.radius_m
    return _compliance_change(blade, lambda x: (R - x) ** 2, 0, n_points)


def lag_compliance_change(blade, n_points: int = 20001) -> float:
    """As :func:`flap_compliance_change` for ``EI_lag``."""
    R = blade.radius_m
    return _compliance_change(blade, lambda x: (R - x) ** 2, 1, n_points)


def _compliance_change(blade, weight, which: int, n_points: int,
                       series: float = 0.0) -> float:
    e, R = blade.hinge_offset_m, blade.radius_m
    edges = [x for ch in blade.stiffness_changes for x in (ch.r_start_m, ch.r_end_m)]
    x = np.unique(np.r_[np.linspace(e, R, n_points), edges])
    mid = 0.5 * (x[1:] + x[:-1])                       # midpoint rule: steps at the edges
    dx = np.diff(x)
    sec = blade.sections.at(mid)
    stiff = (sec["ei_flap_n_m2"], sec["ei_lag_n_m2"], sec["gj_n_m2"])[which]
    factor = blade.stiffness_factors(mid)[which]
    w = weight(mid) * dx / stiff
    return float((np.sum(w / factor) + series) / (np.sum(w) + series) - 1.0)


def frequency_changes(study: FaultStudy, case: FaultCase) -> np.ndarray:
    """Relative change of the damaged blade's rotating modal frequencies, ``(n_modes,)``,
    in the order of ``solution.mode_kinds``."""
    b = case.damaged_blade - 1
    return case.solution.frequencies_per_rev[b] / study.baseline.frequencies_per_rev[b] - 1.0


def hub_1p(study: FaultStudy, case: FaultCase) -> dict:
    """The damaged rotor's 1/rev hub loads ``{channel: (magnitude in paper units, class)}``
    and, for a single damaged blade, the check that the 1/rev hub Fz equals the damaged
    blade's 1/rev shear minus an undamaged blade's (the undamaged blades' 1/rev sum to
    minus one of them): key ``'fz_from_blades'`` (paper units)."""
    out: dict = {}
    for ch in HUB_CHANNELS:
        a = float(case.solution.harmonics(ch, 1)[0][1])
        out[ch] = (a * units.TO_PAPER[CHANNEL_KIND[ch]],
                   CLASS_NAMES[int(classify(a, thresholds_si(CHANNEL_KIND[ch])))])
    if len(case.spec.blades) == 1:
        f = blade_hub_contributions(case.solution)[..., HUB_INDEX["hub_fz"]]
        b = case.damaged_blade - 1
        other = (b + 1) % f.shape[0]
        # contributions are on blade-1 azimuth: undo each blade's azimuth offset
        offset = _model(case.solution).azimuths(np.zeros(1))[:, 0]
        z = phasors(f, 1) * np.exp(-1j * offset)
        out["fz_from_blades"] = float(abs(z[b] - z[other])) * units.TO_PAPER["force"]
    return out


def elastic_steady_tip(sol: RotorSolution, blade: int = 1) -> dict:
    """Steady elastic tip deflection of ``blade`` (1-based), m: the tip flap and lag minus
    the rigid rotation about the hinges, ``{'flap': …, 'lag': …}``."""
    bl = sol.rotor.blades[blade - 1]
    arm = bl.radius_m - bl.hinge_offset_m
    rc = sol.root_coordinates()
    L = sol.loads
    return {"flap": float(np.mean(L.tip_flap_m[blade - 1] - arm * np.sin(rc["flap"][blade - 1]))),
            "lag": float(np.mean(L.tip_lag_m[blade - 1] - arm * np.sin(rc["lag"][blade - 1])))}


#: root degree of freedom of each nonlinear kind
NONLINEAR_DOF = {"freeplay_pitch_control": "pitch", "freeplay_lag_damper": "lag",
                 "friction_lag_hinge": "lag", "friction_flap_hinge": "flap",
                 "friction_pitch_control": "pitch"}


def _linear_root_moment(sol: RotorSolution, dof: str, b: int) -> np.ndarray:
    """The linear root element's moment on blade ``b`` (0-based), ``(N,)`` N m: pitch-link
    spring, lag damper, nothing at the flap hinge."""
    bl, rc = sol.rotor.blades[b], sol.root_coordinates()
    if dof == "pitch":
        return -bl.pitch_link_stiffness_n_m_rad * rc["pitch"][b]
    if dof == "lag":
        return -bl.lag_damper_n_m_s_rad * rc["lag_rate"][b]
    return np.zeros_like(rc["flap"][b])


@dataclass(frozen=True)
class RootElementFacts:
    """What a nonlinear root fault does on its blade (SI; angles rad, rates rad/s).

    ``baseline_moment_1p``: 1/rev amplitude of the moment the undamaged root element (or,
    at the flap hinge, the centrifugal restoring moment I_β Ω² β) carries at that dof;
    ``fault_moment``: the fault's extra moment (damaged minus the linear element's) as
    harmonics 0–2 amplitudes; ``inside_band``: fraction of the revolution the undamaged
    blade's coordinate (pitch) or rate (lag) lies inside the dead band (freeplay only)."""

    fault: str
    dof: str
    magnitude: float
    baseline_moment_1p: float
    fault_moment: tuple
    inside_band: float | None


def root_element_facts(study: FaultStudy, case: FaultCase) -> RootElementFacts:
    """:class:`RootElementFacts` of a freeplay or friction ``case``."""
    kind, mag = case.spec.kind, case.spec.magnitude
    if mag is None:
        raise ValueError(f"{kind}: give a resolved FaultSpec (magnitude filled in)")
    dof = NONLINEAR_DOF[kind]
    b = case.damaged_blade - 1
    base, dmg = study.baseline, case.solution
    rc = base.root_coordinates()
    bl = base.rotor.blades[b]
    if dof == "flap":
        ref = bl.flap_inertia_kg_m2() * _model(base).omega ** 2 * np.sin(rc["flap"][b])
    else:
        ref = _linear_root_moment(base, dof, b)
    extra = dmg.loads.root_moment_n_m[dof][b] - _linear_root_moment(dmg, dof, b)
    amps = tuple(float(abs(phasors(extra, n))) for n in range(3))
    inside = None
    if kind == "freeplay_pitch_control":
        inside = float(np.mean(np.abs(rc["pitch"][b]) < np.deg2rad(mag)))
    elif kind == "freeplay_lag_damper":
        band = mag * base.lag_rate_1p_rad_s
        inside = float(np.mean(np.abs(rc["lag_rate"][b]) < band))
    return RootElementFacts(kind, dof, float(mag),
                            float(abs(phasors(ref, 1))), amps, inside)
