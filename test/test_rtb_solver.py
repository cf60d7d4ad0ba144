"""RTB solver on synthetic linear models (no physics): exactness against brute force,
recovery of a known integer adjustment, limits, the no-adjustment blade, fewest
adjustments, confidence, bad input, and the learned coefficient update."""
import dataclasses
import itertools

import numpy as np
import pytest

from rotor_hums.rtb.measurements import (
    AdjustmentType,
    InfluenceCoefficients,
    Measurements,
    Weights,
    passes_limits,
    track_split_in,
    within_limits,
)
from rotor_hums.rtb.solver import solve, update_coefficients

TYPES = (AdjustmentType("pitch_link", "flat", 0.5, 2),
         AdjustmentType("balance_weight", "lb", 0.25, 2))


def synthetic(nb=3, nr=2, types=TYPES, seed=0, scale=(0.3, 0.6)):
    """Random coefficients (per unit) of ``nr`` regimes, ``nb`` blades."""
    rng = np.random.default_rng(seed)
    nt, nv = len(types), 2
    v = (rng.standard_normal((nr, nv, nt, nb)) + 1j * rng.standard_normal((nr, nv, nt, nb)))
    v *= scale[0]
    t = rng.standard_normal((nr, nb, nt, nb)) * scale[1]
    ll = rng.standard_normal((nr, nb, nt, nb)) * scale[1]
    return InfluenceCoefficients(types, tuple(f"r{i}" for i in range(nr)), v, t, ll)


def zero_measurements(c):
    nr, nb, nv = len(c.regimes), c.n_blades, len(c.vibration_channels)
    return Measurements(c.regimes, np.zeros((nr, nv), complex), np.zeros((nr, nb)),
                        np.zeros((nr, nb)), c.vibration_channels)


def apply(c, m, amounts):
    return m.with_stacked(m.stacked() + c.stacked() @ np.asarray(amounts).reshape(-1))


def weighted_norm(c, m, steps, weights=Weights()):
    """The measurement part of the objective, ||W (y + A x)||."""
    w = weights.rows(len(m.regimes), len(m.vibration_channels), m.n_blades)
    x = (np.asarray(steps) * c.steps[:, None]).reshape(-1)
    return float(np.linalg.norm(w * (m.stacked() + c.stacked() @ x)))


def objective(c, m, steps, weights=Weights()):
    """The solver's objective, written out independently: measurements plus the cost of the
    blade-centred steps, mu / max_steps per step of each type."""
    k = np.asarray(steps, dtype=float)
    cost = [weights.adjustment_per_limit / a.max_steps * (k[t] - k[t].mean())
            for t, a in enumerate(c.adjustments)]
    return float(np.sqrt(weighted_norm(c, m, k, weights) ** 2 + np.sum(np.square(cost))))


def brute_force(c, m, limits, free_mask, max_nnz=None, installed_steps=None):
    """Every admissible step array with its weighted residual norm."""
    nt, nb = len(c.adjustments), c.n_blades
    i = np.zeros((nt, nb), int) if installed_steps is None else installed_steps
    ranges = [range(-limits[t] - i[t, b], limits[t] - i[t, b] + 1) if free_mask[t, b]
              else range(0, 1) for t in range(nt) for b in range(nb)]
    out = []
    for k in itertools.product(*ranges):
        if max_nnz is not None and np.count_nonzero(k) > max_nnz:
            continue
        out.append((np.reshape(k, (nt, nb)), objective(c, m, np.reshape(k, (nt, nb)))))
    return out


def check_against(sol, candidates, tolerance):
    """``sol`` has the best objective, the fewest adjustments within ``tolerance`` of it, and
    the best objective among those."""
    best = min(r for _, r in candidates)
    assert sol.best_objective == pytest.approx(best, rel=1e-9, abs=1e-12)
    near = [(k, r) for k, r in candidates if r <= best + tolerance + 1e-9]
    fewest = min(np.count_nonzero(k) for k, _ in near)
    assert sol.n_adjustments == fewest
    assert sol.objective == pytest.approx(min(r for k, r in near
                                              if np.count_nonzero(k) == fewest), rel=1e-9)
    assert any(np.array_equal(sol.steps, k) for k, _ in near)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_equals_brute_force(seed):
    c = synthetic(seed=seed)
    rng = np.random.default_rng(100 + seed)
    m = apply(c, zero_measurements(c), rng.uniform(-1.0, 1.0, (2, 3)) * c.steps[:, None] * 2)
    every = brute_force(c, m, [2, 2], np.ones((2, 3), bool))
    for tol in (0.0, 0.05, 0.5):
        sol = solve(m, c, tolerance=tol, reach_search=False)
        check_against(sol, every, tol)
        assert weighted_norm(c, m, sol.steps) == pytest.approx(sol.residual, rel=1e-12)
    # with a cardinality limit and a no-adjustment blade
    mask = np.ones((2, 3), bool)
    mask[:, 1] = False
    sol2 = solve(m, c, no_adjust_blade=2, max_adjustments=2, tolerance=0.0, reach_search=False)
    check_against(sol2, brute_force(c, m, [2, 2], mask, max_nnz=2), 0.0)
    assert np.all(sol2.steps[:, 1] == 0) and sol2.n_adjustments <= 2
    # installed adjustments: the limit holds for the totals
    inst = np.array([[2, 0, -1], [0, 1, 0]])
    sol3 = solve(m, c, installed=inst * c.steps[:, None], tolerance=0.0,
                 reach_search=False)
    assert np.all(np.abs(sol3.steps + inst) <= 2)
    check_against(sol3, brute_force(c, m, [2, 2], np.ones((2, 3), bool),
                                    installed_steps=inst), 0.0)


def test_recovers_known_integer_adjustment():
    types = (AdjustmentType("pitch_link", "flat", 0.5, 20),
             AdjustmentType("trim_tab", "deg", 0.5, 10),
             AdjustmentType("balance_weight", "lb", 0.0625, 80))
    c = synthetic(nb=4, nr=4, types=types, seed=7, scale=(0.2, 0.5))
    true_steps = np.zeros((3, 4), int)
    true_steps[0, 2], true_steps[2, 0], true_steps[1, 3] = 3, -17, 2
    # a rotor mistracked/imbalanced by the opposite of the true fix
    m = apply(c, zero_measurements(c), -true_steps * c.steps[:, None])
    sol = solve(m, c, no_adjust_blade=2)
    np.testing.assert_array_equal(sol.steps, true_steps)
    assert sol.residual == pytest.approx(0.0, abs=1e-9)
    assert sol.within_limits and 0.0 <= sol.confidence <= 1.0
    assert ("pitch_link", 3, 1.5) in sol.adjustment_list()
    np.testing.assert_allclose(sol.amounts, true_steps * c.steps[:, None])
    np.testing.assert_allclose(sol.predicted.stacked(), 0.0, atol=1e-9)


def test_limits_are_respected_and_bind():
    c = synthetic(seed=4)
    m = apply(c, zero_measurements(c), -np.array([[5, 0, 0], [0, 0, 0]]) * c.steps[:, None])
    free = solve(m, c, limits=[10, 10])
    assert free.steps[0, 0] == 5 and free.residual == pytest.approx(0.0, abs=1e-9)
    lim = solve(m, c, limits=[2, 2])
    assert np.all(np.abs(lim.steps) <= 2)
    assert lim.residual > 1e-3
    per = solve(m, c, limits=[[1, 2, 2], [2, 2, 2]])
    assert abs(per.steps[0, 0]) <= 1


def test_gauge_and_fewest_adjustments():
    """A pitch offset of blade 1 is fixed by blade 1 alone or by the other three together
    (equal changes on all blades move nothing relative to the mean): the fewest wins."""
    nb, nr = 4, 1
    types = (AdjustmentType("pitch_link", "flat", 1.0, 3),)
    tr = np.zeros((nr, nb, 1, nb))
    for b in range(nb):
        tr[0, b, 0, b] = 0.5   # in per flat on its own blade
    c = InfluenceCoefficients(types, ("hover",), np.zeros((nr, 2, 1, nb), complex), tr,
                              np.zeros_like(tr))
    m = apply(c, zero_measurements(c), np.array([[2, 0, 0, 0]]))
    sol = solve(m, c)
    np.testing.assert_array_equal(sol.steps, [[-2, 0, 0, 0]])
    assert sol.rank == nb - 1           # the collective gauge
    # with blade 1 frozen, the others go up together
    sol1 = solve(m, c, no_adjust_blade=1)
    np.testing.assert_array_equal(sol1.steps, [[0, 2, 2, 2]])
    assert sol1.residual == pytest.approx(0.0, abs=1e-9)


def test_sparsity_tolerance():
    """A second small correction that buys less than the tolerance is dropped."""
    nb = 3
    types = (AdjustmentType("balance_weight", "lb", 1.0, 5),)
    v = np.zeros((1, 2, 1, nb), complex)
    v[0, 0, 0] = [1.0, 0.005j, -1.0 - 0.005j]    # ips per lb, vertical; gauge-free
    c = InfluenceCoefficients(types, ("hover",), v, np.zeros((1, nb, 1, nb)),
                              np.zeros((1, nb, 1, nb)))
    np.testing.assert_allclose(c.vibration_ips_per_unit, v)
    m = Measurements(("hover",), np.array([[-3.0 - 0.005j, 0.0]]), np.zeros((1, nb)),
                     np.zeros((1, nb)))
    exact = solve(m, c, tolerance=0.0)
    assert exact.residual == pytest.approx(0.0, abs=1e-9) and exact.n_adjustments == 2
    np.testing.assert_array_equal(exact.steps, [[2, 0, -1]])   # fewest, then smallest
    sparse = solve(m, c)                   # default tolerance: 5 % of a limit
    np.testing.assert_array_equal(sparse.steps, [[3, 0, 0]])
    assert sparse.n_adjustments == 1
    assert sparse.residual == pytest.approx(0.025)
    assert sparse.objective <= sparse.best_objective + 0.05 + 1e-12


def test_confidence_is_a_probability_and_falls_with_uncertainty():
    c = synthetic(seed=5)
    rng = np.random.default_rng(3)
    m = apply(c, zero_measurements(c), rng.uniform(-2, 2, (2, 3)) * c.steps[:, None])
    confs = []
    for u in (0.0, 0.2, 2.0):
        cu = InfluenceCoefficients(c.adjustments, c.regimes, c.vibration_ips_per_unit,
                                   c.track_in_per_unit, c.lead_lag_in_per_unit,
                                   relative_uncertainty=u)
        s = solve(m, cu)
        assert 0.0 <= s.confidence <= 1.0
        confs.append(s.confidence)
    assert confs[0] == float(within_limits(solve(m, c).predicted).all())
    assert confs[2] <= confs[1] <= confs[0]


def test_within_limits_and_track_split():
    m = Measurements(("a", "b"), np.array([[0.1, 0.19j], [0.25, 0.0]]),
                     np.array([[0.1, -0.1, 0.0], [0.3, 0.0, -0.3]]), np.zeros((2, 3)))
    np.testing.assert_array_equal(within_limits(m), [True, False])
    np.testing.assert_allclose(track_split_in(m.track_in), [0.2, 0.6])
    np.testing.assert_array_equal(passes_limits(m.vibration_ips, m.track_in), [True, False])
    # centred on construction
    m2 = Measurements(("a",), np.zeros((1, 2)), np.array([[1.0, 2.0, 3.0]]), np.zeros((1, 3)))
    np.testing.assert_allclose(m2.track_in, [[-1.0, 0.0, 1.0]])


def test_from_regimes_stacks_triples():
    tr = [(np.array([0.1 + 0.2j, 0.3]), np.array([1.0, 0.0, -1.0]), np.zeros(3)),
          (np.array([0.0, 0.1j]), np.array([0.5, 0.5, -1.0]), np.ones(3))]
    m = Measurements.from_regimes(("hover", "mu_0.30"), tr)
    assert m.regimes == ("hover", "mu_0.30") and m.vibration_ips.shape == (2, 2)
    np.testing.assert_allclose(m.lead_lag_in, 0.0)
    with pytest.raises(ValueError, match="triples"):
        Measurements.from_regimes(("hover",), tr)


def test_bad_inputs():
    c = synthetic()
    m = zero_measurements(c)
    with pytest.raises(ValueError, match="no_adjust_blade"):
        solve(m, c, no_adjust_blade=0)          # 1-based
    with pytest.raises(ValueError, match="no_adjust_blade"):
        solve(m, c, no_adjust_blade=4)
    with pytest.raises(ValueError, match="max_adjustments"):
        solve(m, c, max_adjustments=-1)
    with pytest.raises(ValueError, match="limits"):
        solve(m, c, limits=[-1, 2])
    with pytest.raises(ValueError, match="limits shape"):
        solve(m, c, limits=[1, 2, 3])
    with pytest.raises(ValueError, match="steps"):
        solve(m, c, steps=[0.0, 1.0])
    with pytest.raises(ValueError, match="tolerance"):
        solve(m, c, tolerance=-0.1)
    with pytest.raises(ValueError, match="weights shape"):
        solve(m, c, weights=np.ones((1, 3)))
    other = Measurements(("x", "y"), m.vibration_ips, m.track_in, m.lead_lag_in)
    with pytest.raises(ValueError, match="regimes"):
        solve(other, c)
    with pytest.raises(ValueError, match="step"):
        AdjustmentType("pitch_link", "flat", 0.0, 3)
    with pytest.raises(ValueError, match="max_steps"):
        AdjustmentType("pitch_link", "flat", 0.5, -1)
    with pytest.raises(ValueError, match="non-finite"):
        Measurements(("a",), np.array([[np.nan, 0]]), np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="vibration_ips shape"):
        Measurements(("a",), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="applied shape"):
        update_coefficients(c, m, m, np.zeros(3))
    with pytest.raises(ValueError, match="forgetting"):
        update_coefficients(c, m, m, np.zeros((2, 3)), forgetting=0.0)


def test_update_converges_to_the_true_matrix():
    true = synthetic(nb=4, nr=2, seed=11)
    rng = np.random.default_rng(12)
    start = true.with_stacked(true.stacked() * (1 + 0.3 * rng.standard_normal(
        true.stacked().shape)), None)
    # coefficients 30 % off (another tail number): say so, it sets the update's prior
    start = dataclasses.replace(start, relative_uncertainty=0.3)
    n = len(true.adjustments) * true.n_blades
    before = apply(true, zero_measurements(true), rng.standard_normal((2, 4)))

    def err(c):
        return float(np.linalg.norm(c.stacked() - true.stacked())
                     / np.linalg.norm(true.stacked()))

    errors, c = [err(start)], start
    for _ in range(3 * n):
        x = rng.integers(-3, 4, (2, 4)) * true.steps[:, None]
        after = apply(true, before, x)
        c = update_coefficients(c, before, after, x)
        errors.append(err(c))
        before = after
    assert errors[-1] < 0.1 * errors[0]
    assert errors[n + 4] < errors[0]
    # a vanishing prior: exact after N independent pairs (recursive = batch least squares)
    c, before = start, apply(true, zero_measurements(true), np.zeros((2, 4)))
    for _ in range(n + 2):
        x = rng.integers(-3, 4, (2, 4)) * true.steps[:, None]
        after = apply(true, before, x)
        c = update_coefficients(c, before, after, x, measurement_noise=1e-9)
        before = after
    assert err(c) < 1e-5
    # a zero adjustment teaches nothing
    same = update_coefficients(c, before, before, np.zeros((2, 4)))
    np.testing.assert_allclose(same.stacked(), c.stacked())
