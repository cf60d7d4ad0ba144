"""All parameters of ``rotor_sim_node``: schema, validation, README table (no ROS imports).

The node declares exactly :func:`all_parameter_specs` (with ROS ParameterDescriptors built
from them) and validates every candidate parameter set with :func:`validate_parameters`,
so a parameter file can be checked without a ROS graph as well.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .fault_params import (
    N_BLADES,
    ParamSpec,
    fault_kinds,
    fault_parameter_specs,
    short_repr,
    validate_fault_parameters,
)
from .stream import MIN_SAMPLES_PER_REV, NOISE_CHANNELS, Realism
from .trim import FlightCondition

_NOISE_MAX = {"m": 0.5, "rad": 0.1, "N": 1.0e5, "N m": 1.0e6}
_NOISE_WHAT = {
    "tip_flap": "blade tip flap displacement", "tip_lag": "blade tip lag displacement",
    "tip_twist": "blade tip elastic twist", "hub_force": "hub force (each component)",
    "hub_moment": "hub moment (each component)", "pitch_link": "pitch-link force",
    "lag_damper": "lag-damper force", "flap_moment_15": "flap bending moment at 15 % span",
}

#: C_T/sigma the node accepts: what trims, healthy and with every fault kind at its range
#: ends, over mu 0..0.4 (measured with rotor_sim.api.solve_with_faults; 0.05 = air 1.45x
#: denser than the paper's 0.0726, already beyond a cold sea-level day)
CT_SIGMA_RANGE = (0.05, 0.15)

RCLPY_BUILTIN_PARAMETERS = {"use_sim_time", "start_type_description_service"}

SIM_PARAMETERS = [
    ParamSpec("advance_ratio", "double", 0.3,
              "advance ratio mu = flight speed / tip speed (725 ft/s), within [0, 0.4]",
              range=(0.0, 0.4), runtime="re-trimmed in the background, switched in at a "
              "revolution boundary"),
    ParamSpec("thrust_coefficient_over_solidity", "double", 0.0726,
              "weight coefficient C_T/sigma (sets the air density), within "
              f"[{CT_SIGMA_RANGE[0]:g}, {CT_SIGMA_RANGE[1]:g}] (the node's range: the trim "
              "fails below ~0.02 at mu 0.3-0.4, and faulted rotors near 0.02; the library's "
              "FlightCondition takes 0.01)",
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
]


def all_parameter_specs(n_blades: int = N_BLADES) -> list[ParamSpec]:
    """Every parameter the node declares: the sim's own, then the fault parameters.

    Parameters
    ----------
    n_blades : int
        Blades of the rotor.

    Returns
    -------
    list of ParamSpec
    """
    return SIM_PARAMETERS + fault_parameter_specs(n_blades)


def parameter_defaults(n_blades: int = N_BLADES) -> dict:
    """``{name: default}`` of every declared parameter."""
    return {p.name: p.default for p in all_parameter_specs(n_blades)}


_TYPE_WORDS = {"bool": "true or false", "integer": "an integer", "double": "a number",
               "string": "a string", "integer_array": "a list of integers",
               "string_array": "a list of strings"}


def coerce_parameter(spec: ParamSpec, value):
    """``value`` as the Python type of ``spec``, converting what the ROS tools send.

    Conversions: an integer for a double (``ros2 param set ... advance_ratio 0`` sends an
    integer); an empty list of any element type for an array (the CLI types ``[]`` as an
    empty bool array); for ``faults`` also a plain string (split at commas) and the
    no-fault entries ``''``/``'none'`` dropped (:func:`rotor_sim.fault_params.fault_kinds`).
    Ranges are not checked here (:func:`validate_parameters` does). Linear in the size of
    ``value``.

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
    t = spec.type
    ok: Any = None
    if t == "bool":
        ok = value if isinstance(value, bool) else None
    elif t == "integer":
        ok = value if isinstance(value, int) and not isinstance(value, bool) else None
    elif t == "double":
        ok = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) \
            else None
    elif t == "string":
        ok = value if isinstance(value, str) else None
    elif spec.name == "faults":
        try:
            return fault_kinds(value)
        except ValueError:
            ok = None
    elif t.endswith("_array") and isinstance(value, (list, tuple)):
        elem = int if t == "integer_array" else str
        if all(isinstance(v, elem) and not isinstance(v, bool) for v in value):
            ok = list(value)
    if ok is None:
        raise ValueError(f"{spec.name} must be {_TYPE_WORDS.get(t, t)}, got {short_repr(value)} "
                         f"({type(value).__name__}); {spec.name}: {spec.description}")
    return ok


def unknown_parameter_reason(names, node_name: str = "/rotor_sim_node",
                             n_blades: int = N_BLADES) -> str:
    """Refusal reason for parameters the node does not declare: names them, suggests the
    nearest declared names and points at the list (``ros2 param list``).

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
    import difflib
    valid = [s.name for s in all_parameter_specs(n_blades)]
    fqn = node_name if node_name.startswith("/") else "/" + node_name
    names = sorted(set(names))
    hints = []
    for n in names:
        close = difflib.get_close_matches(n, valid, n=2)
        if close:
            hints.append(f"{n!r}: did you mean {' or '.join(repr(c) for c in close)}?")
    return (f"undeclared parameter(s) {', '.join(repr(n) for n in names)}: {fqn} has "
            f"no such parameter and does not accept new ones. "
            + (" ".join(hints) + " " if hints else "")
            + f"Its {len(valid)} parameters: `ros2 param list {fqn}` (README "
            "parameter table); valid: " + ", ".join(valid))


@dataclass(frozen=True)
class SimConfig:
    flight: FlightCondition
    samples_per_rev: int
    publish_clock: bool
    real_time_factor: float
    realism: Realism
    faults: list = field(default_factory=list)     # resolved FaultSpec list


def _number(name, v, spec: ParamSpec):
    assert spec.range is not None, spec.name
    lo, hi = spec.range
    if spec.type == "integer":
        if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
            raise ValueError(f"{name} must be an integer within [{lo}, {hi}], got {v!r}")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or not lo <= v <= hi:
        unit = f" ({spec.unit})" if spec.unit else ""
        raise ValueError(f"{name} must be a finite number within [{lo:g}, {hi:g}]{unit}, got {v!r}")
    return float(v)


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
    p = {n: s.default for n, s in specs.items()}
    p.update({k: v for k, v in params.items() if k in specs})
    for s in SIM_PARAMETERS:
        if s.type in ("double", "integer"):
            p[s.name] = _number(s.name, p[s.name], s)
        elif s.type == "bool" and not isinstance(p[s.name], bool):
            raise ValueError(f"{s.name} must be true or false, got {p[s.name]!r}")
    flight = FlightCondition(p["advance_ratio"], p["thrust_coefficient_over_solidity"])
    flight.validate()
    rtf = p["real_time_factor"]
    publish_clock = bool(p["publish_clock"]) or rtf != 1.0
    realism = Realism(noise={c: p[f"noise.{c}"] for c in NOISE_CHANNELS},
                      rotor_speed_drift=p["rotor_speed_drift"],
                      drift_period_s=p["rotor_speed_drift_period"],
                      drop_probability=p["drop_probability"], seed=p["seed"])
    faults = validate_fault_parameters(p, n_blades)
    return SimConfig(flight, p["samples_per_rev"], publish_clock, rtf, realism, faults)


def markdown_parameter_table(n_blades: int = N_BLADES) -> str:
    """The README's parameter table."""
    lines = ["| name | type | default | range | unit | changes while running | description |",
             "|---|---|---|---|---|---|---|"]
    for s in all_parameter_specs(n_blades):
        rng = "" if s.range is None else (f"{s.range[0]} … {s.range[1]}" if "integer" in s.type
                                          else f"{s.range[0]:g} … {s.range[1]:g}")
        if s.choices:
            rng = "kinds above"
        dflt = str(s.default).lower() if isinstance(s.default, bool) else str(s.default)
        run = "no (read-only)" if s.read_only else (s.runtime or "yes")
        lines.append(f"| `{s.name}` | {s.type} | `{dflt}` | {rng} | {s.unit} | {run} | "
                     f"{s.description} |")
    return "\n".join(lines)
