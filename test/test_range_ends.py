"""Every accepted parameter value solves: each fault kind at the ends of its magnitude range,
the located kinds at the ends of the location range, the corners of the flight-condition
box; and the fallback that makes the strong faults solvable (continuation in the fault
magnitude, :func:`rotor_sim.api.solve_with_faults`) is exercised, needed and right.

The ranges are read from their one home (:data:`rotor_sim.faults.FAULT_KINDS`,
:data:`rotor_sim.faults.LOCATION_RANGE`, :data:`rotor_sim.flight.ADVANCE_RATIO_RANGE`,
:data:`rotor_sim.flight.CT_SIGMA_RANGE`), so a widened range is tested at its new end.
"""
from __future__ import annotations

import copy
import functools

import numpy as np
import pytest

from rotor_sim import api
from rotor_sim.baseline import PITCH_LINK_STIFFNESS_RANGE_N_M_RAD, baseline_rotor, load_config
from rotor_sim.faults import FAULT_KINDS, LOCATION_RANGE, FaultSpec, apply_faults
from rotor_sim.flight import ADVANCE_RATIO_RANGE, CT_SIGMA_RANGE, FlightCondition

LOCATED = [n for n, k in FAULT_KINDS.items() if k.default_location is not None]
CORNERS = [(mu, ct) for mu in ADVANCE_RATIO_RANGE for ct in CT_SIGMA_RANGE]
#: kinds whose range end needs the continuation at mu 0.3 or whose solves take over ~1 s
#: (friction): their range-end cases run in the slow tier
SLOW_KINDS = ("friction_lag_hinge", "friction_flap_hinge", "friction_pitch_control")
#: a case the direct re-trim from the baseline cannot solve (the harmonic balance does not
#: converge from the baseline response), at the default flight condition
HARD_CASE = FaultSpec("friction_pitch_control", magnitude=FAULT_KINDS[
    "friction_pitch_control"].magnitude_range[1])


@functools.cache
def _baseline(mu: float, ct: float) -> api.RotorSolution:
    sol = api.solve_rotor(flight=FlightCondition(mu, ct))
    assert sol.converged, (mu, ct)
    return sol


def _finite(sol) -> bool:
    L = sol.loads
    return all(np.all(np.isfinite(a)) for a in (
        L.hub_force_n, L.hub_moment_n_m, L.pitch_link_n, L.lag_damper_n, L.flap_moment_15_n_m,
        L.tip_flap_m, L.tip_lag_m, L.tip_twist_rad, sol.trim.x))


def _solves(spec: FaultSpec, mu: float = 0.3, ct: float = 0.0726) -> api.RotorSolution:
    base = _baseline(mu, ct)
    sol = api.solve_with_faults([spec], flight=base.flight, baseline=base)
    assert sol.converged and _finite(sol), (spec, mu, ct, sol.continuation)
    assert float(np.max(np.abs(sol.trim.residual))) < 1e-5
    return sol


def _ends(kind: str) -> list:
    return [m for m in FAULT_KINDS[kind].magnitude_range if m != 0.0]


def _slow_if(kind: str):
    return [pytest.mark.slow] if kind in SLOW_KINDS else []


RANGE_ENDS = [pytest.param(kind, m, id=f"{kind}={m:g}", marks=_slow_if(kind))
              for kind in FAULT_KINDS for m in _ends(kind)]


# ------------------------------------------------------------------ the range ends
def test_every_kind_has_a_nonzero_range_end():
    """The parametrisation below covers every kind (a zero end is the baseline itself)."""
    assert {p.values[0] for p in RANGE_ENDS} == set(FAULT_KINDS)


@pytest.mark.parametrize("kind,magnitude", RANGE_ENDS)
def test_range_end_converges(kind, magnitude):
    """Each kind at each nonzero end of its magnitude range (located kinds at their default
    location) trims at the default flight condition."""
    _solves(FaultSpec(kind, magnitude=magnitude))


@pytest.mark.parametrize("kind", LOCATED)
@pytest.mark.parametrize("location", LOCATION_RANGE, ids=lambda v: f"x/R={v:g}")
def test_located_kind_at_location_range_ends(kind, location):
    """The located kinds at their strongest magnitude with the centre at either end of the
    location range."""
    _solves(FaultSpec(kind, magnitude=FAULT_KINDS[kind].magnitude_range[1], location=location))


@pytest.mark.slow
@pytest.mark.parametrize("mu,ct", CORNERS, ids=lambda v: f"{v:g}")
def test_flight_corners_every_kind_default_and_range_ends(mu, ct):
    """At each corner of the (advance ratio, C_T/sigma) box: the healthy rotor, every kind
    at its default magnitude and at each nonzero range end (located kinds with the centre
    at the outer location end, where the stiffness defect is hardest)."""
    base = _baseline(mu, ct)
    assert _finite(base)
    for kind, k in FAULT_KINDS.items():
        _solves(FaultSpec(kind), mu, ct)
        loc = LOCATION_RANGE[1] if k.default_location is not None else None
        for m in _ends(kind):
            _solves(FaultSpec(kind, magnitude=m, location=loc), mu, ct)


# ------------------------------------------------------------------ the fallback
def _direct(spec: FaultSpec, base: api.RotorSolution) -> api.RotorSolution:
    """The re-trim :func:`api.solve_with_faults` tries first (from the baseline)."""
    damaged = apply_faults(base.rotor, [spec], base.lag_rate_1p_rad_s)
    return api.solve_rotor(damaged, base.flight, base.options, x0=base.trim.x,
                           jacobian=base.trim.jacobian, q0=base.trim.response.q,
                           reuse_model=base.model,
                           response_sensitivity=base.trim.response_sensitivity)


def _fine_continuation(spec: FaultSpec, base: api.RotorSolution, n: int = 40):
    """The same fault reached by hand in ``n`` equal magnitude steps from the baseline,
    each trim started from the last one (same mesh and modes: friction)."""
    r = spec.resolved()
    prev = base
    for s in np.linspace(1.0 / n, 1.0, n):
        damaged = apply_faults(base.rotor, [FaultSpec(r.kind, r.blades, r.magnitude * s)],
                               base.lag_rate_1p_rad_s)
        prev = api.solve_rotor(damaged, base.flight, base.options, x0=prev.trim.x,
                               jacobian=prev.trim.jacobian, q0=prev.trim.response.q,
                               reuse_model=base.model,
                               response_sensitivity=prev.trim.response_sensitivity)
        assert prev.converged, s
    return prev


def test_hard_case_needs_the_fallback():
    """Without the continuation the hard case does not solve: the direct re-trim fails."""
    base = _baseline(0.3, 0.0726)
    try:
        sol = _direct(HARD_CASE, base)
    except api.SOLVE_ERRORS:
        return
    assert not sol.converged


@pytest.mark.slow                     # a fine manual continuation: 4 s, full suite only
def test_fallback_is_taken_and_matches_a_fine_manual_continuation():
    """The hard case solves through the continuation (the fractions it took end at 1), and
    its solution is the one a fine manual continuation (40 equal steps) reaches."""
    base = _baseline(0.3, 0.0726)
    sol = _solves(HARD_CASE)
    assert len(sol.continuation) >= 2 and sol.continuation[-1] == 1.0
    assert all(b > a for a, b in zip(sol.continuation, sol.continuation[1:]))
    ref = _fine_continuation(HARD_CASE, base)
    # both are trims to 1e-6 of the normalised residual: measured 1.5e-7 rad in the trim
    # state and <= 1e-5 of each channel's peak (the same with 80 manual steps)
    np.testing.assert_allclose(sol.trim.x, ref.trim.x, rtol=0, atol=1e-6)
    for ch in api.BLADE_CHANNELS + api.HUB_CHANNELS:
        a, b = sol.channel(ch), ref.channel(ch)
        scale = float(np.max(np.abs(b)))
        assert float(np.max(np.abs(a - b))) < 5e-5 * scale, ch
    # and it is not the baseline: the fault changed the response
    assert float(np.max(np.abs(sol.channel("pitch_link") - base.channel("pitch_link")))) > \
        0.1 * float(np.max(np.abs(base.channel("pitch_link"))))


def test_accepted_defect_at_the_hard_corner_solves_by_continuation():
    """An accepted value that the direct re-trim does not solve: the stiffness defect at
    its range end centred at 0.24 R, at mu 0.4 and C_T/sigma 0.05 (the harmonic balance
    fails from the baseline response); the continuation solves it."""
    mu, ct = ADVANCE_RATIO_RANGE[1], CT_SIGMA_RANGE[0]
    spec = FaultSpec("stiffness_defect", magnitude=FAULT_KINDS[
        "stiffness_defect"].magnitude_range[1], location=0.24)
    base = _baseline(mu, ct)
    try:
        direct = _direct(spec, base)
        assert not direct.converged
    except api.SOLVE_ERRORS:
        pass
    sol = _solves(spec, mu, ct)
    assert sol.continuation and sol.continuation[-1] == 1.0


def test_direct_solution_is_untouched_by_the_fallback():
    """A fault the direct re-trim solves is returned as it is (no continuation): bit for
    bit the direct re-trim."""
    base = _baseline(0.3, 0.0726)
    spec = FaultSpec("friction_pitch_control")
    sol = api.solve_with_faults([spec], baseline=base)
    ref = _direct(spec, base)
    assert sol.continuation == () and ref.converged
    np.testing.assert_array_equal(sol.trim.x, ref.trim.x)
    np.testing.assert_array_equal(sol.trim.response.q, ref.trim.response.q)
    np.testing.assert_array_equal(sol.loads.hub_force_n, ref.loads.hub_force_n)


def test_failed_continuation_raises_the_direct_error_with_a_note(monkeypatch):
    """With a minimum step too coarse for the hard case the continuation gives up: the
    direct attempt's error is raised, noting how far the continuation got."""
    monkeypatch.setattr(api, "CONTINUATION_MIN_STEP", 1.0)
    base = _baseline(0.3, 0.0726)
    with pytest.raises(api.SOLVE_ERRORS) as info:
        api.solve_with_faults([HARD_CASE], baseline=base)
    assert any("continuation" in n for n in getattr(info.value, "__notes__", ()))


@pytest.mark.slow
def test_two_strong_faults_on_two_blades_by_continuation():
    """Several specs are scaled together: the strongest pitch-bearing and flap-hinge
    friction on blades 1 and 2 solve."""
    base = _baseline(0.3, 0.0726)
    specs = [HARD_CASE, FaultSpec("friction_flap_hinge", (2,),
                                  FAULT_KINDS["friction_flap_hinge"].magnitude_range[1])]
    sol = api.solve_with_faults(specs, baseline=base)
    assert sol.converged and _finite(sol) and sol.continuation[-1] == 1.0


#: the veering cell: a 0.99 crack at 0.36 R makes the 2nd flap and the 1st torsion mode
#: (2.77 and 2.90 /rev) about half flap, half torsion each, and both classify as torsion
VEERING = [FaultSpec(kind, (1,), 0.99, loc) for kind in ("torsion_crack", "compound_crack")
           for loc in (0.35, 0.36)]


@pytest.mark.parametrize("spec", VEERING, ids=lambda s: f"{s.kind}@{s.location}")
@pytest.mark.parametrize("mu, ct", [(0.3, 0.0726)] + CORNERS[1:3])
def test_deep_crack_at_the_flap_torsion_veering_trims(spec, mu, ct):
    """Failed before the mode pick took a mixed mode for its second kind (the basis dropped
    the second flap mode and the harmonic balance diverged at 0.36 R, mu 0.3)."""
    sol = _solves(spec, mu, ct)
    assert sol.continuation == ()


def test_mode_pick_keeps_both_modes_of_a_veering_pair():
    from rotor_sim.structure import MIXED_MODE_FRACTION, BladeStructure

    rotor = apply_faults(baseline_rotor(), [FaultSpec("torsion_crack", (1,), 0.99, 0.36)])
    st = BladeStructure(rotor.blades[0], rotor.rotor_speed_rad_s)
    freq, vec = st.eigen()
    kinds, fractions = st.classify(vec)
    per_rev = freq / rotor.rotor_speed_rad_s
    pair = [i for i in range(6) if 2.5 < per_rev[i] < 3.2]
    assert len(pair) == 2 and all(kinds[i] == "torsion" for i in pair)       # the trap
    assert all(fractions[0, i] > MIXED_MODE_FRACTION for i in pair)          # both mixed
    basis = st.modal_basis()
    picked = np.sort(basis.frequencies_rad_s / rotor.rotor_speed_rad_s)
    np.testing.assert_allclose(picked, np.sort(per_rev[:7]))                 # the 7 lowest
    assert sorted(basis.kinds) == sorted(["flap"] * 4 + ["lag"] * 2 + ["torsion"])
    # the baseline blade's clean modes are picked as before: by their dominant kind
    base = BladeStructure(baseline_rotor().blades[0], rotor.rotor_speed_rad_s)
    bk, bf = base.classify(base.eigen()[1])
    assert list(base.modal_basis().kinds) == [k for i, k in enumerate(bk)
                                              if i in _first_of_each(bk)]


def _first_of_each(kinds, want=(("flap", 4), ("lag", 2), ("torsion", 1))):
    left, out = dict(want), []
    for i, k in enumerate(kinds):
        if left[k] > 0:
            out.append(i)
            left[k] -= 1
    return out


@pytest.mark.parametrize("k", PITCH_LINK_STIFFNESS_RANGE_N_M_RAD, ids=lambda v: f"{v:g}")
@pytest.mark.parametrize("mu, ct", CORNERS + [(0.3, 0.0726)])
def test_pitch_link_stiffness_range_ends_trim(k, mu, ct):
    cfg = copy.deepcopy(load_config())          # load_config is cached: never mutate it
    cfg["chosen"]["pitch_link_stiffness_n_m_rad"] = k
    sol = api.solve_rotor(baseline_rotor(cfg), FlightCondition(mu, ct))
    assert sol.converged and _finite(sol), (k, mu, ct)


@pytest.mark.parametrize("k", [1.0e4, float("nan"), 2e9])
def test_pitch_link_stiffness_outside_its_range_is_refused(k):
    cfg = copy.deepcopy(load_config())          # load_config is cached: never mutate it
    cfg["chosen"]["pitch_link_stiffness_n_m_rad"] = k
    with pytest.raises(ValueError,
                       match=r"pitch_link_stiffness_n_m_rad must be within \[15000, 1e\+09\]"):
        baseline_rotor(cfg)
