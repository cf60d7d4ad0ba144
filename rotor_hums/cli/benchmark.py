"""``rotor_benchmark``: speed figures of the rotor analysis (prints, never asserts)."""
from __future__ import annotations

import argparse
import time

import numpy as np

from rotor_sim.api import solve_rotor
from rotor_sim.baseline import baseline_aircraft, baseline_rotor
from rotor_sim.blas import limit_blas_threads
from rotor_sim.report import fig5_summary
from rotor_sim.response import HarmonicBalance
from rotor_sim.rotor_model import ModelOptions, RotorModel
from rotor_sim.time_march import time_march_periodic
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


def main(argv=None):
    limit_blas_threads(1)
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-time-marching", action="store_true")
    ap.add_argument("--skip-tables", action="store_true")
    ap.add_argument("--skip-ros", action="store_true", help="skip the rclpy stream figures")
    a = ap.parse_args(argv)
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
        t_tm, _, tm = _best(lambda: time_march_periodic(model, op), 1)
        print(f"  time-marching periodic solve (RK4 shooting, {tm.iterations} it.) {t_tm:6.2f} s")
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


def _hums_figures():
    """HUMS core throughput next to a bare numpy FFT of the same data (rotor_hums.benchmark)."""
    try:
        from ..benchmark import benchmark_core
    except ImportError as exc:
        print(f"  (HUMS figures skipped: {exc})")
        return
    r = benchmark_core()
    print("  HUMS core (fit 0-8/rev, 30 channels, 64 samples/rev): "
          f"{r['core_revs_per_s']:9.0f} revs/s")
    print("  bare numpy FFT of the same data:                      "
          f"{r['fft_revs_per_s']:9.0f} revs/s")
    print(f"  HUMS ingest of serialised messages (batched decode):  "
          f"{r['serialized_ingest_revs_per_s']:9.0f} revs/s; one verdict {r['evaluate_ms']:.2f} ms")


def _bag_figures():
    """Offline evaluation throughput over the dataset and replay timing accuracy."""
    try:
        from rotor_sim.bag_io import BagError
        from rotor_sim.ros.replayer import measure_replay_timing

        from ..evaluate import dataset_throughput
    except ImportError as exc:
        print(f"  (bag figures skipped: {exc})")
        return
    try:
        t = dataset_throughput()
        print(f"  rotor_evaluate offline, {t['bags']} bags: {t['revolutions_per_s']:8.0f} revs/s")
        from ..evaluate import default_dataset
        healthy = default_dataset() / "healthy"
        for rate in (1.0, 10.0):
            r = measure_replay_timing(str(healthy), rate, max_bag_s=3.0)
            print(f"  rotor_replay at {rate:g}x: achieved {r.achieved_rate:.4f}x, late mean "
                  f"{r.lateness_mean_ms:.2f} ms, p95 {r.lateness_p95_ms:.2f} ms")
    except (BagError, OSError, KeyError, AttributeError) as exc:
        print(f"  (bag figures skipped: {exc})")


def _ros_figures():
    """Live-stream figures (rclpy on a private domain); see rotor_sim.ros.stream_benchmark."""
    try:
        from rotor_sim.ros.stream_benchmark import stream_benchmark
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
