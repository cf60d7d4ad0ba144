"""The HUMS decision studies as checks (rotor_hums.study.decisions, rotor_hums.study.rates).

* every kind on every blade at off-grid magnitudes (0.75 x, 1.5 x default) and, for the
  located kinds, off-grid locations (0.25, 0.42, 0.8 x/R), noiseless with dropped,
  duplicated and jittered samples, at the default flight condition (the default-condition
  map) and at mu 0.25, C_T/sigma 0.08 (the feature atlas): never a wrong name (a poor
  match, which says the explanation is incomplete, is honest, not wrong);
* the two strict pairs of simultaneous faults: both named;
* the compound crack on blade 4 under the noisy-sensor profile (config/), 40 successive
  verdicts: never wrong, the named kinds do not alternate;
* false alarms over 2e4 healthy revolutions at the noisy-sensor noise: none (the benchmark,
  ``rotor_benchmark --hums-study``, runs 1e5);
* calibration: in the bins of stated probability >= 0.9 the observed fraction right is
  within a 3-sigma binomial tolerance of the stated mean.

The scoring rule and the alternation count of the scenario study are checked on hand-made
findings.
"""
import functools

import hums_support as hs
import pytest

from rotor_hums.isolation_types import Finding
from rotor_hums.study import decisions, harness, rates, scenarios


def _f(kinds, blades, p=None):
    kinds = tuple(kinds)
    probs = tuple(p or [1.0 / len(kinds)] * len(kinds))
    return Finding(kinds, probs, tuple(blades), 1.0, 0.1, "u")


def test_scoring_rule():
    truth = [("torsion_crack", (2,))]
    assert harness.score([], truth) == "healthy"
    assert harness.score([_f(["torsion_crack"], [2])], truth) == "right"
    assert harness.score([_f(["torsion_crack", "compound_crack"], [2])], truth) == \
        "right_ambiguous"
    assert harness.score([_f(["torsion_crack"], [3])], truth) == "wrong"
    assert harness.score([_f(["compound_crack"], [2])], truth) == "wrong"
    assert harness.score([_f(["torsion_crack"], [2]), _f(["track_split"], [1, 3])],
                       truth) == "wrong"                         # an extra finding
    two = [("track_split", (2, 4)), ("freeplay_lag_damper", (1,))]
    got = [_f(["freeplay_lag_damper"], [1]), _f(["track_split"], [2, 4])]
    assert harness.score(got, two) == "right"
    assert harness.score(got[:1], two) == "wrong"


def test_poisson_bound_and_reliability_bins():
    assert rates.poisson_upper(0) == pytest.approx(2.9957, abs=1e-3)     # rule of three
    assert rates.poisson_upper(1) == pytest.approx(4.7439, abs=1e-3)
    recs = [(0.95, True)] * 19 + [(0.95, False)] + [(0.6, True), (0.6, False)]
    t = rates.reliability_table(recs, bins=(0.0, 0.9, 1.0))
    (lo0, hi0, n0, m0, o0, _), (lo1, hi1, n1, m1, o1, tol1) = t.rows
    assert (n0, n1) == (2, 20)
    assert m1 == pytest.approx(0.95) and o1 == pytest.approx(0.95)
    assert o0 == pytest.approx(0.5) and tol1 > 0
    assert "0.90-1.00" in t.table()


@functools.cache
def kinds_result():
    return decisions.kinds_blades_study(hs.feature_map(), conditions=[(0.3, 0.0726)], quick=True)


@pytest.mark.slow
def test_every_kind_on_every_blade_is_never_named_wrong():
    r = kinds_result()
    assert r.total("n") == 46                      # 11 kinds x 4 blades + track split x 2
    kinds = {row[0].split()[-1] for row in r.rows}
    assert kinds == set(hs.KINDS)
    assert r.total("wrong") == 0, r.table()
    # and most are named outright (missed and poor matches are the exception)
    assert r.total("right") + r.total("right_ambiguous") >= 0.9 * r.total("n"), r.table()


@pytest.mark.slow
def test_every_kind_on_every_blade_off_the_map_grid_condition_is_never_named_wrong():
    """At mu 0.25, C_T/sigma 0.08 (between the atlas's grid conditions), with the feature
    atlas (built once into the session's map cache: ~2 min on 2 cores the first time)."""
    from rotor_hums.maps.atlas_build import load_or_build_atlas
    atlas = load_or_build_atlas(cache_dir=hs.CACHE_DIR)
    r = decisions.kinds_blades_study(atlas, conditions=[decisions.OFF_GRID_CONDITION], quick=True)
    assert r.total("n") == 46
    assert r.total("wrong") == 0, r.table()
    assert r.total("right") + r.total("right_ambiguous") >= 0.9 * r.total("n"), r.table()


@pytest.mark.slow
@pytest.mark.parametrize("pair", decisions.STRICT_PAIRS,
                         ids=["imbalance+friction", "split+freeplay"])
def test_the_strict_pairs_are_both_named(pair):
    r = decisions.pairs_study(hs.feature_map(), pairs=[pair])
    case, outcome, state, message = r.rows[0]
    assert outcome == "both", f"{case}: [{state}] {message}"
    assert state == "fault" and "2 faults" in message, message


@pytest.mark.slow
def test_noisy_compound_crack_is_never_wrong_and_does_not_alternate():
    r = decisions.noisy_crack_study(hs.feature_map(), n_verdicts=40)
    assert sum(r.counts.values()) == 40
    assert r.counts["wrong"] == 0, r.table()
    assert r.alternations == 0, r.table()
    assert r.counts["right"] + r.counts["right_ambiguous"] >= 20, r.table()


@pytest.mark.slow
def test_no_false_alarm_over_2e4_healthy_noisy_revolutions():
    r = rates.false_alarm_study(hs.feature_map(), n_revs=20_000, runs=5, verdict_every=16)
    assert r.revolutions >= 20_000
    assert r.decisions >= 1200
    assert r.alarms == 0, r.table()
    assert r.per_revolution_upper95 == pytest.approx(2.9957 / r.revolutions, rel=1e-3)


@pytest.mark.slow
def test_stated_probabilities_are_calibrated_where_they_are_high():
    recs = rates.calibration_records(40, seed=1, feature_map=hs.feature_map())
    assert len(recs) >= 25
    t = rates.reliability_table(recs, bins=(0.0, 0.5, 0.9, 1.0))
    high = [row for row in t.rows if row[0] >= 0.9 and row[2] >= 10]
    assert high, t.table()
    for _lo, _hi, _n, mean, observed, tol in high:
        assert abs(observed - mean) <= tol, t.table()


def test_alternations_count_returns_to_an_answer_left():
    a = ((("torsion_crack",), (3,)),)
    b = ((("compound_crack",), (3,)),)
    group = ((("torsion_crack", "compound_crack"), (3,)),)
    assert scenarios.alternations([]) == 0
    assert scenarios.alternations([a, a, a]) == 0
    assert scenarios.alternations([group, group, a, a]) == 0       # a group narrows: fine
    assert scenarios.alternations([a, b, a]) == 1                  # kind A -> B -> A
    assert scenarios.alternations([a, group, a]) == 1              # kind -> group -> kind
    assert scenarios.alternations([a, b, a, b]) == 2
