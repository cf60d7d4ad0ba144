"""Hit/miss POD statistics and false-alarm intervals (rotor_hums.study.pod), each against
an independent computation: the logit MLE against a direct minimisation of the
likelihood and its covariance against the inverse Fisher information; the a90/95 band
crossing against a root search of the band itself; the coverage of a90/95 over simulated
studies of a known POD; the binomial fallback against the 29-of-29 rule; the Poisson
intervals against tabulated values."""
import numpy as np
import pytest
from scipy.optimize import brentq, minimize
from scipy.special import expit, logit
from scipy.stats import norm

from rotor_hums.study.designs import bracket, parse_factor, pilot_spec, resolve_kinds
from rotor_hums.study.flights import flight_schedule
from rotor_hums.study.pod import (
    alarm_rate,
    band_crossing,
    binomial_bound,
    clopper_pearson_lower,
    fit_pod,
)
from rotor_hums.study.spec import StudySpec, expand

B0, B1 = 2.0, 3.0             # true POD: logit = 2 + 3 ln a  -> a50 = e^(-2/3)
A90_TRUE = float(np.exp((logit(0.9) - B0) / B1))


def _simulate(rng, n_per=20, sizes=np.geomspace(0.2, 2.0, 10)):
    a = np.repeat(sizes, n_per)
    return a, rng.random(a.size) < expit(B0 + B1 * np.log(a))


def test_mle_and_covariance_match_a_direct_minimisation_and_the_fisher_information():
    a, hit = _simulate(np.random.default_rng(1))
    f = fit_pod(a, hit)
    assert f.method == "logit"
    X = np.column_stack([np.ones(a.size), np.log(a)])

    def nll(b):
        eta = X @ b
        return float(np.sum(np.logaddexp(0, eta) - hit * eta))
    b = minimize(nll, [0.0, 1.0], method="Nelder-Mead",
                 options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000}).x
    np.testing.assert_allclose([f.b0, f.b1], b, rtol=1e-4)
    p = expit(X @ b)
    fisher = X.T @ (X * (p * (1 - p))[:, None])
    np.testing.assert_allclose(f.cov, np.linalg.inv(fisher), rtol=1e-3)
    assert f.a50 == pytest.approx(np.exp(-f.b0 / f.b1))
    assert f.pod(f.a90) == pytest.approx(0.9)


def test_the_wald_a90_95_is_where_the_lower_band_crosses_0_9():
    a, hit = _simulate(np.random.default_rng(2))
    f = fit_pod(a, hit)
    lo = brentq(lambda x: f.pod_lower(np.exp(x)) - 0.9, np.log(f.a90), np.log(50.0))
    assert np.log(f.a90_95_wald) == pytest.approx(lo, abs=1e-9)
    assert f.a90_95_wald > f.a90 and f.pod_lower(f.a90_95_wald) == pytest.approx(0.9)
    # a band that never reaches 0.9 (a slope not distinguishable from zero)
    assert band_crossing(0.0, 0.1, np.diag([1.0, 1.0])) == np.inf


def test_a90_95_covers_the_true_a90_at_about_95_percent():
    rng = np.random.default_rng(3)
    covered = []
    for _ in range(300):
        f = fit_pod(*_simulate(rng))
        covered.append((f.fitted and f.a90_95 >= A90_TRUE,
                        f.fitted and f.a90_95_wald >= A90_TRUE))
    lr, wald = np.mean(covered, axis=0)
    # 300 studies: binomial sd 0.013 around a nominal 0.95 (both bounds are asymptotic)
    assert 0.90 <= lr <= 0.99 and 0.90 <= wald <= 0.99, (lr, wald)


def _brute_force_lr_a90_95(a, hit):
    """The likelihood-ratio a90/95 by a second method: the unconstrained fit from
    statsmodels' GLM (binomial family, logit link), then the profile log-likelihood of
    ln a90 by brute force over a fine grid of slopes, and the interval's upper end where
    it falls chi2_1(0.90) / 2 below the maximum (bisection on the grid profile)."""
    import statsmodels.api as sm
    from scipy.stats import chi2
    x = np.log(a)
    X = np.column_stack([np.ones(x.size), x])
    res = sm.GLM(hit.astype(float), X, family=sm.families.Binomial()).fit()
    b0, b1 = res.params
    ll_max = float(res.llf)
    slopes = np.exp(np.linspace(-6.0, 8.0, 40001))            # (S,)

    def prof(x90):
        eta = logit(0.9) + np.multiply.outer(slopes, x - x90)  # (S, n)
        ll = np.where(hit, -np.logaddexp(0, -eta), -np.logaddexp(0, eta)).sum(axis=1)
        return float(ll.max())
    x90_hat = (logit(0.9) - b0) / b1
    crit = chi2.ppf(0.90, 1)
    lo, hi = x90_hat, x90_hat + 5.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 2 * (ll_max - prof(mid)) < crit else (lo, mid)
    return float(np.exp(0.5 * (lo + hi))), ll_max


def test_the_likelihood_ratio_a90_95_matches_a_brute_force_profile():
    a, hit = _simulate(np.random.default_rng(5), n_per=6)
    f = fit_pod(a, hit)
    ref, _ = _brute_force_lr_a90_95(a, hit)
    # the grid of slopes resolves the profile to about 1e-4 in ln a
    assert f.a90_95 == pytest.approx(ref, rel=1e-3)
    assert f.a90 < f.a90_95


@pytest.mark.slow                     # profile likelihood over many fits: 5 s, full suite only
def test_nearly_separated_data_give_a_likelihood_ratio_value_within_the_sizes_tested():
    # one miss among the hits and one hit among the misses, between sizes of a sharp
    # detection threshold
    a = np.repeat([0.001, 0.002, 0.004, 0.006], 20)
    hit = np.concatenate([np.arange(20) < h for h in (0, 1, 19, 20)])
    f = fit_pod(a, hit)
    assert f.fitted
    ref, _ = _brute_force_lr_a90_95(a, hit)
    assert f.a90_95 == pytest.approx(ref, rel=1e-3)
    assert 0.002 < f.a90 < f.a90_95 <= 0.006 and f.summary() == f"{f.a90_95:.3g}"
    assert np.isfinite(f.a90_95_wald) and f.summary_wald() != "-"


def test_a_bound_beyond_the_sizes_tested_is_reported_as_a_bound():
    a = np.repeat([0.5, 1.0, 2.0], 4)
    hit = np.r_[[False] * 4, [False, True, False, False], [True, False, True, True]]
    f = fit_pod(a, hit)
    assert f.fitted and f.a90_95 > 2.0
    assert f.summary() == "> 2 (largest size tested)"


def test_separated_data_give_the_binomial_bound_not_a_curve():
    a = np.r_[np.full(20, 0.1), np.full(29, 1.0), np.full(5, 2.0)]
    hit = a >= 1.0
    f = fit_pod(a, hit)
    assert f.method == "separated" and not f.fitted and np.isnan(f.a90_95)
    assert f.a90_95_bound == 1.0                     # 34 of 34 at sizes >= 1
    assert clopper_pearson_lower(29, 29) >= 0.9 > clopper_pearson_lower(28, 28)
    assert clopper_pearson_lower(29, 29) == pytest.approx(0.05 ** (1 / 29))
    few = np.r_[np.full(20, 0.1), np.full(10, 1.0)]
    assert np.isnan(binomial_bound(few, few >= 1.0))  # 10 of 10 demonstrate nothing
    assert fit_pod(few, few >= 1.0).summary() == "step in (0.1, 1] (separated)"


@pytest.mark.parametrize("hits, method", [(0, "no hits"), (30, "all hits")])
def test_no_hits_or_all_hits_say_so(hits, method):
    a = np.geomspace(0.1, 1, 30)
    f = fit_pod(a, np.arange(30) < hits)
    assert f.method == method and not f.fitted


def test_bad_pod_input_is_refused():
    with pytest.raises(ValueError, match="> 0"):
        fit_pod([0.0, 1.0], [False, True])
    with pytest.raises(ValueError, match="equal, non-empty"):
        fit_pod([], [])


def test_poisson_intervals_match_tabulated_values():
    r = alarm_rate(0, 2.0)
    assert r.rate == 0 and r.low == 0
    assert r.upper == pytest.approx(-np.log(0.05) / 2.0)           # rule of three
    assert r.high == pytest.approx(-np.log(0.025) / 2.0)
    r = alarm_rate(10, 1.0)                  # Garwood (1936): 10 events -> 4.795 .. 18.39
    assert (r.low, r.high) == (pytest.approx(4.7954, abs=1e-3), pytest.approx(18.390, abs=1e-3))
    with pytest.raises(ValueError):
        alarm_rate(1, 0.0)


def test_the_refined_range_brackets_the_pilots_first_transition():
    f = [0.01, 0.02, 0.04, 0.08]
    assert bracket(f, [0, 0, 1, 1], 4.0) == (pytest.approx(0.02 / 1.5), pytest.approx(0.06))
    lo, hi = bracket(f, [0, 0, 0, 0], 0.08)           # never found: the top
    assert hi == 0.08 and lo < 0.08
    lo, hi = bracket(f, [1, 1, 1, 1], 4.0)            # always found: below the smallest
    assert lo < 0.01 < hi


def test_the_pilot_spans_each_kinds_range_and_specs_are_checked():
    s = pilot_spec(["chordwise_imbalance"], ["dataset_sensors"], quick=True)
    fs = sorted({p["magnitude_factor"] for p in s.points})
    assert fs[0] == pytest.approx(1e-5) and fs[-1] == 1.0      # its range ends at 1 lb
    assert len(expand(s)) == 2 * len(fs)
    with pytest.raises(ValueError, match="valid: all, chordwise_imbalance"):
        resolve_kinds(["no_such"])
    assert parse_factor("kind=none,track_split") == ("kind", [None, "track_split"])
    assert parse_factor("noise_scale=1,2") == ("noise_scale", [1.0, 2.0])
    with pytest.raises(ValueError, match="unknown study factor 'speed'"):
        parse_factor("speed=1")
    with pytest.raises(ValueError, match="unknown noise 'loud'; valid: noisy_sensors"):
        StudySpec("x", factors={"noise": ["loud"]}).validate()


def test_a_points_seed_and_id_survive_a_change_of_the_other_points():
    a = StudySpec("s", factors={"kind": ["track_split"], "magnitude_factor": [0.5]}, seeds=2)
    b = StudySpec("s", factors={"kind": ["track_split"], "magnitude_factor": [0.1, 0.5]},
                  seeds=2)
    ids_b = {t.id for t in expand(b)}
    assert {t.id for t in expand(a)} <= ids_b


def test_flight_profiles_fill_the_flight_and_visit_the_sweep_ends():
    s = flight_schedule("mu_ramps", 0.3, 0.0726, 500)
    assert sum(n for _, _, n in s) == 500
    mus = [m for m, _, _ in s]
    assert min(mus) == pytest.approx(0.1) and max(mus) == pytest.approx(0.35)
    assert max(abs(np.diff(mus))) <= 0.005 + 1e-12
    assert flight_schedule("steady", 0.3, 0.0726, 7) == [(0.3, 0.0726, 7)]
    with pytest.raises(ValueError, match="valid: steady, mu_ramps"):
        flight_schedule("barrel_roll", 0.3, 0.07, 10)


def test_z_is_the_one_sided_95_quantile():
    # the band uses z = 1.645 (one-sided), not 1.96
    f = fit_pod(*_simulate(np.random.default_rng(4)))
    x = np.log(1.0)
    se = np.sqrt(f.cov[0, 0] + 2 * f.cov[0, 1] * x + f.cov[1, 1] * x * x)
    assert f.pod_lower(1.0) == pytest.approx(expit(f.b0 + f.b1 * x - norm.ppf(0.95) * se))


def test_the_progress_bar_counts_from_its_first_report():
    import io

    from rotor_hums.study.progress import ProgressBar
    out = io.StringIO()
    bar = ProgressBar("x", stream=out, width=10)
    bar(0, 20)
    bar(10, 20)
    bar(20, 20)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("x [..........] 0/20")
    assert lines[1].startswith("x [#####.....] 10/20") and "eta" in lines[1]
    assert lines[-1].startswith("x [##########] 20/20") and "eta" not in lines[-1]
