"""docs/paper_comparison.md: every stated cell of the paper, the agreement rules, the
blade-sum bound on the computed fault study, and the committed file is current."""
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from text_compare import text_differences

from rotor_sim import units
from rotor_sim.change_classes import HarmonicChange
from rotor_sim.fault_study import TIP_CHANNELS
from rotor_sim.harmonics import harmonics
from rotor_sim.reports import paper_comparison as pc
from rotor_sim.reports import paper_comparison_markdown as pcm
from rotor_sim.reports import paper_physics as pp
from rotor_sim.trim import FlightCondition

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: relative tolerance on the committed comparison's printed numbers. Each is a change
#: between two trims converged to a normalised residual of 1e-6 (rotor_sim.trim); the
#: smallest (the cracks' 0.03-0.3 lb 1/rev hub changes) are differences of loads of order
#: 1e4 lb, and moved by up to 1 % between two BLAS builds of one thread (0.216 against
#: 0.218 lb); 3 % keeps that margin threefold while a class or a word still must match
COMPARISON_RTOL = 0.03
ROW = re.compile(r"^\|\s*`([a-z_]+)`\s*\|([^|]*)\|([^|]*)\|([^|]*)\|([^|]*)\|\s*$")


def _reference_rows():
    """The reference table's rows, read independently of the parser: (line, fault,
    channel, harmonic, class, direction), stripped strings."""
    text = pc.reference_path().read_text(encoding="utf-8")
    rows = []
    for i, line in enumerate(text.splitlines(), start=1):
        m = ROW.match(line.strip())
        if m:
            rows.append((i, *(g.strip() for g in m.groups())))
    return text, rows


def test_every_stated_cell_is_parsed_exactly_once():
    text, rows = _reference_rows()
    stated = [r for r in rows if r[2] != "all tip channels"]
    blanket = [r for r in rows if r[2] == "all tip channels"]
    # the reference says how many cells it states
    said = int(re.search(r"(\d+)\s+stated cells", text).group(1))
    assert len(stated) == said == 51
    assert len(blanket) == 3
    cells = pc.load_stated_results()
    parsed = [c for c in cells if not c.expanded]
    assert len(parsed) == len(stated)
    assert sorted(c.line for c in parsed) == [r[0] for r in stated]       # one per row
    by_line = {c.line: c for c in parsed}
    for line, fault, channel, n, cls, direction in stated:
        c = by_line[line]
        assert (c.fault, c.channel, c.harmonic, c.paper_class) == (
            fault, pc.PAPER_CHANNELS[channel], int(n), cls)
        assert c.direction == direction.replace("-", "−")
    expanded = [c for c in cells if c.expanded]
    assert len(expanded) == len(blanket) * len(TIP_CHANNELS) * len(pc.TABLE_HARMONICS) == 81
    keys = [(c.fault, c.channel, c.harmonic) for c in cells]
    assert len(set(keys)) == len(keys)                      # no cell twice
    assert {c.fault for c in expanded} == {r[1] for r in blanket}


def test_committed_comparison_lists_every_stated_cell_once():
    _, rows = _reference_rows()
    stated = {(r[1], r[2], int(r[3])) for r in rows if r[2] != "all tip channels"}
    doc = (DOCS / "paper_comparison.md").read_text(encoding="utf-8")
    listed = re.findall(r"^\| (\d+) \| `([a-z_]+)` \| (\w+) \| (\d) \|", doc, re.M)
    assert [int(i) for i, *_ in listed] == list(range(1, len(stated) + 1))
    assert sorted((f, ch, int(n)) for _, f, ch, n in listed) == sorted(stated)


def test_parser_expands_and_refuses():
    head = "| fault | channel | harmonic | class | direction |\n|---|---|---|---|---|\n"
    cells = pc.parse_stated_results(head + "| `torsion_crack` | all tip channels | – | "
                                    "negligible | – |\n| `track_split` | Mx | 2 | significant "
                                    "| + |\n")
    assert len(cells) == 3 * 9 + 1
    assert {(c.channel, c.harmonic) for c in cells[:-1]} == {
        (ch, n) for ch in TIP_CHANNELS for n in range(9)}
    assert cells[-1] == pc.StatedCell("track_split", "hub_mx", 2, "significant", "+", 4)
    for bad, what in (("| `track_split` | Qx | 2 | moderate | + |", "channel"),
                      ("| `track_split` | Mx | 9 | moderate | + |", "harmonic"),
                      ("| `track_split` | Mx | two | moderate | + |", "harmonic"),
                      ("| `track_split` | Mx | 2 | large | + |", "class"),
                      ("| `track_split` | Mx | 2 | moderate | ↑ |", "direction"),
                      ("| `warp_drive` | Mx | 2 | moderate | + |", "fault")):
        with pytest.raises(ValueError, match=f"line 3: .*{what}"):
            pc.parse_stated_results(head + bad + "\n")


def test_direction_and_verdict_rules():
    assert pc.direction_agrees("?", "+") and pc.direction_agrees("?", "−")
    assert pc.direction_agrees("–", "−")
    assert pc.direction_agrees("+", "+") and not pc.direction_agrees("+", "−")
    assert not pc.direction_agrees("−", "+")
    v = pc.verdict
    assert v("moderate", "+", "moderate", "+") == "agree"
    assert v("moderate", "?", "moderate", "−") == "agree"
    assert v("moderate", "+", "moderate", "−") == "direction"
    assert v("significant", "−", "negligible", "−") == "model_negligible"
    assert v("moderate", "?", "negligible", "+") == "model_negligible"
    assert v("significant", "+", "moderate", "+") == "class"
    assert v("moderate", "−", "significant", "+") == "class"
    assert v("negligible", "–", "moderate", "+") == "class"
    assert v("negligible", "–", "negligible", "−") == "agree"
    with pytest.raises(ValueError, match="unknown class"):
        v("large", "+", "moderate", "+")


def _hand_study(base_lb, dmg_lb):
    """A one-fault study whose hub Fz 4/rev goes from ``base_lb`` to ``dmg_lb``."""
    lb = 1 / units.TO_PAPER["force"]
    mags = lambda a: np.array([0, 0, 0, 0, a * lb, 0, 0, 0, 0], float)    # noqa: E731
    z = np.zeros(9)
    change = HarmonicChange("hub_fz", "force", mags(base_lb), z, mags(dmg_lb), z)
    case = SimpleNamespace(spec=SimpleNamespace(kind="torsion_crack"),
                           changes={"hub_fz": change})
    return SimpleNamespace(cases=[case])


@pytest.mark.parametrize("base, dmg, stated, expect", [
    (200.0, 400.0, ("moderate", "+"), ("moderate", "+", "agree")),
    (200.0, 400.0, ("moderate", "−"), ("moderate", "+", "direction")),
    (200.0, 400.0, ("significant", "?"), ("moderate", "+", "class")),
    (400.0, 0.0, ("significant", "?"), ("significant", "−", "agree")),
    (200.0, 100.0, ("moderate", "−"), ("negligible", "−", "model_negligible")),
])
def test_compare_grades_hand_made_changes(base, dmg, stated, expect):
    cell = pc.StatedCell("torsion_crack", "hub_fz", 4, *stated, line=1)
    (row,) = pc.compare(_hand_study(base, dmg), [cell])
    assert row.value == pytest.approx(dmg - base) and row.unit == "lb"
    assert (row.model_class, row.model_direction, row.verdict) == expect
    assert (pc.cause_of(row) is None) == (expect[2] == "agree")


def test_comparison_is_written_only_where_it_applies(tmp_path):
    off = SimpleNamespace(flight=FlightCondition(0.2), cases=[])
    path, why = pcm.write_comparison(off, tmp_path)
    assert path is None and "μ = 0.3" in why
    case = SimpleNamespace(spec=SimpleNamespace(kind="track_split"))
    partial = SimpleNamespace(flight=FlightCondition(), cases=[case])
    path, why = pcm.write_comparison(partial, tmp_path)
    assert path is None and "torsion_crack" in why
    assert not (tmp_path / pcm.COMPARISON_FILE).exists()


def test_torsion_compliance_of_a_crack():
    """25 % GJ lost over 1 % of the span: the compliance rises by the segment's share of
    ∫dx/GJ times 1/0.75 − 1, i.e. a fraction of a percent."""
    from rotor_sim.baseline import baseline_rotor
    from rotor_sim.faults import FaultSpec, apply_faults
    blade = apply_faults(baseline_rotor(), [FaultSpec("torsion_crack")], 0.1).blades[0]
    crack = blade.stiffness_changes[0]
    x = np.linspace(crack.r_start_m, crack.r_end_m, 201)
    e, R = blade.hinge_offset_m, blade.radius_m
    y = np.linspace(e, R, 200001)
    share = (np.trapezoid(1 / blade.sections.at(x)["gj_n_m2"], x)
             / np.trapezoid(1 / blade.sections.at(y)["gj_n_m2"], y))
    assert pp.torsion_compliance_change(blade) == pytest.approx(share * (1 / 0.75 - 1), rel=1e-3)
    assert 0.001 < pp.torsion_compliance_change(blade) < 0.01
    assert pp.flap_compliance_change(blade) == 0.0
    assert 0 < pp.torsion_compliance_change(blade, with_pitch_link=True) < \
        pp.torsion_compliance_change(blade)


@pytest.mark.slow
def test_blade_contributions_add_up_to_the_hub(fault_study):
    for sol in [fault_study.baseline] + [c.solution for c in fault_study.cases]:
        hub = np.concatenate([sol.loads.hub_force_n, sol.loads.hub_moment_n_m], axis=-1)
        parts = pp.blade_hub_contributions(sol)
        np.testing.assert_allclose(parts.sum(0), hub, rtol=0, atol=1e-9 * np.abs(hub).max())
        # a blade's vertical force is its own root vertical shear
        np.testing.assert_array_equal(parts[..., 2], sol.loads.root_shear_n[..., 2])


@pytest.mark.slow
def test_hub_4p_fz_change_is_bounded_by_the_damaged_blades_own_shear(fault_study):
    """The fixed-frame 4/rev Fz is the sum of the blades' 4/rev vertical shears: a fault
    moves it by its damaged blade(s)' own 4/rev shear change plus what the re-trim does to
    the other blades, and for a single damaged blade that re-trim part is tiny."""
    lb = 1 / units.TO_PAPER["force"]
    base = fault_study.baseline
    zb = base.loads.root_shear_n[..., 2]
    for case in fault_study.cases:
        sol = case.solution
        zd = sol.loads.root_shear_n[..., 2]

        def phasor(x):
            m, p = harmonics(x, 4)
            return m[..., 4] * np.exp(-1j * p[..., 4])

        dz = np.abs(phasor(zd) - phasor(zb))                     # (Nb,) each blade's own
        hit = np.zeros(dz.size, bool)
        hit[np.asarray(case.spec.blades) - 1] = True
        hub_change = abs(sol.harmonics("hub_fz", 4)[0][4] - base.harmonics("hub_fz", 4)[0][4])
        assert hub_change <= dz[hit].sum() + dz[~hit].sum() + 1e-9, case.label
        if len(case.spec.blades) == 1:
            assert dz[~hit].sum() < 1.0 * lb, case.label      # re-trim barely moves the others
            assert hub_change <= dz[hit].sum() + 1.0 * lb, case.label
        bb = pp.blade_bound(fault_study, case, "hub_fz", 4)
        assert bb.damaged_change == pytest.approx(dz[hit].sum(), rel=1e-9, abs=1e-12)
        assert abs(bb.hub_change) == pytest.approx(hub_change, rel=1e-9, abs=1e-12)
    # the documented figures: ≈ 46 lb per blade of the rotor's ≈ 185 lb
    per_blade = harmonics(zb, 4)[0][:, 4] / lb
    np.testing.assert_allclose(per_blade, per_blade[0], rtol=1e-9)
    assert base.harmonics("hub_fz", 4)[0][4] / lb == pytest.approx(4 * per_blade[0], rel=1e-9)


@pytest.mark.slow
def test_single_blade_1p_hub_fz_is_the_blade_difference(fault_study):
    for case in fault_study.cases:
        h = pp.hub_1p(fault_study, case)
        if len(case.spec.blades) == 1:
            assert h["fz_from_blades"] == pytest.approx(h["hub_fz"][0], rel=1e-6, abs=1e-6)
        else:           # two opposite blades alike: no odd harmonics at all
            assert all(h[ch][0] < 1e-6 for ch in ("hub_fx", "hub_fy", "hub_fz"))


@pytest.mark.slow
def test_committed_comparison_matches_the_physics(fault_study):
    """docs/paper_comparison.md is what the generator writes now (rerun `rotor_tables`)."""
    committed = (DOCS / "paper_comparison.md").read_text(encoding="utf-8")
    diff = text_differences(committed, pcm.markdown_comparison(fault_study), COMPARISON_RTOL)
    assert not diff, ("docs/paper_comparison.md is out of date (regenerate with "
                      "`rotor_tables`):\n" + "\n".join(diff[:10]))


@pytest.mark.slow
def test_every_disagreement_has_a_computed_cause(fault_study):
    rows = pc.compare(fault_study, pc.load_stated_results())
    causes = [pc.cause_of(r) for r in rows]
    assert all((c is None) == r.agrees for c, r in zip(causes, rows))
    assert "unexplained" not in causes
    counts = pc.summary_counts(rows)
    assert sum(counts.values()) == len(rows) == 51 + 81


@pytest.mark.slow
def test_rotor_tables_writes_the_comparison(tmp_path, capsys):
    from rotor_sim.cli.tables import main
    assert main(["--out", str(tmp_path), "--no-plots", "--quiet"]) == 0
    assert "paper_comparison.md" in capsys.readouterr().out
    written = (tmp_path / "paper_comparison.md").read_text(encoding="utf-8")
    diff = text_differences((DOCS / "paper_comparison.md").read_text(encoding="utf-8"), written,
                            COMPARISON_RTOL)
    assert not diff, "\n".join(diff[:10])
