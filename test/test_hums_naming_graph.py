"""A crack switched in while ``rotor_sim_node`` and ``hums_node`` run as separate processes
(installed console scripts, dataset sensors, private domain), observed on ``/diagnostics``
from a third process: after a learned healthy baseline the HUMS names the torsion crack
itself on blade 3 (not its family's group), and the named sets of the isolation statuses
never return to one they left (rotor_hums.monitor.naming). Timeouts only catch hangs.
"""
from __future__ import annotations

import time

import graph_support as gs
import pytest

from rotor_hums.monitor.naming import alternations
from rotor_sim import wire

pytestmark = pytest.mark.node

SIM = "/" + wire.SIM_NODE
T_START = 120.0
T_HEALTHY = 120.0
T_VERDICT = 120.0
#: seconds watched after the crack is named (the isolation status comes at about 1 Hz)
WATCH_S = 20.0


@pytest.fixture(scope="module")
def pair(tmp_path_factory, feature_map_cache_dir, module_ros_domain_id):
    with gs.sim_and_hums(module_ros_domain_id, tmp_path_factory.mktemp("naming_graph_logs"),
                         "naming_graph_client", feature_map_cache_dir) as p:
        yield p


def test_a_crack_set_mid_flight_is_named_itself_and_the_naming_never_alternates(pair):
    client, sim, hums = pair
    procs = (sim, hums)
    healthy = (lambda s: gs.status_values(s).get("state") == "healthy"
               and gs.level_of(s) == 0)
    gs.wait_isolation(client, procs, healthy, T_START + T_HEALTHY,
                      "the HUMS to call the rotor healthy")
    client.wait_for_parameter_services(SIM)
    t0 = time.monotonic()
    res = client.set_parameters(SIM, {"faults": ["torsion_crack"], "torsion_crack.blade": 3})
    assert all(r.successful for r in res), [r.reason for r in res]

    def torsion_on_3(s):
        v = gs.status_values(s)
        return (v.get("state") == "fault" and v.get("finding_1_kinds") == "torsion_crack"
                and v.get("finding_1_blades") == "3")
    gs.wait_isolation(client, procs, torsion_on_3, T_VERDICT,
                      "the HUMS to name the torsion crack itself on blade 3", since=t0)
    time.sleep(WATCH_S)
    statuses = client.statuses(wire.TASK_ISOLATION, since=t0)
    named = [gs.status_values(s).get("finding_1_kinds") for _, s in statuses
             if int(gs.status_values(s).get("findings", "0")) > 0]
    assert named and all("torsion_crack" in k for k in named), named
    assert alternations([set(k.split(",")) for k in named]) == 0, named
    assert gs.status_values(statuses[-1][1]).get("finding_1_kinds") == "torsion_crack"
