"""The on-disk cache of the sim's baseline (rotor_sim.baseline_cache), ROS-free: exact round
trip, the same stream as the solved baseline, and a bad cache is never trusted."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rotor_sim import baseline_cache as bc
from rotor_sim.flight import FlightCondition
from rotor_sim.stream import PeriodicStream, Realism

FLIGHT = FlightCondition()


def test_round_trip_is_exact_and_streams_the_same_samples(baseline_solution, tmp_path):
    path = bc.save(baseline_solution, cache_dir=tmp_path)
    assert path is not None and path.is_file() and path.parent == tmp_path
    got = bc.load(FLIGHT, cache_dir=tmp_path)
    assert isinstance(got, bc.StreamBaseline)
    assert got.same_stream(baseline_solution)
    assert got.trim_deg == baseline_solution.trim_deg
    assert (got.trim.iterations, got.trim.rotor_solves, got.converged) == (
        baseline_solution.trim.iterations, baseline_solution.trim.rotor_solves, True)
    assert got.solve_time_s == baseline_solution.solve_time_s
    realism = Realism(noise={"tip_flap": 0.001}, rotor_speed_drift=0.01, drop_probability=0.1)
    a = PeriodicStream(baseline_solution, 64, realism).next_block(1000)
    b = PeriodicStream(got, 64, realism).next_block(1000)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y, f.name


def test_missing_stale_or_other_flight_is_not_used(baseline_solution, tmp_path):
    assert bc.load(FLIGHT, cache_dir=tmp_path) is None                 # missing
    bc.save(baseline_solution, cache_dir=tmp_path)
    assert bc.load(FlightCondition(0.2), cache_dir=tmp_path) is None    # another flight
    # the key covers the physics sources: a file written under another key is stale
    (path,) = tmp_path.glob("*.npz")
    stale = path.with_name(path.name.replace(bc.cache_key(FLIGHT)[:16], "0" * 16))
    path.rename(stale)
    assert bc.load(FLIGHT, cache_dir=tmp_path) is None
    stale.rename(path)
    assert bc.load(FLIGHT, cache_dir=tmp_path) is not None


def test_key_changes_with_what_the_baseline_depends_on(monkeypatch, tmp_path):
    k0 = bc.cache_key(FLIGHT)
    assert bc.cache_key(FlightCondition(0.3, 0.08)) != k0
    fake = tmp_path / "pkg"
    fake.mkdir()
    for f in bc._PKG_DIR.glob("*.py"):
        (fake / f.name).write_bytes(f.read_bytes())
    monkeypatch.setattr(bc, "_PKG_DIR", fake)
    assert bc.cache_key(FLIGHT) == k0
    (fake / "trim.py").write_text((fake / "trim.py").read_text() + "\n# changed\n")
    assert bc.cache_key(FLIGHT) != k0


@pytest.mark.parametrize("damage", ["truncate", "garbage", "flip_value", "not_converged"])
def test_corrupt_cache_is_refused_never_raised(baseline_solution, tmp_path, damage, caplog):
    path = bc.save(baseline_solution, cache_dir=tmp_path)
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(b"\x00not an npz" * 100)
    elif damage == "flip_value":
        with np.load(path) as z:
            arrays = {k: z[k].copy() for k in z.files}
        arrays["loads_pitch_link_n"][1, 7] += 1.0          # checksum no longer matches
        np.savez(path, **arrays)
    else:
        base = bc.StreamBaseline.from_solution(baseline_solution)
        bad = dataclasses.replace(base, trim=dataclasses.replace(base.trim, converged=False))
        bc.save(bad, cache_dir=tmp_path)
    assert bc.load(FLIGHT, cache_dir=tmp_path) is None
    assert "cache not used" in caplog.text


def test_unwritable_cache_dir_is_not_an_error(baseline_solution, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert bc.save(baseline_solution, cache_dir=blocker / "sub") is None


def test_old_files_of_a_flight_are_pruned(baseline_solution, tmp_path):
    for k in range(bc.KEEP_FILES + 3):
        (tmp_path / f"sim_baseline_mu0.3000_ct0.07260_{k:016d}.npz").write_bytes(b"old")
    (tmp_path / "sim_baseline_mu0.2000_ct0.07260_0000000000000000.npz").write_bytes(b"other")
    path = bc.save(baseline_solution, cache_dir=tmp_path)
    mine = sorted(tmp_path.glob("sim_baseline_mu0.3000_*.npz"))
    assert path in mine and len(mine) == bc.KEEP_FILES + 1
    assert (tmp_path / "sim_baseline_mu0.2000_ct0.07260_0000000000000000.npz").exists()
