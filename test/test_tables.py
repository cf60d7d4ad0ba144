"""The diagnostic tables: Table 2 notation, raw exports, and the committed tables are current."""
import csv
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from rotor_sim import units
from rotor_sim.change_classes import (
    MODERATE,
    NEGLIGIBLE,
    NOT_APPLICABLE,
    SIGNIFICANT,
    HarmonicChange,
    classify,
    thresholds_si,
    wrap_deg,
)
from rotor_sim.reports.tables import TABLES, markdown_table, raw_csv, raw_json

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _change(kind, base, dmg, base_ph=None, dmg_ph=None):
    n = len(base)
    z = np.zeros(n)
    return HarmonicChange("x", kind, np.array(base, float), z if base_ph is None else
                          np.array(base_ph, float), np.array(dmg, float),
                          z if dmg_ph is None else np.array(dmg_ph, float))


@pytest.mark.parametrize("kind, paper", [("length", (0.25, 0.5)), ("angle", (0.25, 0.5)),
                                         ("force", (170, 340)), ("moment", (2500, 5000))])
def test_table2_thresholds_exactly_in_si(kind, paper):
    lo, hi = thresholds_si(kind)
    f = units.TO_PAPER[kind]
    assert lo * f == pytest.approx(paper[0], rel=1e-12)
    assert hi * f == pytest.approx(paper[1], rel=1e-12)


def test_classification_boundaries_follow_table2():
    t = (170.0, 340.0)
    assert list(classify([0, 169.999, 170, 255, 340, 340.001, -400], t)) == [
        NEGLIGIBLE, NEGLIGIBLE, MODERATE, MODERATE, MODERATE, SIGNIFICANT, SIGNIFICANT]


def test_cell_notation():
    lb = 1 / units.TO_PAPER["force"]      # one pound in newtons
    c = _change("force", [1000 * lb, 0, 300 * lb, 0, 200 * lb],
                [1000 * lb, 400 * lb, 100 * lb, 0, 200 * lb])
    assert c.cell() == "1-●+ 2-○−"
    assert _change("force", [0, 10 * lb], [0, 20 * lb]).cell() == "~"
    # the steady part is compared with its sign: mean moving from +100 to -300 lb falls 400
    s = _change("force", [100 * lb, 0], [300 * lb, 0], [0, 0], [np.pi, 0])
    assert s.delta_mag[0] == pytest.approx(-400 * lb)
    assert s.cell() == "0-●−"


def test_phase_is_graded_only_where_the_harmonic_is_present():
    lb = 1 / units.TO_PAPER["force"]
    c = _change("force", [0, 500 * lb, 1 * lb], [0, 500 * lb, 400 * lb],
                [0, 0, 0], [0, np.deg2rad(20), np.deg2rad(90)])
    assert list(c.phase_class) == [NOT_APPLICABLE, MODERATE, NOT_APPLICABLE]
    assert c.cell("phase") == "1-○+"
    assert wrap_deg(350.0) == pytest.approx(-10.0) and wrap_deg(-180.0) == 180.0


@pytest.mark.slow
def test_raw_exports_hold_every_number(fault_study):
    rows = list(csv.DictReader(io.StringIO(raw_csv(fault_study))))
    n_channels = len(fault_study.cases[0].changes)
    assert len(rows) == 12 * n_channels * 9
    doc = json.loads(raw_json(fault_study))
    assert len(doc["rows"]) == len(rows)
    r = next(r for r in doc["rows"] if r["fault"] == "chordwise_imbalance"
             and r["channel"] == "hub_fz" and r["harmonic"] == 1)
    assert r["delta_mag_paper"] == pytest.approx(r["delta_mag_si"] / units.LBF_N, rel=1e-6)
    assert r["magnitude_class"] in ("negligible", "moderate", "significant")


@pytest.mark.slow
def test_committed_tables_match_the_physics(fault_study):
    """docs/diagnostic_tables.md is regenerated when the physics changes (run rotor_tables)."""
    text = (DOCS / "diagnostic_tables.md").read_text()
    for title, channels, symbols in TABLES:
        fresh = markdown_table(fault_study, channels, symbols)
        assert fresh in text, (f"{title} in docs/diagnostic_tables.md is out of date: "
                               "regenerate with `rotor_tables`")


@pytest.mark.slow
def test_tables_cli_writes_everything(tmp_path):
    from rotor_sim.cli.tables import main
    assert main(["--out", str(tmp_path), "--faults", "track_split", "--quiet"]) == 0
    md = (tmp_path / "diagnostic_tables.md").read_text()
    assert "`track_split`" in md and "Table 4" in md
    assert re.search(r"2-[○●]\+", md)                       # the 2/rev rise of a track split
    assert (tmp_path / "plots" / "track_split.png").stat().st_size > 10_000
    assert (tmp_path / "plots" / "crack_frequencies.png").exists()
    assert (tmp_path / "diagnostic_tables.csv").read_text().count("\n") == 1 + 12 * 9
