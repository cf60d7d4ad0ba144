"""The twelve faults in the trimmed rotor: verification against physics, not against tables.

* zero magnitude reproduces the baseline (every kind, through the re-trim);
* a single-blade fault puts non-4/rev content into the hub loads;
* track split in hover vs a rigid-blade coning estimate with momentum inflow (15 %);
* the size of the change grows monotonically with the magnitude (every kind);
* friction results converge as the sign-function regularisation shrinks;
* harmonic balance agrees with time marching on the fault-induced *change*.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rotor_sim import units
from rotor_sim.api import HUB_CHANNELS, solve_with_faults
from rotor_sim.baseline import baseline_rotor
from rotor_sim.change_classes import thresholds_si
from rotor_sim.fault_study import NONLINEAR_KINDS, TIP_CHANNELS, change_norm, changes_for
from rotor_sim.faults import FAULT_KINDS, FaultSpec, apply_faults
from rotor_sim.harmonics import harmonics
from rotor_sim.inflow import target_inflow
from rotor_sim.loads import ForceSummation
from rotor_sim.response import HarmonicBalance
from rotor_sim.rotor_model import RotorModel
from rotor_sim.time_march import time_march_periodic
from rotor_sim.trim import FlightCondition

#: every test re-trims faulted rotors (0.3-5 s each): the full tier (`make test`) only
pytestmark = pytest.mark.slow

ALL = list(FAULT_KINDS)
SINGLE_BLADE = [k for k in ALL if k != "track_split"]


@pytest.fixture(scope="module")
def study(fault_study):
    return fault_study


def test_study_solves_every_kind_and_converges(study):
    assert [c.spec.kind for c in study.cases] == ALL
    assert all(c.solution.converged for c in study.cases)
    # each re-trim balances the aircraft again: residual forces tiny against the weight
    for c in study.cases:
        assert np.max(np.abs(c.solution.trim.balance_n[:3])) < 1.0, c.label    # N


@pytest.mark.parametrize("kind", ALL)
def test_zero_magnitude_reproduces_the_baseline(kind, baseline_solution):
    sol = solve_with_faults([FaultSpec(kind, magnitude=0.0)], baseline=baseline_solution)
    ch = changes_for(baseline_solution, sol, 1)
    for name, c in ch.items():
        # to solver tolerance: 1e-4 of the Table 2 negligible threshold
        assert np.max(np.abs(c.delta_complex_mag)) < 1e-4 * thresholds_si(c.kind)[0], name


@pytest.mark.parametrize("kind", SINGLE_BLADE)
def test_single_blade_fault_puts_non_4_per_rev_content_into_the_hub(kind, study, baseline_solution):
    """An identical rotor passes only 4n/rev to the hub; a dissimilar blade breaks that."""
    case = next(c for c in study.cases if c.spec.kind == kind)
    off = [1, 2, 3, 5, 6, 7]
    for sol, expect in ((baseline_solution, False), (case.solution, True)):
        ratio = max(sol.harmonics(ch)[0][off].max() / sol.harmonics(ch)[0][4]
                    for ch in ("hub_fz", "hub_mx", "hub_my"))
        if expect:
            assert ratio > 1e-4, f"{kind}: no non-4/rev hub content ({ratio:.2e})"
        else:
            assert ratio < 1e-9


# ---- track split in hover ---------------------------------------------------------------

def rigid_flap_estimate(blade, omega, rho, sound_m_s, lift_slope):
    """Rigid articulated blade in hover: coning per unit pitch and per unit inflow ratio,
    and thrust per unit pitch / inflow (strip theory with Prandtl-Glauert, no spring).

    Moment balance about the flap hinge: Ω² (I_β + e S_β) β = ∫ (r − e) dL.
    """
    e, R, c = blade.hinge_offset_m, blade.radius_m, blade.chord_m
    r = np.linspace(e, R, 4001)
    m = blade.sections.at(r)["mass_kg_m"]
    i_beta = np.trapezoid(m * (r - e) ** 2, r) + sum(p.mass_kg * (p.radius_m - e) ** 2
                                                      for p in blade.point_masses)
    s_beta = np.trapezoid(m * (r - e), r) + sum(p.mass_kg * (p.radius_m - e)
                                                 for p in blade.point_masses)
    k_cf = omega ** 2 * (i_beta + e * s_beta)
    ra = np.linspace(blade.root_cutout_m, R, 4001)
    a = lift_slope / np.sqrt(1 - (omega * ra / sound_m_s) ** 2)
    q = 0.5 * rho * a * c * omega ** 2                      # dL/dr = q (r² θ − R r λ)
    beta_theta = np.trapezoid(q * ra ** 2 * (ra - e), ra) / k_cf
    beta_lambda = -np.trapezoid(q * R * ra * (ra - e), ra) / k_cf
    t_theta = np.trapezoid(q * ra ** 2, ra)
    t_lambda = -np.trapezoid(q * R * ra, ra)
    return beta_theta, beta_lambda, t_theta, t_lambda


def _hover_fixed_controls(rotor, base):
    """Periodic solve of ``rotor`` at the baseline hover controls, uniform inflow iterated
    to momentum balance (no re-trim: the pilot has not reacted yet)."""
    model = RotorModel(rotor, base.options, density_kg_m3=base.density_kg_m3)
    hb, fs = HarmonicBalance(model), ForceSummation(model)
    op = base.trim.op
    q = base.trim.response.q
    for _ in range(30):
        resp = hb.solve(op, q0=q)
        q = resp.q
        loads = fs(resp, op)
        lam = target_inflow("uniform", op.inflow, op.mu_x, op.mu_z, loads.thrust_coefficient)
        if abs(lam[0] - op.inflow[0]) < 1e-9:
            break
        new = 0.5 * (lam[0] + op.inflow[0])              # damped fixed point
        op = dataclasses.replace(op, inflow=np.array([new, 0.0, 0.0]))
    return loads, op


def test_track_split_in_hover_matches_the_rigid_blade_estimate(solve_baseline):
    base = solve_baseline(0.0)
    assert base.converged
    rotor = baseline_rotor()
    blade, omega = rotor.blades[0], rotor.rotor_speed_rad_s
    dtheta = np.deg2rad(FAULT_KINDS["track_split"].default_magnitude)
    b_th, b_lam, t_th, t_lam = rigid_flap_estimate(
        blade, omega, base.density_kg_m3, rotor.speed_of_sound_m_s,
        blade.airfoil.lift_slope_per_rad)
    arm = blade.radius_m - blade.hinge_offset_m
    lam0 = base.trim.op.inflow[0]
    area = np.pi * blade.radius_m ** 2
    # two blades at +dtheta; momentum T = 2 rho A (Omega R)^2 lambda^2 closes the inflow
    d_lam = 2 * t_th * dtheta / (4 * base.density_kg_m3 * area * (omega * blade.radius_m) ** 2
                                 * lam0 - len(rotor.blades) * t_lam)
    rise_fixed = arm * (b_th * dtheta + b_lam * d_lam)
    split = arm * b_th * dtheta              # damaged minus undamaged blades (same inflow)

    damaged = apply_faults(rotor, [FaultSpec("track_split")])
    loads, _ = _hover_fixed_controls(damaged, base)
    w0 = lambda L: np.mean(L.tip_flap_m, axis=1)          # noqa: E731  steady tip flap
    got_fixed = w0(loads)[0] - w0(base.loads)[0]
    got_split = w0(loads)[0] - w0(loads)[1]
    retrim = solve_with_faults([FaultSpec("track_split")], flight=FlightCondition(0.0),
                               baseline=base)
    got_retrim_split = w0(retrim.loads)[0] - w0(retrim.loads)[1]
    got_retrim_rise = w0(retrim.loads)[0] - w0(base.loads)[0]
    print(f"\ntrack split 0.635 deg in hover (paper: 1.5 in higher than the undamaged blades):"
          f"\n  fixed controls: rise {got_fixed / units.IN_M:.2f} in (estimate "
          f"{rise_fixed / units.IN_M:.2f} in, inflow change {d_lam:.5f}), split "
          f"{got_split / units.IN_M:.2f} in (estimate {split / units.IN_M:.2f} in)"
          f"\n  re-trimmed: split {got_retrim_split / units.IN_M:.2f} in, rise vs baseline "
          f"{got_retrim_rise / units.IN_M:.2f} in (estimate {0.5 * split / units.IN_M:.2f} in)")
    assert got_fixed == pytest.approx(rise_fixed, rel=0.15)
    assert got_split == pytest.approx(split, rel=0.15)
    assert got_retrim_split == pytest.approx(split, rel=0.15)
    assert got_retrim_rise == pytest.approx(0.5 * split, rel=0.15)


# ---- monotonic growth with magnitude ------------------------------------------------------

def _sweep(kind):
    k = FAULT_KINDS[kind]
    lo, hi = k.magnitude_range
    mags = [f * k.default_magnitude for f in (0.5, 1.0, 1.5)]
    return [m for m in mags if lo <= m <= hi] if max(mags) <= hi else \
        [0.25 * hi, 0.5 * hi, hi]


@pytest.mark.parametrize("kind", ALL)
def test_change_grows_monotonically_with_magnitude(kind, baseline_solution):
    mags = _sweep(kind)
    assert len(mags) >= 3
    norms = [change_norm(changes_for(baseline_solution, solve_with_faults(
        [FaultSpec(kind, magnitude=m)], baseline=baseline_solution), 1)) for m in mags]
    assert norms[0] > 0
    assert all(b > a for a, b in zip(norms, norms[1:])), f"{kind}: {mags} -> {norms}"


# ---- friction regularisation --------------------------------------------------------------

@pytest.mark.parametrize("kind", ["friction_lag_hinge", "friction_flap_hinge",
                                  "friction_pitch_control"])
def test_friction_converges_as_the_regularisation_shrinks(kind, baseline_solution):
    """tanh(qdot/s) -> sign(qdot): successive halvings of s change the result less and less
    (about first order), and the default s is within 3 % of the extrapolated limit
    (measured: lag hinge ~2 %, pitch bearing ~0.4 %, flap hinge 1e-9: its rate crosses zero
    fast, so the regularisation hardly matters)."""
    from rotor_sim import faults
    rotor = apply_faults(baseline_rotor(), [FaultSpec(kind)])
    blade = rotor.blades[0]
    nl0 = blade.root_nonlinearities[0]
    assert nl0.smoothing == faults.FRICTION_SMOOTHING_RAD_S
    scales = nl0.smoothing * np.array([4.0, 2.0, 1.0, 0.5])
    vec = []
    for s in scales:
        b = dataclasses.replace(blade, root_nonlinearities=(dataclasses.replace(nl0, smoothing=s),))
        sol = _resolve(rotor.with_blades([b] + list(rotor.blades[1:])), baseline_solution)
        ch = changes_for(baseline_solution, sol, 1)
        vec.append(np.concatenate([ch[c].delta_complex_mag / thresholds_si(ch[c].kind)[0]
                                   for c in TIP_CHANNELS + HUB_CHANNELS]))
    diffs = [np.linalg.norm(b - a) for a, b in zip(vec, vec[1:])]
    size = np.linalg.norm(vec[-1])
    print(f"\n{kind}: |change| {size:.3f}, successive differences {np.round(diffs, 4)}")
    floor = 1e-6 * size                       # below this: converged to solver tolerance
    assert diffs[1] < max(0.8 * diffs[0], floor) and diffs[2] < max(0.8 * diffs[1], floor)
    # geometric tail beyond the default scale (index 2) bounds its error
    ratio = min(diffs[2] / max(diffs[1], 1e-300), 0.8)
    assert diffs[2] / (1 - ratio) < 0.03 * size


def _resolve(rotor, base):
    from rotor_sim.api import solve_rotor
    return solve_rotor(rotor, base.flight, base.options, x0=base.trim.x,
                       jacobian=base.trim.jacobian, q0=base.trim.response.q)


# ---- harmonic balance vs time marching on the change ---------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("kind", list(NONLINEAR_KINDS) + ["chordwise_imbalance"])
def test_harmonic_balance_and_time_marching_agree_on_the_change(kind, baseline_solution,
                                                                baseline_time_march):
    """Same trimmed controls, both periodic methods: the fault-induced change of the damaged
    blade's tip harmonics agrees within 5 % of its largest component or 5 % of the Table 2
    negligible threshold, whichever is larger: no table cell can change between the methods
    by more than that. (Lag-hinge friction is the loosest: its steady lag shift differs by
    0.25 mm = 4 % of the threshold; the stick-slip corners are where both 48-point
    discretisations are coarsest.)"""
    sol = solve_with_faults([FaultSpec(kind)], baseline=baseline_solution)
    model = sol.model
    tm = time_march_periodic(model, sol.trim.op)
    base_model = baseline_solution.model
    for key, kind_u in (("v", "length"), ("w", "length"), ("phi", "angle")):
        def tip(q, m, key=key):
            return np.einsum("bnm,bm->bn", q, m.tip[key])[0]
        hb_d = harmonics(tip(sol.trim.response.q, model))[0] - \
            harmonics(tip(baseline_solution.trim.response.q, base_model))[0]
        tm_d = harmonics(tip(tm.q, model))[0] - harmonics(tip(baseline_time_march.q, base_model))[0]
        tol = max(0.05 * np.max(np.abs(hb_d)), 0.05 * thresholds_si(kind_u)[0])
        assert np.max(np.abs(hb_d - tm_d)) < tol, (kind, key, hb_d[:4], tm_d[:4])


# ---- crack frequencies (the paper's Fig. 2 trend) ----------------------------------------

def test_crack_frequencies_follow_the_fig2_trend():
    from rotor_sim.fault_study import crack_frequency_trend
    d = np.array([0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 0.99, 0.999])
    _, r = crack_frequency_trend(d)
    assert np.allclose(r[0], 1.0, atol=1e-12)
    assert np.all(np.diff(r, axis=0) < 0)                 # every family falls with D
    assert np.all(r[d <= 0.5] > 0.98)                     # slight change below D = 0.5
    assert np.all(r[d == 0.99] < 0.75)                    # steep drop towards D = 1
    assert np.all(r[d == 0.999] < 0.35)
    # the drop is concentrated near D = 1: half the loss over 0..0.9 happens above 0.75
    loss = 1 - r
    assert np.all(loss[d == 0.5] < 0.25 * loss[d == 0.9])


def test_crack_frequencies_are_mesh_converged():
    """The mesh is graded around the 1 % crack: 20 and 40 elements agree to 0.2 %."""
    from rotor_sim.fault_study import crack_frequency_trend
    d = [0.5, 0.9, 0.99]
    _, a = crack_frequency_trend(d, n_elements=20)
    _, b = crack_frequency_trend(d, n_elements=40)
    assert np.max(np.abs(a - b)) < 2e-3


def test_mesh_refinement_alone_puts_no_1_per_rev_into_the_hub(baseline_solution):
    """A factor-1 'crack' only refines blade 1's mesh. Its hub 1/rev must stay far below the
    real faults' (the section properties are integrated exactly on any mesh; plain Gauss
    quadrature gave a spurious 20 lb here from a 0.1 % mass difference)."""
    base = baseline_rotor()
    R = base.radius_m
    from rotor_sim.blade import StiffnessChange
    b1 = dataclasses.replace(base.blades[0], stiffness_changes=(
        StiffnessChange(0.495 * R, 0.505 * R, 1.0, 1.0, 1.0),))
    sol = _resolve(base.with_blades([b1] + list(base.blades[1:])), baseline_solution)
    lb = units.LBF_N
    for ch in ("hub_fx", "hub_fy", "hub_fz"):
        assert sol.harmonics(ch)[0][1] < 1.0 * lb, ch
    # and the refined blade's own response moves by < 0.1 %
    a, b = sol.channel("tip_flap")[0], baseline_solution.channel("tip_flap")[0]
    assert np.max(np.abs(a - b)) < 1e-3 * np.max(np.abs(b))


def test_section_integrals_are_exact_on_any_mesh():
    from rotor_sim.structure import BladeStructure
    blade = baseline_rotor().blades[0]
    e, R = blade.hinge_offset_m, blade.radius_m
    r = np.linspace(e, R, 200001)
    m = blade.sections.at(r)["mass_kg_m"]
    exact = [np.trapezoid(m * r ** k, r) for k in (0, 1, 2)]
    for n in (7, 13, 20, 31):
        st = BladeStructure(blade, 27.0, n).stations
        sel = ~st.is_lump
        for k in (0, 1, 2):
            got = np.sum(st.mass_kg[sel] * st.radius_m[sel] ** k)
            assert got == pytest.approx(exact[k], rel=1e-8), (n, k)
