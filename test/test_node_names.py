"""Node names in the graph as launch files make them: ``hums_node`` and ``rtb_node``
renamed (``-r __node:=``), in a namespace (``-r __ns:=``) and with a topic remapped the
way a launch file remaps (``-r /rotor/hub_wrench:=...``, on the sim too), each an
installed console script in its own process, watched by a graph client in the test's.

Each node name appears once in ``get_node_names_and_namespaces`` (the companion intake
nodes carry a name of their own, derived from the final name and hidden), every visible
node answers the parameter services (what ``ros2 param list`` walks), and the renamed
HUMS still receives the sim's stream on the remapped topic (its ``data`` status counts
used revolutions and a hub-wrench stream that is not silent). Timeouts only catch hangs.
"""
from __future__ import annotations

import collections

import graph_support as gs
import pytest

from rotor_sim import wire

pytestmark = pytest.mark.node

NS = "/fleet"
HUMS_NAME = "monitor"
RTB_NAME = "balancer"
REMAPPED_HUB = "/aircraft_7/hub_wrench"
REMAP = f"{wire.HUB_WRENCH}:={REMAPPED_HUB}"
#: hang detectors (s), not performance bounds
T_GRAPH = 120.0
T_DATA = 180.0


@pytest.fixture
def renamed(ros_domain_id, tmp_path):
    env = gs.graph_env(ros_domain_id)
    client = gs.GraphClient(ros_domain_id, name="names_client")
    procs = []
    try:
        procs.append(gs.NodeProcess("rotor_sim_node", ["--ros-args", "-r", REMAP],
                                    env=env, log_dir=tmp_path))
        procs.append(gs.NodeProcess("hums_node", [
            "--ros-args", "-r", f"__node:={HUMS_NAME}", "-r", f"__ns:={NS}", "-r", REMAP,
            "-p", "feature_map:=none", "-p", "baseline:=learn"], env=env, log_dir=tmp_path))
        procs.append(gs.NodeProcess("rtb_node", [
            "--ros-args", "-r", f"__node:={RTB_NAME}", "-r", f"__ns:={NS}", "-r", REMAP,
            "-p", f"coefficient_cache_dir:={tmp_path / 'coefficients'}"],
            env=env, log_dir=tmp_path))
        yield client, procs
    finally:
        for p in reversed(procs):
            p.stop(timeout=10.0)
        client.close()


def _describe(client, procs):
    return client.describe() + "\n" + "\n".join(p.tail() for p in procs)


def test_renamed_nodes_appear_once_answer_and_take_the_remapped_stream(renamed):
    client, procs = renamed
    expected = {("rotor_sim_node", "/"), (HUMS_NAME, NS), (RTB_NAME, NS),
                (f"_{HUMS_NAME}_intake", NS), (f"_{RTB_NAME}_intake", NS)}

    def all_there():
        for p in procs:
            assert p.running(), f"{p.label} exited\n{p.tail()}"
        names = client.node.get_node_names_and_namespaces()
        return names if expected <= set(names) else None

    names, _ = gs.wait_for(all_there, T_GRAPH, "the five node names in the graph",
                           describe=lambda: str(client.node.get_node_names_and_namespaces())
                           + "\n" + _describe(client, procs))
    ours = [n for n in names if n != (client.node.get_name(), client.node.get_namespace())]
    counts = collections.Counter(ours)
    assert all(c == 1 for c in counts.values()), f"duplicate node names: {counts}"
    assert ("hums_node", "/") not in counts and ("rtb_node", "/") not in counts, counts
    # what `ros2 param list` asks of every visible node: each answers
    for name, ns in ours:
        if not name.startswith("_"):
            fqn = f"{ns.rstrip('/')}/{name}"
            client.wait_for_parameter_services(fqn, timeout=60.0)
            assert client.get_parameters(fqn, ["use_sim_time"]) == {"use_sim_time": False}

    def hums_has_data():
        for p in procs:
            assert p.running(), f"{p.label} exited\n{p.tail()}"
        s = client.latest(wire.TASK_DATA)
        if s is None or not s.name.startswith(f"{HUMS_NAME}:"):
            return None
        v = gs.status_values(s)
        used = int(float(v.get("revolutions_used", "0")))
        silent = v.get("hub_wrench_silent_s")
        ok = used > 0 and silent is not None and v.get("hub_wrench_level") == "OK"
        return v if ok else None

    gs.wait_for(hums_has_data, T_DATA, f"{HUMS_NAME}: data with the remapped hub wrench",
                describe=lambda: _describe(client, procs))
