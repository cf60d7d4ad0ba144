"""The offline HUMS decision studies of healthy and faulted flights (ROS-free), each driving
:class:`~rotor_hums.core.HumsCore` as :mod:`rotor_hums.study.harness` does and returning a
small dataclass of numbers with a ``.table()`` text:

* :func:`healthy_flight_sweep` -- a healthy rotor flown through slow ramps and steps of
  advance ratio 0.1-0.35 and C_T/sigma 0.06-0.09 after learning at the default condition;
  every verdict with a level above OK or any finding is a false alarm;
* :func:`kinds_blades_study` -- every kind on every blade at off-grid magnitudes and (for
  the located kinds) off-grid locations, at the default and an off-grid flight condition;
* :func:`pairs_study` -- two simultaneous faults on different blades;
* :func:`noisy_crack_study` -- the compound crack under the noisy-sensor profile, many
  successive verdicts: wrong names and alternation of the named kinds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rotor_sim.faults import FAULT_KINDS
from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA

from ..core import HumsCore
from ..hums_config import HumsConfig
from ..monitor.naming import alternations
from ..synthetic import schedule_stream, sensor_profile
from .harness import (
    case_text,
    fault_magnitude,
    fault_solution,
    feed,
    healthy_solution,
    is_alarm,
    noise_sets,
    run_case,
    score,
    text_table,
    verdict_outcome,
)

__all__ = ["STRICT_PAIRS", "OFF_GRID_CONDITION", "OFF_GRID_FACTORS", "OFF_GRID_LOCATIONS",
           "PAIRS", "SWEEP_ADVANCE_RATIO", "SWEEP_CT_SIGMA", "SWEEP_CT_STEP", "SWEEP_MU_STEP",
           "blade_sets", "healthy_flight_sweep", "kind_cases", "kinds_blades_study",
           "noisy_crack_study", "pair_outcome", "pairs_study", "ramp", "sweep_schedules"]

#: the study's off-grid flight condition (advance ratio, C_T/sigma)
OFF_GRID_CONDITION = (0.25, 0.08)
#: off-grid magnitude factors (x default magnitude, clipped to the kind's range)
OFF_GRID_FACTORS = (0.75, 1.5)
#: off-grid locations of the located kinds (x/R)
OFF_GRID_LOCATIONS = (0.25, 0.42, 0.8)
#: the healthy sweep's envelope (advance ratio, C_T/sigma) and ramp steps
SWEEP_ADVANCE_RATIO = (0.1, 0.35)
SWEEP_CT_SIGMA = (0.06, 0.09)
SWEEP_MU_STEP = 0.005
SWEEP_CT_STEP = 0.001
#: the two pairs held to the strictest check, both faults named as two:
#: ((kind, blades, magnitude or None), ...)
STRICT_PAIRS = (
    (("chordwise_imbalance", (2,), None), ("friction_pitch_control", (4,), None)),
    (("track_split", (2, 4), None), ("freeplay_lag_damper", (1,), None)),
)
#: a representative set of pairs on different blades (the strict pairs first)
PAIRS = STRICT_PAIRS + (
    (("chordwise_imbalance", (1,), None), ("chordwise_imbalance", (3,), 0.6)),
    (("friction_lag_hinge", (1,), None), ("friction_lag_hinge", (2,), 600.0)),
    (("freeplay_pitch_control", (3,), None), ("friction_flap_hinge", (1,), None)),
    (("torsion_crack", (2,), None), ("chordwise_imbalance", (4,), None)),
    (("stiffness_defect", (1,), None), ("friction_lag_hinge", (3,), None)),
    (("manufacturing_defect", (4,), None), ("freeplay_pitch_control", (2,), None)),
    (("bending_crack", (3,), None), ("track_split", (2, 4), None)),
    (("freeplay_lag_damper", (2,), None), ("friction_pitch_control", (3,), None)),
)


# ------------------------------------------------------------------------------ (a) sweep
def ramp(a: float, b: float, step: float) -> list:
    """The values from ``a`` to ``b`` in steps of ``step`` (both ends included)."""
    n = int(math.ceil(abs(b - a) / step - 1e-9))          # steps of at most ``step``
    return [a + (b - a) * i / n for i in range(1, n + 1)] if n else []


def sweep_schedules(quick: bool = False) -> dict:
    """The healthy flight sweep's schedules: name -> ``[(mu, C_T/sigma, n_revs), ...]``,
    each starting with the learning at the default condition: ramps of mu by
    :data:`SWEEP_MU_STEP` and of C_T/sigma by :data:`SWEEP_CT_STEP`, each value held one
    or two revolutions (``quick``: one), and steps across the envelope held 24
    revolutions (``quick``: 12)."""
    mu0, ct0 = DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA
    (mlo, mhi), (clo, chi) = SWEEP_ADVANCE_RATIO, SWEEP_CT_SIGMA
    learn = [(mu0, ct0, 30)]
    mus = ramp(mu0, mhi, SWEEP_MU_STEP) + ramp(mhi, mlo, SWEEP_MU_STEP) + \
        ramp(mlo, mu0, SWEEP_MU_STEP)
    cts = ramp(ct0, chi, SWEEP_CT_STEP) + ramp(chi, clo, SWEEP_CT_STEP) + \
        ramp(clo, ct0, SWEEP_CT_STEP)
    hold = (lambda i: 1) if quick else (lambda i: 1 + i % 2)   # noqa: E731
    out = {
        "slow ramp of mu (0.005 per 1-2 revs)":
            learn + [(m, ct0, hold(i)) for i, m in enumerate(mus)] + [(mu0, ct0, 12)],
        "slow ramp of C_T/sigma (0.001 per 1-2 revs)":
            learn + [(mu0, c, hold(i)) for i, c in enumerate(cts)] + [(mu0, ct0, 12)],
    }
    corners = [(mlo, clo), (mhi, chi), (0.2, 0.08), (mhi, clo), (mlo, chi), (0.25, 0.07),
               (mu0, ct0), (0.15, 0.065), (mhi, 0.085)]
    n_hold = 12 if quick else 24
    out["steps across the envelope"] = learn + [(m, c, n_hold) for m, c in corners]
    return out


@dataclass
class SweepResult:
    """False alarms of the healthy flight sweep: rows ``(schedule, noise, revolutions,
    verdicts, alarms, findings, restarts, states)``."""

    rows: list = field(default_factory=list)
    examples: list = field(default_factory=list)     # first alarm messages

    @property
    def alarms(self) -> int:
        return int(sum(r[4] for r in self.rows))

    @property
    def verdicts(self) -> int:
        return int(sum(r[3] for r in self.rows))

    def table(self) -> str:
        head = ["healthy flight sweep", "noise", "revs", "verdicts", "alarms", "findings",
                "restarts", "verdict states"]
        t = text_table(head, [list(r[:7]) + [r[7]] for r in self.rows])
        t += f"\ntotal: {self.alarms} alarms in {self.verdicts} verdicts"
        for e in self.examples[:5]:
            t += f"\n  alarm: {e}"
        return t


def healthy_flight_sweep(fm, noises=None, seed: int = 0, quick: bool = False,
                         average_revs: int = 8, learn_revs: int = 16) -> SweepResult:
    """(a) The healthy rotor through :func:`sweep_schedules` under each noise set (default
    all of :func:`noise_sets`); a verdict after every revolution (module docstring)."""
    sets = noise_sets()
    names = list(sets) if noises is None else list(noises)
    res = SweepResult()
    for sname, sched in sweep_schedules(quick).items():
        pieces = [(healthy_solution(m, c), n) for m, c, n in sched]
        for j, nname in enumerate(names):
            noise, drop = sets[nname]
            core = HumsCore(HumsConfig(average_revs=average_revs, learn_revs=learn_revs),
                            feature_map=fm)
            s = schedule_stream(pieces, noise=noise, drop=drop, rng=seed + 17 * j)
            states: dict = {}
            cnt = {"n": 0, "alarms": 0, "findings": 0}

            def on(r, v, states=states, cnt=cnt, sname=sname, nname=nname, core=core, s=s):
                if core.baseline is None:
                    return
                cnt["n"] += 1
                states[v.state] = states.get(v.state, 0) + 1
                if is_alarm(v):
                    cnt["alarms"] += 1
                    cnt["findings"] += len(v.findings)
                    if len(res.examples) < 20:
                        res.examples.append(f"{sname}, {nname}, rev {r} at mu "
                                            f"{s.flight_advance_ratio[r]:.3f} C_T/sigma "
                                            f"{s.flight_ct_sigma[r]:.4f}: [{v.state}] "
                                            f"{v.message}")
            R = feed(core, s, on_verdict=on)
            st = ", ".join(f"{k} {n}" for k, n in sorted(states.items()))
            res.rows.append((sname, nname, R, cnt["n"], cnt["alarms"], cnt["findings"],
                             core.averaging_restarts, st))
    return res


# ------------------------------------------------------------------------------ (b) kinds
def blade_sets(kind: str) -> list:
    """Every blade set a kind can sit on: each blade, or for track split the two pairs of
    opposite blades."""
    if len(FAULT_KINDS[kind].default_blades) == 2:
        return [(1, 3), (2, 4)]
    return [(b,) for b in range(1, 5)]


def kind_cases(quick: bool = False) -> list:
    """``[(kind, blades, magnitude, location), ...]`` of :func:`kinds_blades_study`:
    every kind on every blade set at :data:`OFF_GRID_FACTORS` and, for located kinds,
    :data:`OFF_GRID_LOCATIONS`; ``quick``: each blade set once, factor and location
    cycling."""
    out = []
    for kind, k in FAULT_KINDS.items():
        locs = OFF_GRID_LOCATIONS if k.default_location is not None else (None,)
        i = 0
        for blades in blade_sets(kind):
            combos = [(f, loc) for f in OFF_GRID_FACTORS for loc in locs]
            if quick:
                combos = [combos[i % len(combos)]]
            for f, loc in combos:
                out.append((kind, blades, fault_magnitude(kind, f), loc))
                i += 1
    return out


@dataclass
class ScoreResult:
    """Outcome counts per group: ``rows`` ``(group, n, right, right_ambiguous, healthy,
    wrong, poor_match)`` (:func:`verdict_outcome`; poor_match: not right, and the verdict
    says its explanation is incomplete); ``failures`` (case, state, message) of every
    case not right."""

    title: str
    rows: list = field(default_factory=list)
    failures: list = field(default_factory=list)

    def total(self, what: str) -> int:
        i = ["n", "right", "right_ambiguous", "healthy", "wrong", "poor_match"].index(what)
        return int(sum(r[1 + i] for r in self.rows))

    def table(self) -> str:
        t = text_table([self.title, "cases", "right", "right ambig.", "healthy (missed)",
                    "wrong", "poor match (not right)"], self.rows)
        tot = [self.total(w) for w in ("n", "right", "right_ambiguous", "healthy", "wrong",
                                       "poor_match")]
        t += "\ntotal: " + ", ".join(f"{n} {w}" for n, w in zip(
            tot, ("cases", "right", "right ambiguous", "missed", "wrong", "poor match")))
        for f in self.failures[:12]:
            t += f"\n  {f[0]}: [{f[1]}] {f[2]}"
        if len(self.failures) > 12:
            t += f"\n  ... {len(self.failures) - 12} more"
        return t
def kinds_blades_study(fm, conditions=((DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA),
                                       OFF_GRID_CONDITION), quick: bool = False,
                       noise=None, seed: int = 0) -> ScoreResult:
    """(b) Every kind on every blade (:func:`kind_cases`) at each flight condition, noiseless
    by default, with dropped, duplicated and jittered samples; rows per (condition, kind)."""
    res = ScoreResult("kind on every blade")
    for mu, ct in conditions:
        by_kind: dict = {}
        for i, (kind, blades, mag, loc) in enumerate(kind_cases(quick)):
            sol = fault_solution([(kind, blades, mag, loc)], mu, ct)
            c = by_kind.setdefault(kind, dict.fromkeys(
                ("n", "right", "right_ambiguous", "healthy", "wrong", "poor_match"), 0))
            c["n"] += 1
            case = f"mu {mu:g} C_T/sigma {ct:g}: " + case_text([(kind, blades, mag, loc)])
            try:
                _, v = run_case(fm, sol, noise=noise, seed=seed + i)
            except Exception as exc:           # a crash of the HUMS is a wrong verdict
                c["wrong"] += 1
                res.failures.append((case, "error", f"{type(exc).__name__}: {exc}"))
                continue
            sc = verdict_outcome(v, [(kind, blades)])
            c[sc] += 1
            if sc not in ("right", "right_ambiguous"):
                res.failures.append((case, v.state, v.message))
        for kind, c in by_kind.items():
            res.rows.append((f"mu {mu:g} C_T/s {ct:g} {kind}", c["n"], c["right"],
                             c["right_ambiguous"], c["healthy"], c["wrong"], c["poor_match"]))
    return res


# ------------------------------------------------------------------------------ (c) pairs
@dataclass
class PairResult:
    """Pairs of faults: rows ``(case, outcome, state, message)``, outcome 'both' (both
    named, right or right-ambiguous), 'one+poor' (one named and a poor match), 'one' (one
    named, the other missed without a poor match), 'wrong'."""

    rows: list = field(default_factory=list)

    def count(self, outcome: str) -> int:
        return sum(r[1] == outcome for r in self.rows)

    def table(self) -> str:
        t = text_table(["pair of faults", "outcome", "state"], [r[:3] for r in self.rows])
        t += "\ntotal: " + ", ".join(f"{self.count(o)} {o}" for o in
                                     ("both", "one+poor", "one", "wrong"))
        for r in self.rows:
            if r[1] != "both":
                t += f"\n  {r[0]}: {r[3]}"
        return t


def pair_outcome(v, truth) -> str:
    """Outcome of a verdict on two true faults (:class:`PairResult`)."""
    sc = score(v.findings, truth)
    if sc in ("right", "right_ambiguous"):
        return "both"
    named = [t for t in truth if score([f for f in v.findings
                                        if tuple(f.blades) == tuple(sorted(t[1]))], [t])
             in ("right", "right_ambiguous")]
    extra = len(v.findings) - len(named)
    if len(named) == 1 and extra == 0:
        return "one+poor" if v.state == "poor_match" else "one"
    return "wrong"


def pairs_study(fm, pairs=PAIRS, condition=(DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA),
                noise=None, seed: int = 0) -> PairResult:
    """(c) Each pair of :data:`PAIRS` (magnitude None = the kind's default) at ``condition``."""
    res = PairResult()
    for i, pair in enumerate(pairs):
        faults = [(k, tuple(b), fault_magnitude(k, 1.0) if m is None else float(m), None)
                  for k, b, m in pair]
        sol = fault_solution(faults, *condition)
        truth = [(k, b) for k, b, _, _ in faults]
        try:
            _, v = run_case(fm, sol, noise=noise, seed=seed + i)
        except Exception as exc:               # a crash of the HUMS is a wrong verdict
            res.rows.append((case_text(faults), "wrong", "error",
                             f"{type(exc).__name__}: {exc}"))
            continue
        res.rows.append((case_text(faults), pair_outcome(v, truth), v.state, v.message))
    return res


# ------------------------------------------------------------------------------ (d) crack
@dataclass
class NoisyCrackResult:
    """Successive verdicts on one faulted rotor: counts by score, ``alternations`` (a
    return to a named set left before: :func:`rotor_hums.monitor.naming.alternations`),
    the named sets seen."""

    case: str
    noise: str
    counts: dict
    alternations: int
    kind_sets: dict
    messages: list

    def table(self) -> str:
        n = sum(self.counts.values())
        rows = [[k, v] for k, v in self.counts.items()]
        rows.append(["alternations of the named kinds", self.alternations])
        t = f"noisy-sensor set: {self.case} ({self.noise}), {n} successive verdicts\n"
        t += text_table(["outcome", "verdicts"], rows)
        for ks, c in self.kind_sets.items():
            t += f"\n  named {ks}: {c} verdicts"
        wrong = [m for s, m in self.messages if s == "wrong"]
        for m in wrong[:3]:
            t += f"\n  wrong: {m}"
        return t


def noisy_crack_study(fm, kind: str = "compound_crack", blades=(4,), magnitude=None,
                      n_verdicts: int = 40, every: int = 4, profile: str = "noisy_sensors",
                      average_revs: int = 64, learn_revs: int = 64, seed: int = 3,
                      location=None) -> NoisyCrackResult:
    """(d) ``kind`` on ``blades`` under a sensor profile of ``config/``; after learning and
    one full window, ``n_verdicts`` verdicts ``every`` revolutions (4: the node's 1 Hz)."""
    p = sensor_profile(profile)
    mag = fault_magnitude(kind, 1.0) if magnitude is None else float(magnitude)
    sol = fault_solution([(kind, blades, mag, location)])
    core = HumsCore(HumsConfig(average_revs=average_revs, learn_revs=learn_revs),
                    feature_map=fm)
    rng = np.random.default_rng(seed)
    h = schedule_stream([(healthy_solution(), learn_revs + 2)], noise=p.noise, drop=p.drop,
                        rng=rng)
    feed(core, h)
    s = schedule_stream([(sol, average_revs + 2 + n_verdicts * every)], noise=p.noise,
                        drop=p.drop, rng=rng, t0_ns=h.next_t0_ns, psi0=h.next_psi0)
    counts = dict.fromkeys(("right", "right_ambiguous", "healthy", "wrong"), 0)
    msgs: list = []
    sets: dict = {}
    state: dict = {"n": 0}
    named: list = []
    truth = [(kind, tuple(blades))]

    def on(r, v):
        if state["n"] >= n_verdicts:
            return
        state["n"] += 1
        sc = score(v.findings, truth)
        counts[sc] += 1
        msgs.append((sc, v.message))
        if v.findings:
            ks = " | ".join(f"{'/'.join(f.kinds)} {list(f.blades)}" for f in v.findings)
            sets[ks] = sets.get(ks, 0) + 1
            named.append(ks)
    feed(core, s, on_verdict=on,
          when=lambda r: r >= average_revs + 1 and (r - average_revs - 1) % every == 0)
    return NoisyCrackResult(f"{kind} on blade(s) {list(blades)} at {mag:g}", p.source,
                            counts, alternations([{k} for k in named]), sets, msgs)
