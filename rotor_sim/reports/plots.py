"""Figures of a fault study: tip response against azimuth and hub-load harmonic bars.

Matplotlib is imported inside the functions (Agg backend), so the physics imports fast.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import units
from ..api import HUB_CHANNELS
from ..change_classes import thresholds_si
from ..fault_study import FaultCase, FaultStudy

_TIP = (("tip_flap", "tip flap w (in)"), ("tip_lag", "tip lag v (in)"),
        ("tip_twist", "tip elastic twist φ (deg)"))


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def fault_figure(study: FaultStudy, case: FaultCase, path: Path, dpi: int = 80) -> Path:
    """Tip flap/lag/torsion of the damaged blade (baseline vs damaged) and hub harmonics."""
    plt = _pyplot()
    base, dmg, k = study.baseline, case.solution, case.damaged_blade - 1
    psi = np.rad2deg(base.psi)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.4))
    for ax, (ch, label) in zip(axes[0], _TIP):
        f = units.TO_PAPER[("angle" if ch == "tip_twist" else "length")]
        ax.plot(psi, base.channel(ch)[k] * f, "k-", lw=1.2, label="undamaged")
        ax.plot(psi, dmg.channel(ch)[k] * f, "r--", lw=1.2, label=f"blade {k + 1} damaged")
        ax.set_xlabel("blade-1 azimuth ψ (deg)")
        ax.set_ylabel(label)
        ax.set_xlim(0, 360)
        ax.set_xticks(range(0, 361, 90))
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    n = np.arange(9)
    for ax, group, title in ((axes[1, 0], HUB_CHANNELS[:3], "hub forces (lb)"),
                             (axes[1, 1], HUB_CHANNELS[3:], "hub moments (lb-in)")):
        for j, ch in enumerate(group):
            c = case.changes[ch]
            f = units.TO_PAPER[c.kind]
            ax.bar(n + (j - 1) * 0.27, c.dmg_mag * f, width=0.27, label=ch[4:].upper())
        lo, hi = (thresholds_si(case.changes[group[0]].kind)[i] * units.TO_PAPER[
            case.changes[group[0]].kind] for i in (0, 1))
        ax.axhline(lo, color="0.5", ls=":", lw=1)
        ax.axhline(hi, color="0.3", ls="--", lw=1)
        ax.set_yscale("symlog", linthresh=lo / 10)
        ax.set_xticks(n)
        ax.set_xlabel("harmonic (/rev)  — lines: Table 2 moderate / significant")
        ax.set_title(f"damaged rotor {title}", fontsize=9)
        ax.legend(fontsize=7)
    ax = axes[1, 2]
    names, vals = [], []
    for ch, c in case.changes.items():
        ratio = np.abs(c.delta_mag) / thresholds_si(c.kind)[0]
        names.append(ch)
        vals.append(ratio.max())
    order = np.argsort(vals)
    ax.barh(np.array(names)[order], np.array(vals)[order], color="tab:orange")
    ax.axvline(1.0, color="0.5", ls=":")
    ax.axvline(2.0, color="0.3", ls="--")
    ax.set_xscale("log")
    ax.set_xlabel("largest |Δ| / Table 2 moderate threshold")
    ax.tick_params(axis="y", labelsize=7)
    s = case.spec
    fig.suptitle(f"{s.kind} (magnitude {s.magnitude:g}, blade(s) {', '.join(map(str, s.blades))})"
                 f" — μ = {study.flight.advance_ratio}, re-trimmed", fontsize=11)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def crack_figure(damages, ratios, path: Path, location_over_r: float = 0.3, dpi: int = 90) -> Path:
    """The paper's Fig. 2 trend: normalised non-rotating frequencies against crack damage."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for j, (name, style) in enumerate((("flap", "b-o"), ("lag", "r-s"), ("torsion", "g-^"))):
        ax.plot(damages, ratios[:, j], style, ms=3, lw=1.2, label=f"first {name}")
    ax.set_xlabel("crack damage D (fraction of stiffness lost over 1 % of R)")
    ax.set_ylabel("non-rotating frequency / undamaged")
    ax.set_title(f"Crack at x = {location_over_r} "
                 "(cantilevered blade, EI_flap, EI_lag, GJ reduced)",
                 fontsize=9)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
