"""The isolation's probabilities are calibrated: over many noisy runs a stated p is right
about p of the time (rotor_hums.calibration; the hardest case, the near-parallel
signatures of the cracks and the local stiffness defect)."""
import hums_support as hs
import numpy as np
import pytest

from rotor_hums.calibration import calibration_records, log_loss, reliability

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def records():
    return calibration_records(n_runs=160, seed=11, feature_map=hs.feature_map())


def test_stated_probabilities_match_the_observed_fractions(records):
    rows = reliability(records.stated, records.right)
    tested = 0
    for lo, hi, n, stated, observed in rows:
        if n < 10:
            continue
        # binomial tolerance (3 sigma) plus the spread of the stated values within the bin
        tol = 3.0 * np.sqrt(max(stated * (1 - stated), 0.01) / n) + 0.5 * (hi - lo)
        assert abs(observed - stated) <= tol, (lo, hi, n, stated, observed, rows)
        tested += 1
    assert tested >= 3, rows            # low, middle and high bins all populated
    assert log_loss(records.stated, records.right) < 0.1


def test_a_finding_is_right_as_often_as_it_says(records):
    # findings name a kind when it is >= 0.9 probable, else the group: both must hold up
    assert records.group_stated.size > 40
    high = records.group_stated >= 0.9
    assert high.sum() > 30
    assert records.group_right[high].mean() >= 0.9 - 3 * np.sqrt(0.09 / high.sum())
