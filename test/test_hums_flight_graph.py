"""The HUMS that flies, as users run it: ``rotor_sim_node`` and ``hums_node``
as separate processes (installed console scripts) on a private domain, the sim's flight
condition changed through its SetParameters service while both run, observed on
``/diagnostics`` from a third process.

A healthy rotor whose speed and weight change (advance ratio 0.30 -> 0.32 -> 0.27, C_T/sigma
0.0726 -> 0.08) must never raise a WARN or ERROR on the HUMS's fault isolation, and the
HUMS must report the condition it gets from ``/rotor/flight_condition``; a fault set
after the changes is still named. Timeouts only catch hangs.
"""
from __future__ import annotations

import time

import graph_support as gs
import pytest

from rotor_sim import wire

pytestmark = pytest.mark.node

SIM = "/" + wire.SIM_NODE
T_START = 120.0
T_HEALTHY = 120.0
T_VERDICT = 90.0
#: seconds observed after each flight-condition change (beyond the HUMS's 8-revolution
#: window at 4.3 rev/s, so the new condition fills it)
HOLD_S = 6.0


def _values(status) -> dict:
    return gs.status_values(status)


@pytest.fixture(scope="module")
def pair(tmp_path_factory, feature_map_cache_dir, module_ros_domain_id):
    with gs.sim_and_hums(module_ros_domain_id, tmp_path_factory.mktemp("flight_graph_logs"),
                         "flight_graph_client", feature_map_cache_dir) as p:
        yield p


def test_flight_condition_changes_raise_no_alarm_and_a_later_fault_is_named(pair):
    client, sim, hums = pair
    procs = (sim, hums)
    healthy = (lambda s: _values(s).get("state") == "healthy" and gs.level_of(s) == 0)
    gs.wait_isolation(client, procs, healthy, T_START + T_HEALTHY,
                      "the HUMS to call the rotor healthy")
    t_watch = time.monotonic()
    client.wait_for_parameter_services(SIM)
    for params in ({"advance_ratio": 0.32}, {"advance_ratio": 0.27},
                   {"thrust_coefficient_over_solidity": 0.08}):
        res = client.set_parameters(SIM, params)
        assert all(r.successful for r in res), [r.reason for r in res]
        (name, value), = params.items()
        # the HUMS reports the condition it reads off /rotor/flight_condition
        def reports(s, name=name, value=value):
            v = _values(s)
            return (abs(float(v.get(name, "nan")) - value) < 1e-9
                    and v.get("flight_condition_source") == "topic")
        gs.wait_isolation(client, procs, reports, T_VERDICT,
                          f"the HUMS to report {name} {value} from the flight-condition topic")
        time.sleep(HOLD_S)
    statuses = client.statuses(wire.TASK_ISOLATION, since=t_watch)
    assert len(statuses) >= 3 * HOLD_S * 0.5, client.describe()   # ~1 Hz
    alarms = [(t, s.message) for t, s in statuses if gs.level_of(s) != 0]
    assert not alarms, f"alarms while the flight condition changed: {alarms[:5]}"
    named = [s.message for _, s in statuses if _values(s).get("findings")]
    assert not named, named[:3]
    gs.record("flight_changes_isolation_statuses", len(statuses))
    # still a working HUMS at the new condition: a fault set now is named, blade and kind
    t0 = time.monotonic()
    res = client.set_parameters(SIM, {"faults": ["chordwise_imbalance"],
                                      "chordwise_imbalance.blade": 3})
    assert all(r.successful for r in res), [r.reason for r in res]

    def imbalance_on_3(s):
        v = _values(s)
        return (v.get("state") == "fault" and v.get("finding_1_kinds") == "chordwise_imbalance"
                and v.get("finding_1_blades") == "3")
    _, dt = gs.wait_isolation(client, procs, imbalance_on_3, T_VERDICT,
                              "the HUMS to name chordwise imbalance on blade 3", since=t0)
    gs.record("fault_to_verdict_after_flight_changes_s", round(dt, 2))
