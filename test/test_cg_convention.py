"""The chordwise c.g. convention of the UH-60A property set: the model carries
the deck's offsets with the deck's sign (positive toward the leading edge), checked
against the independent Davis (1981) tabulation of the same c.g. (docs/model.md, "The c.g.
convention"), and the sign drives the steady twist as documented there."""
import copy

import numpy as np
import pytest

from rotor_sim.api import solve_rotor
from rotor_sim.baseline import baseline_rotor, load_config

#: Davis (1981), UH-60A c.g. as transcribed in the public SONATA project
#: (uh60a_data_blade/uh60a_blade/cg.dat, mm): -20.88 mm (aft) from 2118 to 3825 mm radius,
#: the most aft value at the swept tip (-145.49 mm at 8178 mm)
DAVIS_MIDSPAN_CG_MM = -20.88
DAVIS_PLATEAU_MM = (2200.0, 3800.0)


def test_the_model_carries_the_deck_c_g_with_its_sign():
    s = baseline_rotor().blades[0].sections
    r = np.linspace(*DAVIS_PLATEAU_MM, 9) / 1000.0
    inside = (s.radius_m >= r[0]) & (s.radius_m <= r[-1])
    assert inside.sum() >= 5
    np.testing.assert_allclose(s.cg_offset_m[inside] * 1000.0, DAVIS_MIDSPAN_CG_MM, atol=0.01)
    # the swept tip's c.g. is the most aft of the blade, as in Davis's table
    assert int(np.argmin(s.cg_offset_m)) == s.cg_offset_m.size - 1
    assert s.cg_offset_m[-1] * 1000.0 < 5 * DAVIS_MIDSPAN_CG_MM


@pytest.mark.slow
def test_the_sign_sets_the_steady_twist_as_documented():
    """+1 (the deck) gives a small nose-up steady tip twist (+0.06 deg), zero offset a
    nose-down one (-0.28 deg), the flipped sign more (-0.64 deg), theta0 rising with it."""
    out = {}
    for sign in (1.0, 0.0, -1.0):
        cfg = copy.deepcopy(load_config())
        cfg["chosen"]["cg_offset_sign"] = sign
        sol = solve_rotor(baseline_rotor(cfg))
        twist = float(np.rad2deg(np.asarray(sol.channel("tip_twist"))[0].mean()))
        out[sign] = (twist, sol.trim_deg["theta0"])
    assert out[1.0][0] == pytest.approx(0.062, abs=0.01)
    assert out[0.0][0] == pytest.approx(-0.283, abs=0.01)
    assert out[-1.0][0] == pytest.approx(-0.639, abs=0.01)
    assert out[1.0][1] < out[0.0][1] < out[-1.0][1]
