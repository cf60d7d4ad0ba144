"""All parameters of ``rotor_sim_node``: schema, validation, docs table (no ROS imports).

The node declares exactly :func:`all_parameter_specs` (with ROS ParameterDescriptors built
from them by :func:`rotor_sim.ros.params.descriptor_for`) and validates every candidate
parameter set with :func:`validate_parameters`, so a parameter file can be checked without
a ROS graph as well. The flight-condition defaults and ranges are
:class:`~rotor_sim.trim.FlightCondition`'s; the fault bands are
:data:`rotor_sim.faults.FAULT_KINDS`'. ``docs/parameters.md`` is generated from this
schema (:mod:`rotor_hums.param_docs`).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .adjustment_params import (
    adjustment_parameter_specs,
    validate_adjustment_parameters,
)
from .fault_params import (
    N_BLADES,
    fault_kinds,
    fault_parameter_specs,
    validate_fault_parameters,
)
from .flight import (
    ADVANCE_RATIO_RANGE,
    CT_SIGMA_RANGE,
    DEFAULT_ADVANCE_RATIO,
    DEFAULT_CT_SIGMA,
    FlightCondition,
)
from .param_schema import (
    RCLPY_BUILTIN_PARAMETERS,
    ParamSpec,
    coerce_value,
    markdown_table,
    schema_values,
)
from .param_schema import unknown_parameter_reason as schema_unknown_reason
from .stream import MIN_SAMPLES_PER_REV, NOISE_CHANNELS, Realism
from .wire import SIM_NODE

__all__ = ["CT_SIGMA_RANGE", "RCLPY_BUILTIN_PARAMETERS", "SIM_PARAMETERS", "ParamSpec",
           "SimConfig", "all_parameter_specs", "coerce_parameter", "markdown_parameter_table",
           "parameter_defaults", "unknown_parameter_reason", "validate_parameters"]

_NOISE_MAX = {"m": 0.5, "rad": 0.1, "N": 1.0e5, "N m": 1.0e6}
_NOISE_WHAT = {
    "tip_flap": "blade tip flap displacement", "tip_lag": "blade tip lag displacement",
    "tip_twist": "blade tip elastic twist", "hub_force": "hub force (each component)",
    "hub_moment": "hub moment (each component)", "pitch_link": "pitch-link force",
    "lag_damper": "lag-damper force", "flap_moment_15": "flap bending moment at 15 % span",
}

SIM_PARAMETERS = [
    ParamSpec("advance_ratio", "double", DEFAULT_ADVANCE_RATIO,
              "advance ratio mu = flight speed / tip speed (725 ft/s), within "
              f"[{ADVANCE_RATIO_RANGE[0]:g}, {ADVANCE_RATIO_RANGE[1]:g}]",
              range=ADVANCE_RATIO_RANGE, runtime="re-trimmed in the background, switched in "
              "at a revolution boundary"),
    ParamSpec("thrust_coefficient_over_solidity", "double", DEFAULT_CT_SIGMA,
              "weight coefficient C_T/sigma (sets the air density), within "
              f"[{CT_SIGMA_RANGE[0]:g}, {CT_SIGMA_RANGE[1]:g}] (where the healthy rotor and "
              "every fault kind trim over the whole mu range: the trim fails below ~0.02 at "
              "mu 0.3-0.4, and faulted rotors near 0.02)",
              range=CT_SIGMA_RANGE, runtime="re-trimmed in the background"),
    ParamSpec("samples_per_rev", "integer", 64,
              f"samples per revolution of every topic (>= {MIN_SAMPLES_PER_REV}, the "
              "solution's azimuth grid, so the published harmonics are exact)",
              unit="1/rev", range=(MIN_SAMPLES_PER_REV, 1024), read_only=True),
    ParamSpec("publish_clock", "bool", False,
              "run in simulated time and publish /clock (others use use_sim_time:=true); "
              "false = wall-clock time. Switched on automatically when real_time_factor != 1",
              read_only=True),
    ParamSpec("real_time_factor", "double", 1.0,
              "simulated seconds per wall second in simulated time; 0 = as fast as possible. "
              "Must be 1 in wall-clock time", range=(0.0, 10000.0),
              runtime="immediate (simulated time only)"),
    *[ParamSpec(f"noise.{c}", "double", 0.0,
                f"Gaussian sensor noise std of the {_NOISE_WHAT[c]} ({u}); 0 = clean",
                unit=u, range=(0.0, _NOISE_MAX[u]), runtime="immediate")
      for c, u in NOISE_CHANNELS.items()],
    ParamSpec("rotor_speed_drift", "double", 0.0,
              "amplitude of a slow sinusoidal rotor-speed drift as a fraction of Omega "
              "(speed stays within Omega (1 +- drift)); 0 = constant speed",
              unit="fraction of Omega", range=(0.0, 0.05), read_only=True),
    ParamSpec("rotor_speed_drift_period", "double", 60.0,
              "period of the rotor-speed drift sinusoid", unit="s", range=(1.0, 3600.0),
              read_only=True),
    ParamSpec("drop_probability", "double", 0.0,
              "probability that a sample instant (all three topics) is not published",
              range=(0.0, 0.5), runtime="immediate"),
    ParamSpec("seed", "integer", 0,
              "seed of the noise, drop and drift-phase random generators",
              range=(0, 2 ** 31 - 1), read_only=True),
    ParamSpec("mission", "string", "",
              "mission to fly from start-up: the name of an installed mission "
              "(config/missions/, docs/usage.md) or the path of a mission file; '' = none. "
              "While it flies it sets the flight condition (advance_ratio and "
              "thrust_coefficient_over_solidity are refused) and adds its faults at their "
              "times; at its end the last condition is held", read_only=True),
]


def all_parameter_specs(n_blades: int = N_BLADES) -> list[ParamSpec]:
    """Every parameter the node declares: the sim's own, the fault parameters, then the
    track-and-balance adjustments (:mod:`rotor_sim.adjustment_params`).

    Parameters
    ----------
    n_blades : int
        Blades of the rotor.

    Returns
    -------
    list of ParamSpec
    """
    return (SIM_PARAMETERS + fault_parameter_specs(n_blades)
            + adjustment_parameter_specs(n_blades))


def parameter_defaults(n_blades: int = N_BLADES) -> dict:
    """``{name: default}`` of every declared parameter."""
    return {p.name: p.default for p in all_parameter_specs(n_blades)}


def coerce_parameter(spec: ParamSpec, value):
    """``value`` as the Python type of ``spec``: :func:`rotor_sim.param_schema.coerce_value`
    (an integer for a double, integers in a double array, an empty list of any element
    type), and for ``faults`` also a plain string (split at commas) and the no-fault entries
    ``''``/``'none'`` dropped (:func:`rotor_sim.fault_params.fault_kinds`). Ranges are not
    checked here (:func:`validate_parameters` does).

    Parameters
    ----------
    spec : ParamSpec
        The declared parameter.
    value
        The value received (Python objects: bool, int, float, str or a list of them).

    Returns
    -------
    object
        The converted value.

    Raises
    ------
    ValueError
        Naming the parameter, the expected type and its description (the valid choices).
    """
    if spec.name == "faults" and spec.type.endswith("_array"):
        try:
            return fault_kinds(value)
        except ValueError:
            pass
    return coerce_value(spec, value)


def unknown_parameter_reason(names, node_name: str = "/" + SIM_NODE,
                             n_blades: int = N_BLADES) -> str:
    """Refusal reason for parameters ``rotor_sim_node`` does not declare
    (:func:`rotor_sim.param_schema.unknown_parameter_reason` over its schema).

    Parameters
    ----------
    names : iterable of str
        The undeclared names.
    node_name : str
        The node's (fully qualified) name, for the ``ros2 param list`` hint.
    n_blades : int
        Blades of the rotor.

    Returns
    -------
    str
        One line.
    """
    return schema_unknown_reason(names, [s.name for s in all_parameter_specs(n_blades)],
                                 node_name)


@dataclass(frozen=True)
class SimConfig:
    flight: FlightCondition
    samples_per_rev: int
    publish_clock: bool
    real_time_factor: float
    realism: Realism
    faults: list = field(default_factory=list)     # resolved FaultSpec list
    #: the non-zero track-and-balance adjustments (rotor_sim.adjustments.Adjustment)
    adjustments: tuple = ()
    #: the mission flown (rotor_sim.mission.Mission), None = none
    mission: Any = None


def resolve_mission(value: str):
    """The :class:`~rotor_sim.mission.Mission` the ``mission`` parameter names, or None
    for ``''``.

    Raises
    ------
    ValueError
        For a name that is neither an installed mission nor a file (naming the installed
        ones), or a file that is not a valid mission (naming the field).
    """
    from .mission import installed_missions, load_mission  # yaml only when a mission flies
    if not value:
        return None
    installed = installed_missions()
    if value not in installed and not Path(value).is_file():
        raise ValueError(f"mission {value!r} is neither an installed mission nor a file; "
                         "installed missions: " + ", ".join(installed)
                         + " (or the path of a mission file, or '' for none)")
    try:
        return load_mission(value)
    except OSError as e:
        raise ValueError(f"mission {value!r}: cannot be read: {e}") from None


def validate_parameters(params: Mapping[str, Any], n_blades: int = N_BLADES,
                        strict: bool = True) -> SimConfig:
    """A full, checked configuration from a (partial) parameter dict.

    Parameters
    ----------
    params : mapping
        Parameter name -> value (missing names take their defaults).
    n_blades : int
        Blades of the rotor.
    strict : bool
        Names outside the schema are an error (rclpy's own ``use_sim_time`` and
        ``start_type_description_service`` are accepted).

    Returns
    -------
    SimConfig

    Raises
    ------
    ValueError
        With a reason naming the offending parameter and its valid values.
    """
    specs = {s.name: s for s in all_parameter_specs(n_blades)}
    if strict:
        unknown = sorted(set(params) - set(specs) - RCLPY_BUILTIN_PARAMETERS)
        if unknown:
            raise ValueError("unknown parameter(s) " + ", ".join(unknown) + "; "
                             + unknown_parameter_reason(unknown, n_blades=n_blades))
    p = schema_values(specs.values(), params, checked=SIM_PARAMETERS)
    flight = FlightCondition(p["advance_ratio"], p["thrust_coefficient_over_solidity"])
    flight.validate()
    rtf = p["real_time_factor"]
    publish_clock = bool(p["publish_clock"]) or rtf != 1.0
    realism = Realism(noise={c: p[f"noise.{c}"] for c in NOISE_CHANNELS},
                      rotor_speed_drift=p["rotor_speed_drift"],
                      drift_period_s=p["rotor_speed_drift_period"],
                      drop_probability=p["drop_probability"], seed=p["seed"])
    faults = validate_fault_parameters(p, n_blades)
    adjustments = validate_adjustment_parameters(p, n_blades)
    return SimConfig(flight, p["samples_per_rev"], publish_clock, rtf, realism, faults,
                     adjustments, resolve_mission(p["mission"]))


def markdown_parameter_table(n_blades: int = N_BLADES) -> str:
    """The node's parameter table (Markdown), every fault kind spelled out."""
    return markdown_table(all_parameter_specs(n_blades),
                          choices_note="fault kinds, each at most once")


#: top-level key of the package's params files: the node under any namespace (rcl's ``/**``
#: wildcard), so ``--params-file`` applies under ``namespace:=...`` too
PARAMS_FILE_KEY = f"/**/{SIM_NODE}"


def params_file_parameters(doc: Mapping, node_name: str = SIM_NODE) -> dict:
    """The ``ros__parameters`` of ``node_name`` in a loaded params file, under whichever key
    rcl would apply to it without a namespace: ``/**/<name>``, ``/<name>``, ``<name>``,
    ``/**`` (later keys override earlier ones, as rcl merges them)."""
    out: dict = {}
    for key in ("/**", node_name, f"/{node_name}", f"/**/{node_name}"):
        section = (doc or {}).get(key)
        if isinstance(section, Mapping):
            out.update(section.get("ros__parameters") or {})
    return out
