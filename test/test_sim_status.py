"""The sim's /diagnostics content without ROS (rotor_sim.sim_status.sim_reports): names,
hardware ids, levels, keys with units, nothing unknown spelled as nan, the ground truth
readable by its codec."""
from __future__ import annotations

import math

import pytest

from rotor_sim import truth, wire
from rotor_sim.faults import FaultSpec
from rotor_sim.sim_status import ActiveConfiguration, PublishingState, SolverState, sim_reports
from rotor_sim.status import ERROR, OK, WARN
from rotor_sim.stream import NOISE_CHANNELS, PeriodicStream, Realism
from rotor_sim.trim import FlightCondition

N = 64
START_NS = 5_000_000_000
IDLE = SolverState(solving=False, requested_faults=(), request_failed=False, last_failed=False,
                   failed_request=(), last_error="", last_solve_time_s=float("nan"),
                   solves_ok=0, solves_failed=0)
PUB = PublishingState(sim_time=True, real_time_factor=0.0, samples_published=0,
                      blocks_skipped=0)


def _stream(sol, faults=(), realism=Realism()):
    tag = ActiveConfiguration(0, FlightCondition(), tuple(faults), sol.trim_deg, sol.converged,
                              1.25, sol.trim.iterations, sol.trim.rotor_solves)
    return PeriodicStream(sol, N, realism, tag=tag)


def _stamp(st):
    return lambda k: START_NS + int(round(k * st.sample_period_s * 1e9))


def _values(r):
    return dict(r.values)


def test_names_hardware_and_levels_of_a_healthy_stream(baseline_solution):
    st = _stream(baseline_solution)
    reports = sim_reports("rotor_sim_b", st, IDLE, PUB, _stamp(st))
    assert [r.name for r in reports] == ["rotor_sim_b: ground truth", "rotor_sim_b: solver",
                                         "rotor_sim_b: stream"]
    assert [wire.task_of(r.name) for r in reports] == [wire.TASK_TRUTH, wire.TASK_SOLVER,
                                                       wire.TASK_STREAM]
    assert [r.hardware_id for r in reports] == [wire.HW_ROTOR, wire.HW_ROTOR, wire.HW_SENSORS]
    assert [r.level for r in reports] == [OK, OK, OK]
    tr, so, sm = reports
    assert "healthy" in tr.message and so.message == "trim converged (1.25 s)"
    sv = _values(so)
    assert sv["state"] == "idle" and sv["trim_converged"] == "true"
    assert float(sv["collective_theta0_deg"]) == pytest.approx(baseline_solution.trim_deg["theta0"],
                                                               rel=1e-5)
    assert sv["requested_faults"] == "none" and sv["last_error"] == "none"
    xv = _values(sm)
    assert xv["time_mode"] == "sim" and int(xv["samples_per_rev"]) == N
    assert sm.message.startswith("simulated time, 64/rev at ")


def test_unknown_values_left_out_never_nan(baseline_solution):
    st = _stream(baseline_solution)
    tr, so, sm = sim_reports(wire.SIM_NODE, st, IDLE, PUB, _stamp(st))
    assert "last_solve_time_s" not in _values(so)          # no solve yet
    assert "real_time_factor_achieved" not in _values(sm)  # no wall time given
    for r in (tr, so, sm):
        for k, v in r.values:
            assert isinstance(v, str) and v.lower() not in ("nan", "inf", "-inf", ""), k
            if k.endswith(("_s", "_deg", "_hz", "_rad_s", "_m", "_n", "_n_m", "_ns", "_rad")):
                assert math.isfinite(float(v)), k
    st.next_block(4 * N)
    pub = PublishingState(False, 1.0, 4 * N, 0, wall_elapsed_s=2.0)
    solver = SolverState(**{**IDLE.__dict__, "last_solve_time_s": 0.5, "solves_ok": 1})
    _, so, sm = sim_reports(wire.SIM_NODE, st, solver, pub, _stamp(st))
    assert float(_values(so)["last_solve_time_s"]) == 0.5
    xv = _values(sm)
    sim_s = 4 * N * st.sample_period_s
    assert float(xv["real_time_factor_achieved"]) == pytest.approx(sim_s / 2.0, rel=1e-5)
    assert float(xv["stream_time_s"]) == pytest.approx(sim_s, rel=1e-5)
    assert int(xv["revolution"]) == 4 and xv["time_mode"] == "wall"
    assert sm.message.startswith("wall-clock time")


def test_noise_keys_carry_their_unit(baseline_solution):
    st = _stream(baseline_solution, realism=Realism(noise={"hub_moment": 12.5, "tip_lag": 1e-3},
                                                    rotor_speed_drift=0.01,
                                                    drop_probability=0.02))
    xv = _values(sim_reports(wire.SIM_NODE, st, IDLE, PUB, _stamp(st))[2])
    assert {k for k in xv if k.startswith("noise.")} == {
        f"noise.{c}_{truth.unit_key(u)}" for c, u in NOISE_CHANNELS.items()}
    assert float(xv["noise.hub_moment_n_m"]) == 12.5 and float(xv["noise.tip_lag_m"]) == 1e-3
    assert float(xv["noise.tip_flap_m"]) == 0.0
    assert float(xv["rotor_speed_drift_fraction"]) == 0.01
    assert float(xv["drop_probability"]) == 0.02


def test_failed_request_is_solver_error_and_truth_warn(baseline_solution):
    st = _stream(baseline_solution)
    req = (FaultSpec("torsion_crack"),)
    failed = SolverState(solving=False, requested_faults=req, request_failed=True,
                         last_failed=True, failed_request=req,
                         last_error="RuntimeError: trim did not converge",
                         last_solve_time_s=3.0, solves_ok=0, solves_failed=1)
    tr, so, _ = sim_reports(wire.SIM_NODE, st, failed, PUB, _stamp(st))
    assert so.level == ERROR and "torsion_crack" in so.message
    assert so.message.endswith("RuntimeError: trim did not converge")
    sv = _values(so)
    assert (sv["state"], sv["requested_faults"], sv["request_failed"], sv["solves_failed"]) == \
        ("failed", "torsion_crack", "true", "1")
    assert tr.level == WARN and "failed to solve" in tr.message
    tv = _values(tr)
    assert (tv["faults"], tv["requested_faults"], tv["request_failed"]) == \
        ("none", "torsion_crack", "true")


def test_solving_is_pending_in_truth_and_solver(baseline_solution):
    st = _stream(baseline_solution)
    solving = SolverState(**{**IDLE.__dict__, "solving": True})
    tr, so, _ = sim_reports(wire.SIM_NODE, st, solving, PUB, _stamp(st))
    assert so.level == OK and so.message == "solving the requested configuration"
    assert _values(so)["state"] == "solving" and _values(tr)["change_pending"] == "true"


class _KV:
    def __init__(self, key, value):
        self.key, self.value = key, value


class _Status:
    def __init__(self, report):
        self.values = [_KV(k, v) for k, v in report.values]


def test_truth_reads_back_with_its_codec(baseline_solution):
    """What streams after a switch: the truth codec parses the sim's report."""
    st = _stream(baseline_solution)
    spec = FaultSpec("chordwise_imbalance", blades=(2,)).resolved()
    st.next_block(N // 2)
    tag2 = ActiveConfiguration(3, FlightCondition(), (spec,), baseline_solution.trim_deg, True,
                               2.0, 5, 9)
    st.set_solution(baseline_solution, tag=tag2)
    st.next_block(N)                                   # switches in at revolution 1
    tr = sim_reports(wire.SIM_NODE, st, IDLE, PUB, _stamp(st))[0]
    assert truth.is_truth_status(tr.name)
    seg = truth.parse_truth_status(_Status(tr), 0)
    assert [f.kind for f in seg.faults] == ["chordwise_imbalance"]
    assert seg.faults[0].blades == (2,) and seg.faults[0].magnitude == spec.magnitude
    tv = _values(tr)
    assert int(tv["configuration"]) == 3 and int(tv["active_since_revolution"]) == 1
    assert int(tv["active_since_stamp_ns"]) == _stamp(st)(N)
