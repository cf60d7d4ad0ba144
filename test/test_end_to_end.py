"""End to end over real rclpy in one process: rotor_sim_node -> hums_node -> /diagnostics.

The sim runs in simulated time (publishing /clock) at a few times real time; the HUMS
follows with use_sim_time, learns the healthy rotor, and every fault kind is then switched
in through the sim's parameters, each on the blade of its example parameter file
(config/fault_<kind>.yaml: blades 1-4 all used). The HUMS must name kind and blade.
"""
from __future__ import annotations

import time
from pathlib import Path

import graph_support
import pytest
import yaml

from rotor_hums.ros.live import GROUND_TRUTH
from rotor_sim.faults import FAULT_KINDS
from rotor_sim.sim_params import params_file_parameters
from rotor_sim.wire import TASK_DATA, TASK_ISOLATION

pytestmark = pytest.mark.node

CONFIG = Path(__file__).resolve().parents[1] / "config"
DOMAIN = graph_support.reserve_domain("test_end_to_end", env="SH60_TEST_ROS_DOMAIN_E2E")


def fault_settings(kind: str) -> dict:
    doc = yaml.safe_load((CONFIG / f"fault_{kind}.yaml").read_text())
    return params_file_parameters(doc)


def expected_blades(settings: dict, kind: str) -> tuple:
    if kind == "track_split":
        return tuple(settings.get("track_split.blades", [1, 3]))
    return (int(settings.get(f"{kind}.blade", 1)),)


@pytest.fixture(scope="module")
def feature_map_ready():
    """Build (or load) the physics feature map once, so the HUMS starts with it."""
    from rotor_hums.maps.cache import load_or_build
    return load_or_build(0.3, 0.0726)


def _wait_learned(pair, timeout_s=60.0):
    ok = pair.wait_for(lambda p: p.verdict()[0] == "healthy", timeout_s)
    assert ok, f"HUMS never reported healthy: {pair.status(TASK_ISOLATION)}"


def _wait_verdict(pair, kind, blades, timeout_s):
    def right(p):
        state, k, b = p.verdict()
        truth = p.status(GROUND_TRUTH)
        return (state == "fault" and k == kind and tuple(b) == blades
                and truth is not None and kind in truth.message)
    return pair.wait_for(right, timeout_s)


@pytest.fixture(scope="module")
def live_pair(feature_map_ready):
    from rotor_hums.ros.live import LivePair
    pair = LivePair({"real_time_factor": 4.0}, {"learn_revs": 16, "average_revs": 8},
                    domain_id=DOMAIN).start()
    try:
        _wait_learned(pair)
        yield pair
    finally:
        pair.stop()


def test_healthy_rotor_stays_ok(live_pair):
    t_end = live_pair.sim_time_s + 6.0          # ~26 revolutions after learning
    while live_pair.sim_time_s < t_end:
        state, kind, _ = live_pair.verdict()
        assert state == "healthy", live_pair.status(TASK_ISOLATION)
        time.sleep(0.1)
    iso = live_pair.status(TASK_ISOLATION)
    assert iso.level == 0
    data = live_pair.status(TASK_DATA)
    # both nodes share this process: on a starved machine a revolution's message can come
    # too late for its revolution -- a WARN (that revolution not judged), never worse
    graph_support.record("end_to_end_healthy_data", f"level {data.level}: {data.message}")
    assert data.level <= 1, data.message
    assert int(data.values["revolutions_skipped"]) == 0, data.message


@pytest.mark.parametrize("kind", list(FAULT_KINDS))
def test_hums_names_every_fault_kind_and_blade(live_pair, kind):
    settings = fault_settings(kind)
    blades = expected_blades(settings, kind)
    ok, why = live_pair.set_faults(settings)
    assert ok, why
    t0 = live_pair.sim_time_s
    found = _wait_verdict(live_pair, kind, blades, timeout_s=60.0)
    state, got, got_b = live_pair.verdict()
    assert found, (f"injected {kind} on {blades}; HUMS says {state} {got} {got_b}: "
                   f"{live_pair.status(TASK_ISOLATION).message}")
    print(f"\n{kind} on {blades}: named after {live_pair.sim_time_s - t0:.1f} s of sim time")


def test_stale_when_the_sim_stops(live_pair):
    """Runs last in this module: stops the sim's stream and waits for STALE (stale_timeout
    1.5 s; the wait only bounds a hang: the latency is recorded, not asserted, as a
    wall-clock figure of a loaded machine)."""
    live_pair.sim.stop()
    t0 = time.monotonic()
    stale = live_pair.wait_for(
        lambda p: (p.status(TASK_DATA) or None) is not None
        and p.status(TASK_DATA).level == 3, timeout_s=10.0)
    assert stale, live_pair.status(TASK_DATA)
    graph_support.record("in_process_sim_stop_to_stale_s", round(time.monotonic() - t0, 2))


def test_verdict_survives_sensor_noise(feature_map_ready):
    """Noise of config/params_noisy_sensors.yaml (tip 1 mm, twist 1 mrad, hub 50 N / 30 N m,
    component loads ~5 % of vibratory, 0.2 % speed drift, 1 % dropped samples) on the faults
    whose signatures stand well above it; 16 averaged revolutions."""
    from rotor_hums.cli.demo import noisy_sensor_parameters
    from rotor_hums.ros.live import LivePair
    sim = {"real_time_factor": 4.0}
    sim.update(noisy_sensor_parameters())
    with LivePair(sim, {"learn_revs": 16, "average_revs": 16},
                  domain_id=graph_support.reserve_domain("test_end_to_end:2")) as pair:
        _wait_learned(pair)
        for kind in ("chordwise_imbalance", "track_split", "freeplay_pitch_control"):
            settings = fault_settings(kind)
            ok, why = pair.set_faults(settings)
            assert ok, why
            blades = expected_blades(settings, kind)
            assert _wait_verdict(pair, kind, blades, timeout_s=60.0), (
                kind, pair.status(TASK_ISOLATION).message)
