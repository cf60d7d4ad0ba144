"""Time marching (RK4 shooting): the shooting Newton iteration itself.

The agreement with the harmonic balance is tested in test_response.py and
test_fault_study.py; here: the finite-difference shooting Jacobian is a Jacobian (not
rounding noise) from rest, the first step from rest is a Newton step, the iteration count
is reported, and the converged orbit depends neither on the start (rest or the
harmonic-balance orbit) nor, beyond RK4 truncation, on the step.
"""
from __future__ import annotations

import numpy as np
import pytest

from rotor_sim import api
from rotor_sim.faults import FaultSpec
from rotor_sim.harmonics import harmonics
from rotor_sim.loads import ForceSummation
from rotor_sim.time_march import (
    ModalDynamics,
    _jacobian_march,
    _march,
    finite_difference_steps,
    initial_state,
    rk4_steps_per_sample,
    state_floor,
    time_march_periodic,
)


def _relative(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.fixture(scope="module")
def cold_time_march(baseline_solution):
    """The baseline orbit shot from rest (the fixture ``baseline_time_march`` starts from
    the harmonic-balance orbit)."""
    sol = baseline_solution
    return time_march_periodic(sol.model, sol.trim.op)


def test_shooting_jacobian_from_rest_matches_central_differences(baseline_solution):
    """At rest the old step (1e-6 x a scale floored at 1e-9: 1e-15 absolute) gave a
    Jacobian off by ~100 % (rounding noise of a state of order one); the floored step gives
    the Jacobian of central differences at a 100 times larger step to ~1e-6."""
    sol = baseline_solution
    model = sol.model
    f = ModalDynamics(model, sol.trim.op)
    nb, ns = model.nb, 2 * model.n_modes
    n_steps = model.options.n_time
    y = np.zeros((nb, ns))
    eps = finite_difference_steps(y, state_floor(model))
    assert np.all(eps > 0)
    end, J, _, _ = _jacobian_march(f, y, eps, n_steps, 0)
    h = 100 * eps
    eye = np.eye(ns)
    pm = np.concatenate([y[:, None] + h[:, None] * eye, y[:, None] - h[:, None] * eye], axis=1)
    e_pm, _, _ = _march(f, pm, n_steps)
    J_central = ((e_pm[:, :ns] - e_pm[:, ns:]) / (2 * h[:, :, None])).transpose(0, 2, 1) - eye
    assert _relative(J, J_central) < 1e-4
    # copy 0 of the batch is the unperturbed march
    np.testing.assert_allclose(end, _march(f, y[:, None], n_steps)[0][:, 0], rtol=1e-12,
                               atol=1e-12 * np.max(np.abs(end)))


def test_first_shooting_step_from_rest_is_a_newton_step(baseline_solution, cold_time_march):
    """One iteration from rest lands within 8 % of the orbit (the response is mildly
    nonlinear in the state); with the old noise Jacobian it landed 119 % off."""
    sol = baseline_solution
    first = time_march_periodic(sol.model, sol.trim.op, max_iter=1)
    assert _relative(first.q, cold_time_march.q) < 0.2
    assert first.iterations == 1


def test_cold_and_warm_start_converge_to_the_same_orbit(baseline_solution, cold_time_march,
                                                        baseline_time_march):
    """The harmonic-balance orbit is only a guess: from it and from rest the shooting
    reaches the same RK4 orbit (to the 1e-9 tolerance), which differs from the guess by the
    discretisations (~1e-4), far more than the two starts' difference."""
    cold, warm = cold_time_march, baseline_time_march
    hb = baseline_solution.trim.response
    for r in (cold, warm):
        assert r.method == "time_marching" and r.residual < 1e-9
    assert 1 <= warm.iterations < cold.iterations <= 10
    for name in ("q", "qd", "qdd"):
        d = _relative(getattr(warm, name), getattr(cold, name))
        assert d < 1e-8, (name, d)
        assert _relative(getattr(warm, name), getattr(hb, name)) > 1e3 * max(d, 1e-12), name


def test_initial_state_is_the_state_at_psi_zero(baseline_solution):
    hb = baseline_solution.trim.response
    y0 = initial_state(hb)
    nm = hb.q.shape[-1]
    assert y0.shape == (hb.q.shape[0], 2 * nm)
    np.testing.assert_array_equal(y0[:, :nm], hb.q[:, 0])
    np.testing.assert_array_equal(y0[:, nm:], hb.qd[:, 0])


@pytest.mark.slow
def test_orbit_at_4_and_8_rk4_steps_per_sample_agree(baseline_solution, cold_time_march):
    """Both step sizes converge from rest in a few iterations to orbits that differ by the
    RK4 truncation only (the airfoil tables are piecewise linear, so the error does not fall
    as h^4: ~1e-5 here, well below the 1 % of the harmonic-balance cross-check)."""
    sol = baseline_solution
    fine = time_march_periodic(sol.model, sol.trim.op, steps_per_sample=8)
    for r in (cold_time_march, fine):
        assert 1 <= r.iterations <= 10 and r.residual < 1e-9
    assert _relative(cold_time_march.q, fine.q) < 1e-4
    assert _relative(cold_time_march.qd, fine.qd) < 1e-3


@pytest.mark.slow
def test_pitch_friction_orbit_independent_of_start_and_converged_in_the_step(
        baseline_solution):
    """Pitch-bearing friction, the stiffest element (13 RK4 steps per sample): from rest and
    from the harmonic-balance orbit the shooting reaches one orbit, and its pitch-link
    harmonics (the channel the sticking friction moment acts on) move by less than 1 % of
    the largest when the step is halved. (The old code diverged at its 8 steps per sample,
    the noise Jacobian's doing, and retried at 16; at 8 the harmonics were 14 % off.)"""
    sol = api.solve_with_faults([FaultSpec("friction_pitch_control")],
                                baseline=baseline_solution)
    model, op = sol.model, sol.trim.op
    steps = rk4_steps_per_sample(model, model.options.n_time)
    cold = time_march_periodic(model, op)
    warm = time_march_periodic(model, op, y0=initial_state(sol.trim.response))
    assert warm.iterations < cold.iterations
    assert _relative(warm.q, cold.q) < 1e-8 and _relative(warm.qd, cold.qd) < 1e-8
    fine = time_march_periodic(model, op, steps_per_sample=2 * steps,
                               y0=initial_state(sol.trim.response))
    fs = ForceSummation(model)
    a = harmonics(fs(warm, op).pitch_link_n[0], 8)[0]
    b = harmonics(fs(fine, op).pitch_link_n[0], 8)[0]
    assert np.max(np.abs(a - b)) < 0.01 * np.max(b)
