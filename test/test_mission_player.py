"""Flying a mission, ROS-free (:mod:`rotor_sim.mission_player`) and the ``mission``
parameter (:func:`rotor_sim.sim_params.validate_parameters`).

* holds stream their condition exactly; a ramp is a staircase of re-trims, one every
  ``RAMP_RETRIM_REVS`` revolutions, each at the ramp's condition at the middle of its
  step (to the rounding grid), monotone from the start to the end condition;
* faults appear at their mission time and stay; past the end the last condition is held;
* the request the node solves: the mission's condition, its faults replacing a parameter
  fault of the same kind, the adjustments kept;
* the status: the keys of ``wire.MISSION_KEYS`` in order, plain numbers;
* ``mission`` refuses an unknown name naming the installed missions, and a bad file
  naming the field.
"""
from __future__ import annotations

import math

import pytest

from rotor_sim import wire
from rotor_sim.faults import FaultSpec
from rotor_sim.flight import FlightCondition
from rotor_sim.mission import installed_missions, load_mission, parse_mission
from rotor_sim.mission_player import (
    RAMP_GRID,
    RAMP_RETRIM_REVS,
    MissionPlayer,
    compose_request,
    mission_report,
)
from rotor_sim.sim_params import resolve_mission, validate_parameters

#: nominal revolution of the SH-60 rotor at 27.0522 rad/s (test_flight_condition_topic)
T_REV_S = 2 * math.pi / 27.0522
#: a ramp step's value against the ramp at its middle: half a rounding step (+ float slack)
GRID_TOL = (0.5 * RAMP_GRID[0] + 1e-12, 0.5 * RAMP_GRID[1] + 1e-12)

SHORT = {
    "name": "short",
    "segments": [
        {"hold": {"duration_s": 3, "advance_ratio": 0.0,
                  "thrust_coefficient_over_solidity": 0.072, "regime": "hover"}},
        {"ramp": {"duration_s": 5, "to": {"advance_ratio": 0.2,
                                           "thrust_coefficient_over_solidity": 0.08}}},
        {"hold": {"duration_s": 4, "advance_ratio": 0.2,
                  "thrust_coefficient_over_solidity": 0.08, "regime": "level_mid"}},
    ],
    "faults": [{"at_s": 9.5, "fault": "track_split", "blades": [1, 3], "magnitude": 0.5}],
}


@pytest.fixture
def player():
    return MissionPlayer(parse_mission(SHORT), T_REV_S)


def test_holds_stream_their_condition_and_ramps_a_staircase_of_retrims(player):
    m = player.mission
    for t in (0.0, 1.0, 2.999):
        s = player.state_at(t)
        assert (s.condition, s.segment_index, s.segment_kind, s.regime) == \
            ((0.0, 0.072), 0, "hold", "hover")
    step = RAMP_RETRIM_REVS * T_REV_S
    assert player.ramp_step_s == pytest.approx(step, rel=1e-15)
    ramp = m.segments[1]
    n_steps = math.ceil(ramp.duration_s / step)
    values = []
    for k in range(n_steps):
        t0 = ramp.start_s + k * step
        t1 = min(t0 + step, ramp.end_s)
        mid = ramp.condition_at(0.5 * (t0 + t1))
        # constant over the step, equal to the ramp at the step's middle to the grid
        for t in (t0 + 1e-9, 0.5 * (t0 + t1), t1 - 1e-9):
            s = player.state_at(t)
            assert (s.segment_index, s.regime) == (1, "transition")
            assert abs(s.condition[0] - mid[0]) <= GRID_TOL[0]
            assert abs(s.condition[1] - mid[1]) <= GRID_TOL[1]
            assert s.condition == player.state_at(t0 + 1e-9).condition
        values.append(player.state_at(t0 + 1e-9).condition)
    assert values == sorted(values) and len(set(values)) == n_steps     # monotone steps
    assert 0.0 < values[0][0] and values[-1][0] < 0.2
    assert player.state_at(8.0).condition == (0.2, 0.08)
    # one solve per change: the hold, the ramp's steps, the next hold, the fault
    times = player.retrim_times()
    assert len(times) == 1 + n_steps + 1 + 1
    assert times[-1] == 9.5


def test_faults_appear_at_their_time_and_the_end_holds_the_last_condition(player):
    assert player.state_at(9.4999).faults == ()
    s = player.state_at(9.5)
    assert [(f.kind, f.blades, f.magnitude) for f in s.faults] == \
        [("track_split", (1, 3), 0.5)]
    assert not s.ended
    end = player.state_at(100.0)
    assert end.ended and end.time_s == 12.0
    assert (end.condition, end.segment_index, end.faults) == ((0.2, 0.08), 2, s.faults)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="mission time"):
            player.state_at(bad)
    with pytest.raises(ValueError, match="revolution_period_s"):
        MissionPlayer(player.mission, 0.0)


def test_the_request_takes_the_mission_condition_and_its_faults(player):
    cfg = validate_parameters({"faults": ["track_split", "torsion_crack"],
                               "advance_ratio": 0.35, "rtb.pitch_link_flats": [1.0, 0.0, 0.0, 0.0]})
    assert compose_request(cfg, None) == (cfg.flight, tuple(cfg.faults), cfg.adjustments)
    flight, faults, adj = compose_request(cfg, player.state_at(10.0))
    assert flight == FlightCondition(0.2, 0.08)
    assert adj == cfg.adjustments and adj
    # the mission's track split replaces the parameter's; the torsion crack stays
    kinds = [(f.kind, f.magnitude) for f in faults]
    assert kinds == [("torsion_crack", next(f.magnitude for f in cfg.faults
                                            if f.kind == "torsion_crack")),
                     ("track_split", 0.5)]
    assert all(isinstance(f, FaultSpec) for f in faults)


def test_the_mission_status_names_the_segment_in_plain_values(player):
    m = player.mission
    start = mission_report("sim", m, player.state_at(0.0))
    assert start.name == wire.status_name("sim", wire.TASK_MISSION)
    assert "started" in start.message
    assert [k for k, _ in start.values] == list(wire.MISSION_KEYS)
    mid = dict(mission_report("sim", m, player.state_at(10.0)).values)
    assert mid == {"mission": "short", "state": wire.MISSION_FLYING, "segment_index": "2",
                   "segment_count": "3", "segment_kind": "hold",
                   "segment_regime": "level_mid", "mission_time_s": "10",
                   "mission_duration_s": "12", "advance_ratio_target": "0.2",
                   "thrust_coefficient_over_solidity_target": "0.08",
                   "mission_faults": "track_split"}
    end = mission_report("sim", m, player.state_at(30.0))
    assert dict(end.values)["state"] == wire.MISSION_ENDED and "ended" in end.message


def test_installed_missions_play_within_the_sim_bounds():
    for name in installed_missions():
        p = MissionPlayer(load_mission(name), T_REV_S)
        for t in p.retrim_times():
            FlightCondition(*p.state_at(t).condition).validate()


def test_the_mission_parameter_names_the_installed_missions_when_refused(tmp_path):
    assert validate_parameters({}).mission is None
    assert resolve_mission("") is None
    assert validate_parameters({"mission": "cruise_check"}).mission == \
        load_mission("cruise_check")
    with pytest.raises(ValueError) as e:
        validate_parameters({"mission": "no_such_flight"})
    for name in installed_missions():
        assert name in str(e.value)
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nsegments:\n  - hold: {duration_s: 5, advance_ratio: 0.9,"
                   " thrust_coefficient_over_solidity: 0.07, regime: hover}\n")
    with pytest.raises(ValueError, match=r"segments\[0\]\.hold\.advance_ratio"):
        validate_parameters({"mission": str(bad)})


#: the share of revolutions the recogniser must give the segment's nominal regime when
#: the flown schedule (ramps as staircases) is fed to it: the smooth schedule's own
#: accuracy over the installed missions (docs/usage.md: 94.6 % and above) less one point
ACCURACY_FLOOR = 0.93


def test_the_flown_schedule_keeps_the_regime_accuracy():
    from rotor_hums.usage.regimes import RegimeRecognizer
    for name in installed_missions():
        m = load_mission(name)
        p = MissionPlayer(m, T_REV_S)
        rr = RegimeRecognizer()
        n_revs = math.ceil(m.duration_s / T_REV_S)
        hits = 0
        for r in range(n_revs):
            t = r * T_REV_S
            hits += rr.update(t, *p.state_at(t).condition, 2 * math.pi / T_REV_S) == \
                m.segment_at(t).regime
        assert hits / n_revs >= ACCURACY_FLOOR, (name, hits / n_revs)
