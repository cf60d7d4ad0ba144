"""The report of a usage study (``rotor_study usage``): Markdown and a PNG from the records
alone (:func:`usage_report`), so ``rotor_study report DIR`` rewrites it.

Per mission: the flight (hours, revolutions), the time in each regime and the regime
accuracy against the mission's nominal segments, and per component the damage per flight
hour of its most used blade for every fault choice flown, with the ratio to the healthy
flight (the mean over the noise seeds); then the fleet roll-up: every flight of the study
added (Miner's rule is linear), damage per fleet hour per component.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from rotor_sim.wire import LOAD_CHANNELS

from ..usage.regimes import REGIME_NAMES
from ..usage.tracker import usage_key
from .report import REPORT_NAME, _fmt, _md_table, _meta_lines, _plt

#: the PNG of the report
USAGE_PNG = "usage_damage_rates.png"
#: the fault label of the healthy flights (the ratio's denominator)
HEALTHY = "none"


def _order(faults) -> list:
    return sorted(set(faults), key=lambda f: (f != HEALTHY, f))


def mission_rows(records) -> list[dict]:
    """Per mission (in name order): flight hours and revolutions, time per
    regime, regime accuracy (mean and least over its flights), damage per flight hour per
    component and fault choice (mean over seeds)."""
    rows = []
    for mission in sorted(set(records.mission)):
        d = records[records.mission == mission]
        rates = {f: {c: float(g[usage_key("damage_per_hour", c)].mean())
                     for c in LOAD_CHANNELS}
                 for f, g in d.groupby("fault")}
        rows.append({"mission": str(d.mission_name.iloc[0]), "flights": len(d),
                     "hours": float(d.flight_hours.iloc[0]),
                     "revolutions": int(d.revolutions.iloc[0]),
                     "time_s": {r: float(d[usage_key("time_s", r)].mean())
                                for r in REGIME_NAMES},
                     "accuracy": float(d.regime_accuracy.mean()),
                     "accuracy_min": float(d.regime_accuracy.min()),
                     "exceedances": int(d.exceedances_total.sum()),
                     "faults": _order(rates), "rates": rates,
                     "events": {f: str(g.fault_events.iloc[0]) for f, g in d.groupby("fault")}})
    return rows


def fleet_rollup(records) -> dict:
    """Every flight of the study added: flights, hours, time per regime, per component
    the damage of its most used blade (joint damages summed over the flights) and that
    per fleet hour, exceedances."""
    hours = float(records.flight_hours.sum())
    damage: dict[str, float] = {}
    for c in LOAD_CHANNELS:
        cols = [k for k in records.columns if k.startswith("damage.") and k.endswith("/" + c)]
        damage[c] = float(records[cols].sum().max())
    return {"flights": len(records), "hours": hours,
            "time_s": {r: float(records[usage_key("time_s", r)].sum()) for r in REGIME_NAMES},
            "exceedances": int(records.exceedances_total.sum()), "damage": damage,
            "rate": {c: d / hours if hours > 0 else float("nan") for c, d in damage.items()}}


def plot_rates(rows, path: Path) -> Path:
    """Damage per flight hour per component, one panel per mission, a bar per fault."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(rows), figsize=(3.6 * len(rows), 3.0), squeeze=False)
    x = np.arange(len(LOAD_CHANNELS))
    for ax, row in zip(axes.flat, rows):
        w = 0.8 / max(len(row["faults"]), 1)
        for i, f in enumerate(row["faults"]):
            y = [row["rates"][f][c] for c in LOAD_CHANNELS]
            ax.bar(x + (i - 0.5 * (len(row["faults"]) - 1)) * w, y, w, label=f)
        ax.set_yscale("log")
        ax.set_xticks(x, LOAD_CHANNELS, fontsize=7)
        ax.set_title(f"{row['mission']} ({row['hours']:.3g} h)", fontsize=8)
        ax.tick_params(labelsize=6)
        ax.legend(fontsize=6)
    axes.flat[0].set_ylabel("damage per flight hour (most used blade)", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def usage_report(records, directory, meta: dict | None = None) -> Path:
    """``report.md`` and :data:`USAGE_PNG` of a usage study in ``directory``."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    rows = mission_rows(records)
    lines = ["# Usage study", "", "Missions flown in-process as the sim flies them (holds, "
             "ramps as re-trims, faults at their times), the loads with the sensor "
             "profile's noise through the usage tracker `hums_node` runs. Damage: Miner "
             "sums against the generic S-N curves of `config/usage/fatigue.yaml` (relative "
             "numbers: docs/usage.md); per component the most used blade. Fault `mission`: "
             "the mission's own fault events at their times; `<kind>@<blade>`: present from "
             "the start.", ""]
    lines += _meta_lines(meta or {}) + [""]
    for row in rows:
        lines += [f"## {row['mission']}", "",
                  f"{row['hours']:.4f} flight hours ({row['revolutions']} revolutions) per "
                  f"flight, {row['flights']} flights; regime accuracy "
                  f"{100 * row['accuracy']:.1f} % (least {100 * row['accuracy_min']:.1f} %); "
                  f"{row['exceedances']} limit-load exceedances.", ""]
        lines += ["Faults flown: " + "; ".join(f"`{f}`: {row['events'][f]}"
                                               for f in row["faults"]) + ".", ""]
        spent = [[r, f"{t:.1f}"] for r, t in row["time_s"].items() if t > 0]
        lines += [_md_table(["regime", "time (s)"], spent), ""]
        head = ["component"] + [f"{f} (1/h)" for f in row["faults"]] + \
            [f"{f} / none" for f in row["faults"] if f != HEALTHY and HEALTHY in row["rates"]]
        tab = []
        for c in LOAD_CHANNELS:
            vals = [row["rates"][f][c] for f in row["faults"]]
            r = [_fmt(v) for v in vals]
            if HEALTHY in row["rates"]:
                h = row["rates"][HEALTHY][c]
                r += [_fmt(row["rates"][f][c] / h) if h > 0 else "-"
                      for f in row["faults"] if f != HEALTHY]
            tab.append([c] + r)
        lines += [_md_table(head, tab), ""]
    fleet = fleet_rollup(records)
    lines += ["## Fleet roll-up", "",
              f"{fleet['flights']} flights, {fleet['hours']:.4f} flight hours, "
              f"{fleet['exceedances']} exceedances.", "",
              _md_table(["regime", "time (s)"],
                        [[r, f"{t:.1f}"] for r, t in fleet["time_s"].items() if t > 0]), "",
              _md_table(["component", "damage (most used blade)", "per fleet hour"],
                        [[c, _fmt(fleet["damage"][c]), _fmt(fleet["rate"][c])]
                         for c in LOAD_CHANNELS]), ""]
    p = plot_rates(rows, out / USAGE_PNG)
    lines += [f"![damage per flight hour]({p.name})", ""]
    path = out / REPORT_NAME
    path.write_text("\n".join(lines))
    return path
