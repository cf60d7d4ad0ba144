"""``rotor_benchmark``: speed figures of the rotor analysis (prints, never asserts).

Without options: this tree's figures, human-readable (``make bench``). With
``--against COMMIT`` (or ``--old-tree PATH``), and ``--json`` or ``--compare`` if wanted:
every figure of :data:`rotor_bench.compare.FIGURES` measured against that old commit side
by side in one run (child interpreters, old and new interleaved, minimum of ``--rounds``),
with its ratio to the old commit and to its floor; a table, and with ``--json`` the
document (:func:`rotor_bench.compare.document`) on stdout or into a file. ``--json`` or
``--compare`` without the old commit is an error naming what is needed.

``--hums-study [--quick] [--atlas]``: instead, the HUMS decision studies
(:mod:`rotor_hums.study.decisions` and :mod:`rotor_hums.study.rates`: false alarms over a
healthy flight sweep and >= 1e5 noisy revolutions, every kind on every blade, pairs, the
noisy-sensor crack, probability of detection, calibration), one table each. ``--hums-core``:
the HUMS core figures alone (:mod:`rotor_bench.hums_core`).

The ROS wing (:mod:`rotor_bench.ros`) is imported inside the functions that need it, so
the physics figures stand without rclpy.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rotor_bench import compare
from rotor_sim.api import solve_rotor
from rotor_sim.baseline import baseline_aircraft, baseline_rotor
from rotor_sim.blas import limit_blas_threads
from rotor_sim.reports.solution import fig5_summary
from rotor_sim.response import HarmonicBalance
from rotor_sim.rotor_model import ModelOptions, RotorModel
from rotor_sim.time_march import initial_state, time_march_periodic
from rotor_sim.trim import (
    DEFAULT_ADVANCE_RATIO,
    DEFAULT_CT_SIGMA,
    FlightCondition,
    Trim,
    density_for,
)


def _best(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times)), out


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-time-marching", action="store_true")
    ap.add_argument("--skip-tables", action="store_true")
    ap.add_argument("--skip-ros", action="store_true", help="skip the rclpy stream figures")
    h = ap.add_argument_group("HUMS decision studies")
    h.add_argument("--hums-study", action="store_true",
                   help="print the HUMS studies' tables (rotor_hums.study.decisions, "
                   "rotor_hums.study.rates) and exit")
    h.add_argument("--quick", action="store_true",
                   help="with --hums-study: fewer cases, seeds and revolutions (2e4)")
    h.add_argument("--atlas", action="store_true",
                   help="with --hums-study: isolate with the feature atlas over the envelope "
                        "(built and cached on first use) instead of the default-condition map")
    h.add_argument("--fa-revs", type=int, default=None, metavar="N",
                   help="with --hums-study: healthy noisy revolutions of the false-alarm "
                        "study (default 100000, --quick 20000)")
    h.add_argument("--hums-core", action="store_true",
                   help="print the HUMS core figures (rotor_bench.hums_core) and exit")
    h.add_argument("--study-scaling", action="store_true",
                   help="the Dask study runner on 1 and 2 workers against an in-process run "
                        "and exit")
    r = ap.add_argument_group("rotor track and balance")
    r.add_argument("--rtb-monte-carlo", action="store_true",
                   help="the RTB influence coefficients with their linearity and the "
                        "closed-loop Monte Carlo through the physics, and exit")
    r.add_argument("--rtb-samples", type=int, default=None, metavar="N",
                   help="Monte-Carlo samples (default: rotor_bench.rtb.DEFAULT_SAMPLES)")
    r.add_argument("--rtb-plot", type=Path, default=None, metavar="PNG",
                   help="also fly the README example and write its before/after figure")
    c = ap.add_argument_group("comparison with an old commit")
    c.add_argument("--json", nargs="?", const="-", default=None, metavar="PATH",
                   help="compare and write the JSON document to PATH (default stdout; the "
                        "table then goes to stderr); needs --against or --old-tree")
    c.add_argument("--compare", action="store_true",
                   help="compare, print the table; needs --against or --old-tree")
    c.add_argument("--against", default=None, metavar="COMMIT",
                   help="the old commit to compare with (any name git rev-parse takes); a "
                        "clean worktree at it is reused or added")
    c.add_argument("--old-tree", type=Path, default=None, metavar="PATH",
                   help="checkout of the old code to use as it is (instead of --against)")
    c.add_argument("--worktree-dir", type=Path, default=None, metavar="DIR",
                   help="where an added worktree goes (default: the cache dir/worktrees)")
    c.add_argument("--rounds", type=int, default=3,
                   help="interleaved old/new rounds; each time is the minimum (default 3)")
    c.add_argument("--probes", default=None, metavar="NAMES",
                   help=f"comma-separated probes (of {','.join(compare.PROBES)}; "
                        "default: all but hums_ceiling)")
    c.add_argument("--hums-ceiling", action="store_true",
                   help="also the separate-process HUMS ceiling (long)")
    return ap


def main(argv=None):
    limit_blas_threads(1)
    a = _parser().parse_args(argv)
    if a.hums_study:
        return hums_study_main(a)
    if a.hums_core:
        return hums_core_main()
    if a.study_scaling:
        from rotor_bench.study_scaling import main_scaling
        print(main_scaling(), flush=True)
        return 0
    if a.rtb_monte_carlo:
        from rotor_bench.rtb import DEFAULT_SAMPLES, rtb_monte_carlo_main
        return rtb_monte_carlo_main(a.rtb_samples or DEFAULT_SAMPLES, plot_path=a.rtb_plot)
    if a.json is not None or a.compare or a.against or a.old_tree:
        return compare_main(a)
    rotor, aircraft, flight = baseline_rotor(), baseline_aircraft(), FlightCondition()
    rho = density_for(flight, aircraft, rotor.solidity, rotor.tip_speed_m_s, rotor.radius_m)
    options = ModelOptions()
    t_model, _, model = _best(lambda: RotorModel(rotor, options, density_kg_m3=rho), a.repeat)
    sol = solve_rotor(rotor, flight, options)
    op = sol.trim.op
    hb = HarmonicBalance(model)
    t_cold, _, cold = _best(lambda: hb.solve(op), a.repeat)
    t_warm, _, _ = _best(lambda: hb.solve(op, q0=cold.q, reuse_jacobian=True), a.repeat)
    t_trim, t_trim_med, tr = _best(lambda: Trim(model, aircraft, flight).solve(), a.repeat)
    t_api, _, _ = _best(lambda: solve_rotor(rotor, flight, options), a.repeat)
    print(f"rotor_sim benchmark (SH-60 baseline, mu = {DEFAULT_ADVANCE_RATIO}, "
          f"CT/sigma = {DEFAULT_CT_SIGMA}, "
          f"{model.n_modes} modes x {options.n_time} azimuths x {model.nb} blades)")
    print(f"  model assembly (FE + modes, 4 blades)     {t_model * 1e3:8.1f} ms")
    print(f"  periodic solve, cold start ({cold.iterations} Newton it.) {t_cold * 1e3:8.1f} ms")
    print(f"  periodic solve, warm + reused Jacobian    {t_warm * 1e3:8.1f} ms")
    print(f"  full baseline trim (best / median)        {t_trim * 1e3:8.1f} / "
          f"{t_trim_med * 1e3:.1f} ms")
    print(f"  rotor solves per trim                     {tr.rotor_solves:8d}")
    print(f"  solve_rotor() end to end (model + trim)   {t_api * 1e3:8.1f} ms")
    if not a.skip_time_marching:
        y0 = initial_state(sol.trim.response)      # as solve_rotor(method='time_marching')
        t_tm, _, tm = _best(lambda: time_march_periodic(model, op, y0=y0), 1)
        t_tc, _, tc = _best(lambda: time_march_periodic(model, op), 1)
        print(f"  time-marching periodic solve (RK4 shooting) from the HB orbit / from rest "
              f"{t_tm:6.2f} / {t_tc:.2f} s ({tm.iterations} / {tc.iterations} it.)")
    if not a.skip_tables:
        import tempfile

        from rotor_sim.cli.tables import main as tables_main
        from rotor_sim.fault_study import run_fault_study
        t_study, _, study = _best(lambda: run_fault_study(), 2)
        slow = max(study.cases, key=lambda c: c.solve_time_s)
        print(f"  fault study: baseline + 12 faults re-trimmed {t_study:6.2f} s "
              f"(slowest {slow.label} {slow.solve_time_s:.2f} s)")
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            import contextlib
            import io
            with contextlib.redirect_stdout(io.StringIO()):
                tables_main(["--out", tmp, "--quiet"])
            print("  rotor_tables end to end (solves, tables, 13 plots) "
                  f"{time.perf_counter() - t0:6.2f} s")
    _hums_figures()
    if not a.skip_ros:
        _ros_figures()
        _bag_figures()
    print(fig5_summary(sol))
    return 0


def selected_probes(a) -> list:
    """The probes of a comparison run from the options."""
    if a.probes:
        names = [n.strip() for n in a.probes.split(",") if n.strip()]
        unknown = set(names) - set(compare.PROBES)
        if unknown:
            raise SystemExit(f"unknown probes {sorted(unknown)}; "
                             f"known: {', '.join(compare.PROBES)}")
    else:
        names = [n for n, p in compare.PROBES.items() if p.group != "long"
                 and not (a.skip_ros and p.group == "ros")
                 and not (a.skip_time_marching and n == "time_march")]
        if a.hums_ceiling:
            names.append("hums_ceiling")
    return [compare.PROBES[n] for n in names]


def compare_main(a) -> int:
    """``--against``/``--old-tree``: old vs new, interleaved (see the module docstring)."""
    if a.old_tree is not None:
        old = a.old_tree.resolve()
        if not old.is_dir():
            raise SystemExit(f"rotor_benchmark: --old-tree {a.old_tree} is not a folder; it "
                             "needs a checkout of the old code")
    else:
        try:
            old = compare.old_tree(a.against or "", cache_dir=a.worktree_dir)
        except compare.OldTreeError as exc:
            raise SystemExit(f"rotor_benchmark: {exc}") from None
    sides = [compare.Side("old", old), compare.Side("new", compare.NEW_TREE)]
    probes = selected_probes(a)

    def log(line):
        print(line, file=sys.stderr, flush=True)
    log(f"rotor_benchmark: old {old}, new {compare.NEW_TREE}, {a.rounds} rounds of "
        f"{', '.join(p.name for p in probes)}")
    samples = compare.measure(probes, sides, a.rounds, log=log)
    doc = compare.document(samples, sides, a.rounds, probes)
    table = compare.format_table(doc)
    if a.json is None:
        print(table)
        return 0
    text = json.dumps(doc, indent=1, default=float)
    if a.json == "-":
        print(table, file=sys.stderr)
        print(text)
    else:
        Path(a.json).write_text(text + "\n")
        print(table)
    return 0


def hums_study_main(a) -> int:
    """``--hums-study``: every study of :mod:`rotor_hums.study.decisions` and
    :mod:`rotor_hums.study.rates`, a table each, with its wall time."""
    from rotor_hums.study import decisions, rates
    from rotor_hums.study.harness import study_feature_map
    fm = study_feature_map(atlas=a.atlas)
    quick = a.quick
    fa_revs = a.fa_revs or (20_000 if quick else 100_000)
    studies: list[tuple[str, Callable[[], Any]]] = [
        ("(a) healthy flight sweep", lambda: decisions.healthy_flight_sweep(fm, quick=quick)),
        ("(b) every kind on every blade, off-grid magnitudes and locations",
         lambda: decisions.kinds_blades_study(fm, quick=quick)),
        ("(c) pairs of faults", lambda: decisions.pairs_study(fm)),
        ("(d) noisy-sensor compound crack", lambda: decisions.noisy_crack_study(fm)),
        ("(e) probability of detection",
         lambda: rates.detection_study(fm, seeds=6 if quick else 20)),
        ("(f) false alarms", lambda: rates.false_alarm_study(fm, n_revs=fa_revs)),
        ("(g) calibration of the stated probabilities",
         lambda: rates.reliability_table(rates.calibration_records(80 if quick else 400, 0, fm))),
    ]
    kind = "feature atlas" if a.atlas else "feature map at the default condition"
    print(f"HUMS decision studies ({kind}{', quick' if quick else ''})")
    for title, run in studies:
        t0 = time.perf_counter()
        r = run()
        print(f"\n== {title} ({time.perf_counter() - t0:.1f} s)")
        print(r.table(), flush=True)
    return 0


def _hums_core_figures() -> dict:
    """:func:`rotor_bench.hums_core.benchmark_core` with the serialised-message ingest of the
    ROS wing (:func:`rotor_bench.ros.ingest.serialized_ingest`) where rclpy imports, else
    that figure NaN."""
    from rotor_bench.hums_core import SerializedIngest, benchmark_core
    ingest: SerializedIngest | None
    try:
        from rotor_bench.ros.ingest import serialized_ingest as ingest
    except ImportError:                     # rclpy missing: the other figures still stand
        ingest = None
    return benchmark_core(serialized_ingest=ingest)


def hums_core_main() -> int:
    """``--hums-core``: print the HUMS core figures."""
    r = _hums_core_figures()
    print(f"HUMS core: {r['core_revs_per_s']:,.0f} revolutions/CPU-s "
          f"({r['samples_per_rev']} samples/rev x {r['channels']} channels, harmonics 0-8), "
          f"{r['core_to_lsq_floor']:.2f} of the least-squares floor "
          f"({r['lsq_floor_revs_per_s']:,.0f} revolutions/CPU-s); "
          f"bare numpy FFT of the same data: {r['fft_revs_per_s']:,.0f} revolutions/s")
    print(f"serialised messages decoded in batches (the node's raw subscriptions): "
          f"{r['serialized_ingest_revs_per_s']:,.0f} revolutions/s; one message object per "
          f"sample: {r['ingest_revs_per_s']:,.0f} revolutions/s (Python side only, rclpy's "
          f"own cost not included); one verdict: {r['evaluate_ms']:.2f} ms")
    return 0


def _hums_figures():
    """HUMS core throughput next to a bare numpy FFT of the same data."""
    try:
        r = _hums_core_figures()
    except ImportError as exc:
        print(f"  (HUMS figures skipped: {exc})")
        return
    print("  HUMS core (fit 0-8/rev, 30 channels, 64 samples/rev): "
          f"{r['core_revs_per_s']:9.0f} revs/s")
    print("  bare numpy FFT of the same data:                      "
          f"{r['fft_revs_per_s']:9.0f} revs/s")
    print(f"  HUMS ingest of serialised messages (batched decode):  "
          f"{r['serialized_ingest_revs_per_s']:9.0f} revs/s; one verdict {r['evaluate_ms']:.2f} ms")


def _bag_figures():
    """Offline evaluation throughput over the dataset and replay timing accuracy."""
    try:
        from rotor_bench.dataset import dataset_throughput
        from rotor_bench.ros.replay import measure_replay_timing
        from rotor_hums.evaluate import default_dataset
        from rotor_sim.bag_io import BagError
    except ImportError as exc:
        print(f"  (bag figures skipped: {exc})")
        return
    try:
        t = dataset_throughput()
        print(f"  rotor_evaluate offline, {t['bags']} bags: {t['revolutions_per_s']:8.0f} revs/s")
        healthy = default_dataset() / "healthy"
        for rate in (1.0, 10.0):
            r = measure_replay_timing(str(healthy), rate, max_bag_s=3.0)
            print(f"  rotor_replay at {rate:g}x: achieved {r.achieved_rate:.4f}x, late mean "
                  f"{r.lateness_mean_ms:.2f} ms, p95 {r.lateness_p95_ms:.2f} ms")
    except (BagError, OSError, KeyError, AttributeError) as exc:
        print(f"  (bag figures skipped: {exc})")


def _ros_figures():
    """Live-stream figures (rclpy on a private domain); see :mod:`rotor_bench.ros.stream`."""
    try:
        from rotor_bench.ros.stream import stream_benchmark
    except ImportError as exc:       # rclpy missing: the physics figures still stand
        print(f"  (stream figures skipped: {exc})")
        return
    r = stream_benchmark()
    sim, bare, syn = r["sim"], r["bare_publisher"], r["synthesis"]
    rate = sim["sample_rate_hz"]
    print(f"  rotor_sim_node flat out ({sim['samples_per_rev']} samples/rev): "
          f"{sim['real_time_factor']:7.1f}x real time ({sim['instants_per_s']:.0f} instants/s, "
          f"3 messages each)")
    print(f"  bare rclpy publisher, same 3 messages:      {bare['instants_per_s'] / rate:7.1f}x "
          f"real time ({bare['instants_per_s']:.0f} instants/s)")
    print(f"  sim / bare publisher: {r['sim_over_bare']:.2f} wall, "
          f"{r['sim_over_bare_cpu']:.2f} per publishing-thread CPU second")
    print(f"  stream synthesis alone (no ROS):  {syn['real_time_factor']:9.0f}x real time")


if __name__ == "__main__":
    raise SystemExit(main())
