"""The feature atlas: fault maps over the flight envelope and over fault location.

Fast tests use synthetic maps whose signatures are known functions of the flight condition
(bilinear ones, which the atlas must reproduce exactly) and a stand-in for the physics
solve; the ``slow`` ones build real maps at two neighbouring grid conditions.
"""
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from rotor_hums.channels import DEFAULT_LAYOUT as L
from rotor_hums.channels import solution_phasors
from rotor_hums.maps import executor
from rotor_hums.maps.atlas import ATLAS_SNAP, WEIGHT_STEP, FeatureAtlas
from rotor_hums.maps.atlas_build import (
    MAP_ADVANCE_RATIOS,
    MAP_CT_SIGMAS,
    MAP_FLIGHT_GRID,
    build_order,
    condition_label,
    grid_conditions,
    load_or_build_atlas,
)
from rotor_hums.maps.background import BackgroundAtlasBuild
from rotor_hums.maps.cache import cache_key, cache_path, map_sources_digest
from rotor_hums.maps.cases import (
    MAP_LOCATIONS,
    CaseResult,
    map_cases,
    map_locations,
    map_magnitudes,
)
from rotor_hums.maps.feature_map import FeatureMap, FeatureMapError, MapEntry, entry_id
from rotor_sim.api import solve_rotor, solve_with_faults
from rotor_sim.baseline import baseline_blade
from rotor_sim.faults import (
    DEFECT_LENGTH_OVER_R,
    FAULT_KINDS,
    LOCATION_RANGE,
    FaultSpec,
    apply_to_blade,
)
from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA, FlightCondition

H = 9
SHAPE = (L.n_channels, H)
#: entries of the synthetic maps: an unlocated kind (two magnitudes) and a located one
ENTRIES = (("chordwise_imbalance", None, (0.5, 1.0)), ("torsion_crack", 0.5, (0.25,)),
           ("torsion_crack", 0.8, (0.25,)))
RNG = np.random.default_rng(7)
#: the synthetic signatures: A + B mu + C ct + D mu ct per (entry, magnitude), complex
COEF = {(eid, m): RNG.normal(size=(4,) + SHAPE) + 1j * RNG.normal(size=(4,) + SHAPE)
        for eid, m in [(entry_id(k, loc), m) for k, loc, ms in ENTRIES for m in ms]}
BASE_COEF = RNG.normal(size=(4,) + SHAPE) + 1j * RNG.normal(size=(4,) + SHAPE)


def bilinear(c, mu, ct):
    return c[0] + c[1] * mu + c[2] * ct + c[3] * mu * ct


def synthetic_map(mu, ct, drop=(), key=""):
    """A valid map at (mu, ct) with bilinear signatures; ``drop``: (entry id, magnitude)
    pairs (magnitude None: the whole entry) left out, as a failed solve leaves them out."""
    entries = {}
    for kind, loc, mags in ENTRIES:
        eid = entry_id(kind, loc)
        keep = [m for m in mags if (eid, m) not in drop and (eid, None) not in drop]
        if keep:
            entries[eid] = MapEntry(kind, FAULT_KINDS[kind].default_blades, np.array(keep),
                                    np.array([bilinear(COEF[(eid, m)], mu, ct) for m in keep]),
                                    FAULT_KINDS[kind].unit, 0.0, loc)
    return FeatureMap({"advance_ratio": mu, "thrust_coefficient_over_solidity": ct},
                      bilinear(BASE_COEF, mu, ct), entries, key)


def grid_maps(mus=MAP_ADVANCE_RATIOS, cts=MAP_CT_SIGMAS, skip=(), drop=None):
    drop = drop or {}
    return [synthetic_map(m, c, drop.get((m, c), ())) for m in mus for c in cts
            if (m, c) not in skip]


def sig(fm, eid, m):
    e = fm.entries[eid]
    return e.signatures[int(np.flatnonzero(np.isclose(e.magnitudes, m))[0])]


@pytest.fixture(scope="module")
def atlas():
    return FeatureAtlas(grid_maps())


# ---------------------------------------------------------------- grid and locations
def test_grid_and_locations_are_the_stated_ones():
    assert MAP_FLIGHT_GRID == (MAP_ADVANCE_RATIOS, MAP_CT_SIGMAS)
    assert DEFAULT_ADVANCE_RATIO in MAP_ADVANCE_RATIOS and DEFAULT_CT_SIGMA in MAP_CT_SIGMAS
    conds = grid_conditions()
    assert len(conds) == 12 and conds[0] == (0.1, 0.06)
    for c in conds:
        FlightCondition(*c).validate()
    lo, hi = LOCATION_RANGE
    assert all(lo <= x <= hi for x in MAP_LOCATIONS)
    located = [k for k, v in FAULT_KINDS.items() if v.default_location is not None]
    assert located == ["torsion_crack", "bending_crack", "compound_crack", "stiffness_defect"]
    for k in located:
        assert map_locations(k) == MAP_LOCATIONS               # the default 0.5 among them
    assert map_locations("track_split") == (None,)
    assert map_locations("torsion_crack", (0.8,)) == (0.5, 0.8)
    with pytest.raises(ValueError, match="outside"):
        map_locations("torsion_crack", (0.97,))
    # the 7.7 % stiffness-defect segment is never clipped, even at 0.9 R
    b = baseline_blade()
    for x in MAP_LOCATIONS:
        spec = FaultSpec("stiffness_defect", (1,), 0.25, x).resolved()
        ch = apply_to_blade(b, spec).stiffness_changes[-1]
        assert np.isclose((ch.r_end_m - ch.r_start_m) / b.radius_m, DEFECT_LENGTH_OVER_R)
        assert np.isclose(0.5 * (ch.r_start_m + ch.r_end_m) / b.radius_m, x)


def test_cases_hold_every_location_of_the_located_kinds():
    cases = map_cases(kinds=("torsion_crack", "track_split"))
    tc = [c for c in cases if c.kind == "torsion_crack"]
    assert sorted({c.location for c in tc}) == list(MAP_LOCATIONS)
    assert len(tc) == len(map_magnitudes("torsion_crack")) * len(MAP_LOCATIONS) == 4 * 15
    assert {c.location for c in cases if c.kind == "track_split"} == {None}
    assert tc[0].label == "torsion_crack@0.20=0.125" and tc[0].entry == "torsion_crack@0.20"
    # imbalance: 2 magnitudes; the dense kinds (friction, freeplay, track split): 6
    assert len(map_cases()) == 1 + sum(len(map_magnitudes(k)) * len(map_locations(k) or (None,))
                                       for k in FAULT_KINDS)
    with pytest.raises(ValueError, match="unknown fault kinds"):
        map_cases(kinds=("no_such_kind",))


def test_build_order_is_nearest_first():
    grid = grid_conditions()
    order = build_order((0.3, 0.0726), grid)
    assert order[0] == (0.3, 0.0726) and sorted(order) == sorted(grid)
    assert set(order[1:5]) == {(0.2, 0.0726), (0.4, 0.0726), (0.3, 0.06), (0.3, 0.09)}
    assert order[-1] == (0.1, 0.09) or order[-1] == (0.1, 0.06)
    off = build_order((0.25, 0.07), grid)
    assert off[0] == (0.25, 0.07) and len(off) == 13


# ---------------------------------------------------------------- interpolation
def test_exact_at_grid_points(atlas):
    for mu in MAP_ADVANCE_RATIOS:
        for ct in MAP_CT_SIGMAS:
            fm = atlas.at(mu, ct)
            ref = synthetic_map(mu, ct)
            np.testing.assert_array_equal(fm.baseline, ref.baseline)
            assert list(fm.entries) == list(ref.entries)
            for eid, e in ref.entries.items():
                np.testing.assert_array_equal(fm.entries[eid].signatures, e.signatures)
                assert fm.entries[eid].location == e.location
            assert fm.flight == {"advance_ratio": mu, "thrust_coefficient_over_solidity": ct}
            assert "solved at" in fm.interpolation and fm.validate() == ""


def test_bilinear_signatures_are_reproduced_inside_a_cell():
    """Bilinear data come back exactly (unrounded weights); along an edge the map is the
    linear blend of the edge's two maps."""
    exact = FeatureAtlas(grid_maps(), weight_step=0.0)
    for mu, ct in [(0.137, 0.0613), (0.25, 0.08), (0.38, 0.0899), (0.3, 0.065)]:
        fm = exact.at(mu, ct)
        np.testing.assert_allclose(fm.baseline, bilinear(BASE_COEF, mu, ct), atol=1e-12)
        for (eid, m), c in COEF.items():
            np.testing.assert_allclose(sig(fm, eid, m), bilinear(c, mu, ct), atol=1e-12)
    a, b = synthetic_map(0.2, 0.06), synthetic_map(0.3, 0.06)
    for t in (0.1, 0.5, 0.74):
        fm = exact.at(0.2 + 0.1 * t, 0.06)
        assert "bilinear in mu 0.2-0.3" in fm.interpolation and "C_T/sigma 0.06-" \
            not in fm.interpolation
        for eid in a.entries:
            np.testing.assert_allclose(fm.entries[eid].signatures,
                                       (1 - t) * a.entries[eid].signatures
                                       + t * b.entries[eid].signatures, atol=1e-12)


def test_weights_are_rounded_to_the_weight_step(atlas):
    """Requests within one weight step share one map; a step apart they do not."""
    cell = 0.1 * WEIGHT_STEP                       # one step in mu on the 0.1-wide cells
    k1 = atlas.cell_key(0.25, 0.0726)
    assert atlas.cell_key(0.25 + 0.3 * cell, 0.0726) == k1
    assert atlas.cell_key(0.25 + 1.0 * cell, 0.0726) != k1
    f1, f2 = atlas.at(0.25, 0.0726), atlas.at(0.25 + 0.3 * cell, 0.0726)
    assert f1.entries["torsion_crack@0.80"].signatures is \
        f2.entries["torsion_crack@0.80"].signatures                    # re-used, not redone
    assert f2.flight["advance_ratio"] == 0.25 + 0.3 * cell               # the request
    with pytest.raises(ValueError):
        f1.entries["torsion_crack@0.80"].signatures[0, 0, 0] = 0.0       # read-only, shared
    # the linear blend holds at the rounded coordinate
    t = 0.5
    np.testing.assert_allclose(
        sig(f2, "chordwise_imbalance", 1.0),
        (1 - t) * bilinear(COEF[("chordwise_imbalance", 1.0)], 0.2, 0.0726)
        + t * bilinear(COEF[("chordwise_imbalance", 1.0)], 0.3, 0.0726), atol=1e-12)


def test_clamped_to_the_grid_outside(atlas):
    assert atlas.envelope == ((0.1, 0.4), (0.06, 0.09))
    for req, edge in [((0.45, 0.0726), (0.4, 0.0726)), ((0.0, 0.05), (0.1, 0.06)),
                      ((0.25, 0.15), (0.25, 0.09))]:
        fm, ref = atlas.at(*req), atlas.at(*edge)
        assert "clamped to the grid edge" in fm.interpolation
        assert "clamped" not in ref.interpolation
        np.testing.assert_array_equal(fm.baseline, ref.baseline)
        for eid in ref.entries:
            np.testing.assert_array_equal(fm.entries[eid].signatures,
                                          ref.entries[eid].signatures)
        assert fm.flight["advance_ratio"] == req[0]


def test_a_missing_corner_map_renormalises_the_weights():
    atlas = FeatureAtlas(grid_maps(skip=[(0.2, 0.09)]), weight_step=0.0)
    mu, ct = 0.16, 0.08                  # in the cell 0.1-0.2 x 0.0726-0.09
    t, u = 0.6, (ct - 0.0726) / (0.09 - 0.0726)
    w = {(0.1, 0.0726): (1 - t) * (1 - u), (0.2, 0.0726): t * (1 - u),
         (0.1, 0.09): (1 - t) * u}
    total = sum(w.values())
    fm = atlas.at(mu, ct)
    assert "no map at mu 0.2, C_T/sigma 0.09 (weights renormalised)" in fm.interpolation
    for (eid, m), c in COEF.items():
        want = sum(v * bilinear(c, *k) for k, v in w.items()) / total
        np.testing.assert_allclose(sig(fm, eid, m), want, atol=1e-12)


def test_an_entry_missing_at_some_or_every_corner():
    """A magnitude missing at one corner is interpolated over the others; an entry missing
    at every corner of the cell comes from the nearest map that has it, and it is said."""
    drop = {(0.3, 0.0726): [("torsion_crack@0.80", None)],
            (0.4, 0.0726): [("torsion_crack@0.80", None)],
            (0.4, 0.06): [("torsion_crack@0.80", None)],
            (0.3, 0.06): [("torsion_crack@0.80", None), ("chordwise_imbalance", 1.0)]}
    atlas = FeatureAtlas(grid_maps(drop=drop), weight_step=0.0)
    fm = atlas.at(0.35, 0.065)
    assert set(fm.entries) == {"chordwise_imbalance", "torsion_crack@0.50",
                               "torsion_crack@0.80"}
    np.testing.assert_array_equal(fm.entries["chordwise_imbalance"].magnitudes, [0.5, 1.0])
    u = (0.065 - 0.06) / 0.0126
    w = {(0.4, 0.06): 0.5 * (1 - u), (0.3, 0.0726): 0.5 * u, (0.4, 0.0726): 0.5 * u}
    want = sum(v * bilinear(COEF[("chordwise_imbalance", 1.0)], *k) for k, v in w.items()) \
        / sum(w.values())
    np.testing.assert_allclose(sig(fm, "chordwise_imbalance", 1.0), want, atol=1e-12)
    assert "renormalised over the corners holding them" in fm.interpolation
    # the nearest map holding torsion_crack@0.80, distances in mean grid steps (0.1 in mu,
    # 0.015 in C_T/sigma): (0.2, 0.06) at 1.54 before (0.2, 0.0726) at 1.58
    got = sig(fm, "torsion_crack@0.80", 0.25)
    options = {c: bilinear(COEF[("torsion_crack@0.80", 0.25)], *c)
               for c in [(0.3, 0.09), (0.4, 0.09), (0.2, 0.06), (0.2, 0.0726)]}
    d = {c: np.hypot((c[0] - 0.35) / 0.1, (c[1] - 0.065) / 0.015) for c in options}
    nearest = min(d, key=d.get)
    np.testing.assert_array_equal(got, options[nearest])
    assert "from the nearest map holding them (torsion_crack@0.80=0.25 from " \
           f"mu {nearest[0]:g}, C_T/sigma {nearest[1]:g}" in fm.interpolation


def test_no_map_at_any_corner_takes_the_nearest_map():
    skip = [(m, c) for m in (0.1, 0.2) for c in (0.0726, 0.09)]
    atlas = FeatureAtlas(grid_maps(skip=skip))
    fm = atlas.at(0.14, 0.085)
    assert "no map at the corners" in fm.interpolation
    near = synthetic_map(0.3, 0.09)     # 1.63 grid steps; (0.1, 0.06) 1.71, (0.2, 0.06) 1.77
    np.testing.assert_array_equal(fm.baseline, near.baseline)


def test_an_extra_map_is_used_within_the_snap_distance():
    extra = synthetic_map(0.25, 0.07)
    extra.baseline = extra.baseline + 1.0           # tell it apart from any interpolation
    atlas = FeatureAtlas(grid_maps(), [extra])
    assert atlas.conditions[0] == (0.25, 0.07) and len(atlas.conditions) == 13
    fm = atlas.at(0.25 + 0.5 * ATLAS_SNAP, 0.07)
    np.testing.assert_array_equal(fm.baseline, extra.baseline)
    assert "solved at mu 0.25, C_T/sigma 0.07" in fm.interpolation
    far = atlas.at(0.25 + 10 * ATLAS_SNAP, 0.07)
    assert "bilinear" in far.interpolation
    assert np.abs(far.baseline - extra.baseline).max() > 0.5
    assert atlas.envelope == ((0.1, 0.4), (0.06, 0.09))     # extras do not widen the grid
    only = FeatureAtlas([], [extra])                        # the first snapshot of a node
    assert "nearest map" in only.at(0.3, 0.0726).interpolation


def test_cell_key_is_stable_and_follows_the_content(atlas):
    k = atlas.cell_key(0.23, 0.071)
    assert hash(k) == hash(atlas.cell_key(0.23, 0.071))
    again = FeatureAtlas(grid_maps())                       # same content, new objects
    assert again.cell_key(0.23, 0.071) == k
    assert atlas.at(0.23, 0.071).key == again.at(0.23, 0.071).key
    # another cell, or other content at a corner used: another key
    assert atlas.cell_key(0.33, 0.071) != k
    maps = grid_maps()
    i = next(i for i, m in enumerate(maps) if m.condition == (0.2, 0.0726))
    maps[i] = dataclasses.replace(maps[i], baseline=maps[i].baseline * 1.001)
    assert FeatureAtlas(maps).cell_key(0.23, 0.071) != k
    # content at a corner not used does not matter
    j = next(i for i, m in enumerate(grid_maps()) if m.condition == (0.4, 0.09))
    maps = grid_maps()
    maps[j] = dataclasses.replace(maps[j], baseline=maps[j].baseline * 1.001)
    assert FeatureAtlas(maps).cell_key(0.23, 0.071) == k


def test_atlas_refuses_bad_input(atlas):
    with pytest.raises(ValueError, match="finite"):
        atlas.at(float("nan"), 0.07)
    with pytest.raises(ValueError, match="one condition"):
        FeatureAtlas([synthetic_map(0.2, 0.07), synthetic_map(0.2 + 1e-7, 0.07)])
    with pytest.raises(ValueError, match="at least one"):
        FeatureAtlas([])
    bad = synthetic_map(0.3, 0.07)
    bad.entries["chordwise_imbalance"].unit = "kg"
    with pytest.raises(ValueError, match="differs between maps"):
        FeatureAtlas([synthetic_map(0.2, 0.07), bad])
    short = synthetic_map(0.3, 0.07)
    short.baseline = short.baseline[:, :5]
    with pytest.raises(ValueError):
        FeatureAtlas([synthetic_map(0.2, 0.07), short])


# ---------------------------------------------------------------- map with locations
def test_signature_and_candidates_by_location():
    fm = synthetic_map(0.3, 0.0726)
    np.testing.assert_array_equal(fm.signature("torsion_crack"),
                                  fm.entries["torsion_crack@0.50"].signatures[0])
    np.testing.assert_array_equal(fm.signature("torsion_crack", location=0.8),
                                  fm.entries["torsion_crack@0.80"].signatures[0])
    assert fm.locations("torsion_crack") == (0.5, 0.8) and fm.locations("track_split") == ()
    with pytest.raises(KeyError, match="mapped"):
        fm.signature("torsion_crack", location=0.65)
    cands = fm.candidates()
    assert len(cands) == 3 * 4
    assert {(c.kind, c.location) for c in cands} == {
        ("chordwise_imbalance", None), ("torsion_crack", 0.5), ("torsion_crack", 0.8)}


def _tamper(p, edit):
    """Edit the metadata of a map file, checksum recomputed (content checks exercised)."""
    from rotor_hums.maps.feature_map import content_checksum
    with np.load(p, allow_pickle=False) as f:
        meta = json.loads(str(f["meta"]))
        arrays = {k: f[k] for k in f.files if k != "meta"}
    edit(meta)
    try:
        meta["checksum"] = content_checksum(FeatureMap._from_content(meta, arrays)._arrays(),
                                            meta)
    except ValueError:
        pass                      # metadata that no longer fits the arrays: nothing to sum
    np.savez_compressed(p, meta=np.array(json.dumps(meta)), **arrays)


def _entry(meta, eid):
    return next(e for e in meta["entries"] if e["id"] == eid)


TAMPERING = {
    "location moved": (lambda m: _entry(m, "torsion_crack@0.80").update(location=0.65),
                       "holds"),
    "location outside the range": (lambda m: _entry(m, "torsion_crack@0.80").update(
        location=0.99), "outside"),
    "location dropped": (lambda m: _entry(m, "torsion_crack@0.80").update(location=None),
                         "is a located kind"),
    "location on an unlocated kind": (lambda m: _entry(m, "chordwise_imbalance").update(
        location=0.5), "is not a located kind"),
    "entry renamed": (lambda m: _entry(m, "torsion_crack@0.80").update(
        id="torsion_crack@0.81"), "holds"),
    "signatures shape beyond the array": (lambda m: _entry(m, "torsion_crack@0.80").update(
        signatures_shape=[99, 99, 99]), "malformed"),
}


def test_file_round_trip_keeps_the_locations(tmp_path):
    fm = synthetic_map(0.2, 0.09, key="k" * 64)
    back = FeatureMap.load(fm.save(tmp_path / "m.npz"), key="k" * 64, flight=(0.2, 0.09))
    assert list(back.entries) == list(fm.entries)
    for eid, e in fm.entries.items():
        assert back.entries[eid].location == e.location
        np.testing.assert_array_equal(back.entries[eid].signatures, e.signatures)
    interp = FeatureAtlas(grid_maps()).at(0.25, 0.08)
    again = FeatureMap.load(interp.save(tmp_path / "i.npz"))
    assert again.interpolation == interp.interpolation


@pytest.mark.parametrize("case", list(TAMPERING))
def test_tampered_locations_are_refused(tmp_path, case):
    edit, reason = TAMPERING[case]
    p = synthetic_map(0.2, 0.09).save(tmp_path / "m.npz")
    _tamper(p, edit)
    with pytest.raises(FeatureMapError, match=reason):
        FeatureMap.load(p)


def test_an_edited_location_without_a_new_checksum_is_refused(tmp_path):
    p = synthetic_map(0.2, 0.09).save(tmp_path / "m.npz")
    with np.load(p, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays["meta"]))
    _entry(meta, "torsion_crack@0.80")["location"] = 0.65
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez_compressed(p, **arrays)
    with pytest.raises(FeatureMapError, match="checksum"):
        FeatureMap.load(p)


# ---------------------------------------------------------------- the build machinery
@pytest.fixture
def fake_physics(monkeypatch):
    """``solve_case`` replaced by synthetic phasors (bilinear in the condition); the
    baseline trim fails at mu 0.1, C_T/sigma 0.09 and friction_pitch_control at 600 N m
    at mu 0.4. Serial builds only (the pool's workers would import the real one)."""
    calls = []

    def solve(case):
        calls.append(case)
        mu, ct = case.condition
        if case.condition == (0.1, 0.09):
            return CaseResult(case, None, "baseline trim did not converge")
        if case.kind == "friction_pitch_control" and case.magnitude == 600 and mu == 0.4:
            return CaseResult(case, None, "trim did not converge")
        z = bilinear(BASE_COEF, mu, ct)
        if case.kind is not None:
            z = z + case.magnitude * (1 + (case.location or 0)) * bilinear(
                COEF[("chordwise_imbalance", 1.0)], mu, ct)
        return CaseResult(case, z, "", 0.001)
    monkeypatch.setattr(executor, "solve_case", solve)
    return calls


KINDS = ("friction_pitch_control", "torsion_crack")


def test_atlas_build_caches_each_condition_and_copes_with_failures(fake_physics, tmp_path):
    seen = []
    atlas = load_or_build_atlas(workers=1, cache_dir=tmp_path, kinds=KINDS,
                                progress=lambda c, fm, note: seen.append((c, note)))
    per_condition = len(map_cases(kinds=KINDS))
    assert per_condition == 1 + sum(len(map_magnitudes(k)) * len(map_locations(k) or (None,))
                                    for k in KINDS)
    assert len(fake_physics) == 12 * per_condition                  # one pass, all cases
    assert atlas.missing == {(0.1, 0.09): "baseline trim failed at mu 0.1, C_T/sigma 0.09: "
                                          "baseline trim did not converge"}
    assert len(atlas) == 11 and (0.1, 0.09) not in atlas.conditions
    assert [n for _, n in seen].count("built") == 11
    at04 = atlas.maps[atlas.conditions.index((0.4, 0.0726))]
    assert at04.failed == {"friction_pitch_control=600": "trim did not converge"}
    # the atlas copes: 600 N m at mu 0.4 comes from mu 0.3; the cell without (0.1, 0.09)
    fm = atlas.at(0.4, 0.0726)
    np.testing.assert_array_equal(fm.entries["friction_pitch_control"].magnitudes,
                                  map_magnitudes("friction_pitch_control"))
    assert "friction_pitch_control=600 from mu 0.3" in fm.interpolation
    assert "no map at mu 0.1, C_T/sigma 0.09" in atlas.at(0.15, 0.085).interpolation
    sources = map_sources_digest()
    for c in grid_conditions():
        key = cache_key(*c, kinds=KINDS, sources=sources)
        p = cache_path(*c, tmp_path, key=key)
        assert p.is_file() == (c != (0.1, 0.09))
        if c != (0.1, 0.09):
            assert FeatureMap.load(p, key, c).key == key
    # a second call takes every map from the cache and re-tries only the failed condition
    fake_physics.clear()
    seen.clear()
    again = load_or_build_atlas(workers=1, cache_dir=tmp_path, kinds=KINDS,
                                progress=lambda c, fm, note: seen.append((c, note)))
    assert [n for _, n in seen].count("cached") == 11 and len(again) == 11
    assert {c.condition for c in fake_physics} == {(0.1, 0.09)}
    assert again.cell_key(0.25, 0.08) == atlas.cell_key(0.25, 0.08)


def test_background_atlas_build_gives_the_configured_condition_first(fake_physics, tmp_path):
    b = BackgroundAtlasBuild(0.25, 0.08, tmp_path, mode="thread", kinds=KINDS)
    assert b.conditions[0] == (0.25, 0.08) and len(b.conditions) == 13
    assert b.wait(timeout=120) and b.error == ""
    first = fake_physics[0].condition
    assert first == (0.25, 0.08)
    order = list(dict.fromkeys(c.condition for c in fake_physics))
    assert order == b.conditions
    atlas = b.result()
    assert atlas.conditions[0] == (0.25, 0.08) and len(atlas) == 12
    assert b.missing == {(0.1, 0.09): "baseline trim failed at mu 0.1, C_T/sigma 0.09: "
                                      "baseline trim did not converge"}
    assert "solved at mu 0.25, C_T/sigma 0.08" in atlas.at(0.25, 0.08).interpolation
    assert b.snapshot() is atlas                              # unchanged: the same object
    # all cached now: done at once, nothing solved but the failed condition
    fake_physics.clear()
    b2 = BackgroundAtlasBuild(0.25, 0.08, tmp_path, mode="thread", kinds=KINDS)
    assert b2.wait(timeout=60) and len(b2.result()) == 12
    assert {c.condition for c in fake_physics} == {(0.1, 0.09)}


def test_done_waits_for_a_snapshot_with_every_map(fake_physics, tmp_path, monkeypatch):
    """A caller polling ``snapshot()`` then ``done()`` must not miss the maps that
    arrive between the two calls: ``done()`` stays false until a snapshot has them all."""
    import threading
    gate = threading.Event()
    real = executor.solve_case

    def held(case):
        if case.condition == (0.2, 0.0726) and case.kind is None:
            gate.wait(30)                     # the second condition waits for the test
        return real(case)
    monkeypatch.setattr(executor, "solve_case", held)
    b = BackgroundAtlasBuild(0.3, 0.0726, tmp_path, mode="thread", kinds=KINDS,
                             grid=((0.2, 0.3), (0.0726,)))
    first = b.snapshot()
    assert first is None or first.conditions == [(0.3, 0.0726)]
    gate.set()
    b._thread.join(60)
    assert not b._thread.is_alive()
    assert not b.done()                # the build has ended, the caller has not seen it all
    assert len(b.snapshot()) == 2 and b.done()
    assert len(b.result()) == 2


def test_background_atlas_build_snapshots_grow_and_cancel(fake_physics, tmp_path, monkeypatch):
    import threading
    gate = threading.Event()
    real = executor.solve_case

    def slow(case):
        if case.condition == (0.2, 0.0726) and case.kind is None:
            gate.wait(30)                     # hold the build after the first condition
        return real(case)
    monkeypatch.setattr(executor, "solve_case", slow)
    b = BackgroundAtlasBuild(0.3, 0.0726, tmp_path, mode="thread", kinds=KINDS,
                             grid=((0.2, 0.3), (0.0726,)))
    assert b.conditions == [(0.3, 0.0726), (0.2, 0.0726)]
    snap = None
    for _ in range(600):
        snap = b.snapshot()
        if snap is not None:
            break
        b.wait(0.05)
    assert snap is not None and snap.conditions == [(0.3, 0.0726)] and not b.done()
    b.cancel()
    gate.set()
    assert b.wait(timeout=30) and b.error == "cancelled"
    assert b.result().conditions == [(0.3, 0.0726)]


def test_command_line_atlas_prints_time_and_failures_per_condition(fake_physics, tmp_path,
                                                                   capsys):
    from rotor_hums.cli.feature_map import main
    args = ["--atlas", "--workers", "1", "--cache-dir", str(tmp_path), "--kinds",
            ",".join(KINDS), "--grid-advance-ratios", "0.1,0.4", "--grid-ct-sigmas", "0.09"]
    assert main(args) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 3 and lines[-1].startswith("atlas: 1 maps, 1 conditions without one")
    by = {c: ln[len(condition_label(c)):] for ln in lines[:2]
          for c in [(0.1, 0.09), (0.4, 0.09)] if ln.startswith(condition_label(c))}
    assert by[(0.1, 0.09)].strip().startswith("FAILED: baseline trim failed at mu 0.1")
    built = by[(0.4, 0.09)]
    assert "built in" in built and f"{len(map_cases(kinds=KINDS))} cases" in built
    assert "1 failed: friction_pitch_control=600 (trim did not converge)" in built
    assert main(args) == 0                                     # again: from the cache
    again = capsys.readouterr().out.splitlines()
    assert again[0].startswith(f"{condition_label((0.4, 0.09))}  cached, 1 failed")


def test_background_atlas_build_refuses_bad_input(tmp_path):
    with pytest.raises(ValueError, match="mode"):
        BackgroundAtlasBuild(0.3, 0.0726, tmp_path, mode="fork")
    with pytest.raises(ValueError, match="advance_ratio"):
        BackgroundAtlasBuild(0.7, 0.0726, tmp_path, mode="thread")
    with pytest.raises(ValueError, match="distinct"):
        load_or_build_atlas(grid=((0.2, 0.2), (0.07,)), cache_dir=tmp_path)


# ---------------------------------------------------------------- real physics
#: two neighbouring grid conditions and two kinds (a located crack, a friction kind)
REAL_GRID = ((0.2, 0.3), (DEFAULT_CT_SIGMA,))
REAL_KINDS = ("bending_crack", "friction_lag_hinge")


@pytest.fixture(scope="module")
def real_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("atlas")


@pytest.fixture(scope="module")
def real_atlas(real_cache):
    return load_or_build_atlas(REAL_GRID, workers=2, kinds=REAL_KINDS, cache_dir=real_cache)


@pytest.mark.slow
def test_real_atlas_interpolates_between_neighbours(real_atlas):
    assert len(real_atlas) == 2 and not real_atlas.missing
    a, b = real_atlas.maps
    mid = real_atlas.at(0.25, DEFAULT_CT_SIGMA)
    assert "bilinear in mu 0.2-0.3 (t 0.50)" in mid.interpolation
    for eid, e in mid.entries.items():
        sa, sb = a.entries[eid].signatures, b.entries[eid].signatures
        tol = 1e-12 * np.abs(sa).max()
        for part in (np.real, np.imag):
            assert (part(e.signatures) >= np.minimum(part(sa), part(sb)) - tol).all()
            assert (part(e.signatures) <= np.maximum(part(sa), part(sb)) + tol).all()
        assert np.abs(sa - sb).max() > 1e-3 * np.abs(sa).max()      # they do differ
    # and the interpolation is nearer the real solve at mu 0.25 than either neighbour is
    # (at 0.8 R; near the root, 0.2 R, the raw phasor change has a common-mode part, the
    # same on every blade, that is not smooth in mu: the blade-to-blade features, which
    # interpolate like the phasors, do not carry it)
    base = solve_rotor(flight=FlightCondition(0.25, DEFAULT_CT_SIGMA))
    spec = FaultSpec("bending_crack", (1,), 0.5, 0.8)
    real = solution_phasors(solve_with_faults([spec], flight=base.flight, baseline=base)) \
        - solution_phasors(base)

    def err(s):
        return np.max(np.abs(s - real) / L.scale[:, None])
    interp = err(mid.signature("bending_crack", magnitude=0.5, location=0.8))
    corners = [err(m.signature("bending_crack", magnitude=0.5, location=0.8)) for m in (a, b)]
    assert interp < min(corners), (interp, corners)      # measured: 0.42 x the nearer one


@pytest.mark.slow
def test_real_located_entries_differ_by_location(real_atlas):
    fm = real_atlas.maps[1]
    assert fm.locations("bending_crack") == MAP_LOCATIONS
    s5 = fm.signature("bending_crack", location=0.5)
    s8 = fm.signature("bending_crack", location=0.8)
    size = np.max(np.abs(s5) / L.scale[:, None])
    assert np.max(np.abs(s8 - s5) / L.scale[:, None]) > 0.1 * size
    np.testing.assert_array_equal(s5, fm.signature("bending_crack"))      # default 0.5


@pytest.mark.slow
def test_command_line_atlas_reports_every_condition(real_atlas, real_cache):
    out = subprocess.run([sys.executable, "-m", "rotor_hums.cli.feature_map", "--atlas",
                          "--cache-dir", str(real_cache), "--grid-advance-ratios", "0.2,0.3",
                          "--grid-ct-sigmas", str(DEFAULT_CT_SIGMA),
                          "--kinds", ",".join(REAL_KINDS)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("mu 0.2000 C_T/sigma 0.07260  cached")     # the grid's order
    assert lines[1].startswith("mu 0.3000 C_T/sigma 0.07260  cached")
    assert lines[-1].startswith("atlas: 2 maps, 0 conditions without one")
    assert real_atlas.maps[0].key == cache_key(0.2, DEFAULT_CT_SIGMA, kinds=REAL_KINDS)


@pytest.mark.slow
def test_process_atlas_build_picks_up_the_child_maps(tmp_path):
    """The child (``hums_feature_map --atlas``) writes one file per condition; the
    snapshot loads each as it appears, the configured off-grid condition first."""
    b = BackgroundAtlasBuild(0.25, DEFAULT_CT_SIGMA, tmp_path, workers=2,
                             grid=((0.2, 0.3), (DEFAULT_CT_SIGMA,)),
                             kinds=("chordwise_imbalance",))
    assert b._proc is not None
    assert b.wait(timeout=300), "atlas build did not end"
    assert b.error == "" and b.missing == {}
    atlas = b.result()
    assert atlas.conditions == [(0.25, DEFAULT_CT_SIGMA), (0.3, DEFAULT_CT_SIGMA),
                                (0.2, DEFAULT_CT_SIGMA)] or atlas.conditions == [
        (0.25, DEFAULT_CT_SIGMA), (0.2, DEFAULT_CT_SIGMA), (0.3, DEFAULT_CT_SIGMA)]
    assert "solved at mu 0.25" in atlas.at(0.25, DEFAULT_CT_SIGMA).interpolation
    assert atlas.envelope == ((0.2, 0.3), (DEFAULT_CT_SIGMA, DEFAULT_CT_SIGMA))


def test_an_atlas_pickles_for_the_workers_of_a_study(atlas):
    """A study scatters the atlas to its Dask workers: it must pickle (without its lock)
    and interpolate the same afterwards, with a working lock."""
    import pickle
    a = atlas.at(0.25, 0.08)
    b = pickle.loads(pickle.dumps(atlas))
    for _ in range(2):                                 # the second call: from its cache
        c = b.at(0.25, 0.08)
        np.testing.assert_array_equal(c.baseline, a.baseline)
        for eid, e in a.entries.items():
            np.testing.assert_array_equal(c.entries[eid].signatures, e.signatures)
    assert b.cell_key(0.25, 0.08) == atlas.cell_key(0.25, 0.08)
