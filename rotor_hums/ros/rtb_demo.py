"""``rotor_rtb demo``: the closed track-and-balance loop as separate processes.

Starts (or uses running) ``rotor_sim_node``, ``hums_node`` and ``rtb_node`` from the installed
executables, injects an imbalance and a mistrack through the sim's fault parameters, prints
the HUMS verdict, flies the regime schedule, applies the RTB solution through the sim's
``rtb.*`` parameters and flies again, printing vibration and track per regime before and
after each adjustment flight. Talks to the nodes only through topics and parameter services.
"""
from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from rotor_sim import wire
from rotor_sim.install_paths import executable
from rotor_sim.ros.graph_client import GraphClient

from ..rtb.parameters import (
    ADJUSTMENT_PARAMETERS,
    DEMO_IMBALANCE_LB,
    DEMO_MISTRACK_DEG,
    DEMO_RATE,
    RTB_NODE,
    TASK_RTB_MEASUREMENT,
    TASK_RTB_SOLUTION,
    RtbSettings,
    adjustment_key,
    installed_parameter,
)
from ..rtb.sensors import VIBRATION_CHANNELS

__all__ = ["run_demo"]


# ------------------------------------------------------------------ rotor_rtb demo
def _set_parameters(client: GraphClient, node_name: str, values: dict) -> None:
    """Set ``values`` on ``node_name``; a refusal stops the demo with the node's reasons."""
    res = client.set_parameters(node_name, values)
    bad = [r.reason for r in res if not r.successful]
    if bad:
        raise RuntimeError(f"{node_name} refused {list(values)}: {'; '.join(bad)}")


def _trigger(client: GraphClient, service: str, timeout: float = 30.0) -> str:
    """Call a Trigger service; its message (the demo stops when the service is absent)."""
    res = client.call_trigger(service, timeout)
    if res is None:
        raise RuntimeError(f"service {service} not available")
    return res.message


class _Abort(Exception):
    """The demo cannot go on (timeout, refused parameter, a node died, a signal)."""


@dataclasses.dataclass
class _Demo:
    settings: RtbSettings
    flights: int
    rate: float
    imbalance_blade: int
    mistrack_blades: tuple
    imbalance_lb: float
    mistrack_deg: float
    use_running: bool
    hums: bool
    timeout_s: float

    def __post_init__(self):
        self.t0 = time.monotonic()
        self.procs: list = []
        self.stop = threading.Event()
        self.sim = "/" + wire.SIM_NODE
        self.rtb = "/" + RTB_NODE
        self.totals = {k: [0.0] * self.settings.n_blades for k in self.settings.adjustments}
        self.adjusted = 0

    # -- output and waiting ------------------------------------------------------------
    def say(self, who: str, text: str):
        print(f"[{time.monotonic() - self.t0:7.1f} s] {who:<5s} {text}", flush=True)

    def wait(self, predicate, what: str, timeout: float | None = None):
        end = min(self.t0 + self.timeout_s, time.monotonic() + (timeout or self.timeout_s))
        while True:
            if self.stop.is_set():
                raise _Abort("interrupted")
            for p in self.procs:
                if p[1].poll() is not None:
                    raise _Abort(f"{p[0]} exited with {p[1].returncode} "
                                 f"(log: {p[2]})")
            v = predicate()
            if v:
                return v
            if time.monotonic() > end:
                raise _Abort(f"timed out waiting for {what}")
            time.sleep(0.05)

    # -- processes ---------------------------------------------------------------------
    def start(self, exe: str, args: list):
        log = Path(os.environ.get("TMPDIR", "/tmp")) / f"rotor_rtb_demo_{os.getpid()}_{exe}.log"
        f = open(log, "wb")
        env = dict(os.environ, PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1")
        p = subprocess.Popen([executable(exe), "--ros-args", *args], stdout=f,
                             stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                             start_new_session=True)
        self.procs.append((exe, p, log, f))
        self.say("DEMO", f"started {exe} (pid {p.pid}, log {log})")

    def stop_all(self):
        for _exe, p, _log, _f in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for _exe, p, _log, f in self.procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=5)
            f.close()

    # -- the loop ----------------------------------------------------------------------
    def truth(self):
        s = self.c.status(wire.TASK_TRUTH)
        return None if s is None else s[2]

    def set_sim(self, values: dict, what: str):
        before = self.truth() or {}
        gen = int(before.get("configuration", "-1"))
        _set_parameters(self.c, self.sim, values)
        self.wait(lambda: (t := self.truth()) is not None
                  and int(t.get("configuration", "-1")) > gen
                  and t.get("change_pending") == "false", f"the sim to switch in {what}")

    def fly(self, flight: int):
        """Fly the schedule once; returns the solution status values."""
        regs = self.settings.regimes
        last = self.c.status(TASK_RTB_SOLUTION)
        n0 = int(last[2].get("solution_number", "0")) if last else 0
        for i, r in enumerate(regs):
            t = self.truth() or {}
            here = (abs(float(t.get("advance_ratio", "nan")) - r.advance_ratio) < 1e-9 and
                    abs(float(t.get("thrust_coefficient_over_solidity", "nan"))
                        - r.ct_sigma) < 1e-9)
            if not here:
                self.set_sim({"advance_ratio": float(r.advance_ratio),
                              "thrust_coefficient_over_solidity": float(r.ct_sigma)},
                             f"regime {r.name}")
            if i == 0:
                _trigger(self.c, self.rtb + "/restart_measurement")
            self.say("FLY", f"flight {flight}: regime {r.name} (mu {r.advance_ratio:g}, "
                     f"C_T/sigma {r.ct_sigma:g})")
            if i < len(regs) - 1:
                def measured(name=r.name):
                    s = self.c.status(TASK_RTB_MEASUREMENT)
                    if s is not None and name in s[2].get("regimes_measured", "").split(","):
                        return s[2]
                    s = self.c.status(TASK_RTB_SOLUTION)     # the set completed meanwhile
                    return s[2] if s is not None and \
                        int(s[2].get("solution_number", "0")) > n0 else None
                vals = self.wait(measured, f"the RTB measurement of {r.name}")
                self.say("RTB", f"  {r.name} measured: "
                         + self._regime_line(vals, r.name, "solution_number" in vals))

        def solved():
            s = self.c.status(TASK_RTB_SOLUTION)
            return s if s is not None and int(s[2].get("solution_number", "0")) > n0 else None
        level, msg, vals, _ = self.wait(solved, "the RTB solution")
        self.say("RTB", f"  {regs[-1].name} measured: "
                 + self._regime_line(vals, regs[-1].name, solution=True))
        return vals, msg

    @staticmethod
    def _regime_line(vals: dict, name: str, solution: bool = False) -> str:
        suf = "_measured" if solution else ""
        parts = [f"{c} {float(vals[f'{name}_{c}{suf}_ips']):.3f} ips"
                 for c in VIBRATION_CHANNELS if f"{name}_{c}{suf}_ips" in vals]
        split = vals.get(f"{name}_track_split{suf}_in")
        if split is not None:
            parts.append(f"track split {float(split):.3f} in")
        return ", ".join(parts)

    def table(self, vals: dict, which: str) -> list:
        out = []
        for r in self.settings.regimes:
            v = [float(vals.get(f"{r.name}_{c}_{which}_ips", "nan"))
                 for c in VIBRATION_CHANNELS]
            s = float(vals.get(f"{r.name}_track_split_{which}_in", "nan"))
            ok = (max(v) <= self.settings.vibration_limit_ips
                  and s <= self.settings.track_split_limit_in)
            out.append((r.name, v[0], v[1], s, ok))
        return out

    def run(self) -> int:
        s = self.settings
        if not self.use_running:
            self.start(wire.SIM_NODE, ["-p", "publish_clock:=true",
                                       "-p", f"real_time_factor:={self.rate:g}"])
            if self.hums:
                self.start(wire.HUMS_NODE, ["-p", "use_sim_time:=true",
                                            "-p", "baseline:=model",
                                            "-p", "feature_map_envelope:=false"])
            self.start(RTB_NODE, ["-p", "use_sim_time:=true",
                                  "-p", f"revolutions_per_regime:={s.revolutions_per_regime}",
                                  "-p", "regimes:=[" + ",".join(r.name for r in s.regimes) + "]",
                                  "-p", "adjustments:=[" + ",".join(s.adjustments) + "]",
                                  "-p", f"no_adjust_blade:={s.no_adjust_blade}",
                                  "-p", f"max_adjustments:={s.max_adjustments}"])
        self.c = GraphClient("rotor_rtb_demo")
        self.wait(lambda: self.truth() is not None, "the sim's ground truth status")
        self.wait(lambda: self.c.status(TASK_RTB_MEASUREMENT) is not None, "rtb_node")
        # the injection: an imbalance and a mistrack
        kinds = ["chordwise_imbalance", "track_split"]
        self.say("USER", f"inject chordwise_imbalance ({self.imbalance_lb:g} lb moved) on "
                 f"blade {self.imbalance_blade} and track_split ({self.mistrack_deg:g} deg) "
                 f"on blades {list(self.mistrack_blades)}")
        self.set_sim({"faults": kinds, "chordwise_imbalance.blade": self.imbalance_blade,
                      "chordwise_imbalance.magnitude": float(self.imbalance_lb),
                      "track_split.blades": list(self.mistrack_blades),
                      "track_split.magnitude": float(self.mistrack_deg)}, "the faults")
        self.say("SIM", (self.c.status(wire.TASK_TRUTH) or (0, ""))[1])
        if self.hums:
            def verdict():
                v = self.c.status(wire.TASK_ISOLATION)
                return v if v is not None and v[2].get("state") in ("fault", "poor_match") \
                    else None
            try:
                v = self.wait(verdict, "the HUMS verdict", timeout=240.0)
                self.say("HUMS", f"fault isolation: {v[1]}")
            except _Abort as e:
                if "interrupted" in str(e):
                    raise
                v = self.c.status(wire.TASK_ISOLATION)
                self.say("HUMS", f"no fault verdict ({e}); last: {v[1] if v else 'none'}")
        self.wait(lambda: (self.c.status(TASK_RTB_MEASUREMENT) or (0, "", {}))[2]
                  .get("coefficients") == "ready", "the influence coefficients", timeout=1800)
        first = None
        vals = {}
        for flight in range(self.flights + 1):
            vals, msg = self.fly(flight)
            first = first or vals
            self.say("RTB", f"solution {vals.get('solution_number')}: {msg}")
            if vals.get("within_limits_measured") == "true":
                break
            if flight == self.flights:
                break
            change = {}
            for kind in s.adjustments:
                for b in range(s.n_blades):
                    self.totals[kind][b] += float(vals.get(adjustment_key(kind, b + 1), "0"))
                change[ADJUSTMENT_PARAMETERS[kind]] = [float(x) for x in self.totals[kind]]
            self.say("USER", f"apply: {vals.get('adjustments')} -> "
                     + "; ".join(f"{k} {v}" for k, v in change.items()))
            # the maintainer's entry of what is now installed (limits, learned update)
            _set_parameters(self.c, self.rtb, {installed_parameter(k): v for k, v in
                                               zip(s.adjustments, change.values())})
            self.set_sim(change, "the adjustments")
            self.adjusted += 1
        ok = vals.get("within_limits_measured") == "true"
        print("\nbefore / after (measured), per regime:", flush=True)
        print(f"  {'regime':<9s} {'vertical ips':>20s} {'roll ips':>20s} "
              f"{'track split in':>20s}  within limits")
        for (name, v0, r0, s0, _), (_, v1, r1, s1, ok1) in zip(self.table(first, "measured"),
                                                               self.table(vals, "measured")):
            print(f"  {name:<9s} {v0:9.3f} -> {v1:7.3f} {r0:9.3f} -> {r1:7.3f} "
                  f"{s0:9.3f} -> {s1:7.3f}  {'yes' if ok1 else 'NO'}")
        print("applied in total: " + "; ".join(
            f"{ADJUSTMENT_PARAMETERS[k]} {[round(x, 4) for x in v]}"
            for k, v in self.totals.items()))
        print(("WITHIN LIMITS" if ok else "NOT within limits")
              + f" after {self.adjusted} adjustment flight(s); "
              f"{time.monotonic() - self.t0:.1f} s wall", flush=True)
        return 0 if ok else 1


def run_demo(settings: RtbSettings, *, flights: int = 2, rate: float = DEMO_RATE,
             imbalance_blade: int = 2, mistrack_blades: tuple = (1, 3),
             imbalance_lb: float = DEMO_IMBALANCE_LB, mistrack_deg: float = DEMO_MISTRACK_DEG,
             use_running: bool = False, hums: bool = True, timeout_s: float = 900.0) -> int:
    """``rotor_rtb demo`` (see :mod:`rotor_hums.ros.rtb_demo`); returns the exit status."""
    from rotor_sim.ros.runtime import ignore_stop_signals
    d = _Demo(settings, flights, rate, imbalance_blade, mistrack_blades, imbalance_lb,
              mistrack_deg, use_running, hums, timeout_s)
    old = {sig: signal.signal(sig, lambda *_: d.stop.set())
           for sig in (signal.SIGINT, signal.SIGTERM)}
    rc = 1
    try:
        rc = d.run()
    except (_Abort, RuntimeError, FileNotFoundError) as e:
        print(f"rotor_rtb demo: {e}", file=sys.stderr, flush=True)
        rc = 1
    finally:
        if getattr(d, "c", None) is not None:
            d.c.close()
        d.stop_all()
        for sig, h in old.items():
            signal.signal(sig, h)
        ignore_stop_signals()
    return rc

