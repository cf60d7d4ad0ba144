"""ROS-free checks of the node's parameter schema and validation (fault and sim parameters)."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from rotor_sim.fault_params import (describe_faults, fault_parameter_defaults,
                                    fault_parameter_specs, validate_fault_parameters)
from rotor_sim.faults import FAULT_KINDS, FaultSpec
from rotor_sim.sim_params import (all_parameter_specs, markdown_parameter_table,
                                  validate_parameters)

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
        validate_fault_parameters({"faults": "torsion_crack"})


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
    return sorted(p for p in CONFIG.glob("*.yaml") if p.name != "sh60_rotor.yaml")


def test_config_files_exist_for_every_kind():
    names = {p.name for p in _param_files()}
    assert {"params_healthy.yaml", "params_noisy_sensors.yaml"} <= names
    assert {f"fault_{k}.yaml" for k in KINDS} <= names


@pytest.mark.parametrize("path", _param_files(), ids=lambda p: p.name)
def test_config_files_validate(path):
    doc = yaml.safe_load(path.read_text())
    (node_key,) = doc
    assert node_key in ("rotor_sim_node", "/**")
    cfg = validate_parameters(doc[node_key]["ros__parameters"])
    if path.name.startswith("fault_"):
        kind = path.stem[len("fault_"):]
        assert [s.kind for s in cfg.faults] == [kind]
        assert cfg.faults[0].magnitude == FAULT_KINDS[kind].default_magnitude
    else:
        assert cfg.faults == []
    if path.name == "params_noisy_sensors.yaml":
        assert all(v > 0 for v in cfg.realism.noise.values())


def test_markdown_table_lists_everything():
    table = markdown_parameter_table()
    for s in all_parameter_specs():
        assert f"`{s.name}`" in table
