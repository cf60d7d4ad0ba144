"""Table 2 classification of harmonic changes (reuses rotor_sim.change_classes)."""
import hums_support as hs
import numpy as np
import pytest

from rotor_hums.channels import DEFAULT_LAYOUT as L
from rotor_hums.channels import solution_phasors
from rotor_hums.thresholds import (
    MODERATE,
    NEGLIGIBLE,
    NOT_APPLICABLE,
    SIGNIFICANT,
    classify_changes,
)
from rotor_sim import units
from rotor_sim.change_classes import harmonic_change


def _one(kind_col, delta, base=0.0):
    zb = np.zeros((L.n_channels, 9), complex)
    zb[kind_col, 1] = base
    zc = zb.copy()
    zc[kind_col, 1] = base + delta
    return classify_changes(zb, zc).magnitude_class[kind_col, 1]


@pytest.mark.parametrize("column, unit, lo, hi", [
    ("blade_1/tip_flap", units.IN_M, 0.25, 0.50),
    ("blade_2/tip_lag", units.IN_M, 0.25, 0.50),
    ("blade_3/tip_twist", units.DEG_RAD, 0.25, 0.50),
    ("hub_fz", units.LBF_N, 170.0, 340.0),
    ("hub_my", units.LBF_IN_NM, 2500.0, 5000.0),
    # component loads: the rule stated in rotor_hums.thresholds (their physical kind)
    ("blade_1/pitch_link", units.LBF_N, 170.0, 340.0),
    ("blade_4/lag_damper", units.LBF_N, 170.0, 340.0),
    ("blade_1/flap_moment_15", units.LBF_IN_NM, 2500.0, 5000.0),
])
def test_magnitude_class_boundaries_in_si(column, unit, lo, hi):
    c = L.index[column]
    eps = 1e-6
    assert _one(c, (lo - eps) * unit) == NEGLIGIBLE
    assert _one(c, (lo + eps) * unit) == MODERATE
    assert _one(c, (hi - eps) * unit) == MODERATE
    assert _one(c, (hi + eps) * unit) == SIGNIFICANT
    assert _one(c, -(hi + eps) * unit, base=3 * hi * unit) == SIGNIFICANT   # a decrease


def test_phase_classes_and_presence():
    c = L.index["hub_fx"]
    zb = np.zeros((L.n_channels, 9), complex)
    zb[c, 1:4] = 1000.0                                  # present (> 0.5 x 170 lb)
    zb[c, 4] = 100.0                                     # not present
    zc = zb.copy()
    zc[c, 1] *= np.exp(-1j * np.deg2rad(9.0))            # phase +9 deg
    zc[c, 2] *= np.exp(-1j * np.deg2rad(20.0))
    zc[c, 3] *= np.exp(-1j * np.deg2rad(-45.0))
    zc[c, 4] *= np.exp(-1j * np.deg2rad(90.0))
    cl = classify_changes(zb, zc)
    assert list(cl.phase_class[c, 1:5]) == [NEGLIGIBLE, MODERATE, SIGNIFICANT, NOT_APPLICABLE]
    np.testing.assert_allclose(cl.delta_phase_deg[c, 1:4], [9.0, 20.0, -45.0])
    assert cl.phase_class[c, 0] == NOT_APPLICABLE


def test_same_classes_and_cells_as_rotor_sim_diagnostics():
    """On a real fault (track split) the vectorised classes equal HarmonicChange's."""
    base, dmg = hs.baseline(), hs.fault_solution("track_split", (1, 3), 0.635)
    cl = classify_changes(solution_phasors(base), solution_phasors(dmg))
    for c, name in enumerate(L.names):
        q, k = L.quantity[c], int(L.blade[c])
        hc = harmonic_change(base, dmg, q, k if k else None)
        np.testing.assert_array_equal(cl.magnitude_class[c], hc.magnitude_class, err_msg=name)
        np.testing.assert_array_equal(cl.phase_class[c], hc.phase_class, err_msg=name)
        assert cl.cell(c) == hc.cell("magnitude"), name
        assert cl.cell(c, "phase") == hc.cell("phase"), name
    assert cl.cell(L.index["blade_1/tip_flap"]).startswith("0-●+")


def test_missing_channel_is_not_applicable():
    zb = np.ones((L.n_channels, 9), complex)
    zc = zb.copy()
    zc[3] = np.nan
    cl = classify_changes(zb, zc)
    assert (cl.magnitude_class[3] == NOT_APPLICABLE).all()
    assert cl.worst([3]) == NEGLIGIBLE
