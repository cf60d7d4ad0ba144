"""``rotor_rtb bag`` across flights, as the installed console script: the installed totals.

Flight 1: the shipped ``track_split`` bag (blades 1 and 3 flying 0.635 deg high, ~10.5
flats) gives a solution that moves pitch links by ~10.5 flats, written as an
``RtbSolution`` record. Flight 2 measures the rotor again (the same bag: a rotor that the
first correction did not cure); the solution it asks for would again be ~10.5 flats on
the same blades, 21 in total against the 20-flat per-blade limit. With the first flight's
record (``--previous``) or the totals entered by hand (``--installed.pitch_link_flats``,
``rtb_node``'s parameter name), every blade's installed + new stays within every kind's
limit, the record says what was installed, and with ``--previous`` the learned update
runs (the installed totals changed between the two sets).
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import graph_support
import numpy as np
import pytest

from rotor_sim import bag_io
from rotor_sim.adjustments import ADJUSTMENT_KINDS

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "track_split"
#: the limits are multiples of the fielded step: exact in binary, compared to 1e-9
EPS = 1e-9


def run(args, timeout=900):
    return subprocess.run([graph_support.executable("rotor_rtb"), *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def _record(path):
    recs = [m.msg for m in bag_io.read_bag(path, require_rotor_topics=False)]
    assert len(recs) == 1 and recs[0].__msgtype__ == "sh60_rotor/msg/RtbSolution"
    r = recs[0]
    kinds = list(r.adjustment_kinds)
    shape = (len(kinds), int(r.n_blades))
    return (kinds, np.asarray(r.adjustments).reshape(shape),
            np.asarray(r.installed).reshape(shape), r)


def _within_limits(kinds, total):
    for i, k in enumerate(kinds):
        assert np.all(np.abs(total[i]) <= ADJUSTMENT_KINDS[k].limit + EPS), (k, total[i])


@pytest.fixture(scope="module")
def first_flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("rtb_installed") / "flight_1"
    p = run(["bag", BAG, "--output", out])
    assert p.returncode == 0, (p.stdout, p.stderr)
    kinds, adj, inst, rec = _record(out)
    assert not np.any(inst), inst                   # nothing installed before flight 1
    pl = adj[kinds.index("pitch_link")]
    # the premise: the same correction again would pass the 20-flat limit on some blade
    assert np.abs(2 * pl).max() > ADJUSTMENT_KINDS["pitch_link"].limit, pl
    return out, kinds, adj, p.stdout


def test_second_flight_from_the_first_flights_record_respects_the_limits(first_flight,
                                                                          tmp_path):
    rec1, kinds, adj1, _ = first_flight
    out = tmp_path / "flight_2"
    p = run(["bag", BAG, "--previous", rec1, "--output", out])
    assert p.returncode == 0, (p.stdout, p.stderr)
    kinds2, adj2, inst2, rec = _record(out)
    assert kinds2 == kinds
    # installed now: the first flight's recommendation, applied as given
    np.testing.assert_allclose(inst2, adj1, atol=EPS)
    _within_limits(kinds, inst2 + adj2)
    assert "installed.pitch_link_flats" in p.stdout, p.stdout
    assert "learned update" in p.stdout, p.stdout
    assert rec.solution_number == 2


def test_installed_totals_entered_by_flag_respect_the_limits(first_flight, tmp_path):
    _, kinds, adj1, _ = first_flight
    pl = adj1[kinds.index("pitch_link")]
    out = tmp_path / "flight_2_flags"
    p = run(["bag", BAG, "--installed.pitch_link_flats", ",".join(f"{x:g}" for x in pl),
             "--output", out])
    assert p.returncode == 0, (p.stdout, p.stderr)
    kinds2, adj2, inst2, _ = _record(out)
    np.testing.assert_allclose(inst2[kinds2.index("pitch_link")], pl, atol=EPS)
    assert not np.any(inst2[kinds2.index("trim_tab")])
    _within_limits(kinds2, inst2 + adj2)
    assert "learned update" not in p.stdout                 # no earlier set: nothing learned


@pytest.mark.parametrize("args, words", [
    (["--installed.pitch_link_flats", "1,2,3"], "4 values"),
    (["--installed.pitch_link_flats", "1,2,x,4"], "comma-separated"),
    (["--installed.trim_tab_deg", "0,0,99,0"], "installed.trim_tab_deg"),
    (["--previous", ROOT / "bags" / "healthy"], "no /hums/rtb_solution record"),
    (["--previous", ROOT / "bags" / "no_such_bag"], "--previous"),
])
def test_bad_installed_totals_exit_2_with_a_reason(args, words):
    p = run(["bag", BAG, *args], timeout=120)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert words in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize("given", [["--installed.pitch_link_flats", "-10.5,0,-10.5,0"],
                                   ["--installed.pitch_link_flats=-10.5,0,-10.5,0"]])
def test_a_lowered_pitch_link_is_a_value_not_an_option(given):
    """Installed totals that start with a minus sign (lowered pitch links) are taken as the
    flag's value in both spellings (argparse alone refuses the separate form)."""
    from rotor_hums.cli.rtb import _list_values_joined, _parser
    a = _parser().parse_args(_list_values_joined(["bag", str(BAG), *given]))
    assert getattr(a, "installed.pitch_link_flats") == "-10.5,0,-10.5,0"
