"""Fault catalogue groundwork: definitions, validation and the symmetry laws of the hub loads."""
import numpy as np
import pytest

from rotor_sim.api import solve_rotor
from rotor_sim.baseline import baseline_rotor
from rotor_sim.faults import FAULT_KINDS, FaultSpec, apply_faults


def test_every_kind_has_the_paper_default():
    paper = {"chordwise_imbalance": 1.0, "track_split": 0.635, "torsion_crack": 0.25,
             "bending_crack": 0.50, "compound_crack": 0.25, "stiffness_defect": 0.25,
             "manufacturing_defect": 0.03, "freeplay_pitch_control": 0.15,
             "freeplay_lag_damper": 0.5}
    assert len(FAULT_KINDS) == 12
    for k, v in paper.items():
        assert FAULT_KINDS[k].default_magnitude == v


@pytest.mark.parametrize("spec, words", [
    (FaultSpec("no_such_fault"), "valid kinds"),
    (FaultSpec("torsion_crack", magnitude=1.5), "within"),
    (FaultSpec("torsion_crack", magnitude=float("nan")), "within"),
    (FaultSpec("torsion_crack", location=2.0), "x/R"),
])
def test_bad_fault_values_are_refused_with_a_reason(spec, words):
    with pytest.raises(ValueError, match=words):
        spec.resolved()


def test_blade_outside_the_rotor_is_refused():
    with pytest.raises(ValueError, match="outside 1..4"):
        apply_faults(baseline_rotor(), [FaultSpec("torsion_crack", blades=(5,))])


def test_crack_is_a_one_percent_segment_at_the_location():
    rot = apply_faults(baseline_rotor(), [FaultSpec("bending_crack", blades=(2,))])
    ch = rot.blades[1].stiffness_changes[0]
    R = rot.radius_m
    assert ch.r_end_m - ch.r_start_m == pytest.approx(0.01 * R)
    assert 0.5 * (ch.r_start_m + ch.r_end_m) == pytest.approx(0.5 * R)
    assert (ch.flap_factor, ch.lag_factor, ch.torsion_factor) == (1, 0.5, 1)
    assert rot.blades[0].stiffness_changes == ()


def test_chordwise_imbalance_keeps_the_blade_mass():
    base = baseline_rotor()
    rot = apply_faults(base, [FaultSpec("chordwise_imbalance")])
    assert rot.blades[0].total_mass_kg() == pytest.approx(base.blades[0].total_mass_kg())
    offsets = [p.chord_offset_m for p in rot.blades[0].point_masses]
    assert len(offsets) == 1 and offsets[0] > 0


@pytest.fixture(scope="module")
def baseline_solution():
    return solve_rotor()


def test_zero_magnitude_reproduces_the_baseline(baseline_solution):
    sol = solve_rotor(apply_faults(baseline_rotor(), [FaultSpec("stiffness_defect", magnitude=0.0)]))
    for ch in ("tip_flap", "hub_fz", "hub_mx"):
        a, b = sol.channel(ch), baseline_solution.channel(ch)
        assert np.max(np.abs(a - b)) <= 1e-6 * np.max(np.abs(b))


def test_mesh_refined_around_a_segment_changes_the_baseline_little(baseline_solution):
    """A factor-1 'crack' only refines the mesh: the solution moves by < 0.1 %."""
    import dataclasses
    from rotor_sim.blade import StiffnessChange
    base = baseline_rotor()
    R = base.radius_m
    b1 = dataclasses.replace(base.blades[0], stiffness_changes=(
        StiffnessChange(0.495 * R, 0.505 * R, 1.0, 1.0, 1.0),))
    sol = solve_rotor(base.with_blades([b1] + list(base.blades[1:])))
    a, b = sol.channel("tip_flap")[0], baseline_solution.channel("tip_flap")[0]
    assert np.max(np.abs(a - b)) < 1e-3 * np.max(np.abs(b))


def test_single_blade_fault_puts_1_per_rev_into_the_hub(baseline_solution):
    sol = solve_rotor(apply_faults(baseline_rotor(), [FaultSpec("chordwise_imbalance", blades=(2,))]))
    mag4 = sol.harmonics("hub_fz")[0][4]
    assert sol.harmonics("hub_fz")[0][1] > 0.05 * mag4
    assert baseline_solution.harmonics("hub_fz")[0][1] < 1e-6 * mag4


def test_track_split_on_opposite_blades_has_no_odd_harmonics():
    sol = solve_rotor(apply_faults(baseline_rotor(), [FaultSpec("track_split")]))
    for ch in ("hub_fx", "hub_fy", "hub_fz", "hub_mx", "hub_my", "hub_mz"):
        mag = sol.harmonics(ch)[0]
        ref = max(mag[2], mag[4])
        assert np.all(mag[[1, 3, 5, 7]] < 1e-6 * ref), ch
    assert max(sol.harmonics(ch)[0][2] for ch in ("hub_fz", "hub_mx", "hub_my")) > 0


def test_friction_fault_harmonic_balance_agrees_with_time_marching():
    """The nonlinear (regularised Coulomb) pitch friction: both periodic methods agree."""
    from rotor_sim.harmonics import harmonics
    from rotor_sim.response import time_march_periodic
    sol = solve_rotor(apply_faults(baseline_rotor(), [FaultSpec("friction_pitch_control")]))
    assert sol.converged
    model, op = sol.model, sol.trim.op
    tm = time_march_periodic(model, op)
    for key in ("w", "phi"):
        a = np.einsum("bnm,bm->bn", sol.trim.response.q, model.tip[key])[0]
        b = np.einsum("bnm,bm->bn", tm.q, model.tip[key])[0]
        ha, hb = harmonics(a, 4)[0], harmonics(b, 4)[0]
        assert np.max(np.abs(ha - hb)) < 0.01 * np.max(ha), key
