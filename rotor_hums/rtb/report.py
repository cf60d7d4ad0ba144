"""What the RTB reports: the ``/diagnostics`` content of ``rtb_node``
(:func:`solution_report`, :func:`measurement_report`), the ``sh60_rotor/msg/RtbSolution``
bag record (:func:`solution_record`), the solution as text (:func:`solution_summary`,
:func:`print_result`) and the before/after figure (:func:`before_after_plot`).

:func:`before_after_plot` draws what :func:`rotor_hums.rtb.closed_loop.iterate` returns (the
README's figure, ``docs/plots/rtb_before_after.png``, is :data:`EXAMPLE_FAULTS` flown by
``rotor_benchmark --rtb-monte-carlo --rtb-plot PATH``).
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rotor_sim import wire
from rotor_sim.faults import FaultSpec
from rotor_sim.status import ERROR, OK, STALE, WARN, StatusReport, value_pairs

from .acquisition import QUALITY_KEYS, RtbAcquisition
from .measurements import (
    TRACK_SPLIT_LIMIT_IN,
    VIBRATION_LIMIT_IPS,
    Measurements,
    track_split_in,
    within_limits,
)
from .parameters import (
    HW_RTB,
    TASK_RTB_MEASUREMENT,
    TASK_RTB_SOLUTION,
    adjustment_key,
    installed_parameter,
)
from .result import RtbResult
from .sensors import VIBRATION_CHANNELS

if TYPE_CHECKING:                    # the physics flights: imported by the figure's callers
    from .closed_loop import Flight

__all__ = ["EXAMPLE_FAULTS", "before_after_plot", "flight_rows", "measurement_report",
           "print_result", "regime_table", "solution_record", "solution_report",
           "solution_summary"]

#: the example of the README figure (and of ``test_rtb_physics``): a 0.3 deg mistrack of
#: blade 2 and a 0.5 lb chordwise imbalance of blade 3
EXAMPLE_FAULTS = (FaultSpec("track_split", (2,), 0.3), FaultSpec("chordwise_imbalance", (3,), 0.5))


def flight_rows(flights: list[Flight]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Labels and per-regime worst vibration (ips) and track split (in), ``(F + 1, R)``:
    row 0 the measurement before any adjustment, row ``k`` after flight ``k``."""
    if not flights:
        raise ValueError("no adjustment flights to plot (the rotor was within limits)")
    ms: list[Measurements] = [flights[0].before] + [f.after for f in flights]
    labels = ["before"] + [f"after flight {k}" for k in range(1, len(flights) + 1)]
    vib = np.array([np.abs(m.vibration_ips).max(axis=1) for m in ms])
    split = np.array([track_split_in(m.track_in) for m in ms])
    return labels, vib, split


def before_after_plot(flights: list[Flight], path: str | Path) -> Path:
    """Bar charts of the worst 1/rev vibration channel and of the track split per regime,
    before and after each adjustment flight, with the acceptance limits; a PNG at ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels, vib, split = flight_rows(flights)
    regimes = flights[0].before.regimes
    x = np.arange(len(regimes))
    width = 0.8 / len(labels)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, values, limit, title, unit in (
            (axes[0], vib, VIBRATION_LIMIT_IPS, "worst 1/rev vibration", "in/s"),
            (axes[1], split, TRACK_SPLIT_LIMIT_IN, "track split", "in")):
        for k, label in enumerate(labels):
            ax.bar(x + (k - (len(labels) - 1) / 2) * width, values[k], width, label=label)
        ax.axhline(limit, color="k", ls="--", lw=1, label=f"limit {limit:g} {unit}")
        ax.set_xticks(x, regimes)
        ax.set_yscale("log")
        ax.set_ylabel(unit)
        ax.set_title(title)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ------------------------------------------------------------------ statuses and records
def solution_summary(res: RtbResult) -> str:
    """One line: the verdict and the adjustments."""
    m, p = res.measurements, res.solution.predicted
    worst = max(range(len(m.regimes)), key=lambda r: float(np.abs(m.vibration_ips[r]).max()))
    vib = float(np.abs(m.vibration_ips[worst]).max())
    split = float(track_split_in(m.track_in).max())
    pv = float(np.abs(p.vibration_ips).max())
    ps = float(track_split_in(p.track_in).max())
    head = (f"measured: max 1/rev {vib:.3f} ips ({m.regimes[worst]}), max track split "
            f"{split:.3f} in")
    if res.state == "within_limits":
        return f"within limits in every regime, no adjustment needed ({head})"
    tail = (f"predicted max {pv:.3f} ips, split {ps:.3f} in, confidence "
            f"{res.solution.confidence:.2f}")
    if not res.solution.search_complete:
        tail += " (search stopped at its budget: the best combination found)"
    if res.state == "adjust" and not res.predicted_ok().all():
        return (f"out of limits ({head}): adjust {res.words()}; {tail}; predicted just "
                f"above the limits, within the linear model's error of them: fly and "
                f"re-measure")
    if res.state == "adjust":
        return f"out of limits ({head}): adjust {res.words()}; {tail}"
    return f"out of limits ({head}); best adjustment {res.words()} leaves it out: {tail}"


def solution_report(node_name: str, res: RtbResult | None, progress: str = "") -> StatusReport:
    """The ``<node>: rtb solution`` status (hardware ``main_rotor/rtb``)."""
    name = wire.status_name(node_name, TASK_RTB_SOLUTION)
    if res is None:
        return StatusReport(name, OK, "no complete measurement set yet"
                            + (f" ({progress})" if progress else ""),
                            value_pairs([("state", "measuring"), ("solution_number", 0)]),
                            HW_RTB)
    level = {"within_limits": OK, "adjust": WARN, "out_of_reach": ERROR}[res.state]
    m, p = res.measurements, res.solution.predicted
    pairs: list = [("state", res.state), ("solution_number", res.number),
                   ("within_limits", bool(res.predicted_ok().all())),
                   ("within_limits_measured", bool(res.measured_ok().all())),
                   ("within_limits_predicted", bool(res.predicted_ok().all())),
                   ("confidence", float(res.solution.confidence)),
                   ("adjustments", res.words()), ("n_adjustments", int(res.solution.n_adjustments)),
                   ("residual", float(res.solution.residual)),
                   ("initial_residual", float(res.solution.initial_residual)),
                   ("revolutions_per_regime", res.revolutions),
                   ("coefficients_learned", bool(res.learned)),
                   ("vibration_limit_ips", res.settings.vibration_limit_ips),
                   ("track_split_limit_in", res.settings.track_split_limit_in),
                   ("regimes", ",".join(m.regimes))]
    for kind, amounts in res.amounts().items():
        for b, x in enumerate(amounts, start=1):
            pairs.append((adjustment_key(kind, b), float(x)))
    split_m, split_p = track_split_in(m.track_in), track_split_in(p.track_in)
    for r, reg in enumerate(m.regimes):
        for c, ch in enumerate(m.vibration_channels):
            pairs += [(f"{reg}_{ch}_measured_ips", float(abs(m.vibration_ips[r, c]))),
                      (f"{reg}_{ch}_measured_phase_deg",
                       float(np.degrees(np.angle(m.vibration_ips[r, c])))),
                      (f"{reg}_{ch}_predicted_ips", float(abs(p.vibration_ips[r, c])))]
        pairs += [(f"{reg}_track_split_measured_in", float(split_m[r])),
                  (f"{reg}_track_split_predicted_in", float(split_p[r]))]
        for b in range(m.n_blades):
            pairs.append((f"{reg}_blade_{b + 1}_track_measured_in", float(m.track_in[r, b])))
    return StatusReport(name, level, solution_summary(res), value_pairs(pairs), HW_RTB)


def measurement_report(node_name: str, acq: RtbAcquisition, *, stale: bool = False,
                       stale_for_s: float = 0.0, coefficients: str = "ready") -> StatusReport:
    """The ``<node>: rtb measurement`` status: progress and data quality (hardware
    ``main_rotor/rtb``). WARN while bad data are being left out (since the last
    measurement), STALE without data."""
    name = wire.status_name(node_name, TASK_RTB_MEASUREMENT)
    s = acq.settings
    v = acq.visit
    done = [r.name for r in s.regimes if r.name in acq.measured]
    todo = [r.name for r in s.regimes if r.name not in acq.measured]
    reg = v.regime.name if v is not None and v.regime is not None else "none"
    pairs: list = [("state", acq.state), ("regime", reg),
                   ("revolutions_collected", len(v.revs) if v is not None else 0),
                   ("revolutions_per_regime", s.revolutions_per_regime),
                   ("regimes_measured", ",".join(done) or "none"),
                   ("regimes_to_measure", ",".join(todo) or "none"),
                   ("sets_completed", acq.sets_completed),
                   ("revolutions_seen", acq.revolutions),
                  ("revolutions_waiting_for_flight_condition", acq.waiting_revolutions),
                  ("unreported_revolutions", acq.unreported_revolutions),
                  ("leading_partial_revolutions", acq.leading_partial_revolutions),
                   ("coefficients", coefficients)]
    if acq.flight is not None:
        pairs += [("advance_ratio", acq.flight[0]),
                  ("thrust_coefficient_over_solidity", acq.flight[1])]
    for rname in done:                 # the regimes of the set measured so far
        m = acq.measured[rname]
        pairs += [(f"{rname}_{ch}_ips", float(abs(x)))
                  for ch, x in zip(VIBRATION_CHANNELS, m.vibration_ips)]
        pairs.append((f"{rname}_track_split_in", float(track_split_in(m.track_in))))
    pairs += [(k, acq.quality[k]) for k in QUALITY_KEYS]
    pairs.append(("last_problem", acq.last_problem or "none"))
    progress = (f"regime {reg} ({acq.state}, {len(v.revs) if v else 0}/"
                f"{s.revolutions_per_regime} rev); measured: {', '.join(done) or 'none'}")
    if stale:
        return StatusReport(name, STALE, f"no rotor data for {stale_for_s:.1f} s; {progress}",
                            value_pairs(pairs + [("stale_for_s", stale_for_s)]), HW_RTB)
    if acq.problem_since_measure:
        bad = sum(acq.quality[k] for k in QUALITY_KEYS)
        return StatusReport(name, WARN, f"data quality: {acq.last_problem} ({bad} problems "
                            f"counted); bad data left out, no measurement from them; "
                            f"{progress}", value_pairs(pairs), HW_RTB)
    return StatusReport(name, OK, progress, value_pairs(pairs), HW_RTB)


def solution_record(res: RtbResult, ts=None):
    """The ``sh60_rotor/msg/RtbSolution`` bag record of a result."""
    from rotor_sim.bags.types import RTB_SOLUTION, new_message, time_msg
    m, p = res.measurements, res.solution.predicted
    level = {"within_limits": OK, "adjust": WARN, "out_of_reach": ERROR}[res.state]
    return new_message(
        RTB_SOLUTION, ts=ts,
        header=new_message("std_msgs/msg/Header", ts=ts, stamp=time_msg(res.stamp_ns, ts=ts),
                           frame_id=wire.HUB_FRAME),
        state=res.state, level=level, solution_number=res.number,
        regimes=list(m.regimes),
        advance_ratio=[r.advance_ratio for r in res.regimes],
        thrust_coefficient_over_solidity=[r.ct_sigma for r in res.regimes],
        revolutions_per_regime=res.revolutions,
        vibration_channels=list(m.vibration_channels), n_blades=m.n_blades,
        vibration_measured_ips=np.abs(m.vibration_ips).ravel(),
        vibration_measured_phase_rad=np.angle(m.vibration_ips).ravel(),
        vibration_predicted_ips=np.abs(p.vibration_ips).ravel(),
        vibration_predicted_phase_rad=np.angle(p.vibration_ips).ravel(),
        track_measured_in=m.track_in.ravel(), track_predicted_in=p.track_in.ravel(),
        lead_lag_measured_in=m.lead_lag_in.ravel(), lead_lag_predicted_in=p.lead_lag_in.ravel(),
        track_split_measured_in=track_split_in(m.track_in),
        track_split_predicted_in=track_split_in(p.track_in),
        adjustment_kinds=list(res.kinds), adjustment_units=list(res.units),
        adjustments=np.asarray(res.solution.amounts, dtype=float).ravel(),
        adjustment_steps=np.asarray(res.solution.steps).ravel(),
        installed=np.stack([res.installed_arrays()[k] for k in res.kinds]).ravel(),
        vibration_limit_ips=res.settings.vibration_limit_ips,
        track_split_limit_in=res.settings.track_split_limit_in,
        within_limits_measured=bool(res.measured_ok().all()),
        within_limits_predicted=bool(res.predicted_ok().all()),
        confidence=float(res.solution.confidence), residual=float(res.solution.residual),
        initial_residual=float(res.solution.initial_residual), message=solution_summary(res))


def regime_table(res: RtbResult, which: str = "measured") -> list[str]:
    """Lines ``regime  vertical ips  roll ips  track split in  ok`` of the measured or
    predicted values."""
    m = res.measurements if which == "measured" else res.solution.predicted
    ok = within_limits(m, res.settings.vibration_limit_ips, res.settings.track_split_limit_in)
    split = track_split_in(m.track_in)
    lines = [f"  {'regime':<9s} " + " ".join(f"{c + ' ips':>13s}" for c in m.vibration_channels)
             + f" {'track split in':>15s}  within limits"]
    for r, reg in enumerate(m.regimes):
        lines.append(f"  {reg:<9s} " + " ".join(f"{abs(x):13.3f}" for x in m.vibration_ips[r])
                     + f" {split[r]:15.3f}  {'yes' if ok[r] else 'NO'}")
    return lines


def print_result(res: RtbResult, out=sys.stdout) -> None:
    """The solution as a table: measured and predicted per regime, then the adjustments."""
    out.write(f"RTB solution {res.number}: {solution_summary(res)}\n")
    inst = res.installed_arrays()
    parts = [f"{installed_parameter(k)} {[round(float(x), 4) for x in inst[k]]}"
             for k in res.kinds if np.any(inst[k])]
    out.write("installed before it (the limits apply to installed + new): "
              + ("; ".join(parts) or "nothing") + "\n")
    if res.learned:
        out.write("coefficients refined from the previous set and this one (learned "
                  "update)\n")
    out.write("measured:\n" + "\n".join(regime_table(res, "measured")) + "\n")
    out.write("predicted after the adjustments:\n"
              + "\n".join(regime_table(res, "predicted")) + "\n")
    out.write(f"adjustments: {res.words()}\n")
    out.flush()
