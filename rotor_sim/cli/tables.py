"""``rotor_tables``: recompute the rotor-system diagnostic tables (the paper's Tables 3-5).

Solves the undamaged rotor and every fault kind at its paper magnitude (each re-trimmed to
the same flight condition) and writes, into ``--out`` (default ``docs/``):
``diagnostic_tables.md`` (the three tables with the Table 2 symbols),
``diagnostic_tables.csv`` and ``.json`` (every harmonic 0-8, baseline and damaged, SI and
paper units) and ``plots/<fault>.png``; at the paper's condition (mu 0.3, C_T/sigma 0.0726)
with every stated fault solved, also ``paper_comparison.md`` (the paper's stated results
against the model, :mod:`rotor_sim.reports.paper_comparison_markdown`).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..blas import limit_blas_threads
from ..fault_study import NONLINEAR_KINDS, run_fault_study
from ..faults import FAULT_KINDS, FaultSpec
from ..reports.tables import TABLES, markdown_report, markdown_table, raw_csv, raw_json
from ..rotor_model import ModelOptions
from ..trim import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA, FlightCondition


def _progress(stream):
    t0 = time.perf_counter()

    def show(i, n, text):
        bar = "#" * i + "." * (n - i)
        stream.write(f"\r[{bar}] {i + 1:2d}/{n} {time.perf_counter() - t0:5.1f} s  "
                     f"solving {text:<26s}")
        stream.flush()
    return show


def main(argv=None):
    limit_blas_threads(1)
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs", help="output folder (default: docs)")
    ap.add_argument("--mu", type=float, default=DEFAULT_ADVANCE_RATIO,
                    help=f"advance ratio (default {DEFAULT_ADVANCE_RATIO})")
    ap.add_argument("--ct-sigma", type=float, default=DEFAULT_CT_SIGMA,
                    help=f"C_T/sigma (default {DEFAULT_CT_SIGMA})")
    ap.add_argument("--faults", nargs="+", metavar="KIND", choices=list(FAULT_KINDS),
                    help="fault kinds to include (default: all twelve)")
    ap.add_argument("--nonlinear-method", default="harmonic_balance",
                    choices=("harmonic_balance", "time_marching"),
                    help="periodic solution of the freeplay/friction kinds "
                         f"({', '.join(NONLINEAR_KINDS)}); time marching is 0.5-2 s per fault")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    ap.add_argument("--quiet", action="store_true", help="no progress display")
    a = ap.parse_args(argv)
    try:
        flight = FlightCondition(a.mu, a.ct_sigma)
        flight.validate()
    except ValueError as exc:
        ap.error(str(exc))
    t0 = time.perf_counter()
    kinds = a.faults or list(FAULT_KINDS)
    study = run_fault_study([FaultSpec(k) for k in kinds], flight, ModelOptions(),
                            nonlinear_method=a.nonlinear_method,
                            progress=None if a.quiet else _progress(sys.stderr))
    t_solve = time.perf_counter() - t0
    if not a.quiet:
        sys.stderr.write(f"\r{len(kinds) + 1} solutions in {t_solve:.1f} s" + " " * 50 + "\n")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "rotor_tables" + ("" if argv is None else (" " + " ".join(argv) if argv else ""))
    (out / "diagnostic_tables.md").write_text(markdown_report(study, cmd.strip()))
    (out / "diagnostic_tables.csv").write_text(raw_csv(study))
    (out / "diagnostic_tables.json").write_text(raw_json(study))
    from ..reports.paper_comparison_markdown import write_comparison
    print(write_comparison(study, out)[1])
    if not a.no_plots:
        from ..reports.plots import fault_figure
        for i, case in enumerate(study.cases, start=1):
            if not a.quiet:
                sys.stderr.write(f"\rplotting {i}/{len(study.cases)} {case.label:<26s}")
                sys.stderr.flush()
            fault_figure(study, case, out / "plots" / f"{case.label}.png")
        if not a.quiet:
            sys.stderr.write("\r" + " " * 60 + "\r")
        import numpy as np

        from ..fault_study import crack_frequency_trend
        from ..reports.plots import crack_figure
        d, ratios = crack_frequency_trend(np.r_[np.linspace(0, 0.9, 10), 0.95, 0.98, 0.99, 0.995])
        crack_figure(d, ratios, out / "plots" / "crack_frequencies.png")
        with open(out / "crack_frequencies.csv", "w") as f:
            f.write("damage_D,flap_ratio,lag_ratio,torsion_ratio\n")
            for di, r in zip(d, ratios):
                f.write(f"{di:.3f},{r[0]:.5f},{r[1]:.5f},{r[2]:.5f}\n")
    for title, channels, symbols in TABLES:
        print(f"\n{title}\n")
        print(markdown_table(study, channels, symbols))
    total = time.perf_counter() - t0
    print(f"\nwrote {out}/diagnostic_tables.md, .csv, .json"
          + ("" if a.no_plots else f", plots/*.png ({len(study.cases)} faults + crack "
                                   "frequencies), crack_frequencies.csv"))
    print(f"total time {total:.1f} s ({t_solve:.1f} s for {len(kinds) + 1} trimmed solutions)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
