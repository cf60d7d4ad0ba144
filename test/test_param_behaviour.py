"""One parameter behaviour on the three nodes, as users meet it: ``rotor_sim_node``,
``hums_node`` and ``rtb_node`` as installed console scripts in their own processes, set
through the standard parameter services (``rclpy.parameter_client.AsyncParameterClient``,
what ``ros2 param set`` uses) from the test's process, and started with bad values.

On every node: an integer for a double and integers in a double array are taken (as
doubles); a value of the wrong type is refused with a reason naming the parameter; an
undeclared name and the empty name ``''`` are refused with a reason naming them ("did you
mean" for a near name) and never appear in the parameter list. At start-up: an empty
array exits 2 with one line naming the parameter, an unknown name is warned about with
"did you mean", ``hums_node -p baseline:=bogus`` names the valid choices. Timeouts only
catch hangs.
"""
from __future__ import annotations

import subprocess

import graph_support as gs
import pytest
from rclpy.parameter import Parameter

pytestmark = pytest.mark.node

#: node -> (a runtime double, a runtime double array or None, a typo, the name it is near)
CASES = {
    "rotor_sim_node": ("noise.hub_force", "rtb.trim_tab_deg", "advance_ration",
                       "advance_ratio"),
    "hums_node": ("detection_threshold", None, "detection_treshold", "detection_threshold"),
    "rtb_node": ("vibration_limit_ips", "installed.pitch_link_flats", "vibration_limit",
                 "vibration_limit_ips"),
}
T_SERVICES = 120.0          # hang detector: start-up to parameter services


@pytest.fixture(scope="module")
def nodes(module_ros_domain_id, tmp_path_factory):
    logs = tmp_path_factory.mktemp("param_behaviour")
    env = gs.graph_env(module_ros_domain_id)
    client = gs.GraphClient(module_ros_domain_id, name="param_behaviour_client")
    procs = [gs.NodeProcess("rotor_sim_node", ["--ros-args"], env=env, log_dir=logs),
             gs.NodeProcess("hums_node", ["--ros-args", "-p", "feature_map:=none",
                                          "-p", "baseline:=learn"], env=env, log_dir=logs),
             gs.NodeProcess("rtb_node", ["--ros-args", "-p",
                                         f"coefficient_cache_dir:={logs / 'coefficients'}"],
                            env=env, log_dir=logs)]
    try:
        for p in procs:
            client.wait_for_parameter_services("/" + p.label, timeout=T_SERVICES)
        yield client, {p.label: p for p in procs}
    finally:
        for p in reversed(procs):
            p.stop(timeout=10.0)
        client.close()


def _set(client, node, params):
    fut = client._param_client(node).set_parameters(params)
    return list(client._result(fut, 30.0, f"set_parameters {node}").results)


def _names(client, node):
    fut = client._param_client(node).list_parameters([], 0)
    return set(client._result(fut, 30.0, f"list_parameters {node}").result.names)


@pytest.mark.parametrize("node", sorted(CASES))
def test_integers_for_doubles_taken_wrong_types_and_names_refused_by_name(nodes, node):
    client, procs = nodes
    fqn = "/" + node
    double, array, typo, near = CASES[node]
    # `ros2 param set <node> <double> 1` sends an integer
    (res,) = _set(client, fqn, [Parameter(double, Parameter.Type.INTEGER, 1)])
    assert res.successful, res.reason
    got = client.get_parameters(fqn, [double])[double]
    assert isinstance(got, float) and got == pytest.approx(1.0, abs=0.0)
    if array is not None:
        (res,) = _set(client, fqn, [Parameter(array, Parameter.Type.INTEGER_ARRAY,
                                              [0, 2, 0, 0])])
        assert res.successful, res.reason
        got = client.get_parameters(fqn, [array])[array]
        assert [float(x) for x in got] == pytest.approx([0.0, 2.0, 0.0, 0.0], abs=0.0)
    (res,) = _set(client, fqn, [Parameter(double, Parameter.Type.STRING, "high")])
    assert not res.successful and res.reason.startswith(f"{double} must be "), res.reason
    assert client.get_parameters(fqn, [double])[double] == pytest.approx(1.0, abs=0.0)
    (res,) = _set(client, fqn, [Parameter(typo, Parameter.Type.DOUBLE, 0.2)])
    assert not res.successful and f"'{typo}'" in res.reason, res.reason
    assert f"did you mean '{near}'" in res.reason and f"ros2 param list {fqn}" in res.reason
    (res,) = _set(client, fqn, [Parameter("", Parameter.Type.INTEGER, 1)])
    assert not res.successful and "'' (an empty name)" in res.reason, res.reason
    names = _names(client, fqn)
    assert double in names and "" not in names and typo not in names
    for p in procs.values():
        assert p.running(), p.tail()


def _start(exe, args, env, timeout=120.0):
    return subprocess.run([gs.executable(exe), "--ros-args", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


def _reason_lines(stderr: str) -> list:
    return [ln for ln in stderr.splitlines() if ln.strip() and "RTPS_TRANSPORT_SHM" not in ln]


@pytest.mark.parametrize("exe,name", [("rtb_node", "adjustments"), ("rtb_node", "regimes"),
                                      ("rtb_node", "installed.pitch_link_flats"),
                                      ("rotor_sim_node", "track_split.blades"),
                                      ("rotor_sim_node", "rtb.pitch_link_flats")])
def test_empty_array_at_start_up_is_exit_2_with_one_line(ros_domain_id, exe, name):
    r = _start(exe, ["-p", f"{name}:=[]"], gs.graph_env(ros_domain_id))
    lines = _reason_lines(r.stderr)
    assert r.returncode == 2, r.stderr[-2000:]
    assert len(lines) == 1 and "invalid configuration" in lines[0] and name in lines[0], lines
    assert "Traceback" not in r.stderr


def test_bogus_baseline_names_the_choices(ros_domain_id):
    r = _start("hums_node", ["-p", "baseline:=bogus", "-p", "feature_map:=none"],
               gs.graph_env(ros_domain_id))
    lines = _reason_lines(r.stderr)
    assert r.returncode == 2, r.stderr[-2000:]
    assert len(lines) == 1 and "'bogus'" in lines[0], lines
    assert all(c in lines[0] for c in ("'learn'", "'model'", "'model+learn'", "path")), lines


def test_unknown_start_up_parameter_is_warned_with_did_you_mean(ros_domain_id, tmp_path):
    """rtb_node (the quickest to start): the warning is logged at start; the node runs."""
    p = gs.NodeProcess("rtb_node", ["--ros-args", "-p", "vibration_limit:=0.3", "-p",
                                    f"coefficient_cache_dir:={tmp_path / 'coefficients'}"],
                       env=gs.graph_env(ros_domain_id), log_dir=tmp_path)
    try:
        gs.wait_for(lambda: "did you mean 'vibration_limit_ips'" in p.stderr() + p.stdout(),
                    T_SERVICES, "the start-up warning", describe=p.tail)
        assert p.running(), p.tail()
        assert "'vibration_limit'" in p.stderr() + p.stdout()
    finally:
        p.stop(timeout=10.0)


def test_sim_logs_what_it_flies_and_each_switch(nodes):
    """What a ROS user reads first (``ros2 run`` output, ``/rosout``): the sim's start
    line names the flight condition and the faults, and a fault set at run time is logged
    when it switches in; the HUMS logs its verdict when it changes."""
    client, procs = nodes
    sim, hums = procs["rotor_sim_node"], procs["hums_node"]
    assert "flying mu 0.300, C_T/sigma 0.0726; healthy rotor (no faults)" in sim.stderr(), \
        sim.tail()
    (res,) = _set(client, "/rotor_sim_node", [Parameter("faults", Parameter.Type.STRING_ARRAY,
                                                        ["torsion_crack"])])
    assert res.successful, res.reason
    gs.wait_for(lambda: "faults: torsion_crack on blade" in sim.stderr(), T_SERVICES,
                "the sim's log of the fault switching in", describe=sim.tail)
    line = next(ln for ln in sim.stderr().splitlines() if "faults: torsion_crack" in ln)
    assert "switched in at revolution" in line and "[INFO]" in line, line
    gs.wait_for(lambda: "verdict: " in hums.stderr(), T_SERVICES, "the HUMS verdict log",
                describe=hums.tail)
    (res,) = _set(client, "/rotor_sim_node", [Parameter("faults", Parameter.Type.STRING_ARRAY,
                                                        ["none"])])
    assert res.successful, res.reason
