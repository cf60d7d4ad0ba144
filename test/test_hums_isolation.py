"""Fault isolation end to end through HumsCore on physics-synthesised streams.

Streams: a healthy rotor is learned (16 revolutions), then the faulted rotor streams with
10 % dropped, 5 % duplicated and jittered samples; the verdict averages 8 revolutions.
Faults are off the map's magnitude grid (1.5 x default on the map's blade, 0.75 x default
on another blade, solved there for real).

Noise (1 sigma per sample, 64 samples/rev): tip flap and lag 1 mm, tip twist 0.01 deg,
hub forces 20 N, hub moments 20 N m, pitch link and lag damper 20 N, flap moment 20 N m
(:data:`rotor_hums.synthetic.TEST_NOISE`). At this noise the three cracks (signatures of
0.5-6 % of a Table 2 bound) need 64 averaged and 64 learned revolutions; the other nine
kinds are isolated with the default 8.
"""
import hums_support as hs
import pytest

from rotor_hums.synthetic import TEST_NOISE
from rotor_sim.status import ERROR, OK, WARN

CRACKS = ("torsion_crack", "bending_crack", "compound_crack")


def _check(v, kind, blades):
    """One finding, on the right blades, naming the kind (alone, or within its ambiguity
    group: a compound crack and a stiffness defect of equal local compliance are alike)."""
    assert v.state == "fault", v.message
    assert v.level in (WARN, ERROR)
    assert len(v.findings) == 1, v.message
    f = v.findings[0]
    assert f.blades == tuple(sorted(blades)) and kind in f.kinds, v.message
    assert kind.replace("_", " ") in v.message
    return f


@pytest.mark.parametrize("kind", hs.KINDS)
def test_each_kind_and_blade_is_named_noiseless(kind):
    i = hs.KINDS.index(kind)
    cases = [(hs.FAULT_KINDS[kind].default_blades, 1.5), (hs.other_blades(kind, i), 0.75)]
    for blades, factor in cases:
        m = hs.off_grid_magnitude(kind, factor)
        _, v = hs.run_core(hs.fault_solution(kind, blades, m), seed=i)
        f = _check(v, kind, blades)
        assert f.probability > 0.9
        assert not v.isolation.poor_match
        if f.kind == kind:                      # the magnitude is the most probable kind's
            assert f.magnitude == pytest.approx(m, rel=0.15)


@pytest.mark.parametrize("seed", range(3))
def test_healthy_stays_healthy_with_noise(seed):
    core, v = hs.run_core(hs.baseline(), noise=TEST_NOISE, seed=seed)
    assert v.state == "healthy" and v.level == OK, v.message
    assert "healthy" in v.message
    assert v.isolation.explained_chi2 < 15


@pytest.mark.parametrize("kind", [k for k in hs.KINDS if k not in CRACKS])
def test_kind_and_blade_are_named_with_noise(kind):
    i = hs.KINDS.index(kind)
    blades = hs.other_blades(kind, i)
    sol = hs.fault_solution(kind, blades, hs.off_grid_magnitude(kind, 0.75))
    _, v = hs.run_core(sol, noise=TEST_NOISE, seed=10 + i)
    assert _check(v, kind, blades).probability > 0.9


@pytest.mark.parametrize("kind", CRACKS)
def test_cracks_are_named_with_noise_and_longer_averaging(kind):
    i = hs.KINDS.index(kind)
    blades = hs.other_blades(kind, i)
    sol = hs.fault_solution(kind, blades, hs.off_grid_magnitude(kind, 0.75))
    _, v = hs.run_core(sol, noise=TEST_NOISE, seed=20 + i, average_revs=64, learn_revs=64)
    assert _check(v, kind, blades).probability > 0.5


def test_cracks_at_default_averaging_with_noise_are_not_falsely_named():
    """Below the detection limit the HUMS says healthy or names the crack, nothing else."""
    for kind in CRACKS:
        i = hs.KINDS.index(kind)
        blades = hs.other_blades(kind, i)
        sol = hs.fault_solution(kind, blades, hs.off_grid_magnitude(kind, 0.75))
        _, v = hs.run_core(sol, noise=TEST_NOISE, seed=30 + i)
        assert v.isolation is not None, v.message        # a full window went through the map
        assert v.state in ("healthy", "fault"), (kind, v.state, v.message)
        if v.state == "healthy":
            assert v.level == OK and not v.isolation.detected, v.message
        else:
            _check(v, kind, blades)


def test_two_faults_on_two_blades_are_both_named():
    sol = hs.mixed_solution((("chordwise_imbalance", (1,), 1.0),
                             ("friction_lag_hinge", (3,), 300.0)))
    _, v = hs.run_core(sol)
    assert v.state == "fault", v.message
    got = sorted((f.kind, f.blades) for f in v.findings)
    assert got == [("chordwise_imbalance", (1,)), ("friction_lag_hinge", (3,))], v.message
    mags = {f.kind: (f.magnitude, f.magnitude_sd) for f in v.findings}
    assert abs(mags["chordwise_imbalance"][0] - 1.0) < 0.05, v.message
    assert abs(mags["friction_lag_hinge"][0] - 300.0) < 15.0, v.message
    assert "2 faults" in v.message


def test_two_faults_on_one_blade_are_a_poor_match():
    # the decomposition puts faults on different blades only: two kinds on one blade are
    # beyond it, and the residual test must say the explanation is incomplete
    sol = hs.mixed_solution((("chordwise_imbalance", (1,), 1.0),
                             ("friction_lag_hinge", (1,), 300.0)))
    _, v = hs.run_core(sol)
    assert v.state == "poor_match", v.message
    assert v.isolation.poor_match and "poor match" in v.message


def test_a_deep_torsion_crack_under_the_noisy_sensors_is_named():
    """A torsion crack of 0.70 of GJ lost (2.8 x the default, in the detection study's
    range) under the noisy-sensor profile is named on its blade, never another kind: the
    map reaches 0.75 lost for it; a path ending at 0.5 named a stiffness defect at 1.00."""
    from rotor_hums.study.harness import fault_solution, run_case
    from rotor_hums.synthetic import sensor_profile
    prof = sensor_profile("noisy_sensors")
    sol = fault_solution([("torsion_crack", (1,), 0.70, None)])
    for seed in range(3):
        _, v = run_case(hs.feature_map(), sol, noise=prof.noise, seed=seed, drop=prof.drop)
        assert v.state == "fault", v.message
        _check(v, "torsion_crack", (1,))
