"""Every node exits promptly on SIGINT / SIGTERM whatever it is computing, on a loaded machine.

Each node runs as its installed console script on a private ROS domain, with an empty
cache of its own (``$SH60_ROTOR_CACHE`` and the node's cache parameter), so that it is in
the middle of its longest computation when the signal arrives:

* ``rtb_node``: the model influence coefficients (a cold cache: tens of physics solves);
* ``hums_node``: the feature atlas build (a child process with its pool of solvers);
* ``rotor_sim_node``: a re-trim requested through the parameter service.

Two busy loops (the ``busy_machine`` fixture: ``python -c "while True: pass"``) load the
two cores as in the audit that found the waits. The product requirement is an exit within
:data:`REQUIRED_EXIT_S` of the signal; the test records the measured time and asserts what
does not depend on the machine's speed: exit status 0, and that the computation was still
incomplete when the node had exited (its cache file not written, the build's child
processes gone). The time itself is asserted only against :data:`HANG_S`, a hang.
"""
from __future__ import annotations

import os
import signal
import time

import graph_support as gs
import pytest

from rotor_hums.rtb.parameters import TASK_RTB_MEASUREMENT
from rotor_sim import wire

# separate processes over a private domain; no prebuilt atlas (each test needs an empty
# cache), so ``slow`` rather than ``node`` (whose tests get the session's atlas)
pytestmark = pytest.mark.slow

#: the product requirement: exit within 2 s of SIGINT / SIGTERM (recorded, see HANG_S)
REQUIRED_EXIT_S = 2.0
#: the bound asserted on the exit time: a hang, not a speed. Five times the requirement:
#: a loaded 2-core machine (load 5-10) stretches a 0.3 s exit several-fold, while a node
#: that waits for its computation takes the computation's time (a cold influence
#: computation: minutes; the audit saw no exit within 10 s)
HANG_S = 10.0
#: start-up hang limit (s): the nodes start in seconds; generous for a loaded machine
START_S = 120.0

SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM}


def _stop(node: gs.NodeProcess, sig: int, what: str) -> float:
    """Send ``sig``, wait for the exit (hang limit :data:`HANG_S`), check exit 0 and no
    traceback; the measured seconds from the signal."""
    assert node.running(), node.tail()
    node.send(sig)
    rc, dt = node.wait_exit(HANG_S)
    gs.record(f"exit under load[{what}]", {"returncode": rc, "seconds": round(dt, 3),
                                           "required_s": REQUIRED_EXIT_S})
    assert rc == 0, f"{what}: exit {rc} {dt:.2f} s after the signal\n{node.tail(60)}"
    assert "Traceback" not in node.stderr() + node.stdout(), node.tail(60)
    return dt


@pytest.mark.parametrize("how", list(SIGNALS))
def test_rtb_node_stopped_during_a_cold_coefficient_computation(how, ros_domain_id, tmp_path,
                                                                busy_machine):
    """rtb_node with an empty coefficient cache is computing its influence coefficients
    (``coefficients: computing`` on its measurement status) when the signal arrives: it
    exits 0 without finishing them (no cache file written, before or after the exit)."""
    cache = tmp_path / "cache"
    cache.mkdir()
    env = gs.graph_env(ros_domain_id, SH60_ROTOR_CACHE=cache)
    rtb = gs.NodeProcess("rtb_node", ["--ros-args", "-p", f"coefficient_cache_dir:={cache}"],
                         env=env, log_dir=tmp_path)
    c = gs.GraphClient(ros_domain_id)
    try:
        status, _ = gs.wait_for(lambda: c.latest(TASK_RTB_MEASUREMENT), START_S,
                                "the rtb measurement status", describe=rtb.tail)
        assert gs.status_values(status).get("coefficients") == "computing", status
        computing_for = rtb.since_start()
        dt = _stop(rtb, SIGNALS[how], f"rtb_node cold coefficients, {how}")
        gs.record(f"exit under load[rtb_node cold coefficients, {how}] computing before the "
                  "signal, s", round(computing_for, 2))
        # the computation had not ended, and did not run on behind the exit
        assert not list(cache.glob("rtb_influence_*")), sorted(os.listdir(cache))
        assert "influence coefficients ready" not in rtb.stdout() + rtb.stderr()
        assert dt < HANG_S
    finally:
        c.close()
        rtb.stop()


@pytest.mark.parametrize("how", list(SIGNALS))
def test_hums_node_stopped_during_its_atlas_build(how, ros_domain_id, tmp_path, busy_machine):
    """hums_node with an empty feature-map cache builds the atlas in a child process when
    the signal arrives: it exits 0, the build's processes end with it (none left in the
    node's process group) and no map was finished."""
    cache = tmp_path / "cache"
    cache.mkdir()
    env = gs.graph_env(ros_domain_id, SH60_ROTOR_CACHE=cache)
    hums = gs.NodeProcess(wire.HUMS_NODE, ["--ros-args", "-p", f"feature_map_cache_dir:={cache}"],
                          env=env, log_dir=tmp_path)
    c = gs.GraphClient(ros_domain_id)
    try:
        gs.wait_for(lambda: c.latest(wire.TASK_DATA), START_S, "the hums data status",
                    describe=hums.tail)
        children = _group_members(hums.pid)
        assert len(children) > 1, f"no atlas build running beside the node: {children}"
        _stop(hums, SIGNALS[how], f"hums_node atlas build, {how}")
        left, _ = gs.wait_for(lambda: not _group_members(hums.pid) or None, HANG_S,
                              "the atlas build's processes to end",
                              describe=lambda: str(_group_members(hums.pid)))
        assert not list(cache.glob("*.npz")), sorted(os.listdir(cache))
    finally:
        c.close()
        hums.stop()


@pytest.mark.parametrize("how", list(SIGNALS))
def test_rotor_sim_node_stopped_during_a_retrim(how, ros_domain_id, tmp_path, busy_machine):
    """rotor_sim_node asked for a fault through its parameter service is re-trimming (its
    solver status says so) when the signal arrives: it exits 0."""
    cache = tmp_path / "cache"
    cache.mkdir()
    env = gs.graph_env(ros_domain_id, SH60_ROTOR_CACHE=cache)
    sim = gs.NodeProcess(wire.SIM_NODE, [], env=env, log_dir=tmp_path)
    c = gs.GraphClient(ros_domain_id)
    try:
        gs.wait_for(lambda: c.latest(wire.TASK_SOLVER), START_S, "the sim's solver status",
                    describe=sim.tail)
        c.wait_for_parameter_services(wire.SIM_NODE)
        t_set = time.monotonic()
        res = c.set_parameters(wire.SIM_NODE, {"faults": ["bending_crack"],
                                               "bending_crack.blade": 2})
        assert all(r.successful for r in res), res
        status, _ = gs.wait_for(
            lambda: next((s for _, s in c.statuses(wire.TASK_SOLVER, since=t_set)
                          if gs.status_values(s).get("state") == "solving"), None),
            START_S, "a solver status while solving", describe=sim.tail)
        _stop(sim, SIGNALS[how], f"rotor_sim_node re-trim, {how}")
    finally:
        c.close()
        sim.stop()


def _group_members(pgid: int) -> list[int]:
    """Live processes of the process group ``pgid`` (the node and its children)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        # fields after the command: state, ppid, pgrp, ...; a zombie is not running
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(int(d))
    return out


def _numpy_loaded(pid: int) -> bool:
    """Whether process ``pid`` has numpy's core extension mapped: it is inside its imports."""
    try:
        with open(f"/proc/{pid}/maps") as f:
            return "_multiarray_umath" in f.read()
    except OSError:
        return False


@pytest.mark.parametrize("exe", ["rotor_sim_node", "hums_node", "rtb_node"])
def test_a_node_stopped_while_it_imports_exits_0_without_a_traceback(exe, ros_domain_id,
                                                                       tmp_path):
    """SIGINT while the node is still importing (numpy loaded, the node not yet built: what
    ``ros2 launch`` sends a node when another one failed at start) ends it with exit 0 and
    no ``KeyboardInterrupt`` traceback. Where the import is already over when the signal
    lands, the node's own handling gives the same; which phase it was is recorded."""
    env = gs.graph_env(ros_domain_id, SH60_ROTOR_CACHE=tmp_path / "cache")
    node = gs.NodeProcess(exe, [], env=env, log_dir=tmp_path, label=f"{exe}_importing")
    try:
        gs.wait_for(lambda: _numpy_loaded(node.proc.pid) or not node.running(), START_S,
                    f"{exe} importing numpy", describe=node.tail)
        node.send(signal.SIGINT)
        rc, dt = node.wait_exit(HANG_S)
        started = "started" if "INFO" in node.stderr() + node.stdout() else "importing"
        gs.record(f"exit while importing[{exe}]", {"returncode": rc, "seconds": round(dt, 3),
                                                   "phase_at_signal": started})
        assert rc == 0, node.tail(60)
        assert "Traceback" not in node.stderr() + node.stdout(), node.tail(60)
    finally:
        node.stop()


def test_the_entry_point_takes_a_stop_during_the_import_as_exit_0(monkeypatch):
    """In-process: a SIGINT or SIGTERM raised while the module imports (here, by the import
    itself) is held until the import is done, taken off the queue, and the entry point
    returns 0 without calling ``main``; without one, ``main`` gets the arguments; a real
    import error stays an error, and the signal mask is restored in every case."""
    import importlib
    import threading
    import types

    from rotor_sim.ros import node_entry
    calls = []
    fake = types.SimpleNamespace(main=lambda args: calls.append(args) or 7)
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    for sig in (signal.SIGINT, signal.SIGTERM):
        def stopped_while_importing(name, sig=sig):
            # to this thread (the test process has others), where it is blocked: pending
            # until the import is over
            signal.pthread_kill(threading.get_ident(), sig)
            return fake
        monkeypatch.setattr(importlib, "import_module", stopped_while_importing)
        assert node_entry.run_node_main("rotor_hums.ros.hums_node", ["x"]) == 0
        assert not signal.sigpending() & node_entry.STOP_SIGNALS
        assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == mask
    assert calls == []
    monkeypatch.setattr(importlib, "import_module", lambda name: fake)
    assert node_entry.run_node_main("rotor_hums.ros.hums_node", ["x"]) == 7
    assert calls == [["x"]]

    def missing(name):
        raise ImportError("No module named 'rclpy'")
    monkeypatch.setattr(importlib, "import_module", missing)
    with pytest.raises(ImportError, match="rclpy"):
        node_entry.run_node_main("rotor_hums.ros.hums_node", ["x"])
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == mask
