"""The parameter handling of ``rotor_sim_node`` (:class:`SimParameters`, a mixin of
:class:`rotor_sim.ros.rotor_sim_node.RotorSimNode`).

Start-up values and runtime changes get the same conversions
(:func:`rotor_sim.sim_params.coerce_parameter`: an empty list of any type, an integer for
a double, a plain string for ``faults``);
undeclared names and values that cannot be converted are refused with a reason naming the
parameter; the whole set is validated by :func:`rotor_sim.sim_params.validate_parameters`
(through :func:`rotor_sim.ros.params.parameter_change_handler`), and an accepted change is
applied to the stream or queued for the solver.
"""
from __future__ import annotations

import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter

from ..mission_player import compose_request
from ..sim_params import coerce_parameter, unknown_parameter_reason, validate_parameters
from .params import PARAMETER_TYPES as _PTYPES
from .params import declare_schema, plain_value

__all__ = ["SimParameters", "UndeclaredParameterError"]

#: the parameters a flying mission sets (a change is refused while it flies)
MISSION_SET = ("advance_ratio", "thrust_coefficient_over_solidity")


class UndeclaredParameterError(ParameterNotDeclaredException):
    """rclpy's refusal of an undeclared parameter, with a reason that names it (rclpy
    7.1.6's own names nothing) and points at the node's parameter list."""

    def __init__(self, message: str):
        Exception.__init__(self, message)


class SimParameters:
    """The parameter methods of the sim node; the node provides ``_specs`` (the schema by
    name), ``_refusals`` (a ``threading.local``), ``_check_parameters`` (the validation
    loop), ``stream``, ``sim_time``, ``_requested`` and ``_request_solve``."""

    def _declare_all(self):
        # start-up values (``-p``, ``--params-file``, launch) get the same conversions as
        # runtime changes: an empty list of any type, a plain string for ``faults``, ...
        for name, ov in list(self._parameter_overrides.items()):
            s = self._specs.get(name)
            if s is None or ov.type_ == Parameter.Type.NOT_SET:
                continue
            v = coerce_parameter(s, plain_value(ov.value))
            if isinstance(v, list) and not v:
                # rclpy re-types an override's value from the value itself at declaration
                # (an empty list becomes a BYTE_ARRAY): leave the empty default instead
                if list(s.default) != v:
                    validate_parameters({name: v})          # raises the reason
                del self._parameter_overrides[name]
                continue
            self._parameter_overrides[name] = Parameter(name, _PTYPES[s.type], v)
        declare_schema(self, self._specs.values())

    def _current_values(self) -> dict:
        return {n: plain_value(self.get_parameter(n).value) for n in self._specs}

    def _pre_set_parameters(self, params) -> list:
        """Before rclpy's type and range checks: refuse undeclared names with a clear
        reason; convert what the ROS tools send for a value (an empty list of any type, an
        integer for a double, a string for ``faults``); a value that cannot be converted is
        replaced by the current one and refused by :meth:`_on_set_parameters` with a
        reason naming the parameter (rclpy's own type message names none)."""
        reasons = {}
        self._refusals.reasons = reasons
        undeclared = [p.name for p in params if not self.has_parameter(p.name)]
        if undeclared:
            raise UndeclaredParameterError(
                unknown_parameter_reason(undeclared, self.get_fully_qualified_name()))
        out = []
        for p in params:
            s = self._specs.get(p.name)
            if s is None or p.type_ == Parameter.Type.NOT_SET:
                out.append(p)
                continue
            try:
                v = coerce_parameter(s, plain_value(p.value))
            except ValueError as e:
                reasons[p.name] = str(e)
                v = plain_value(self.get_parameter(p.name).value)
            out.append(Parameter(p.name, _PTYPES[s.type], v))
        return out

    def _on_set_parameters(self, params) -> SetParametersResult:
        reasons = getattr(self._refusals, "reasons", None) or {}
        self._refusals.reasons = {}
        bad = [reasons[p.name] for p in params if p.name in reasons]
        if bad:
            return SetParametersResult(successful=False, reason="; ".join(bad))
        return self._check_parameters(params)

    def _apply_parameters(self, changed: dict, cfg) -> str | None:
        """Take a validated change into effect (None), or the reason it is refused."""
        if "real_time_factor" in changed and not self.sim_time and cfg.real_time_factor != 1.0:
            return ("real_time_factor must stay 1.0 in wall-clock time; start the node "
                    "with publish_clock:=true (or a real_time_factor != 1) for simulated time")
        if any(k.startswith("noise.") for k in changed):
            self.stream.set_noise(cfg.realism.noise)
        if "drop_probability" in changed:
            self.stream.set_drop_probability(cfg.realism.drop_probability)
        if "real_time_factor" in changed:
            self._rtf = cfg.real_time_factor
            self._pace = (self.stream.next_index, time.monotonic())
        flying = [k for k in MISSION_SET if k in changed] if self._player is not None else []
        if flying:
            return (f"{', '.join(flying)} set by the mission "
                    f"{self._player.mission.name!r} while the node flies it (mission is "
                    "read-only; start the node with mission:='' to set the condition)")
        request = compose_request(cfg, self._mission_state)
        if request != self._requested:     # flight condition, a fault or an adjustment changed
            self._request_solve(request)
        self._cfg = cfg
        self._diag_dirty = True
        return None

    def clear_faults(self) -> tuple:
        """Request the healthy rotor through the parameter machinery (the ``faults``
        parameter then reads ``[]``); what ``~/clear_faults`` does.

        Returns
        -------
        tuple
            ``(success, message)``.
        """
        before = list(plain_value(self.get_parameter("faults").value))
        res = self.set_parameters([Parameter("faults", Parameter.Type.STRING_ARRAY, [])])[0]
        if not res.successful:
            return False, f"faults not cleared: {res.reason}"
        streaming = [f.kind for f in self.stream.active_tag.faults]
        if not before and not streaming:
            return True, "no faults were set: the healthy rotor is streaming"
        return True, ("faults cleared (were: " + (", ".join(before) or "none")
                      + "; streaming: " + (", ".join(streaming) or "none")
                      + "): the healthy rotor switches in at a revolution boundary once "
                      "solved (the ground truth status shows when)")

    def _on_clear_faults(self, request, response):
        response.success, response.message = self.clear_faults()
        return response
