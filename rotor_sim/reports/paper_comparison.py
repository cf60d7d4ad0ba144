"""What the paper states against what this model gives.

The reference ``paper_stated_results.md`` (in the package's ``config/`` folder, with its
source: the paper's results prose, classes after its Table 2) lists every result the paper's
prose states per fault at μ = 0.3, C_T/σ = 0.0726: channel, harmonic, Table 2 class and
direction of the change. :func:`parse_stated_results` reads it; :func:`compare` gives, for
each stated cell, the model's change (in the paper's units, as :mod:`rotor_sim.reports.tables`
reports it), its Table 2 class and direction, and whether they agree.
:func:`rotor_sim.paper_comparison_markdown.markdown_comparison` writes
``docs/paper_comparison.md`` with every disagreement explained by numbers this package
computes (``rotor_tables`` regenerates it), in
:mod:`rotor_sim.paper_comparison_markdown`, from the per-blade physics of
:mod:`rotor_sim.paper_physics`.

How cells are counted: every table row naming one channel and one harmonic is one *stated
cell* (51 in the reference). A row "all tip channels … negligible" is expanded to the tip
channels of Table 3 (:data:`~rotor_sim.fault_study.TIP_CHANNELS`) × the harmonics 0–8 the
tables grade (:data:`TABLE_HARMONICS`): 27 *expanded cells* per statement.

The physics behind most disagreements is exact bookkeeping of the force summation
(:mod:`rotor_sim.loads`): the fixed-frame hub load is the sum over the blades of each blade's
contribution, ``F_hub(ψ) = Σ_b f_b(ψ)``, so at n/rev the hub changes by the sum of the blades'
own n/rev changes. A single damaged blade moves the 4/rev hub loads by no more than its own
4/rev contribution change (plus what re-trim changes on the other blades), and its vertical
contribution is its own root vertical shear; its in-plane contributions are its 3/rev and
5/rev rotating-frame loads, turned into the hub frame by cos ψ_b and sin ψ_b.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from .. import units
from ..api import HUB_CHANNELS
from ..change_classes import (
    CLASS_NAMES,
    MODERATE,
    NEGLIGIBLE,
    SIGNIFICANT,
)
from ..fault_study import TIP_CHANNELS, FaultCase, FaultStudy
from ..harmonics import MAX_HARMONIC
from .paper_physics import NONLINEAR_DOF

#: the reference file of stated results (in the package config folder)
REFERENCE_FILE = "paper_stated_results.md"
#: the paper's flight condition of every stated result (advance ratio, C_T/σ)
PAPER_FLIGHT_CONDITION = (0.3, 0.0726)
#: the paper's track split: the mistracked blades "flap 1.5 in. higher" (in)
PAPER_TRACK_SPLIT_RISE_IN = 1.5
#: the paper's freeplay onset φs is "about half of the steady elastic twist"
PAPER_TWIST_PER_FREEPLAY = 2.0
#: harmonics the diagnostic tables grade (0 = steady)
TABLE_HARMONICS = tuple(range(MAX_HARMONIC + 1))
#: the paper's channel symbols -> this package's channel names
PAPER_CHANNELS = {"Fx": "hub_fx", "Fy": "hub_fy", "Fz": "hub_fz",
                  "Mx": "hub_mx", "My": "hub_my", "Mz": "hub_mz",
                  "tip_flap": "tip_flap", "tip_lag": "tip_lag", "tip_twist": "tip_twist"}
#: the row channel that stands for every tip channel (expanded)
ALL_TIP = "all tip channels"
CLASS_BY_NAME = {"negligible": NEGLIGIBLE, "moderate": MODERATE, "significant": SIGNIFICANT}
#: directions: rise, fall, a change of unstated direction, no direction (negligible)
RISE, FALL, EITHER, NONE = "+", "−", "?", "–"
_DIRECTIONS = {"+": RISE, "−": FALL, "-": FALL, "?": EITHER, "–": NONE, "": NONE}
#: verdicts of a cell, mutually exclusive, in the order the summary counts them
VERDICTS = ("agree", "model_negligible", "class", "direction")
VERDICT_TEXT = {"agree": "agree",
                "model_negligible": "disagree: the model's change is negligible",
                "class": "disagree in class",
                "direction": "disagree in direction only"}

_ROW = re.compile(r"^\|\s*`(?P<fault>[a-z_]+)`\s*\|(?P<rest>.*)\|\s*$")


@dataclass(frozen=True)
class StatedCell:
    """One result the paper states: ``channel`` (this package's name), ``harmonic``
    (0 = steady), Table 2 class (:data:`CLASS_BY_NAME` key) and direction (``+``, ``−``,
    ``?`` or ``–``). ``line`` is the reference file's line (1-based); ``expanded`` is true
    for a cell of an "all tip channels" row."""

    fault: str
    channel: str
    harmonic: int
    paper_class: str
    direction: str
    line: int
    expanded: bool = False


def reference_dir() -> Path:
    """The folder holding :data:`REFERENCE_FILE`: the package's ``config/`` folder
    (:func:`rotor_sim.baseline.config_dir`, which ``$SH60_ROTOR_CONFIG`` overrides). The
    paper's stated results are facts of the paper, committed with the package: nothing is
    read from outside the checkout or the install."""
    from ..baseline import config_dir
    d = config_dir()
    if not (d / REFERENCE_FILE).is_file():
        raise FileNotFoundError(f"{REFERENCE_FILE} not found in the config folder {d}")
    return d


def reference_path() -> Path:
    """Path of the paper's stated results (see :func:`reference_dir`)."""
    return reference_dir() / REFERENCE_FILE


def parse_stated_results(text: str) -> list[StatedCell]:
    """Every stated cell of the reference's table, "all tip channels" rows expanded.

    Rows are ``| `fault` | channel | harmonic | class | direction |``. Raises
    ``ValueError`` naming the line for an unknown channel, class or direction, or a
    harmonic outside :data:`TABLE_HARMONICS`.
    """
    from ..faults import FAULT_KINDS
    cells = []
    for i, raw in enumerate(text.splitlines(), start=1):
        m = _ROW.match(raw.strip())
        if not m:
            continue
        parts = [p.strip() for p in m["rest"].split("|")]
        if len(parts) != 4:
            raise ValueError(f"line {i}: expected 5 columns, got {len(parts) + 1}: {raw!r}")
        fault, (channel, harmonic, cls, direction) = m["fault"], parts
        if fault not in FAULT_KINDS:
            raise ValueError(f"line {i}: unknown fault {fault!r}")
        if cls not in CLASS_BY_NAME:
            raise ValueError(f"line {i}: unknown class {cls!r}; valid: {', '.join(CLASS_BY_NAME)}")
        if direction not in _DIRECTIONS:
            raise ValueError(f"line {i}: unknown direction {direction!r}")
        direction = _DIRECTIONS[direction]
        if channel == ALL_TIP:
            cells += [StatedCell(fault, ch, n, cls, direction, i, expanded=True)
                      for ch in TIP_CHANNELS for n in TABLE_HARMONICS]
            continue
        if channel not in PAPER_CHANNELS:
            raise ValueError(f"line {i}: unknown channel {channel!r}; valid: "
                             + ", ".join([*PAPER_CHANNELS, ALL_TIP]))
        try:
            n = int(harmonic)
        except ValueError:
            raise ValueError(f"line {i}: harmonic must be an integer, got {harmonic!r}") from None
        if n not in TABLE_HARMONICS:
            raise ValueError(f"line {i}: harmonic {n} outside {TABLE_HARMONICS[0]}–"
                             f"{TABLE_HARMONICS[-1]}")
        cells.append(StatedCell(fault, PAPER_CHANNELS[channel], n, cls, direction, i))
    return cells


def load_stated_results(path: Path | None = None) -> list[StatedCell]:
    """:func:`parse_stated_results` of the reference file (default :func:`reference_path`)."""
    return parse_stated_results(Path(path or reference_path()).read_text(encoding="utf-8"))


# ------------------------------------------------------------------ agreement
def direction_agrees(paper: str, model: str) -> bool:
    """Whether the model's direction (``+`` or ``−``) matches the paper's: ``?`` (a
    change of unstated direction) and ``–`` (no direction stated) match either."""
    if paper in (EITHER, NONE):
        return True
    return paper == model


def verdict(paper_class: str, paper_direction: str, model_class: str,
            model_direction: str) -> str:
    """One of :data:`VERDICTS` for a cell: ``agree`` (class and direction),
    ``model_negligible`` (the paper states a change, the model's is negligible), ``class``
    (other class differences) or ``direction`` (same class, opposite direction)."""
    for c in (paper_class, model_class):
        if c not in CLASS_BY_NAME:
            raise ValueError(f"unknown class {c!r}; valid: {', '.join(CLASS_BY_NAME)}")
    if paper_class == model_class:
        return "agree" if direction_agrees(paper_direction, model_direction) else "direction"
    if model_class == "negligible":
        return "model_negligible"
    return "class"


@dataclass(frozen=True)
class CellComparison:
    """A stated cell with the model's change: ``value`` in the paper's ``unit`` (signed
    magnitude change |A_n|(damaged) − |A_n|(baseline), steady part signed), its class,
    direction and the :func:`verdict`."""

    cell: StatedCell
    value: float
    unit: str
    model_class: str
    model_direction: str
    verdict: str

    @property
    def agrees(self) -> bool:
        return self.verdict == "agree"


def fault_case(study: FaultStudy, fault: str) -> FaultCase:
    """The case of ``study`` with the fault kind ``fault``.

    Raises
    ------
    KeyError
        When the study holds no such case (naming the ones it holds).
    """
    for c in study.cases:
        if c.spec.kind == fault:
            return c
    raise KeyError(f"the fault study holds no {fault!r} case; it holds "
                   + ", ".join(c.spec.kind for c in study.cases))


def compare(study: FaultStudy, cells: list[StatedCell]) -> list[CellComparison]:
    """The model's value, class, direction and verdict of every stated cell."""
    out = []
    for cell in cells:
        ch = fault_case(study, cell.fault).changes[cell.channel]
        d = float(ch.delta_mag[cell.harmonic])
        cls = CLASS_NAMES[int(ch.magnitude_class[cell.harmonic])]
        sign = RISE if d >= 0 else FALL
        out.append(CellComparison(cell, d * units.TO_PAPER[ch.kind],
                                  units.PAPER_UNIT[ch.kind], cls, sign,
                                  verdict(cell.paper_class, cell.direction, cls, sign)))
    return out


def summary_counts(rows: list[CellComparison]) -> dict:
    """Counts per :data:`VERDICTS` (all keys present)."""
    return {v: sum(r.verdict == v for r in rows) for v in VERDICTS}


# ------------------------------------------------------------------ causes
#: cause id -> heading, in the order the document gives them
CAUSES = {
    "blade_sum": "A single blade's share of the 4/rev hub loads (the blade-sum bound)",
    "stiffness": "A local or small stiffness loss hardly moves the tip",
    "imbalance": "The moved balance weight hardly twists the blade",
    "root_element": "Freeplay and friction: laws and magnitudes the paper leaves open",
    "track_split": "Track split: the mistracked blade's steady lag",
    "unexplained": "Not explained by a computation here",
}
STIFFNESS_KINDS = ("torsion_crack", "bending_crack", "compound_crack", "stiffness_defect",
                   "manufacturing_defect")


def cause_of(row: CellComparison) -> str | None:
    """The :data:`CAUSES` key explaining a disagreeing cell (``None`` when it agrees)."""
    if row.agrees:
        return None
    c = row.cell
    lower = CLASS_BY_NAME[row.model_class] < CLASS_BY_NAME[c.paper_class]
    if c.channel in HUB_CHANNELS and c.harmonic == 4 and lower:
        return "blade_sum"
    if c.channel in TIP_CHANNELS:
        if c.fault in STIFFNESS_KINDS:
            return "stiffness"
        if c.fault == "chordwise_imbalance":
            return "imbalance"
        if c.fault in NONLINEAR_DOF:
            return "root_element"
        if c.fault == "track_split":
            return "track_split"
    return "unexplained"


__all__ = ["ALL_TIP", "CAUSES", "CLASS_BY_NAME", "CellComparison", "PAPER_CHANNELS",
           "PAPER_FLIGHT_CONDITION", "PAPER_TRACK_SPLIT_RISE_IN", "PAPER_TWIST_PER_FREEPLAY",
           "REFERENCE_FILE", "STIFFNESS_KINDS", "StatedCell", "TABLE_HARMONICS", "VERDICTS",
           "VERDICT_TEXT", "cause_of", "compare", "direction_agrees", "fault_case",
           "load_stated_results", "parse_stated_results", "reference_dir", "reference_path",
           "summary_counts", "verdict"]
