"""ROS-free checks of the node's parameter schema and validation (fault and sim parameters)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from rotor_sim import api
from rotor_sim.fault_params import (
    describe_faults,
    fault_kinds,
    fault_parameter_defaults,
    fault_parameter_specs,
    validate_fault_parameters,
)
from rotor_sim.faults import FAULT_KINDS, LOCATION_RANGE, FaultSpec
from rotor_sim.sim_params import (
    PARAMS_FILE_KEY,
    all_parameter_specs,
    coerce_parameter,
    markdown_parameter_table,
    params_file_parameters,
    unknown_parameter_reason,
    validate_parameters,
)
from rotor_sim.trim import FlightCondition

CONFIG = Path(__file__).resolve().parents[1] / "config"
KINDS = list(FAULT_KINDS)


def test_schema_covers_every_kind():
    specs = {s.name: s for s in fault_parameter_specs()}
    assert specs["faults"].default == [] and specs["faults"].type == "string_array"
    for name, k in FAULT_KINDS.items():
        mag = specs[f"{name}.magnitude"]
        assert mag.type == "double" and mag.default == k.default_magnitude
        assert mag.range == k.magnitude_range and k.unit in mag.description and mag.unit == k.unit
        if name == "track_split":
            assert specs["track_split.blades"].default == [1, 3]
            assert "track_split.blade" not in specs
        else:
            b = specs[f"{name}.blade"]
            assert (b.type, b.default, b.range) == ("integer", 1, (1, 4))
        assert (f"{name}.location" in specs) == (k.default_location is not None)
        if k.default_location is not None:
            assert specs[f"{name}.location"].default == k.default_location
    names = [s.name for s in all_parameter_specs()]
    assert len(names) == len(set(names))


def test_defaults_are_healthy_and_valid():
    assert validate_fault_parameters({}) == []
    assert validate_fault_parameters(fault_parameter_defaults()) == []


def test_active_fault_with_settings():
    specs = validate_fault_parameters({"faults": ["torsion_crack"], "torsion_crack.blade": 2})
    assert specs == [FaultSpec("torsion_crack", (2,), 0.25, 0.5)]
    specs = validate_fault_parameters({
        "faults": ["track_split", "friction_lag_hinge"], "track_split.blades": [3, 1],
        "track_split.magnitude": -0.5, "friction_lag_hinge.blade": 4,
        "friction_lag_hinge.magnitude": 120})
    assert specs == [FaultSpec("track_split", (1, 3), -0.5, None),
                     FaultSpec("friction_lag_hinge", (4,), 120.0, None)]
    rec = describe_faults(specs)
    assert rec[1] == {"kind": "friction_lag_hinge", "blades": [4], "magnitude": 120.0,
                      "unit": "N m", "location_x_over_r": None}


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_at_default(kind):
    (s,) = validate_fault_parameters({"faults": [kind]})
    k = FAULT_KINDS[kind]
    assert s.magnitude == k.default_magnitude and s.blades == k.default_blades
    assert s.location == k.default_location


def test_unknown_kind_lists_valid_kinds():
    with pytest.raises(ValueError) as e:
        validate_fault_parameters({"faults": ["torsion_crak"]})
    msg = str(e.value)
    assert "torsion_crak" in msg and all(k in msg for k in KINDS)
    with pytest.raises(ValueError, match="more than once"):
        validate_fault_parameters({"faults": ["torsion_crack", "torsion_crack"]})
    with pytest.raises(ValueError, match="valid kinds"):
        validate_fault_parameters({"faults": 3})
    with pytest.raises(ValueError, match="valid kinds"):
        validate_fault_parameters({"faults": "torsion_crak"})     # a string is one list


@pytest.mark.parametrize("blade", [0, 5, -1, 2.0, True, "2"])
def test_blade_outside_1_to_4(blade):
    with pytest.raises(ValueError, match=r"1\.\.4"):
        validate_fault_parameters({"faults": ["bending_crack"], "bending_crack.blade": blade})


def test_bad_value_of_inactive_kind_is_refused_too():
    with pytest.raises(ValueError, match="torsion_crack.blade"):
        validate_fault_parameters({"faults": [], "torsion_crack.blade": 5})


@pytest.mark.parametrize("value", [1.5, -0.1, math.nan, math.inf, "0.3"])
def test_magnitude_out_of_range_or_nan(value):
    with pytest.raises(ValueError) as e:
        validate_fault_parameters({"faults": ["torsion_crack"], "torsion_crack.magnitude": value})
    assert "[0, 0.99]" in str(e.value) and "fraction of GJ lost" in str(e.value)


def test_magnitude_edges_accepted():
    for kind, k in FAULT_KINDS.items():
        for v in k.magnitude_range:
            (s,) = validate_fault_parameters({"faults": [kind], f"{kind}.magnitude": v})
            assert s.magnitude == v


@pytest.mark.parametrize("value", [0.05, 0.99, math.nan])
def test_location_range(value):
    with pytest.raises(ValueError, match=r"\[0.1, 0.95\]"):
        validate_fault_parameters({"faults": ["bending_crack"], "bending_crack.location": value})


@pytest.mark.parametrize("blades", [[1, 2], [1], [1, 3, 4], [1, 1], [2, 5], [0, 2]])
def test_track_split_needs_two_opposite_blades(blades):
    with pytest.raises(ValueError) as e:
        validate_fault_parameters({"faults": ["track_split"], "track_split.blades": blades})
    assert "track_split.blades" in str(e.value)
    assert ("[1, 3] or [2, 4]" in str(e.value)) or ("1..4" in str(e.value))


def test_sim_parameters_validation():
    cfg = validate_parameters({})
    assert cfg.flight.advance_ratio == 0.3 and cfg.samples_per_rev == 64
    assert not cfg.publish_clock and cfg.real_time_factor == 1.0 and cfg.faults == []
    assert validate_parameters({"real_time_factor": 0.0}).publish_clock   # sim time implied
    with pytest.raises(ValueError, match="unknown parameter"):
        validate_parameters({"advance_ration": 0.3})
    with pytest.raises(ValueError, match=r"\[0, 0.4\]"):
        validate_parameters({"advance_ratio": 0.5})
    with pytest.raises(ValueError, match="noise.tip_flap"):
        validate_parameters({"noise.tip_flap": -0.001})
    with pytest.raises(ValueError, match="noise.hub_force"):
        validate_parameters({"noise.hub_force": math.nan})
    with pytest.raises(ValueError, match="samples_per_rev"):
        validate_parameters({"samples_per_rev": 32})
    with pytest.raises(ValueError, match="true or false"):
        validate_parameters({"publish_clock": 1})
    cfg = validate_parameters({"noise.tip_flap": 0.001, "rotor_speed_drift": 0.002,
                               "drop_probability": 0.01, "seed": 4})
    assert cfg.realism.noise["tip_flap"] == 0.001 and cfg.realism.seed == 4


def _param_files():
    # the sim's parameter files: not the rotor data nor the aggregator's analyzers
    return sorted(p for p in CONFIG.glob("*.yaml")
                  if p.name not in ("sh60_rotor.yaml", "diagnostic_aggregator.yaml"))


def test_config_files_exist_for_every_kind():
    names = {p.name for p in _param_files()}
    assert {"params_healthy.yaml", "params_noisy_sensors.yaml"} <= names
    assert {f"fault_{k}.yaml" for k in KINDS} <= names


@pytest.mark.parametrize("path", _param_files(), ids=lambda p: p.name)
def test_config_files_validate(path):
    doc = yaml.safe_load(path.read_text())
    (node_key,) = doc
    assert node_key == PARAMS_FILE_KEY        # applies under any namespace
    cfg = validate_parameters(params_file_parameters(doc))
    if path.name.startswith("fault_"):
        kind = path.stem[len("fault_"):]
        assert [s.kind for s in cfg.faults] == [kind]
        assert cfg.faults[0].magnitude == FAULT_KINDS[kind].default_magnitude
    elif path.name.startswith("scenario_"):          # dataset scenarios: paper magnitudes
        assert cfg.faults and all(s.magnitude == FAULT_KINDS[s.kind].default_magnitude
                                  for s in cfg.faults)
    else:
        assert cfg.faults == []
    if path.name == "params_noisy_sensors.yaml":
        assert all(v > 0 for v in cfg.realism.noise.values())


def test_markdown_table_lists_everything():
    table = markdown_parameter_table()
    for s in all_parameter_specs():
        assert f"`{s.name}`" in table


# ---------------------------------------------------------------------------------- clearing

@pytest.mark.parametrize("value", [[], [""], ["none"], ["", "none"], [" none "], "none", "",
                                   ()])
def test_no_fault_entries_are_the_healthy_rotor(value):
    assert validate_fault_parameters({"faults": value}) == []
    assert fault_kinds(value) == []


def test_a_string_is_split_at_commas():
    """What launch makes of ``'faults': [LaunchConfiguration('fault')]`` (a plain string)."""
    assert fault_kinds("torsion_crack") == ["torsion_crack"]
    assert [s.kind for s in validate_fault_parameters(
        {"faults": "torsion_crack, track_split"})] == ["torsion_crack", "track_split"]
    assert [s.kind for s in validate_fault_parameters(
        {"faults": ["none", "bending_crack"]})] == ["bending_crack"]


@pytest.mark.parametrize("value", [[True], [1, 2], 3, None, [["torsion_crack"]]])
def test_faults_of_the_wrong_type_are_refused(value):
    with pytest.raises(ValueError) as e:
        validate_fault_parameters({"faults": value})
    assert "faults" in str(e.value) and "torsion_crack" in str(e.value)


def test_faults_description_says_how_to_clear():
    d = {s.name: s for s in all_parameter_specs()}["faults"].description
    assert "['none']" in d and "['']" in d and "~/clear_faults" in d and "params file" in d


# ---------------------------------------------------------------------------------- checks

def test_long_faults_list_is_refused_with_a_short_reason():
    """Checks are linear: 20 000 entries are refused (not timed here: see the report in
    the README/benchmark), the reason stays one short line."""
    many = [KINDS[i % len(KINDS)] for i in range(20_000)]
    with pytest.raises(ValueError) as e:
        validate_fault_parameters({"faults": many})
    assert "more than once" in str(e.value) and len(str(e.value)) < 600
    with pytest.raises(ValueError) as e:
        validate_fault_parameters({"faults": ["x" * 5000] * 20_000})
    assert "unknown fault kind" in str(e.value) and len(str(e.value)) < 600
    assert validate_fault_parameters({"faults": ["none"] * 20_000}) == []
    with pytest.raises(ValueError, match="track_split.blades must be two opposite blades"):
        validate_fault_parameters({"track_split.blades": [1] * 20_000})


def test_coerce_parameter():
    specs = {s.name: s for s in all_parameter_specs()}
    assert coerce_parameter(specs["advance_ratio"], 0) == 0.0
    assert isinstance(coerce_parameter(specs["advance_ratio"], 0), float)
    assert coerce_parameter(specs["faults"], []) == []
    assert coerce_parameter(specs["faults"], ["none"]) == []
    assert coerce_parameter(specs["faults"], "torsion_crack") == ["torsion_crack"]
    assert coerce_parameter(specs["track_split.blades"], []) == []
    assert coerce_parameter(specs["track_split.blades"], (2, 4)) == [2, 4]
    for name, bad in [("torsion_crack.blade", 2.0), ("torsion_crack.blade", True),
                      ("advance_ratio", "0.3"), ("publish_clock", 1), ("faults", [True]),
                      ("track_split.blades", [1.0, 3.0])]:
        with pytest.raises(ValueError) as e:
            coerce_parameter(specs[name], bad)
        assert str(e.value).startswith(name + " must be ")
        assert specs[name].description in str(e.value)       # the valid choices


def test_undeclared_parameter_reason_names_it():
    why = unknown_parameter_reason(["foo", "advance_ration"], "/ns/sim")
    assert "'foo'" in why and "'advance_ration'" in why and "did you mean 'advance_ratio'" in why
    assert "ros2 param list /ns/sim" in why and "torsion_crack.magnitude" in why
    with pytest.raises(ValueError, match="did you mean 'advance_ratio'"):
        validate_parameters({"advance_ration": 0.3})


def test_range_notes_in_the_schema():
    specs = {s.name: s for s in all_parameter_specs()}
    for name, k in FAULT_KINDS.items():
        if k.range_note:
            assert k.range_note in specs[f"{name}.magnitude"].description


# ---------------------------------------------------------------------------------- solvable

def _finite(sol):
    L = sol.loads
    return all(np.all(np.isfinite(a)) for a in (
        L.hub_force_n, L.hub_moment_n_m, L.pitch_link_n, L.lag_damper_n, L.flap_moment_15_n_m,
        L.tip_flap_m, L.tip_lag_m, L.tip_twist_rad)) and np.all(np.isfinite(sol.trim.x))


def _range_ends():
    out = []
    for name, k in FAULT_KINDS.items():
        for m in k.magnitude_range:
            if m == 0.0:
                continue                     # a zero-size fault is the baseline itself
            if k.default_location is None:
                out.append((name, m, None))
            else:
                out += [(name, m, loc) for loc in (LOCATION_RANGE[0], k.default_location,
                                                   LOCATION_RANGE[1])]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("kind,magnitude,location", _range_ends(),
                         ids=lambda v: str(v))
def test_every_accepted_range_end_solves(baseline_solution, kind, magnitude, location):
    """Each kind's magnitude range ends (and, for located faults, at both location range
    ends) trim and give finite loads: the node never accepts what it cannot stream."""
    (spec,) = validate_fault_parameters({"faults": [kind], f"{kind}.magnitude": magnitude,
                                         **({f"{kind}.location": location} if location else {})})
    sol = api.solve_with_faults([spec], baseline=baseline_solution)
    assert sol.converged and _finite(sol), (kind, magnitude, location)


def _corners():
    specs = {s.name: s for s in all_parameter_specs()}
    mu, ct = specs["advance_ratio"].range, specs["thrust_coefficient_over_solidity"].range
    return [(m, c) for m in mu for c in ct]


#: the kinds whose magnitude range ends where the solver stops converging (and the other
#: friction kind): checked at the corners of the node's flight-condition ranges too
TIGHT_KINDS = [n for n, k in FAULT_KINDS.items() if k.range_note] + ["friction_lag_hinge"]


@pytest.mark.slow
@pytest.mark.parametrize("mu,ct", _corners(), ids=lambda v: str(v))
def test_flight_condition_corners_solve(mu, ct):
    """At each corner of the accepted (advance ratio, C_T/sigma) box the healthy rotor and
    the tight kinds at their magnitude range end (located ones at 0.95 R) solve."""
    flight = validate_parameters({"advance_ratio": mu,
                                  "thrust_coefficient_over_solidity": ct}).flight
    assert flight == FlightCondition(mu, ct)
    base = api.solve_rotor(flight=flight)
    assert base.converged and _finite(base), (mu, ct)
    for kind in TIGHT_KINDS:
        k = FAULT_KINDS[kind]
        loc = {f"{kind}.location": LOCATION_RANGE[1]} if k.default_location else {}
        (spec,) = validate_fault_parameters({"faults": [kind],
                                             f"{kind}.magnitude": k.magnitude_range[1], **loc})
        sol = api.solve_with_faults([spec], flight=flight, baseline=base)
        assert sol.converged and _finite(sol), (mu, ct, spec)
