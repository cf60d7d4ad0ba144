"""One parameter behaviour for every node: :class:`ParameterGuard`.

``rotor_sim_node``, ``hums_node`` and ``rtb_node`` declare a schema
(:class:`rotor_sim.param_schema.ParamSpec`) and take values from three places: start-up
overrides (``-p``, ``--params-file``, launch), the parameter services (``ros2 param set``)
and ``Node.set_parameters``. The guard gives them all the same conversions and refusals:

* what the ROS tools send for a value is converted by the schema's ``coerce``
  (:func:`rotor_sim.param_schema.coerce_value`: an integer for a double, integers in a
  double array, an empty list of any element type), at start-up and at run time;
* a value that cannot be converted is refused with a reason naming the parameter and the
  valid values (rclpy's own "Wrong parameter type" names none);
* undeclared names, the empty name ``''`` included, are refused with a reason naming them
  and suggesting the nearest declared names. rclpy 7.1.6 names nothing (its
  ``_check_undeclared_parameters`` consumes its generator with ``any()`` before it lists
  the names) and lets ``''`` through (``any()`` of an empty string is false), so the check
  is done first, in a pre-set callback;
* an empty array at start-up (``-p adjustments:=[]``, which rcl hands over without a type)
  becomes the typed empty list, so the node's validation refuses it with a one-line reason
  (exit 2) instead of rclpy's ``ParameterUninitializedException`` traceback;
* unknown names at start-up are warned about with the same reason ("did you mean"), not
  refused: a parameter file's ``/**`` section is shared by every node of a launch, so a
  name of one node reaches the others too.

The validation of the whole set stays each node's own (the ``check`` callback, normally
:func:`rotor_sim.ros.params.parameter_change_handler`).
"""
from __future__ import annotations

import threading
from collections.abc import Callable, Iterable

from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..param_schema import (
    RCLPY_BUILTIN_PARAMETERS,
    ParamSpec,
    coerce_value,
    unknown_parameter_reason,
)
from .params import PARAMETER_TYPES, declare_schema, plain_value

__all__ = ["ParameterGuard", "UndeclaredParameterError"]


class UndeclaredParameterError(ParameterNotDeclaredException):
    """rclpy's refusal of an undeclared parameter, with a reason that names it (rclpy
    7.1.6's own names nothing) and points at the node's parameter list."""

    def __init__(self, message: str):
        Exception.__init__(self, message)


class ParameterGuard:
    """The schema's parameters on one node: declaration and the callbacks (see the module
    docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node (constructed, nothing declared yet).
    specs : iterable of ParamSpec
        Its schema.
    coerce : callable
        ``(spec, value) -> converted value``, raising ValueError naming the parameter
        (default :func:`rotor_sim.param_schema.coerce_value`).
    """

    def __init__(self, node: Node, specs: Iterable[ParamSpec],
                 coerce: Callable = coerce_value):
        self.node = node
        self.specs = {s.name: s for s in specs}
        self.coerce = coerce
        self._refusals = threading.local()

    def unknown_reason(self, names) -> str:
        """Why ``names`` are not parameters of this node (one line, "did you mean")."""
        return unknown_parameter_reason(names, list(self.specs),
                                        self.node.get_fully_qualified_name())

    def declare(self) -> dict:
        """Convert the start-up overrides, warn about unknown ones, declare the schema.

        Returns
        -------
        dict
            ``{name: plain value}`` of every declared parameter (overrides applied).

        Raises
        ------
        ValueError
            A start-up value that cannot be converted, naming the parameter.
        """
        node = self.node
        overrides = node._parameter_overrides          # rclpy's (no public accessor)
        unknown = [n for n in overrides
                   if n not in self.specs and n not in RCLPY_BUILTIN_PARAMETERS]
        if unknown:
            node.get_logger().warning("start-up parameters ignored: "
                                      + self.unknown_reason(unknown))
        empty = {}
        for name, ov in list(overrides.items()):
            s = self.specs.get(name)
            if s is None:
                continue
            # rcl gives `-p name:=[]` no type (NOT_SET): for an array it is the empty list
            value = [] if ov.type_ == Parameter.Type.NOT_SET and s.type.endswith("_array") \
                else plain_value(ov.value)
            v = self.coerce(s, value)
            if isinstance(v, list) and not v:
                # rclpy re-types an override from its value at declaration (an empty list
                # becomes a BYTE_ARRAY): declare the default, then set the typed empty list
                del overrides[name]
                empty[name] = Parameter(name, PARAMETER_TYPES[s.type], [])
                continue
            overrides[name] = Parameter(name, PARAMETER_TYPES[s.type], v)
        declare_schema(node, self.specs.values())
        if empty:
            # rclpy's own path for start-up values (given descriptors: no read-only check);
            # no callback is installed yet, the node's validation sees the empty list next
            result = node._set_parameters_atomically_common(
                list(empty.values()), {n: node.describe_parameter(n) for n in empty})
            if not result.successful:
                raise ValueError(f"{', '.join(empty)}: {result.reason}")
        return {n: plain_value(node.get_parameter(n).value) for n in self.specs}

    def current(self) -> dict:
        """``{name: plain value}`` of the schema's parameters now."""
        return {n: plain_value(self.node.get_parameter(n).value) for n in self.specs}

    def install(self, check: Callable[[list], SetParametersResult]) -> None:
        """Register the callbacks; ``check`` validates an accepted-looking change
        (typically :func:`rotor_sim.ros.params.parameter_change_handler`)."""
        self._check = check
        self.node.add_pre_set_parameters_callback(self._pre_set)
        self.node.add_on_set_parameters_callback(self._on_set)

    def _pre_set(self, params) -> list:
        """Before rclpy's checks: refuse undeclared and empty names with a reason naming
        them; convert the values; a value that cannot be converted is replaced by the
        current one (so rclpy's type check passes) and refused by :meth:`_on_set` with the
        schema's reason."""
        reasons = {}
        self._refusals.reasons = reasons
        undeclared = [p.name for p in params if not p.name or not self.node.has_parameter(p.name)]
        if undeclared:
            raise UndeclaredParameterError(self.unknown_reason(undeclared))
        out = []
        for p in params:
            s = self.specs.get(p.name)
            if s is None or p.type_ == Parameter.Type.NOT_SET:
                out.append(p)
                continue
            try:
                v = self.coerce(s, plain_value(p.value))
            except ValueError as e:
                reasons[p.name] = str(e)
                v = plain_value(self.node.get_parameter(p.name).value)
            out.append(Parameter(p.name, PARAMETER_TYPES[s.type], v))
        return out

    def _on_set(self, params) -> SetParametersResult:
        reasons = getattr(self._refusals, "reasons", None) or {}
        self._refusals.reasons = {}
        bad = [reasons[p.name] for p in params if p.name in reasons]
        if bad:
            return SetParametersResult(successful=False, reason="; ".join(bad))
        return self._check(params)
