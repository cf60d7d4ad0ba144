"""Node parameter schemas, ROS-free: one :class:`ParamSpec` per parameter.

A node's schema is a list of :class:`ParamSpec`; from it come

* the rclpy ``ParameterDescriptor`` of each parameter
  (:func:`rotor_sim.ros.params.descriptor_for`, the only ROS-bound part);
* the offline validation (:func:`check_value` of one value and :func:`schema_values` of a
  whole schema here, called by each node's own validation function:
  :func:`rotor_sim.sim_params.validate_parameters`,
  :func:`rotor_hums.params.validate_hums_parameters`,
  :func:`rotor_hums.rtb.acquisition.rtb_settings`);
* the documentation tables (:func:`markdown_table`; ``docs/parameters.md`` is rendered by
  :mod:`rotor_hums.param_docs`).

Used by ``rotor_sim_node`` (:mod:`rotor_sim.sim_params`, :mod:`rotor_sim.fault_params`)
and ``hums_node`` (:mod:`rotor_hums.params`).
"""
from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

#: the value types a :class:`ParamSpec` may have (the ROS parameter types of the same names)
TYPES = ("bool", "integer", "double", "string", "integer_array", "double_array",
         "string_array")

#: blades of the SH-60 main rotor: the length of per-blade parameters, the range of blade
#: numbers (config/sh60_rotor.yaml has four; the schemas are built before any config is read)
N_BLADES = 4

#: parameters rclpy declares on every node (accepted by the offline validations)
RCLPY_BUILTIN_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})

#: how a refusal reason spells each type
TYPE_WORDS = {"bool": "true or false", "integer": "an integer", "double": "a number",
              "string": "a string", "integer_array": "a list of integers",
              "double_array": "a list of numbers", "string_array": "a list of strings"}


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: what its ROS ParameterDescriptor, its check and its row of the
    parameter table need.

    ``type``: one of :data:`TYPES`. ``range``: inclusive ``(lo, hi)`` of a number (of each
    element for integer arrays). ``read_only``: fixed at start-up. ``runtime``: how a
    change while running takes effect. ``choices``: the valid values of a string (array).
    """

    name: str
    type: str
    default: Any
    description: str
    unit: str = ""
    range: tuple | None = None
    read_only: bool = False
    runtime: str = ""
    choices: tuple = ()

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"{self.name}: type {self.type!r} is not one of {TYPES}")


def short_repr(v, limit: int = 80) -> str:
    """``repr(v)`` cut to ``limit`` characters (a refusal reason stays one short line)."""
    r = repr(v)
    return r if len(r) <= limit else r[:limit - 5] + " ...]"


def defaults(specs: Iterable[ParamSpec]) -> dict:
    """``{name: default}`` of a schema."""
    return {s.name: s.default for s in specs}


def check_value(spec: ParamSpec, v):
    """``v`` checked against ``spec`` (type, finiteness, range); ``ValueError`` naming the
    parameter and its valid values otherwise. An integer is accepted for a double (and
    returned as a float). Linear in the size of ``v``.

    Parameters
    ----------
    spec : ParamSpec
        The declared parameter.
    v
        The value (Python objects: bool, int, float, str or a list of them).

    Returns
    -------
    object
        The checked value (a float for a double, a list for an array).
    """
    t, name = spec.type, spec.name
    lo, hi = spec.range if spec.range is not None else (None, None)
    if t == "bool":
        if not isinstance(v, bool):
            raise ValueError(f"{name} must be true or false, got {short_repr(v)}")
        return v
    if t == "integer":
        if not isinstance(v, int) or isinstance(v, bool) or \
                (lo is not None and not lo <= v <= hi):
            within = f" within [{lo}, {hi}]" if lo is not None else ""
            raise ValueError(f"{name} must be an integer{within}, got {short_repr(v)}")
        return v
    if t == "double":
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or (lo is not None and not lo <= v <= hi):
            within = f" within [{lo:g}, {hi:g}]" if lo is not None else ""
            unit = f" ({spec.unit})" if spec.unit else ""
            raise ValueError(f"{name} must be a finite number{within}{unit}, got {short_repr(v)}")
        return float(v)
    if t == "string":
        if not isinstance(v, str) or (spec.choices and v not in spec.choices):
            one_of = (" (one of " + ", ".join(spec.choices) + ")") if spec.choices else ""
            raise ValueError(f"{name} must be a string{one_of}, got {short_repr(v)}")
        return v
    if t == "double_array":
        if not isinstance(v, (list, tuple)) or not all(
                isinstance(e, (int, float)) and not isinstance(e, bool) and math.isfinite(e)
                for e in v):
            raise ValueError(f"{name} must be a list of finite numbers, got {short_repr(v)}")
        if lo is not None and not all(lo <= e <= hi for e in v):
            unit = f" ({spec.unit})" if spec.unit else ""
            raise ValueError(f"{name}: each element must be within [{lo:g}, {hi:g}]{unit}, "
                             f"got {short_repr(v)}")
        return [float(e) for e in v]
    elem = int if t == "integer_array" else str
    if not isinstance(v, (list, tuple)) or \
            not all(isinstance(e, elem) and not isinstance(e, bool) for e in v):
        raise ValueError(f"{name} must be {TYPE_WORDS[t]}, got {short_repr(v)}")
    if elem is int and lo is not None and not all(lo <= e <= hi for e in v):
        raise ValueError(f"{name}: each element must be within [{lo}, {hi}], got {short_repr(v)}")
    return list(v)


def coerce_value(spec: ParamSpec, value):
    """``value`` as the Python type of ``spec``, converting what the ROS tools send: an
    integer for a double (``ros2 param set ... advance_ratio 0`` sends an integer),
    integers in a double array (``[0, 2, 0, 0]``), an empty list of any element type for
    an array (the CLI types ``[]`` as an empty bool array). Ranges are not checked here.
    Linear in the size of ``value``.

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
    elif t == "double_array" and isinstance(value, (list, tuple)):
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            ok = [float(v) for v in value]
    elif t.endswith("_array") and isinstance(value, (list, tuple)):
        elem = int if t == "integer_array" else str
        if all(isinstance(v, elem) and not isinstance(v, bool) for v in value):
            ok = list(value)
    if ok is None:
        choices = f" (one of {', '.join(spec.choices)})" if spec.choices else ""
        raise ValueError(f"{spec.name} must be {TYPE_WORDS.get(t, t)}{choices}, got "
                         f"{short_repr(value)} ({type(value).__name__}); {spec.name}: "
                         f"{spec.description}")
    return ok


def unknown_parameter_reason(names, valid, node_name: str) -> str:
    """Why parameters a node does not declare are refused: names them (an empty name as
    such), suggests the nearest declared names and points at the list.

    Parameters
    ----------
    names : iterable of str
        The undeclared names.
    valid : sequence of str
        The node's parameter names.
    node_name : str
        The node's (fully qualified) name, for the ``ros2 param list`` hint.

    Returns
    -------
    str
        One line.
    """
    valid = list(valid)
    fqn = node_name if node_name.startswith("/") else "/" + node_name
    names = sorted(set(names))
    hints = []
    for n in names:
        close = difflib.get_close_matches(n, valid, n=2) if n else []
        if close:
            hints.append(f"{n!r}: did you mean {' or '.join(repr(c) for c in close)}?")
    empty = " (an empty name)" if "" in names else ""
    return (f"undeclared parameter(s) {', '.join(repr(n) for n in names)}{empty}: {fqn} has "
            f"no such parameter and does not accept new ones. "
            + (" ".join(hints) + " " if hints else "")
            + f"Its {len(valid)} parameters: `ros2 param list {fqn}` (README "
            "parameter table); valid: " + ", ".join(valid))


def schema_values(specs: Iterable[ParamSpec], params: Mapping[str, Any],
                  checked: Iterable[ParamSpec] | None = None,
                  check: Callable[[ParamSpec, Any], Any] = check_value) -> dict:
    """Every parameter of a schema, checked: the one loop of the schemas' validators.

    Parameters
    ----------
    specs : iterable of ParamSpec
        The schema.
    params : mapping
        Parameter name -> value; missing names take their defaults, names outside the
        schema are ignored.
    checked : iterable of ParamSpec, optional
        The entries to check, in this order (default: every entry of ``specs``); the others
        are left as given (a later step validates them).
    check : callable
        ``(spec, value) -> checked value``, raising ValueError (default :func:`check_value`).

    Returns
    -------
    dict
        Name -> value of every entry of ``specs``.
    """
    specs = list(specs)
    names = {s.name for s in specs}
    p = defaults(specs)
    p.update({k: v for k, v in params.items() if k in names})
    for s in (specs if checked is None else checked):
        p[s.name] = check(s, p[s.name])
    return p


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def markdown_table(specs: Iterable[ParamSpec], choices_note: str = "") -> str:
    """A Markdown table of a schema: name, type, default, range, unit, how a change while
    running takes effect, description.

    Parameters
    ----------
    specs : iterable of ParamSpec
        The schema, in declaration order.
    choices_note : str
        Range cell of a parameter with ``choices`` (default: the choices, comma-separated).

    Returns
    -------
    str
        The table, without a trailing newline.
    """
    lines = ["| name | type | default | range | unit | changes while running | description |",
             "|---|---|---|---|---|---|---|"]
    for s in specs:
        rng = "" if s.range is None else (f"{s.range[0]} … {s.range[1]}" if "integer" in s.type
                                          else f"{s.range[0]:g} … {s.range[1]:g}")
        if s.choices:
            rng = choices_note or ", ".join(s.choices)
        dflt = str(s.default).lower() if isinstance(s.default, bool) else repr(s.default) \
            if isinstance(s.default, str) else str(s.default)
        run = "no (read-only)" if s.read_only else (s.runtime or "yes")
        lines.append(f"| `{s.name}` | {s.type} | `{dflt}` | {rng} | {_cell(s.unit)} | "
                     f"{_cell(run)} | {_cell(s.description)} |")
    return "\n".join(lines)
