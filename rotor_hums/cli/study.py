"""rotor_study: detection studies on Dask -- POD curves and a90/95 per fault kind,
false-alarm rates of healthy flights, any parameter sweep, the usage of missions (regimes,
fatigue damage per flight hour, healthy and faulted) and the HUMS feature maps built as a
study; a Markdown report with PNG plots in the output directory.

Each study runs on a ``LocalCluster`` sized to the machine, or on an existing cluster with
``--scheduler tcp://host:8786`` (or ``$SH60_DASK_SCHEDULER``); its records are kept as
Parquet next to the study spec, so a re-run (after an interrupt, say) computes only what
is missing. ``rotor_study report DIR`` rewrites a report from the records.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from rotor_sim.blas import limit_blas_threads

from ..study.designs import (
    FULL,
    POD_NOISES,
    QUICK,
    USAGE_FAULTS,
    USAGE_NOISE,
    false_alarm_spec,
    parse_factor,
    pilot_spec,
    refined_spec,
    resolve_kinds,
    usage_spec,
)
from ..study.flights import FLIGHT_PROFILES
from ..study.progress import ProgressBar
from ..study.runner import SCHEDULER_ENV, obtain_feature_map, open_client, run_study
from ..study.spec import StudySpec, expand
from ..study.store import ResultStore, StoreError
from ..synthetic import SENSOR_PROFILES

META_NAME = "study.json"


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") \
            from None


def _common(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("--output", "-o", type=Path, default=Path(default_out),
                   help=f"study directory: records, report, plots (default {default_out})")
    p.add_argument("--scheduler", default=None,
                   help=f"an existing Dask scheduler (tcp://host:8786; default ${SCHEDULER_ENV}, "
                        "else a LocalCluster here); 'serial': in this process, no Dask")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: the usable CPUs)")
    p.add_argument("--quick", action="store_true",
                   help="the small version (minutes on two cores): "
                        f"{QUICK.pilot_seeds}/{QUICK.refined_seeds} seeds, blade 1, "
                        f"{QUICK.flight_revs}-revolution flights (full: {FULL.refined_seeds} "
                        f"seeds, all blades, {FULL.flight_revs})")
    p.add_argument("--seed", type=int, default=0, help="the study's seed (noise seeds)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _bar(args, label: str):
    return None if args.no_progress else ProgressBar(label)


def _meta(args, kind: str, stores, wall: float, **extra) -> dict:
    tasks = sum(len(expand(s.spec)) for s in stores)
    cpu = sum(float(s.table().cpu_s.sum()) for s in stores)
    sched = args.scheduler or "LocalCluster"
    m = {"study": kind, "tasks": tasks, "cpu_s": round(cpu, 1), "wall_s": round(wall, 1),
         "scheduler": sched, "effort": "quick" if args.quick else "full",
         "date": time.strftime("%Y-%m-%d")}
    if args.workers:
        m["workers"] = args.workers
    m.update(extra)
    return m


def _write_meta(out: Path, meta: dict) -> None:
    (out / META_NAME).write_text(json.dumps(meta, indent=1, sort_keys=True))


def cmd_pod(args) -> int:
    kinds = resolve_kinds(args.kinds)
    out: Path = args.output
    t0 = time.monotonic()
    if args.stages < 1:
        raise ValueError(f"--stages must be >= 1, got {args.stages}")
    import pandas as pd
    stores: list[ResultStore] = []
    with open_client(args.scheduler, args.workers) as client:
        kw = dict(scheduler=args.scheduler, client=client, atlas=args.atlas)
        for stage in range(1, args.stages + 1):
            spec = pilot_spec(kinds, args.noise, args.quick, args.seed) if stage == 1 else \
                refined_spec(pd.concat([s.table() for s in stores], ignore_index=True),
                             kinds, args.noise, args.quick, args.seed, stage)
            print(f"stage {stage}: {len(expand(spec))} tasks", file=sys.stderr)
            stores.append(run_study(spec, out / f"stage{stage}",
                                    progress=_bar(args, f"stage {stage}"), **kw))
    meta = _meta(args, "pod", stores, time.monotonic() - t0, kinds=kinds,
                 noise=list(args.noise), stages=args.stages)
    _write_meta(out, meta)
    path = write_report(out)
    print(path)
    return 0


def cmd_false_alarms(args) -> int:
    spec = false_alarm_spec(args.noise, args.scales, args.profiles, args.quick, args.seed)
    if args.flight_revs or args.flights:
        f = dict(spec.factors)
        if args.flight_revs:
            f["flight_revs"] = [args.flight_revs]
        spec = StudySpec(spec.name, factors=f, seeds=args.flights or spec.seeds,
                         seed=spec.seed)
    t0 = time.monotonic()
    print(f"{len(expand(spec))} healthy flights", file=sys.stderr)
    store = run_study(spec, args.output / "flights", scheduler=args.scheduler,
                      n_workers=args.workers, atlas=args.atlas,
                      progress=_bar(args, "flights"), map_progress=_bar(args, "map    "))
    _write_meta(args.output, _meta(args, "false-alarms", [store], time.monotonic() - t0))
    print(write_report(args.output))
    return 0


def cmd_sweep(args) -> int:
    factors = dict(parse_factor(t) for t in args.factor)
    spec = StudySpec(args.name, factors=factors, seeds=args.seeds, seed=args.seed)
    spec.validate()
    t0 = time.monotonic()
    print(f"{len(expand(spec))} tasks", file=sys.stderr)
    store = run_study(spec, args.output / "records", scheduler=args.scheduler,
                      n_workers=args.workers, atlas=args.atlas,
                      progress=_bar(args, "sweep  "), map_progress=_bar(args, "map    "))
    _write_meta(args.output, _meta(args, "sweep", [store], time.monotonic() - t0,
                                   factors=list(factors)))
    print(write_report(args.output))
    return 0


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def cmd_usage(args) -> int:
    if args.seeds is not None and args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    missions = _names(args.missions) if args.missions else None
    spec = usage_spec(missions, _names(args.faults), args.noise, args.seeds, args.quick,
                      args.seed)
    t0 = time.monotonic()
    print(f"{len(expand(spec))} mission flights", file=sys.stderr)
    store = run_study(spec, args.output / "records", scheduler=args.scheduler,
                      n_workers=args.workers, progress=_bar(args, "flights"))
    _write_meta(args.output, _meta(args, "usage", [store], time.monotonic() - t0))
    print(write_report(args.output))
    return 0


def cmd_feature_map(args) -> int:
    t0 = time.monotonic()
    with open_client(args.scheduler, args.workers) as client:
        fm = obtain_feature_map(args.atlas, executor=client, progress=_bar(args, "map    "))
    what = f"atlas of {len(fm.conditions)} conditions" if args.atlas else \
        f"map of {len(fm.entries)} entries"
    print(f"feature {what} ready in {time.monotonic() - t0:.1f} s (cached)")
    return 0


def write_report(directory: Path) -> Path:
    """Rewrite the report of the study in ``directory`` from its records."""
    from ..study import report
    d = Path(directory)
    meta_path = d / META_NAME
    if not meta_path.is_file():
        raise StoreError(f"{d} holds no study ({META_NAME} missing)")
    meta = json.loads(meta_path.read_text())

    def records(sub):
        spec = StudySpec.from_dict(json.loads((d / sub / "spec.json").read_text()))
        return ResultStore(d / sub, spec).table()
    kind = meta["study"]
    if kind == "pod":
        import pandas as pd
        stages = [records(f"stage{i}") for i in range(1, int(meta["stages"]) + 1)]
        refined = pd.concat(stages[1:], ignore_index=True) if len(stages) > 1 else None
        return report.pod_report(pd.concat(stages, ignore_index=True), d, refined, meta)
    if kind == "false-alarms":
        return report.alarm_report(records("flights"), d, meta)
    if kind == "sweep":
        return report.sweep_report(records("records"), meta["factors"], d, meta)
    if kind == "usage":
        from ..study.usage_report import usage_report
        return usage_report(records("records"), d, meta)
    raise StoreError(f"{meta_path}: unknown study {kind!r}")


def cmd_report(args) -> int:
    print(write_report(args.directory))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="rotor_study", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="examples:\n"
                                 "  rotor_study pod --kinds all --quick\n"
                                 "  rotor_study false-alarms --quick\n"
                                 "  rotor_study sweep --factor kind=torsion_crack,none "
                                 "--factor noise_scale=1,2\n"
                                 "  rotor_study usage --missions training_flight "
                                 "--faults none,freeplay_pitch_control@2\n"
                                 "  rotor_study report rotor_study_pod\n\n"
                                 "a cluster: start `dask scheduler` on one host and `dask "
                                 "worker tcp://host:8786 --nthreads 1`\non each (this package "
                                 "installed), then pass --scheduler tcp://host:8786 (or set "
                                 f"${SCHEDULER_ENV}).\nDetails: docs/studies.md")
    sub = ap.add_subparsers(dest="command", required=True)
    noise_help = f"sensor profiles (default {' '.join(POD_NOISES)}; valid: " \
        f"{', '.join(SENSOR_PROFILES)})"

    p = sub.add_parser("pod", help="POD curves and a90/95 per fault kind (staged hit/miss "
                                   "design, MIL-HDBK-1823A)")
    p.add_argument("--kinds", nargs="+", default=["all"], help="fault kinds, or 'all'")
    p.add_argument("--noise", nargs="+", default=list(POD_NOISES), choices=SENSOR_PROFILES,
                   help=noise_help)
    p.add_argument("--stages", type=int, default=3,
                   help="1 pilot, 2 + refined over its transition, 3 + a zoom (default)")
    p.add_argument("--atlas", action="store_true", default=None,
                   help="isolate with the feature atlas (default: only when needed)")
    _common(p, "rotor_study_pod")
    p.set_defaults(func=cmd_pod)

    p = sub.add_parser("false-alarms", help="false alarms per flight hour of healthy flights")
    p.add_argument("--noise", nargs="+", default=list(POD_NOISES), choices=SENSOR_PROFILES,
                   help=noise_help)
    p.add_argument("--scales", type=_floats, default=[1.0, 2.0, 4.0],
                   help="factors on the profiles' noise sigmas, comma-separated (default 1,2,4)")
    p.add_argument("--profiles", nargs="+", default=["steady", "mu_ramps"],
                   choices=FLIGHT_PROFILES, help="flight-condition profiles flown")
    p.add_argument("--flight-revs", type=int, default=0,
                   help="revolutions per flight (default by --quick)")
    p.add_argument("--flights", type=int, default=0,
                   help="flights per combination (default by --quick)")
    p.add_argument("--atlas", action="store_true", default=None,
                   help="isolate with the feature atlas (default: when a profile needs it)")
    _common(p, "rotor_study_false_alarms")
    p.set_defaults(func=cmd_false_alarms)

    p = sub.add_parser("sweep", help="any grid of task fields to a table of outcomes")
    p.add_argument("--factor", action="append", required=True, metavar="FIELD=V1,V2",
                   help="a factor and its values (repeat), e.g. kind=torsion_crack,none "
                        "magnitude_factor=0.5,1 noise=noisy_sensors")
    p.add_argument("--seeds", type=int, default=4, help="noise seeds per point (default 4)")
    p.add_argument("--name", default="sweep", help="the study's name")
    p.add_argument("--atlas", action="store_true", default=None,
                   help="isolate with the feature atlas (default: when a task needs it)")
    _common(p, "rotor_study_sweep")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("usage", help="missions flown as the sim flies them: time in "
                                     "regime, fatigue damage per flight hour, healthy vs "
                                     "faulted, a fleet roll-up")
    p.add_argument("--missions", default=None, metavar="M1,M2",
                   help="installed mission names or mission files, comma-separated "
                        "(default: every installed mission; --quick: cruise_check)")
    p.add_argument("--faults", default=",".join(USAGE_FAULTS), metavar="F1,F2",
                   help="none (healthy), mission (its own fault events) or <kind>[@<blade>] "
                        f"(from the start), comma-separated (default {','.join(USAGE_FAULTS)})")
    p.add_argument("--seeds", type=int, default=None,
                   help="noise seeds per mission and fault (default 2; --quick 1)")
    p.add_argument("--noise", default=USAGE_NOISE, choices=SENSOR_PROFILES,
                   help=f"sensor profile of the loads (default {USAGE_NOISE})")
    _common(p, "rotor_study_usage")
    p.set_defaults(func=cmd_usage)

    p = sub.add_parser("feature-map", help="build the HUMS feature map (or --atlas) as a "
                                           "study on the cluster, into the cache")
    p.add_argument("--atlas", action="store_true", help="the maps of the whole flight grid")
    _common(p, "rotor_study_feature_map")
    p.set_defaults(func=cmd_feature_map)

    p = sub.add_parser("report", help="rewrite a study's report from its records")
    p.add_argument("directory", type=Path)
    p.set_defaults(func=cmd_report)
    return ap


def main(argv=None) -> int:
    """Entry point (exit 0; 2 for a bad argument or a store of another study)."""
    args = build_parser().parse_args(argv)
    limit_blas_threads(1)
    try:
        return int(args.func(args))
    except (ValueError, StoreError) as exc:
        print(f"rotor_study: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rotor_study: interrupted; the finished tasks are kept, run again to resume",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
