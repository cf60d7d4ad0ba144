"""``rotor_sim_node -p mission:=...`` as used: the installed console script in its own
process, watched from a third process over ``/rotor/flight_condition`` and
``/diagnostics``.

* the streamed condition follows the mission's schedule
  (:meth:`rotor_sim.mission_player.MissionPlayer.state_at` at each revolution's mission
  time, to one revolution: simulated time waits for each trim, so the schedule is kept
  whatever a solve costs here);
* the mission's fault appears on the ground truth at the first revolution at or after its
  time;
* the ``mission`` status reports the start, each segment and the end (holding the last
  condition);
* a flight-condition parameter change is refused while the mission flies, naming it;
* an unknown mission ends the node with exit 2 naming the installed missions;
* a ``hums_node`` process beside the flying sim reports the usage live: its regime follows
  the mission's segments, the flight time and the damage rise; ``rotor_usage`` on the
  ``rotor_record`` bag of the same flight gives the last live status's totals.
"""
from __future__ import annotations

import json
import math
import subprocess

import graph_support as gs
import pytest
import yaml

pytest.importorskip("rclpy")

from rotor_sim import wire  # noqa: E402
from rotor_sim.mission import installed_missions, load_mission  # noqa: E402
from rotor_sim.mission_player import MissionPlayer  # noqa: E402

T_FLIGHT = 300.0     # hang detectors (s), not performance bounds
T_FAULT_S = 12.0     # the fault's mission time in MISSION


def _hold(duration_s, mu, ct, regime):
    return {"hold": {"duration_s": duration_s, "advance_ratio": mu,
                     "thrust_coefficient_over_solidity": ct, "regime": regime}}


MISSION = {
    "name": "node_check",
    "description": "hover, a short acceleration, level flight; a track split in level flight",
    "segments": [_hold(8, 0.0, 0.072, "hover"),
                 {"ramp": {"duration_s": 2, "to": {"advance_ratio": 0.1}}},
                 _hold(4, 0.1, 0.0726, "level_low")],
    "faults": [{"at_s": 12, "fault": "track_split", "blades": [1, 3], "magnitude": 0.635}],
}


@pytest.fixture
def graph(ros_domain_id, tmp_path):
    env = gs.graph_env(ros_domain_id)
    client = gs.GraphClient(ros_domain_id, name="mission_test_client")
    listener = gs.FlightConditionListener(client)
    procs = []

    def start(*args, exe="rotor_sim_node"):
        p = gs.NodeProcess(exe, ["--ros-args", *args], env=env, log_dir=tmp_path, label=exe)
        procs.append(p)
        return p
    yield client, listener, start, procs
    for p in procs:
        p.stop(timeout=10.0)
    client.close()


@pytest.mark.node
def test_the_sim_flies_a_mission_file_and_reports_its_progress(graph, tmp_path):
    client, listener, start, procs = graph
    path = tmp_path / "node_check.yaml"
    path.write_text(yaml.safe_dump(MISSION))
    mission = load_mission(path)
    # simulated time at real time: the stream waits for each of the mission's trims (the
    # first hold leaves the third process time to discover the sim's topics)
    sim = start("-p", f"mission:={path}", "-p", "publish_clock:=true")

    def describe():
        return client.describe() + "\n" + sim.tail()

    def ended():
        s = client.latest(wire.TASK_MISSION)
        return s is not None and gs.status_values(s)["state"] == wire.MISSION_ENDED
    gs.wait_for(ended, T_FLIGHT, "the mission to end", describe=describe)
    # one more revolution's worth of messages past the end
    gs.wait_for(lambda: len(listener.snapshot()) > 0, 10.0, "flight messages")
    msgs = listener.snapshot()
    omega = msgs[0][4]
    t_rev = 2 * math.pi / omega
    player = MissionPlayer(mission, t_rev)
    # sample 0 (mission time 0): from any ground truth (its switch revolution and stamp;
    # no drift, so revolution r starts r revolutions after sample 0)
    truth = [gs.status_values(s) for _, s in client.statuses(wire.TASK_TRUTH)]
    t0 = round(int(truth[-1]["active_since_stamp_ns"])
               - int(truth[-1]["active_since_revolution"]) * t_rev * 1e9)
    assert (msgs[0][0] - t0) * 1e-9 < 8.0, "no message of the first hold arrived"
    seen = set()
    for stamp, _frame, mu, ct, _omega in msgs:
        t = (stamp - t0) * 1e-9 + 1e-6               # (the stamps are rounded to the ns)
        # the condition at this revolution, or (a request made within the revolution
        # before) the one of the revolution before: the switch is at a revolution boundary
        want = {player.state_at(t).condition, player.state_at(max(t - t_rev, 0.0)).condition}
        assert (mu, ct) in want, (t, mu, ct, want)
        seen.add((mu, ct))
    # every step of the schedule was streamed, the ramp's included
    assert {player.state_at(t + 1e-6).condition for t in player.retrim_times()} <= seen
    assert (msgs[-1][2], msgs[-1][3]) == (0.1, 0.0726)            # the end held
    # the fault: on the ground truth from the first revolution at or after its time
    faulted = [v for v in truth if v["faults"] == "track_split"]
    assert faulted, describe()
    t_fault = (int(faulted[0]["active_since_stamp_ns"]) - t0) * 1e-9
    assert T_FAULT_S - 1e-6 <= t_fault <= T_FAULT_S + t_rev + 1e-6
    assert all(v["faults"] == "none" for v in truth[:truth.index(faulted[0])])
    # the mission status: started, each segment in order, ended
    ms = [gs.status_values(s) for _, s in client.statuses(wire.TASK_MISSION)]
    assert ms[0]["state"] == wire.MISSION_FLYING and ms[0]["mission"] == "node_check"
    segs = [int(v["segment_index"]) for v in ms]
    assert segs == sorted(segs) and set(segs) == {0, 1, 2}
    assert [v["segment_regime"] for v in ms if v["segment_index"] == "1"][0] == "transition"
    assert float(ms[-1]["mission_time_s"]) == pytest.approx(mission.duration_s, abs=1e-9)
    assert all(list(v) == list(wire.MISSION_KEYS) for v in ms)
    # a flight-condition change is refused while the mission sets it
    res = client.set_parameters("/" + wire.SIM_NODE, {"advance_ratio": 0.3})
    assert not res[0].successful and "mission" in res[0].reason
    assert sim.running(), sim.tail()


@pytest.mark.node
def test_an_unknown_mission_is_refused_naming_the_installed_ones(graph):
    _, _, start, _ = graph
    sim = start("-p", "mission:=no_such_flight")
    assert sim.wait_exit(timeout=120.0)[0] == 2, sim.tail()
    for name in installed_missions():
        assert name in sim.stderr()


USAGE_MISSION = {
    "name": "usage_check",
    # a long hover: the HUMS joins the flying sim (start-up seconds of the hover unseen)
    "segments": [_hold(20, 0.0, 0.072, "hover"),
                 {"ramp": {"duration_s": 3, "to": {"advance_ratio": 0.25}}},
                 _hold(12, 0.25, 0.0726, "level_mid")],
}


#: live against recorded usage. Each subscriber (hums_node, rotor_record) may miss the
#: first messages the sim sends before discovery matched it (volatile QoS), so the bag is
#: read over the live node's window: its flight time back from the bag's end (to half a
#: sample). On the same samples the count is exact: the tolerances are the status's six
#: significant digits, and one revolution for the time per regime (a flight-condition
#: message at the window's edge)
DAMAGE_REL = 1e-5
T_REV_TOL_S = 0.25


@pytest.mark.node
def test_the_hums_reports_usage_live_and_rotor_usage_gives_its_totals(graph, tmp_path):
    client, _, start, procs = graph
    path = tmp_path / "usage_check.yaml"
    path.write_text(yaml.safe_dump(USAGE_MISSION))
    bag = tmp_path / "flight_bag"
    # the recorder subscribes first and the HUMS joins the flying sim: the sim's publishers
    # match the recorder in their first discovery, the HUMS later, so the bag holds every
    # sample the live node counts (volatile QoS: a late subscriber misses what went before)
    rec = gs.NodeProcess("rotor_record", ["-o", str(bag), "--discovery-wait", "0"],
                         env=gs.graph_env(client.domain_id), log_dir=tmp_path,
                         label="rotor_record")
    procs.append(rec)
    gs.wait_for(lambda: all(client.node.count_subscribers(t) >= 1 for t in wire.DATA_TOPICS),
                120.0, "the recorder to subscribe to the streams",
                describe=lambda: "\n".join(p.tail() for p in procs))
    sim = start("-p", f"mission:={path}", "-p", "publish_clock:=true")
    gs.wait_for(lambda: client.latest(wire.TASK_MISSION) is not None, 120.0,
                "the mission to start", describe=lambda: "\n".join(p.tail() for p in procs))
    # the HUMS on the wall clock: its statuses go on once the sim has stopped
    hums = start("-p", "feature_map:=none", exe="hums_node")

    def describe():
        return client.describe() + "\n" + "\n".join(p.tail() for p in procs)

    def cruising():
        s = client.latest(wire.TASK_USAGE)
        return s is not None and gs.status_values(s)["regime"] == "level_mid" and \
            float(gs.status_values(s)["time_s.level_mid"]) > 5.0
    gs.wait_for(cruising, T_FLIGHT, "the usage status to report 5 s of cruise",
                describe=describe)
    usage = [gs.status_values(s) for _, s in client.statuses(wire.TASK_USAGE)]
    regimes = [v["regime"] for v in usage]
    # the regime follows the segments: hover, then (the ramp) transition, then cruise
    order = list(dict.fromkeys(r for r in regimes if r != "unattributed"))
    assert order[0] == "hover" and order[-1] == "level_mid", order
    assert set(order) <= {"hover", "transition", "level_low", "level_mid"}, order
    hours = [float(v["flight_hours"]) for v in usage]
    damage = [float(v["damage_max"]) for v in usage]
    assert hours == sorted(hours) and hours[-1] > hours[0]
    # damage grows (the open residue, counted as half cycles at report time, may give
    # back a little when a cycle closes: 1 % allowed between two statuses)
    assert all(d1 >= 0.99 * d0 for d0, d1 in zip(damage, damage[1:]))
    assert damage[-1] > damage[0] >= 0.0
    last = usage[-1]
    # every blade and component reported, no exceedance in healthy steady flight
    for name in wire.load_joint_names(4):
        assert float(last[f"damage.{name}"]) > 0.0
        assert last[f"exceedances.{name}"] == "0"
    assert float(last["time_s.hover"]) > 4.0
    assert sim.running() and hums.running(), describe()

    # stop the flight; the last live status is the one that no longer changes
    sim.stop(timeout=30.0)

    def settled():
        st = client.statuses(wire.TASK_USAGE)
        if len(st) < 2:
            return None
        a, b = gs.status_values(st[-2][1]), gs.status_values(st[-1][1])
        return b if a["flight_time_s"] == b["flight_time_s"] else None
    live, _ = gs.wait_for(settled, 60.0, "the live usage to settle", describe=describe)
    assert rec.stop(timeout=30.0) == 0, rec.tail()
    out = tmp_path / "usage.json"

    def rotor_usage(*extra):
        r = subprocess.run([gs.executable("rotor_usage"), str(bag), "--json", str(out),
                            *extra], capture_output=True, text=True, timeout=600,
                           env=gs.graph_env(client.domain_id))
        assert r.returncode == 0, r.stderr
        return json.loads(out.read_text())["flights"][0]
    whole = rotor_usage()
    assert whole["mission"] == "usage_check"
    missed = whole["flight_time_s"] - float(live["flight_time_s"])
    gs.record("usage_bag_minus_live_flight_time_s", round(missed, 4))
    assert missed > -1e-3                  # the recorder subscribed first and stopped last
    half_sample_ns = 0.5 * 2 * math.pi / 27.0522 / 64 * 1e9
    start = int(whole["end_ns"] - float(live["flight_time_s"]) * 1e9 - half_sample_ns)
    flight = rotor_usage("--start-ns", str(start))
    assert flight["flight_time_s"] == pytest.approx(float(live["flight_time_s"]), abs=1e-3)
    for name in wire.load_joint_names(4):
        d_live, d_bag = float(live[f"damage.{name}"]), flight["joints"][name]["damage"]
        assert d_bag == pytest.approx(d_live, rel=DAMAGE_REL), name
        assert int(live[f"exceedances.{name}"]) == flight["joints"][name]["exceedances"]
    for reg in ("hover", "level_mid"):
        assert flight["time_s"][reg] == pytest.approx(float(live[f"time_s.{reg}"]),
                                                      abs=T_REV_TOL_S)
