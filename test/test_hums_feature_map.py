"""The fault feature map: content, blade-rotation symmetry against real solves, caching."""
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import hums_support as hs
import numpy as np
import pytest

import rotor_hums
from rotor_hums.channels import DEFAULT_LAYOUT as L
from rotor_hums.channels import solution_phasors
from rotor_hums.maps import cache
from rotor_hums.maps.background import BackgroundBuild
from rotor_hums.maps.build import assemble_map, build_feature_map
from rotor_hums.maps.cache import (
    cache_key,
    cache_path,
    clear_digests,
    code_digest,
    load_or_build,
    map_source_files,
)
from rotor_hums.maps.cases import (
    MAP_LOCATIONS,
    CaseResult,
    MapCase,
    map_cases,
    map_magnitudes,
    solve_case,
)
from rotor_hums.maps.executor import run_cases
from rotor_hums.maps.feature_map import (
    MAP_VERSION,
    FeatureMap,
    FeatureMapError,
    content_checksum,
    entry_id,
)
from rotor_hums.maps.rotation import rotate_blade_sets, rotate_phasors
from rotor_hums.maps.sources import DIGEST_FILE, tree_digest
from rotor_sim.api import solve_with_faults
from rotor_sim.faults import FAULT_KINDS, FaultSpec

#: The map's solves and the tests' reference solves are each trimmed to the trim tolerance
#: (normalised residual 1e-6, ``rotor_sim.trim.Trim.solve``), so two solves of one case in
#: different processes (a pool's worker warm-starts from its own baseline) agree only to
#: that: measured 2.8e-4 of the negligible-change bound (``L.scale``) between a bending
#: crack at 0.8 R trimmed to 1e-6 and to 1e-10, 4.6e-5 for a torsion crack. The symmetry
#: is checked to this floor, a quarter of its 4e-3 signature; a wrong rotation errs by far
#: more than the floor (checked in each test).
TRIM_FLOOR_SCALED = 1e-3


@pytest.fixture(scope="module")
def fm():
    return hs.feature_map()


def _scaled_error(a, b) -> float:
    """Largest difference of two ``(C, 9)`` phasor tables in negligible-change units."""
    return float(np.max(np.abs(a - b) / L.scale[:, None]))


def test_map_covers_every_kind_at_its_magnitudes_and_locations(fm):
    assert {e.kind for e in fm.entries.values()} == set(FAULT_KINDS) and not fm.failed
    for eid, e in fm.entries.items():
        assert eid == entry_id(e.kind, e.location)
        np.testing.assert_allclose(e.magnitudes, map_magnitudes(e.kind))
        assert e.blades == FAULT_KINDS[e.kind].default_blades
        assert e.signatures.shape == (e.magnitudes.size, L.n_channels, 9)
    for kind, k in FAULT_KINDS.items():
        assert fm.locations(kind) == (() if k.default_location is None else MAP_LOCATIONS)
    assert "torsion_crack@0.80" in fm.entries and "track_split" in fm.entries
    np.testing.assert_allclose(map_magnitudes("torsion_crack"), [0.125, 0.25, 0.5, 0.75])
    np.testing.assert_allclose(map_magnitudes("stiffness_defect"), [0.125, 0.25, 0.5])
    np.testing.assert_allclose(map_magnitudes("chordwise_imbalance"), [0.5, 1.0])  # clipped
    np.testing.assert_allclose(fm.baseline, solution_phasors(hs.baseline()), atol=1e-9)


@pytest.mark.parametrize("kind, blades", [("chordwise_imbalance", (2,)),
                                          ("track_split", (2, 4))])
def test_rotated_signature_equals_a_real_solve_on_another_blade(fm, kind, blades):
    """Blade k = blade 1 advanced by (k-1) 2 pi/4: blade columns permute, hub phasors turn
    by e^{+i n (k-1) pi/2} (phase -n (k-1) pi/2 in x = A cos(n psi - phi))."""
    m = FAULT_KINDS[kind].default_magnitude
    real = solution_phasors(hs.fault_solution(kind, blades, m)) - fm.baseline
    rotated = fm.signature(kind, blades)
    size = np.max(np.abs(real) / L.scale[:, None])
    err = _scaled_error(rotated, real)
    assert err < TRIM_FLOOR_SCALED + 1e-6 * size, (err, size)
    if len(blades) == 1:          # (1, 3) turned either way is (2, 4): no sense to check
        wrong = rotate_phasors(fm.signature(kind), -1)      # the other sense of rotation
        assert _scaled_error(wrong, real) > max(0.1 * size, 10 * TRIM_FLOOR_SCALED)


def test_located_signature_on_another_blade_equals_a_real_solve(fm):
    """The symmetry holds at every location: stiffness defect at 0.8 R on blade 3.

    A stiffness defect, not a crack: a bending crack at 0.8 R changes every channel by at
    most 0.4 % of its negligible-change bound (measured 4.1e-3), barely above the trim floor,
    so no rotation error could show in it; the stiffness defect's is 0.106.
    """
    magnitude = FAULT_KINDS["stiffness_defect"].default_magnitude
    spec = FaultSpec("stiffness_defect", (3,), magnitude, 0.8)
    real = solution_phasors(solve_with_faults([spec], baseline=hs.baseline())) - fm.baseline
    rotated = fm.signature("stiffness_defect", (3,), location=0.8)
    size = np.max(np.abs(real) / L.scale[:, None])
    assert size > 50 * TRIM_FLOOR_SCALED
    assert _scaled_error(rotated, real) < TRIM_FLOOR_SCALED + 1e-6 * size
    other = fm.signature("stiffness_defect", (3,), location=0.5)
    assert _scaled_error(other, real) > 0.1 * size                  # measured 3.3 size
    unrotated = fm.signature("stiffness_defect", (1,), location=0.8)   # the wrong blade
    assert _scaled_error(unrotated, real) > 0.1 * size              # measured 1.5 size


def test_hub_phase_shift_sign_explicitly(fm):
    s1 = fm.signature("chordwise_imbalance")
    s2 = fm.signature("chordwise_imbalance", (2,))
    hub = L.blade == 0
    n = np.arange(9)
    np.testing.assert_allclose(s2[hub], s1[hub] * np.exp(1j * n * np.pi / 2), atol=1e-9)
    phi1, phi2 = -np.angle(s1[hub][:, 1]), -np.angle(s2[hub][:, 1])
    np.testing.assert_allclose(np.angle(np.exp(1j * (phi2 - (phi1 - np.pi / 2)))), 0, atol=1e-9)
    # blade columns permute: blade 2 now carries what blade 1 carried
    np.testing.assert_allclose(s2[L.blade == 2], s1[L.blade == 1])


def test_hypotheses_cover_every_blade_once(fm):
    hyp = fm.candidates()
    sets = {(h.kind, h.location, h.blades) for h in hyp}
    n_located = sum(k.default_location is not None for k in FAULT_KINDS.values())
    assert n_located == 4
    assert len(hyp) == len(sets) == (11 - n_located) * 4 + 2 + n_located * len(MAP_LOCATIONS) * 4
    assert ("track_split", None, (1, 3)) in sets and ("track_split", None, (2, 4)) in sets
    assert ("stiffness_defect", 0.9, (4,)) in sets
    assert rotate_blade_sets((1, 3), 2) == (1, 3)
    for h in hyp:
        assert h.magnitudes[0] == 0 and not np.any(h.signatures[0])


def test_save_load_roundtrip_and_cache_key(fm, tmp_path):
    p = fm.save(tmp_path / "m.npz")
    fm2 = FeatureMap.load(p, key=fm.key, flight=(0.3, 0.0726))
    assert fm2.key == fm.key and fm2.flight == fm.flight and fm2.validate() == ""
    for k in fm.entries:
        np.testing.assert_array_equal(fm2.entries[k].signatures, fm.entries[k].signatures)
    assert cache_key(0.3, 0.0726) == fm.key
    assert cache_key(0.25, 0.0726) != fm.key


def test_background_build_uses_the_cache(fm):
    b = BackgroundBuild(0.3, 0.0726, hs.CACHE_DIR, mode="thread")
    assert b.done() and b.result().key == fm.key


def test_command_line_build_finds_the_cached_map(fm):
    out = subprocess.run([sys.executable, "-m", "rotor_hums.cli.feature_map", "--quiet",
                          "--cache-dir", str(hs.CACHE_DIR)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == str(cache_path(0.3, 0.0726, hs.CACHE_DIR))


def test_cache_key_covers_the_files_that_make_the_map(monkeypatch, tmp_path):
    """The key hashes the map's own modules, the layout, the fit and the physics, found by
    their imports; the ROS wing, the CLIs, the monitor, the atlas and the cache's own
    machinery do not count."""
    names = {f"{f.parent.name}/{f.name}" for f in map_source_files()}
    assert {"maps/feature_map.py", "maps/rotation.py", "maps/build.py", "maps/cases.py",
            "maps/executor.py", "rotor_hums/channels.py", "rotor_hums/harmonic_fit.py",
            "rotor_sim/api.py", "rotor_sim/faults.py", "rotor_sim/trim.py",
            "rotor_sim/structure.py"} <= names
    assert not {n for n in names if n.startswith(("ros/", "cli/", "ingest/", "monitor/"))}
    assert not names & {"rotor_hums/core.py", "rotor_hums/reports.py",
                        "rotor_hums/isolation.py", "rotor_hums/isolation_types.py",
                        "rotor_hums/hypothesis_paths.py", "rotor_hums/hums_config.py",
                        "maps/atlas.py", "maps/background.py"}
    # the digest is taken once per process: many keys, one reading of the sources
    read = []
    real = cache.map_source_files
    monkeypatch.setattr(cache, "map_source_files", lambda: read.append(1) or real())
    monkeypatch.setattr(cache, "default_cache_dir", lambda: tmp_path / "cache")  # no memo
    clear_digests()
    try:
        key = cache_key()
        assert [cache_key(0.3, c) for c in (0.06, 0.0726, 0.09)][1] == key
        assert len(read) == 1
        # a changed source file changes the key (in the next process: here, once the
        # digests are forgotten)
        src = next(f for f in real() if f.name == "feature_map.py")
        copy = tmp_path / "feature_map.py"
        copy.write_bytes(src.read_bytes() + b"\n# edited\n")
        monkeypatch.setattr(cache, "map_source_files",
                            lambda: [copy if f == src else f for f in real()])
        real_stats = cache.package_file_stats
        monkeypatch.setattr(cache, "package_file_stats",   # what the memo sees of the edit
                            lambda: real_stats() + [["edited", 1, 1]])
        assert cache_key() == key
        clear_digests()
        assert cache_key() != key
    finally:
        clear_digests()


def test_a_checkout_memoises_its_digest_against_its_files(monkeypatch, tmp_path):
    """A checkout's code digest is read back from the memo in the cache directory while
    no package file changed (size, modification time), recomputed when any did, and
    correct whatever the memo holds or whether it can be written."""
    import shutil
    roots = {}
    for name in ("rotor_sim", "rotor_hums"):
        roots[name] = tmp_path / "tree" / name
        shutil.copytree(Path(cache._PACKAGES[name]), roots[name],
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc", DIGEST_FILE))
    monkeypatch.setattr(cache, "_PACKAGES", roots)
    monkeypatch.setattr(cache, "BUILT_DIGEST", tmp_path / "absent.txt")
    memo_dir = tmp_path / "cache"
    monkeypatch.setattr(cache, "default_cache_dir", lambda: memo_dir)
    read = []
    real = cache.map_source_files
    monkeypatch.setattr(cache, "map_source_files", lambda: read.append(1) or real())

    def digest():
        clear_digests()
        n = len(read)
        d = code_digest()
        return d, len(read) - n

    try:
        d0, reads = digest()
        assert reads == 1 and d0 == tree_digest(tmp_path / "tree")
        assert (memo_dir / cache.DIGEST_MEMO).is_file()
        assert digest() == (d0, 0)                        # unchanged files: the memo
        f = roots["rotor_hums"] / "maps" / "feature_map.py"
        f.write_text(f.read_text() + "\n# edited\n")     # a map source changes
        d1, reads = digest()
        assert reads == 1 and d1 != d0 and d1 == tree_digest(tmp_path / "tree")
        g = roots["rotor_hums"] / "cli" / "evaluate.py"     # not a map source
        g.write_text(g.read_text() + "\n# edited\n")
        assert digest() == (d1, 1)
        assert digest() == (d1, 0)
        for bad in ("{", "[]", json.dumps({"version": 0, "digest": "0" * 64,
                                           "files": cache.package_file_stats()})):
            (memo_dir / cache.DIGEST_MEMO).write_text(bad)
            assert digest() == (d1, 1)
        blocked = tmp_path / "a_file"
        blocked.write_text("")
        monkeypatch.setattr(cache, "default_cache_dir", lambda: blocked / "cache")
        assert digest() == (d1, 1) and digest() == (d1, 1)   # no memo: correct anyway
    finally:
        clear_digests()


def test_an_installed_copy_reads_the_digest_written_at_build_time(monkeypatch, tmp_path):
    """setup.py's build_py writes the digest of the sources it installs; a checkout has
    none and hashes its sources: the two agree for the same sources, and a written digest
    is used as it is (no source read)."""
    root = Path(rotor_hums.__file__).resolve().parent.parent   # checkout or site-packages
    clear_digests()
    try:
        assert code_digest() == tree_digest(root)
        key = cache_key()
        built = tmp_path / "code_digest.txt"
        built.write_text("0" * 64 + "\n")
        monkeypatch.setattr(cache, "BUILT_DIGEST", built)
        monkeypatch.setattr(cache, "map_source_files", lambda: pytest.fail("sources read"))
        clear_digests()
        assert code_digest() == "0" * 64 and cache_key() != key
    finally:
        clear_digests()


# ---------------------------------------------------------------- cache validation
def _resave(p, edit):
    """Load ``p`` unchecked-by-checksum, apply ``edit(fm)`` and save it properly (a valid
    checksum over invalid content, so the content checks themselves are exercised)."""
    with np.load(p, allow_pickle=False) as f:
        meta = json.loads(str(f["meta"]))
        arrays = {k: f[k] for k in f.files if k != "meta"}
    fm = FeatureMap._from_content(meta, arrays)
    edit(fm)
    fm.save(p)


def _truncated(p):
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _nan_filled(p):
    def edit(fm):
        for e in fm.entries.values():
            e.signatures = np.full_like(e.signatures, np.nan)
    _resave(p, edit)


def _wrong_shape(p):
    def edit(fm):
        e = fm.entries["torsion_crack@0.50"]
        e.signatures = e.signatures[:, :20]
    _resave(p, edit)


def _bad_checksum(p):
    with np.load(p, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    arrays["baseline"] = arrays["baseline"] * (1 + 1e-12)     # content changed, meta kept
    tmp = p.with_name("edited.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(p)


def _other_flight(p):
    def edit(fm):
        fm.flight = dict(fm.flight, advance_ratio=0.25)
    _resave(p, edit)


def _other_key(p):
    def edit(fm):
        fm.key = "0" * 64
    _resave(p, edit)


def _old_version(p):
    with np.load(p, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays["meta"]))
    meta["version"] = MAP_VERSION - 1
    arrays["meta"] = np.array(json.dumps(meta))
    tmp = p.with_name("edited.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(p)


def _not_a_map(p):
    p.write_text("not a feature map")


CORRUPTIONS = {"truncated": (_truncated, "unreadable"), "NaN-filled": (_nan_filled, "non-finite"),
               "wrong shape": (_wrong_shape, "shape"), "bad checksum": (_bad_checksum, "checksum"),
               "other flight condition": (_other_flight, "flight condition"),
               "other cache key": (_other_key, "cache key"),
               "old format version": (_old_version, "version"),
               "not a map": (_not_a_map, "unreadable")}


@pytest.fixture
def fast_build(fm, monkeypatch):
    """The physics build replaced by a copy of the session's map; the calls are counted."""
    calls = []

    def build(advance_ratio=0.3, thrust_coefficient_over_solidity=0.0726, *args, key="",
              **kw):
        calls.append(key)
        return dataclasses.replace(fm, key=key)
    monkeypatch.setattr(cache, "build_feature_map", build)
    return calls


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_a_bad_cache_file_is_rebuilt_never_trusted(fm, fast_build, tmp_path, case):
    corrupt, reason = CORRUPTIONS[case]
    key, flight = cache_key(0.3, 0.0726), (0.3, 0.0726)
    p = cache_path(0.3, 0.0726, tmp_path)
    dataclasses.replace(fm, key=key).save(p)
    assert load_or_build(0.3, 0.0726, tmp_path).key == key and fast_build == []  # valid: used
    corrupt(p)
    with pytest.raises(FeatureMapError, match=reason):
        FeatureMap.load(p, key=key, flight=flight)
    got = load_or_build(0.3, 0.0726, tmp_path)               # no exception: rebuilt
    assert fast_build == [key] and got.key == key and got.validate() == ""
    FeatureMap.load(p, key=key, flight=flight)               # and the cache is good again
    # a node's background build (thread mode) does the same
    corrupt(p)
    b = BackgroundBuild(0.3, 0.0726, tmp_path, mode="thread")
    assert b.wait(timeout=120)
    assert b.result().key == key and len(fast_build) == 2


def test_checksum_covers_every_array_and_the_metadata(fm):
    arrays = fm._arrays()
    meta = {"version": MAP_VERSION, "key": fm.key}
    c = content_checksum(arrays, meta)
    assert c == content_checksum(dict(reversed(list(arrays.items()))), dict(meta))
    assert c != content_checksum(arrays, dict(meta, key="x"))
    other = dict(arrays, baseline=arrays["baseline"].astype(np.complex64))
    assert c != content_checksum(other, meta)
    assert c == content_checksum(arrays, dict(meta, checksum="ignored"))


# ---------------------------------------------------------------- parallel build
#: a reduced build: a smooth kind and a friction kind (damped Newton), two magnitudes each
REDUCED = dict(kinds=("chordwise_imbalance", "friction_lag_hinge"), factors=(0.5, 1.0))


#: two builds of the same cases (in this process, on spawned workers, on an executor) agree
#: to the roundoff of the periodic solves, not bit for bit: serial against a 2-worker pool in
#: fresh processes, measured 3e-14 (baseline) and 1.6e-12-1.9e-12 (signatures) of the largest
#: scaled entry; the bound is 1e-9 of it (a wrong case order or a mixed-up result is O(1))
SAME_MAP_RTOL = 1e-9


def _same_map(a, b):
    assert list(a.entries) == list(b.entries) and a.failed == b.failed
    db = np.max(np.abs(a.baseline - b.baseline) / L.scale[:, None])
    assert db <= SAME_MAP_RTOL * np.max(np.abs(a.baseline) / L.scale[:, None]), db
    for k, e in a.entries.items():
        np.testing.assert_array_equal(e.magnitudes, b.entries[k].magnitudes)
        d = np.max(np.abs(e.signatures - b.entries[k].signatures) / L.scale[:, None])
        assert d <= SAME_MAP_RTOL * np.max(np.abs(e.signatures) / L.scale[:, None]), (k, d)


@pytest.fixture(scope="module")
def serial_reduced():
    return build_feature_map(**REDUCED, workers=1)


def test_map_built_on_a_process_pool_equals_the_serial_map(serial_reduced):
    """Two spawned workers, each solving its own undamaged warm start: the same map."""
    par = build_feature_map(**REDUCED, workers=2)
    assert set(par.entries) == set(REDUCED["kinds"]) and not par.failed
    _same_map(serial_reduced, par)


def test_any_executor_with_submit_runs_the_cases(serial_reduced):
    """The seam a dask Client takes: ``submit(fn, case)`` and ``future.result()``; the
    cases are collected in their order whatever the order they finish in."""
    from concurrent.futures import ThreadPoolExecutor
    submitted = []

    class Recording(ThreadPoolExecutor):
        def submit(self, fn, /, *args, **kw):
            submitted.append(args[0])
            return super().submit(fn, *args, **kw)
    with Recording(2) as ex:
        fm = build_feature_map(**REDUCED, executor=ex)
    cases = map_cases(**REDUCED)
    assert sorted(submitted, key=cases.index) == cases
    assert [c.kind for c in submitted[:2]] == ["friction_lag_hinge"] * 2   # slow ones first
    _same_map(serial_reduced, fm)


def test_cases_are_independent_and_small():
    """Baseline first, then each kind at its magnitudes; a case pickles in well under a
    kilobyte (it travels to a worker), and so does its function, by name."""
    import pickle
    cases = map_cases(**REDUCED)
    # the dense kinds (friction, freeplay, track split) take DENSE_FACTORS too
    assert [c.kind for c in cases] == [None, *(k for k in REDUCED["kinds"] for _ in
                                              map_magnitudes(k, REDUCED["factors"]))]
    assert cases[1].magnitude == 0.5 * FAULT_KINDS["chordwise_imbalance"].default_magnitude
    assert all(len(pickle.dumps(c)) < 1000 for c in cases)
    assert pickle.loads(pickle.dumps(solve_case)) is solve_case
    with pytest.raises(ValueError):
        map_cases(advance_ratio=-1.0)


def test_a_failed_case_is_left_out_not_fatal():
    base = solve_case(MapCase(0.3, 0.0726))
    bad = run_cases([MapCase(0.3, 0.0726, "no_such_kind", 1.0)], workers=1)[0]
    assert base.phasors is not None and bad.phasors is None and "no_such_kind" in bad.error
    ok = CaseResult(MapCase(0.3, 0.0726, "track_split", 0.635), base.phasors * 1.01)
    fm = assemble_map([base, bad, ok])
    assert list(fm.entries) == ["track_split"] and fm.failed == {
        "no_such_kind=1": bad.error, "no_such_kind": "no magnitude converged"}
    with pytest.raises(RuntimeError, match="baseline"):
        assemble_map([dataclasses.replace(base, phasors=None, error="x"), ok])


def _children(pid):
    """Pids of the processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) \
                    == pid:
                out.append(int(d.name))
        except (OSError, ValueError, IndexError):
            continue
    return out


def _running(pid):
    """Whether ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs Linux /proc")
def test_a_cancelled_build_leaves_no_worker_running(tmp_path):
    """The node's process build runs a pool of its own; cancelling the build (SIGTERM to
    the child) must end the pool's workers too (they watch their parent)."""
    b = BackgroundBuild(0.3, 0.0726, tmp_path, mode="process", workers=2)
    assert b._proc is not None
    t0 = time.monotonic()
    while len(_children(b._proc.pid)) < 2 and time.monotonic() - t0 < 30:
        time.sleep(0.1)
    workers = _children(b._proc.pid)
    assert workers
    time.sleep(2.0)                           # the workers are solving now
    b.cancel()
    t0 = time.monotonic()
    alive = workers
    while alive and time.monotonic() - t0 < 20:
        time.sleep(0.2)
        alive = [p for p in workers if _running(p)]
    assert not alive, f"workers {alive} outlived the cancelled build"
