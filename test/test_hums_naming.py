"""What the HUMS names while a rotor state lasts (rotor_hums.monitor.naming) and the window
split at a change point (rotor_hums.change_point.split_point, the monitor's restart).

The physics case: a torsion crack on blade 3 at its default magnitude switched in after
a learned baseline, under the dataset sensors plus noise in the style of Ganguli, Chopra
& Haas (each harmonic of each channel perturbed per revolution by 15 % of the change the
fault makes there). The fault is too small against that noise for the per-revolution
change test, so without the split the first verdict was made on a window mixing healthy
and cracked revolutions and named the whole local-stiffness-loss group. Checked here:
the window restarts at the change point and the crack is named alone; with the split
disabled the group narrows to the crack on fresh verdicts; long noisy runs never
alternate, healthy ones never name a fault.
"""
import hums_support as hs
import numpy as np
import pytest

import rotor_hums.monitor.verdict as verdict_module
from rotor_hums.change_point import SPLIT_T, split_point
from rotor_hums.core import HumsCore
from rotor_hums.hums_config import HumsConfig
from rotor_hums.isolation_types import FAULT_FAMILIES, Finding
from rotor_hums.monitor.naming import NARROW_VERDICTS, NamingMemory, alternations
from rotor_hums.study.harness import fault_solution, feed, healthy_solution
from rotor_hums.synthetic import relative_phasor_noise, schedule_stream, sensor_profile

LOCAL = FAULT_FAMILIES["local stiffness loss"]
#: the case: learned baseline, then the crack from this revolution on
ONSET_REV = 32
FAULT_REVS = 60
#: Ganguli-style noise: this fraction of each harmonic's own change
RELATIVE_NOISE = 0.15


@pytest.fixture(scope="module")
def fm():
    return hs.feature_map()


def _run(fm, seed, profile="dataset_sensors", kind="torsion_crack", blades=(3,),
         fault_revs=FAULT_REVS, onset=ONSET_REV, **config):
    """The case's verdicts: ``[(rev, verdict, window revolutions)]`` after each revolution."""
    h = healthy_solution()
    f = fault_solution([(kind, blades, None, None)])
    pn = relative_phasor_noise(h, f, RELATIVE_NOISE)
    core = HumsCore(HumsConfig(**config), feature_map=fm)
    p = sensor_profile(profile)
    s = schedule_stream([(h, onset), (f, fault_revs)], noise=p.noise,
                        rng=np.random.default_rng(seed), phasor_noise=pn)
    out = []
    feed(core, s, on_verdict=lambda r, v: out.append((r, v, core.window.revolutions())))
    return core, out


def _named_sets(out, blades=(3,)):
    return [frozenset(f.kinds) for _, v, _ in out for f in v.findings
            if tuple(f.blades) == blades]


@pytest.mark.parametrize("seed", range(6))
def test_a_small_crack_under_noise_is_named_alone_after_the_change_point(fm, seed):
    core, out = _run(fm, seed)
    named = [(r, v, w) for r, v, w in out if v.findings]
    assert named, "the crack was never detected"
    for r, v, w in named:
        # never a verdict on a window that reaches back before the change
        assert w.min() >= ONSET_REV - 1, (r, w, v.message)
    sets = _named_sets(out)
    assert sets[-1] == {"torsion_crack"}, out[-1][1].message
    assert all("torsion_crack" in s for s in sets)
    assert alternations(sets) == 0
    assert "within the averaging window" in core.restart_reason or \
        min(w.min() for _, _, w in named) >= ONSET_REV


@pytest.mark.parametrize("seed", range(3))
def test_without_the_split_the_group_narrows_to_the_crack_on_fresh_verdicts(fm, seed,
                                                                           monkeypatch):
    monkeypatch.setattr(verdict_module, "SPLIT_T", np.inf)
    core, out = _run(fm, seed)
    sets = _named_sets(out)
    assert sets and len(sets[0]) > 1 and "torsion_crack" in sets[0], \
        "the mixed window named a group"
    assert sets[0] <= set(LOCAL)
    assert sets[-1] == {"torsion_crack"}
    assert core.naming.narrowed == ["torsion_crack"]
    first = next(w for _, v, w in out if v.findings)
    narrowed = next(w for _, v, w in out if v.findings and len(v.findings[0].kinds) == 1)
    # fresh windows: after the naming one, NARROW_VERDICTS disjoint windows of 8
    assert narrowed.max() >= first.max() + NARROW_VERDICTS * 8
    assert alternations(sets) == 0


def test_long_noisy_sensor_runs_never_alternate_and_never_name_another_family(fm):
    for seed in range(3):
        core, out = _run(fm, 100 + seed, profile="noisy_sensors", kind="compound_crack",
                         blades=(4,), fault_revs=300)
        sets = _named_sets(out, (4,))
        assert alternations(sets) == 0, sets
        assert all("compound_crack" in s for s in sets)
        assert not any(f.blades != (4,) for _, v, _ in out for f in v.findings)


def test_long_healthy_noisy_runs_name_no_fault(fm):
    h = healthy_solution()
    p = sensor_profile("noisy_sensors")
    core = HumsCore(HumsConfig(), feature_map=fm)
    s = schedule_stream([(h, 600)], noise=p.noise, drop=p.drop,
                        rng=np.random.default_rng(7))
    alarms = []
    feed(core, s, on_verdict=lambda r, v: alarms.append(r) if v.findings else None)
    assert alarms == []


# ------------------------------------------------------------------ the split statistic
def test_the_split_statistic_is_standard_normal_on_one_state_and_finds_a_step():
    rng = np.random.default_rng(0)
    R, E = 8, 40
    var = rng.uniform(0.5, 2.0, E)
    f = rng.standard_normal(E) + 1j * rng.standard_normal(E)

    def noise(n):
        return (rng.standard_normal((n, R, E)) + 1j * rng.standard_normal((n, R, E))) \
            * np.sqrt(var / 2)
    ts = np.array([split_point(d, var, f)[1] for d in noise(4000)])
    # the largest of 7 correlated z statistics: above 4.5 at most 7 x 6.8e-6 of the time
    assert np.mean(np.abs(ts) > SPLIT_T) <= 1e-3
    assert 1.0 < np.std(ts) < 2.0
    # a step of 2.5 noise standard deviations per revolution along f, from revolution 3
    g = f / np.sqrt(np.sum(np.abs(f) ** 2 / var))
    d = noise(1)[0]
    d[3:] += 2.5 * np.sqrt(2) * g * np.sqrt(1.0)
    k, t = split_point(d, var, f)
    assert k == 3 and t > SPLIT_T
    assert split_point(d[:1], var, f) == (0, 0.0)


# ------------------------------------------------------------------ the naming rules
def _finding(kinds, probs, blades=(3,)):
    kp = dict(zip(kinds, probs))
    est = {k: (0.1, 0.01, "fraction", 0.5, 0.02) for k in kinds}
    return Finding(tuple(kinds), tuple(probs), blades, 0.1, 0.01, "fraction", 0.5, 0.02,
                   "local stiffness loss" if len(kinds) > 1 else "", 1.0, kp, est)


GROUP = _finding(LOCAL, (0.5, 0.1, 0.2, 0.1, 0.1))
TORSION = _finding(("torsion_crack",), (0.97,))
COMPOUND = _finding(("compound_crack",), (0.95,))


def test_a_group_narrows_only_on_fresh_disjoint_verdicts():
    m = NamingMemory()
    assert m.name(GROUP, 0, 7, 0.9).kinds == LOCAL
    # overlapping the naming window: not fresh, the group is held
    for last in range(8, 15):
        assert m.name(TORSION, last - 7, last, 0.9).kinds == LOCAL
    # fresh windows 8-15, 16-23, 24-31: narrowed at the third
    assert m.name(TORSION, 8, 15, 0.9).kinds == LOCAL
    assert m.name(TORSION, 9, 16, 0.9).kinds == LOCAL        # overlaps the counted one
    assert m.name(TORSION, 16, 23, 0.9).kinds == LOCAL
    shown = m.name(TORSION, 24, 31, 0.9)
    assert shown.kinds == ("torsion_crack",) and m.narrowed == ["torsion_crack"]
    # a later group that holds the named kind names the kind, with its own probability
    later = m.name(GROUP, 32, 39, 0.9)
    assert later.kinds == ("torsion_crack",) and later.probabilities == (0.5,)


def test_an_interrupted_count_starts_again():
    m = NamingMemory()
    m.name(GROUP, 0, 7, 0.9)
    m.name(TORSION, 8, 15, 0.9)
    m.name(TORSION, 16, 23, 0.9)
    m.name(GROUP, 24, 31, 0.9)                    # not alone: the count restarts
    m.name(TORSION, 32, 39, 0.9)
    assert m.name(TORSION, 40, 47, 0.9).kinds == LOCAL
    assert m.name(TORSION, 48, 55, 0.9).kinds == ("torsion_crack",)


def test_alternation_is_a_return_to_a_set_left_and_never_happens():
    assert alternations([{"a"}, {"a"}, {"b"}, {"a"}]) == 1
    assert alternations([{"a"}, {"a", "b"}, {"a"}]) == 1
    assert alternations([{"a", "b"}, {"a"}, {"a"}]) == 0
    m = NamingMemory()
    shown = [m.name(TORSION, 0, 7, 0.9).kinds]
    # a contradicting kind widens (honest); the named kind can then never come back
    shown.append(m.name(COMPOUND, 8, 15, 0.9).kinds)
    assert set(shown[-1]) == {"torsion_crack", "compound_crack"}
    for i in range(2, 12):
        shown.append(m.name(TORSION, 8 * i, 8 * i + 7, 0.9).kinds)
    assert alternations(shown) == 0, shown
    # a rotor state's restart forgets the naming
    m.reset()
    assert m.named((3,)) == () and m.name(TORSION, 200, 207, 0.9).kinds == ("torsion_crack",)
