"""``docs/paper_comparison.md``: the paper's stated results against the model
(:mod:`rotor_sim.paper_comparison`), every disagreement explained by numbers of
:mod:`rotor_sim.paper_physics`, rendered as Markdown (:func:`markdown_comparison`) and
written by ``rotor_tables`` (:func:`write_comparison`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import units
from ..api import CHANNEL_KIND, HUB_CHANNELS
from ..change_classes import CLASS_NAMES, THRESHOLDS_PAPER, classify
from ..fault_study import TIP_CHANNELS, FaultStudy
from .paper_comparison import (
    CAUSES,
    PAPER_CHANNELS,
    PAPER_FLIGHT_CONDITION,
    PAPER_TRACK_SPLIT_RISE_IN,
    PAPER_TWIST_PER_FREEPLAY,
    REFERENCE_FILE,
    STIFFNESS_KINDS,
    TABLE_HARMONICS,
    VERDICT_TEXT,
    VERDICTS,
    CellComparison,
    StatedCell,
    cause_of,
    compare,
    fault_case,
    load_stated_results,
    summary_counts,
)
from .paper_physics import (
    HUB_INDEX,
    blade_bound,
    blade_hub_contributions,
    elastic_steady_tip,
    flap_compliance_change,
    frequency_changes,
    hub_1p,
    lag_compliance_change,
    phasors,
    root_element_facts,
    rotating_sidebands,
    torsion_compliance_change,
)

__all__ = ["COMPARISON_FILE", "markdown_comparison", "write_comparison"]

# ------------------------------------------------------------------ the document
_SYM = {"negligible": "~", "moderate": "○", "significant": "●"}
_LB, _LBIN = units.TO_PAPER["force"], units.TO_PAPER["moment"]
_IN, _DEG = units.TO_PAPER["length"], units.TO_PAPER["angle"]
_NAME = {v: k for k, v in PAPER_CHANNELS.items()}


def _g(x: float, digits: int = 3, floor: float = 0.0) -> str:
    """A number to ``digits`` significant figures, a true minus sign, no '-0'; ``0`` when
    ``|x| < floor`` (round-off of a quantity that is zero by symmetry)."""
    t = f"{x:.{digits}g}"
    if float(t) == 0.0 or abs(x) < floor:
        t = "0"
    return t.replace("-", "−")


def _pct(x: float) -> str:
    return f"{_g(100 * x)} %"


def _to_paper(channel: str, x_si: float) -> float:
    return x_si * units.TO_PAPER[CHANNEL_KIND[channel]]


def _unit(channel: str) -> str:
    return units.PAPER_UNIT[CHANNEL_KIND[channel]]


def _cell_row(i: int, r: CellComparison) -> str:
    c = r.cell
    cause = cause_of(r)
    return (f"| {i} | `{c.fault}` | {_NAME[c.channel]} | {c.harmonic} | "
            f"{c.paper_class} {c.direction} | {_g(r.value)} {r.unit} | "
            f"{r.model_class} {r.model_direction} | {VERDICT_TEXT[r.verdict]} | "
            + ("–" if cause is None else f"[{cause}](#cause-{cause.replace('_', '-')})") + " |")


def _blade_sum_section(study: FaultStudy, rows: list[CellComparison]) -> list[str]:
    base = study.baseline
    contrib = blade_hub_contributions(base)
    nb = contrib.shape[0]
    fz_blade = float(abs(phasors(contrib[0, :, HUB_INDEX["hub_fz"]], 4))) * _LB
    fz_hub = float(base.harmonics("hub_fz", 4)[0][4]) * _LB
    f_mod = THRESHOLDS_PAPER["force"][0]
    weight_lb = None
    try:
        from ..baseline import baseline_aircraft
        weight_lb = baseline_aircraft().weight_n * _LB
    except (FileNotFoundError, KeyError):
        pass
    per = []
    for ch in HUB_CHANNELS:
        a = float(abs(phasors(contrib[0, :, HUB_INDEX[ch]], 4)))
        hub = float(base.harmonics(ch, 4)[0][4])
        thr = THRESHOLDS_PAPER[CHANNEL_KIND[ch]][0]
        per.append(f"| {_NAME[ch]} | {_g(_to_paper(ch, hub))} {_unit(ch)} | "
                   f"{_g(_to_paper(ch, a))} {_unit(ch)} | {_g(thr)} {_unit(ch)} | "
                   f"{_g(thr / _to_paper(ch, a))}× |")
    out = [
        "The force summation (this package's `rotor_sim/loads.py`, the paper's own method: "
        "\"fixed frame hub loads are calculated by summing the contributions of individual "
        "blades\") makes every hub load the sum over the blades of each blade's own "
        "contribution, F_hub(ψ) = Σ_b f_b(ψ). Hence at n/rev the hub changes by the sum of the "
        "blades' own n/rev changes, and a single damaged blade moves a 4/rev hub load by at "
        "most its own 4/rev change plus what the re-trim changes on the other blades. The "
        "vertical force of a blade is its root vertical shear and its yaw moment its lead "
        "shear times the hinge offset less its lag-hinge moment, the same harmonic in both "
        "frames; its in-plane forces and its roll and pitch "
        "moments are its rotating-frame loads turned by cos ψ_b and sin ψ_b, so their 4/rev "
        "hub parts come from the blade's 3/rev and 5/rev loads only.",
        "",
        f"In the undamaged rotor each of the {nb} blades carries {_g(fz_blade)} lb of 4/rev "
        f"vertical shear, and the hub's 4/rev Fz is their in-phase sum, {_g(fz_hub)} lb. A "
        f"moderate ({_g(f_mod)} lb) change of the hub 4/rev Fz by one blade needs that blade's "
        f"own 4/rev shear to change by {_g(f_mod / fz_blade)}× its undamaged value. The same "
        "for every hub channel (one blade's undamaged 4/rev contribution and the change it "
        "needs to make a moderate hub change alone):",
        "",
        "| hub 4/rev | rotor | one blade | moderate from | change needed |",
        "|---|---|---|---|---|",
        *per,
        "",
        "What the model's damaged blade does, per stated 4/rev cell (paper units): the graded "
        "hub change |A₄|(damaged) − |A₄|(baseline); |ΔX₄| the phasor changes of the hub, of "
        "the damaged blade(s)' own contribution and of the other blades' (re-trim); the "
        "damaged blade's relative change; and the undamaged per-blade 4/rev load that this "
        "relative change would need to reach the moderate threshold — what a different "
        "baseline (a free wake's stronger higher-harmonic airloads, say) would have to "
        "provide"
        + (f", against the aircraft's weight of {_g(weight_lb)} lb." if weight_lb else "."),
        "",
        "| fault | channel | hub Δ graded | hub \\|ΔX₄\\| | damaged blade(s) \\|ΔX₄\\| | "
        "other blades \\|ΔX₄\\| | relative change | per-blade baseline needed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    worst, n_force, n_heavy, least, least_stiff = 0.0, 0, 0, float("inf"), float("inf")
    for r in rows:
        c = r.cell
        case = fault_case(study, c.fault)
        bb = blade_bound(study, case, c.channel, c.harmonic)
        u = _unit(c.channel)
        rel = bb.damaged_change / bb.baseline_per_blade
        thr = THRESHOLDS_PAPER[CHANNEL_KIND[c.channel]][0]
        need = thr / rel if rel > 0 else float("inf")
        worst = max(worst, bb.bound * units.TO_PAPER[CHANNEL_KIND[c.channel]] / thr)
        factor = need / _to_paper(c.channel, bb.baseline_per_blade)
        least = min(least, factor)
        if c.fault in STIFFNESS_KINDS:
            least_stiff = min(least_stiff, factor)
        if CHANNEL_KIND[c.channel] == "force":
            n_force += 1
            n_heavy += bool(weight_lb and need > weight_lb)
        out.append(f"| `{c.fault}` | {_NAME[c.channel]} | {_g(_to_paper(c.channel, bb.hub_change))}"
                   f" {u} | {_g(_to_paper(c.channel, bb.hub_phasor_change))} {u} | "
                   f"{_g(_to_paper(c.channel, bb.damaged_change))} {u} | "
                   f"{_g(_to_paper(c.channel, bb.others_change))} {u} | {_pct(rel)} | "
                   f"{_g(need)} {u} |")
    out += [
        "",
        f"In every one of these cells the bound (damaged plus other blades' |ΔX₄|) is at "
        f"most {_pct(worst)} of the moderate threshold: the hub cannot show what the blades "
        "do not carry. The bound holds for any wake or airload model. A free wake would "
        "change the baseline's per-blade 4/rev loads, but the last column shows that the "
        "model's relative blade changes would need per-blade baselines at least "
        f"{_g(least)}× the undamaged model's"
        + (f"; for the stiffness faults, whose effect scales with the load they carry, at "
           f"least {_g(least_stiff)}×" if np.isfinite(least_stiff) else "")
        + (f"; for {n_heavy} of the {n_force} force cells more than the aircraft's weight."
           if weight_lb else "."),
    ]
    # the in-plane sidebands and the crack's torsional compliance
    inplane = [r for r in rows if r.cell.channel in ("hub_fx", "hub_fy", "hub_mx", "hub_my")]
    if inplane:
        out += ["", "The in-plane cells come from the damaged blade's own 3/rev and 5/rev "
                "rotating-frame loads (|ΔX| of the 3/rev, 5/rev harmonics):", "",
                "| fault | radial shear (lb) | lead shear (lb) | hinge flap moment e·S_z − M_β "
                "(lb-in) |", "|---|---|---|---|"]
        for fault in dict.fromkeys(r.cell.fault for r in inplane):
            sb = rotating_sidebands(study, fault_case(study, fault))
            out.append(f"| `{fault}` | {_g(sb['radial shear'][0] * _LB)}, "
                       f"{_g(sb['radial shear'][1] * _LB)} | {_g(sb['lead shear'][0] * _LB)}, "
                       f"{_g(sb['lead shear'][1] * _LB)} | "
                       f"{_g(sb['hinge flap moment'][0] * _LBIN)}, "
                       f"{_g(sb['hinge flap moment'][1] * _LBIN)} |")
    cracks = [c for c in study.cases if c.spec.kind in STIFFNESS_KINDS]
    if cracks:
        kinds = base.mode_kinds
        out += ["", "Why the stiffness faults move their blade so little: the compliance of the "
                "damaged blade (hinge to tip; torsion ∫dx/GJ, flap and lag the cantilever tip "
                "compliance ∫(R−x)²/EI dx) and its rotating frequencies (first torsion, first "
                "elastic flap, second lag), computed on the blade the study solved:", "",
                "| fault | setting | torsion compliance | flap compliance | lag compliance | "
                "torsion frequency | flap 2 frequency | lag 2 frequency |",
                "|---|---|---|---|---|---|---|---|"]
        i_t = kinds.index("torsion")
        i_f = [i for i, k in enumerate(kinds) if k == "flap"][1]
        i_l = [i for i, k in enumerate(kinds) if k == "lag"][1]
        for case in cracks:
            bl = case.solution.rotor.blades[case.damaged_blade - 1]
            fr = frequency_changes(study, case)
            s = case.spec
            loc = "whole span" if s.location is None else f"x/R {s.location:g}"
            out.append(f"| `{s.kind}` | {s.magnitude:g} lost, {loc} | "
                       f"{_pct(torsion_compliance_change(bl))} | "
                       f"{_pct(flap_compliance_change(bl))} | {_pct(lag_compliance_change(bl))} "
                       f"| {_pct(fr[i_t])} | {_pct(fr[i_f])} | {_pct(fr[i_l])} |")
        tc = next((c for c in cracks if c.spec.kind == "torsion_crack"), None)
        if tc is not None:
            bl = tc.solution.rotor.blades[tc.damaged_blade - 1]
            out += ["", f"A {_g(100 * tc.spec.magnitude)} % GJ loss over 1 % of the span "
                    f"raises the blade's torsional compliance by "
                    f"{_pct(torsion_compliance_change(bl))} (with the pitch-link spring in "
                    f"series {_pct(torsion_compliance_change(bl, with_pitch_link=True))}): its "
                    "twist, and every load that follows the twist, changes by that order, not "
                    "by the factor the stated hub cells need."]
    return out


def _tip_sections(study: FaultStudy, by_cause: dict) -> list[str]:
    out = []
    base = study.baseline
    el = elastic_steady_tip(base)
    if by_cause.get("stiffness"):
        out += ["", "## <a id=\"cause-stiffness\"></a>" + CAUSES["stiffness"], "",
                f"The cells: {_cells_list(by_cause['stiffness'])}.", "",
                "A stiffness change acts only on the blade's elastic deflection; the tip flap "
                "and lag of an articulated blade are mostly rigid rotation about the hinges. "
                f"The undamaged blade's steady elastic tip deflection is {_g(el['flap'] * _IN)}"
                f" in in flap and {_g(el['lag'] * _IN)} in in lag (tip minus hinge rotation). "
                "Even if it were all set by EI (a non-rotating cantilever; centrifugal "
                "stiffening makes the real share smaller), the compliance changes above would "
                "move it by:", "",
                "| fault | channel | compliance change × elastic deflection | model | "
                "moderate from |", "|---|---|---|---|---|"]
        for r in by_cause["stiffness"]:
            c = r.cell
            case = fault_case(study, c.fault)
            bl = case.solution.rotor.blades[case.damaged_blade - 1]
            if c.channel == "tip_flap":
                est = flap_compliance_change(bl) * el["flap"] * _IN
            elif c.channel == "tip_lag":
                est = lag_compliance_change(bl) * el["lag"] * _IN
            else:
                continue
            out.append(f"| `{c.fault}` | {_NAME[c.channel]} {c.harmonic}/rev | "
                       f"{_g(est)} in | {_g(r.value)} in | "
                       f"{_g(THRESHOLDS_PAPER['length'][0])} in |")
    if by_cause.get("imbalance"):
        ts = next((c for c in study.cases if c.spec.kind == "track_split"), None)
        ci = fault_case(study, "chordwise_imbalance")
        twist0 = float(ci.changes["tip_twist"].delta_mag[0]) * _DEG
        twist2 = float(ci.changes["tip_twist"].delta_mag[2]) * _DEG
        bl = ci.solution.rotor.blades[ci.damaged_blade - 1]
        out += ["", "## <a id=\"cause-imbalance\"></a>" + CAUSES["imbalance"], "",
                f"The cells: {_cells_list(by_cause['imbalance'])}.", "",
                f"Moving {ci.spec.magnitude:g} lb of a {_g(bl.total_mass_kg() / units.LB_KG)} "
                "lb blade from 0.2c behind to 0.2c ahead of the quarter chord at the tip changes "
                f"the damaged blade's steady tip twist by {_g(twist0)}° and its 2/rev twist by "
                f"{_g(twist2)}° in the model (moderate from "
                f"{_g(THRESHOLDS_PAPER['angle'][0])}°)."]
        if ts is not None:
            sens = float(ts.changes["tip_flap"].delta_mag[0]) * _IN / ts.spec.magnitude
            need = THRESHOLDS_PAPER["length"][1] / sens
            nose = "nose-down" if twist0 < 0 else "nose-up"
            out[-1] += (f" The model's own steady-flap sensitivity to blade pitch, from the "
                        f"track split (Δθ = {ts.spec.magnitude:g}° on the blade, re-trimmed): "
                        f"{_g(sens)} in per degree; the paper's significant (> "
                        f"{_g(THRESHOLDS_PAPER['length'][1])} in) steady flap rise needs about "
                        f"{_g(need)}° of effective pitch on the blade, against a {nose} tip "
                        f"twist of {_g(abs(twist0))}° ({_g(abs(twist0) / need)} of it, at the "
                        "tip only) that the weight produces.")
    if by_cause.get("root_element"):
        out += ["", "## <a id=\"cause-root-element\"></a>" + CAUSES["root_element"], "",
                f"The cells: {_cells_list(by_cause['root_element'])}.", "",
                "The paper gives these laws in a line each and a magnitude without a unit "
                "(friction μ = 300); this model's readings are stated in "
                "[faults.md](faults.md) (symmetric dead bands, 300 N m). What each fault "
                "does on its blade in the model (the fault's extra root moment, against the "
                "undamaged blade's 1/rev moment at that hinge — the lag damper, the pitch link, "
                "at the flap hinge the centrifugal restoring moment I_β Ω² β):", "",
                "| fault | dof | setting | undamaged 1/rev moment | fault moment 0, 1, 2/rev | "
                "fault 1/rev / undamaged 1/rev | undamaged blade inside the dead band |",
                "|---|---|---|---|---|---|---|"]
        from ..faults import FAULT_KINDS
        for fault in dict.fromkeys(r.cell.fault for r in by_cause["root_element"]):
            f = root_element_facts(study, fault_case(study, fault))
            inside = "–" if f.inside_band is None else _pct(f.inside_band)
            out.append(f"| `{fault}` | {f.dof} | {f.magnitude:g} {FAULT_KINDS[fault].unit} | "
                       f"{_g(f.baseline_moment_1p)} N m | "
                       + ", ".join(_g(a, floor=1e-6) for a in f.fault_moment)
                       + f" N m | {_pct(f.fault_moment[1] / f.baseline_moment_1p)} | "
                       f"{inside} |")
        lbin_nm = 1.0 / units.TO_PAPER["moment"]
        twist0 = float(study.cases[0].changes["tip_twist"].base_signed[0]) * _DEG
        pitch0 = float(np.mean(base.root_coordinates()["pitch"][0])) * _DEG
        fp = next((c for c in study.cases if c.spec.kind == "freeplay_pitch_control"), None)
        paper_twist = ("" if fp is None or fp.spec.magnitude is None else
                       f" (≈ {_g(PAPER_TWIST_PER_FREEPLAY * fp.spec.magnitude)}°)")
        mu = next((float(c.spec.magnitude) for c in study.cases
                   if c.spec.kind.startswith("friction") and c.spec.magnitude is not None), None)
        read = ("" if mu is None else f"Read as {_g(mu)} lb-in the friction moment would be "
                f"{_g(mu * lbin_nm)} N m, {_g(1 / lbin_nm)}× weaker. ")
        out += ["", read + "The direction "
                "of a freeplay change depends on where the dead band sits against the blade's "
                "steady deflection: the paper's steady elastic twist is about twice φs"
                f"{paper_twist}, the model's undamaged steady tip twist is {_g(twist0)}° and its "
                f"steady pitch-link deflection {_g(pitch0)}°, so its blade sits inside the "
                "band for the fraction above and the freeplay acts on both sides of it. These "
                "cells test readings of the fault laws more than the physics."]
    if by_cause.get("track_split"):
        ts = fault_case(study, "track_split")
        dv = float(ts.changes["tip_lag"].delta_mag[0]) * _IN
        dw = float(ts.changes["tip_flap"].delta_mag[0]) * _IN
        out += ["", "## <a id=\"cause-track-split\"></a>" + CAUSES["track_split"], "",
                f"The cells: {_cells_list(by_cause['track_split'])}.", "",
                f"The mistracked blade rises {_g(dw)} in (steady) and lags {_g(dv)} in in the "
                f"model: {_g(abs(dv / dw))} in of lag per inch of flap (the drag of its extra "
                f"pitch). The paper's blades rise {_g(PAPER_TRACK_SPLIT_RISE_IN)} in; at the "
                f"model's ratio that is {_g(PAPER_TRACK_SPLIT_RISE_IN * abs(dv / dw))} in of "
                "lag, still " + CLASS_NAMES[int(classify(PAPER_TRACK_SPLIT_RISE_IN * dv / dw,
                                                         THRESHOLDS_PAPER["length"]))]
                + "; the model's rise is larger than the paper's by the Prandtl–Glauert tip "
                "lift gain ([faults.md](faults.md), track split in hover)."]
    if by_cause.get("unexplained"):
        out += ["", "## <a id=\"cause-unexplained\"></a>" + CAUSES["unexplained"], "",
                f"The cells: {_cells_list(by_cause['unexplained'])}."]
    return out


def _cells_list(rows: list[CellComparison]) -> str:
    return ", ".join(f"`{r.cell.fault}` {_NAME[r.cell.channel]} {r.cell.harmonic}/rev"
                     for r in rows)


def _hub_1p_section(study: FaultStudy) -> list[str]:
    out = ["", "## 1/rev hub loads the paper does not mention", "",
           "Identical blades pass only the N_b/rev harmonics to the hub; a single dissimilar "
           "blade passes every harmonic, because the other blades' n/rev contributions no "
           "longer cancel it: at 1/rev the undamaged blades sum to minus one of them, so the "
           "hub 1/rev is the damaged blade's 1/rev load minus an undamaged blade's (column "
           "\"Fz from the blades\": that difference of their root vertical shears, which "
           "equals the hub's 1/rev Fz). The damaged rotor's 1/rev hub loads, paper units, "
           "with the Table 2 class (~ ○ ●):", "",
           "| fault | Fx (lb) | Fy (lb) | Fz (lb) | Mx (lb-in) | My (lb-in) | Mz (lb-in) | "
           "Fz from the blades (lb) |", "|---|---|---|---|---|---|---|---|"]
    n_visible, symmetric = 0, []
    for case in study.cases:
        h = hub_1p(study, case)
        floors = {ch: 1e-6 * THRESHOLDS_PAPER[CHANNEL_KIND[ch]][0] for ch in HUB_CHANNELS}
        if all(h[ch][0] < floors[ch] for ch in HUB_CHANNELS):
            symmetric.append(case.spec.kind)
        vis = any(h[ch][1] != "negligible" for ch in HUB_CHANNELS)
        n_visible += vis
        fz = "–" if "fz_from_blades" not in h else _g(h["fz_from_blades"])
        out.append(f"| `{case.spec.kind}` | "
                   + " | ".join(f"{_g(h[ch][0], floor=floors[ch])} {_SYM[h[ch][1]]}"
                                for ch in HUB_CHANNELS)
                   + f" | {fz} |")
    out += ["", f"{n_visible} of the {len(study.cases)} faults reach a moderate or significant "
            "1/rev hub load — the track-and-balance signature (the paper's own Table 2 "
            "thresholds are 1/rev vibration levels)."]
    if symmetric:
        out[-1] += (" Zero 1/rev (below 10⁻⁶ of the thresholds) for "
                    + ", ".join(f"`{k}`" for k in symmetric)
                    + ": two opposite blades changed alike keep the rotor symmetric under a "
                    "half turn, which cancels every odd harmonic.")
    return out


def markdown_comparison(study: FaultStudy, cells: list[StatedCell] | None = None) -> str:
    """``docs/paper_comparison.md``: summary counts, every stated cell, the causes of the
    disagreements with their computations, and the 1/rev hub loads. Deterministic (no
    timings), so the committed file can be checked against a fresh one."""
    cells = load_stated_results() if cells is None else cells
    rows = compare(study, cells)
    stated = [r for r in rows if not r.cell.expanded]
    expanded = [r for r in rows if r.cell.expanded]
    cs, ce = summary_counts(stated), summary_counts(expanded)
    f, o = study.flight, study.options
    n_statements = len({(r.cell.fault, r.cell.line) for r in expanded})
    out = [
        "# What the paper states against what this model gives",
        "",
        "Generated by `rotor_tables` (`rotor_sim/reports/paper_comparison.py`) from this package's "
        "physics and the paper's stated results (`config/" + REFERENCE_FILE
        + "`); do not edit by hand. The model is not tuned to the paper.",
        "",
        f"* Model: μ = {f.advance_ratio}, C_T/σ = {f.thrust_coefficient_over_solidity}, "
        f"{o.inflow} inflow, {o.aero} aerodynamics, {o.n_elements} beam elements, periodic "
        "solution of the nonlinear kinds by "
        + ", ".join(sorted(set(study.methods.values())) or ["harmonic_balance"])
        + "; each fault re-trimmed (the study of [diagnostic_tables.md](diagnostic_tables.md)). "
        "The paper: "
        "free wake (Scully–Johnson), Leishman–Beddoes, seven elements.",
        f"* Cells: each reference row naming a channel and a harmonic is one stated cell "
        f"({len(stated)}). Each of the {n_statements} \"all tip channels … negligible\" rows "
        f"(the cracks) is expanded to the {len(TIP_CHANNELS)} tip channels × the "
        f"{len(TABLE_HARMONICS)} harmonics 0–{TABLE_HARMONICS[-1]} the tables grade "
        f"({len(expanded)} expanded cells).",
        "* The model's value is the graded change |A_n|(damaged) − |A_n|(baseline) (steady "
        "part: the change of the signed mean) in the paper's units, as in the diagnostic "
        "tables; tip channels are of the damaged blade (blade 1). A cell agrees when the "
        "class and the direction agree; a direction '?' (not given by the paper) matches "
        "either.",
        "",
        "## Summary",
        "",
        "| verdict | stated cells | expanded cells |",
        "|---|---|---|",
        *[f"| {VERDICT_TEXT[v]} | {cs[v]} | {ce[v]} |" for v in VERDICTS],
        f"| total | {len(stated)} | {len(expanded)} |",
        "",
    ]
    by_cause: dict = {}
    for r in stated + expanded:
        k = cause_of(r)
        if k is not None:
            by_cause.setdefault(k, []).append(r)
    out += ["Disagreements by cause: " + ", ".join(
        f"[{CAUSES[k]}](#cause-{k.replace('_', '-')}) {len(by_cause[k])}"
        for k in CAUSES if k in by_cause) + ".", "",
        "## The stated cells", "",
        "| # | fault | channel | n | paper | model Δ | model | verdict | cause |",
        "|---|---|---|---|---|---|---|---|---|",
        *[_cell_row(i, r) for i, r in enumerate(stated, start=1)],
        "", "## The cracks' negligible tip response (expanded cells)", "",
        "| fault | cells | agree | largest change (fraction of its moderate threshold) |",
        "|---|---|---|---|"]
    for fault in dict.fromkeys(r.cell.fault for r in expanded):
        rs = [r for r in expanded if r.cell.fault == fault]
        frac = [abs(r.value) / THRESHOLDS_PAPER[CHANNEL_KIND[r.cell.channel]][0] for r in rs]
        big = rs[int(np.argmax(frac))]
        out.append(f"| `{fault}` | {len(rs)} | {sum(r.agrees for r in rs)} | "
                   f"{_NAME[big.cell.channel]} {big.cell.harmonic}/rev {_g(big.value)} "
                   f"{big.unit} ({_pct(max(frac))}) |")
    if by_cause.get("blade_sum"):
        out += ["", "## <a id=\"cause-blade-sum\"></a>" + CAUSES["blade_sum"], "",
                f"The cells ({len(by_cause['blade_sum'])}): "
                f"{_cells_list(by_cause['blade_sum'])}.", "",
                *_blade_sum_section(study, by_cause["blade_sum"])]
    out += _tip_sections(study, by_cause)
    out += _hub_1p_section(study)
    return "\n".join(out) + "\n"


#: the file :func:`write_comparison` writes
COMPARISON_FILE = "paper_comparison.md"


def write_comparison(study: FaultStudy, out_dir) -> tuple[Path | None, str]:
    """Write :data:`COMPARISON_FILE` into ``out_dir`` when ``study`` is at the paper's flight
    condition and holds every fault the reference states. Returns ``(path, message)``;
    ``path`` is ``None`` (and the message says why) when nothing was written."""
    f = study.flight
    if (f.advance_ratio, f.thrust_coefficient_over_solidity) != PAPER_FLIGHT_CONDITION:
        return None, (f"{COMPARISON_FILE} not written: the paper's results are at μ = "
                      f"{PAPER_FLIGHT_CONDITION[0]}, C_T/σ = {PAPER_FLIGHT_CONDITION[1]}")
    try:
        cells = load_stated_results()
    except FileNotFoundError as exc:
        return None, f"{COMPARISON_FILE} not written: {exc}"
    have = {c.spec.kind for c in study.cases}
    missing = sorted({c.fault for c in cells} - have)
    if missing:
        return None, (f"{COMPARISON_FILE} not written: the study lacks "
                      + ", ".join(missing))
    path = Path(out_dir) / COMPARISON_FILE
    path.write_text(markdown_comparison(study, cells), encoding="utf-8")
    return path, f"wrote {path}"
