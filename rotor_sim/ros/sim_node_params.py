"""The parameter handling of ``rotor_sim_node`` (:class:`SimParameters`, a mixin of
:class:`rotor_sim.ros.rotor_sim_node.RotorSimNode`).

Start-up values and runtime changes get the conversions and refusals of every node
(:class:`rotor_sim.ros.param_guard.ParameterGuard` with
:func:`rotor_sim.sim_params.coerce_parameter`: an empty list of any type, an integer for
a double, a plain string for ``faults``); the whole set is validated by
:func:`rotor_sim.sim_params.validate_parameters` (through
:func:`rotor_sim.ros.params.parameter_change_handler`), and an accepted change is applied
to the stream or queued for the solver.
"""
from __future__ import annotations

import time

from rclpy.parameter import Parameter

from ..mission_player import compose_request
from .params import plain_value

__all__ = ["SimParameters"]

#: the parameters a flying mission sets (a change is refused while it flies)
MISSION_SET = ("advance_ratio", "thrust_coefficient_over_solidity")


class SimParameters:
    """The parameter methods of the sim node; the node provides ``_guard`` (its
    :class:`~rotor_sim.ros.param_guard.ParameterGuard`), ``stream``, ``sim_time``,
    ``_requested`` and ``_request_solve``."""

    def _current_values(self) -> dict:
        return self._guard.current()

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
