"""ROS-free status reports: what one ``diagnostic_msgs/DiagnosticStatus`` says.

The sim and the HUMS build :class:`StatusReport` lists; only the ROS wing turns them into
messages (:func:`rotor_sim.ros.diagnostics.to_diagnostic_array`). Values are ``(key, str)``
pairs in the ``diagnostic_updater`` style: numbers written plainly (:func:`number_text`),
the unit in the key (``tip_flap_1p_m``), non-finite numbers left out.
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["OK", "WARN", "ERROR", "STALE", "LEVEL_NAMES", "StatusReport", "number_text",
           "value_pairs"]

#: status levels, the values ``diagnostic_msgs/DiagnosticStatus`` defines
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


@dataclass
class StatusReport:
    """One DiagnosticStatus worth of content.

    Attributes
    ----------
    name : str
        Status name, ``"<node name>: <task>"`` (:mod:`rotor_sim.wire`).
    level : int
        :data:`OK`, :data:`WARN`, :data:`ERROR` or :data:`STALE`.
    message : str
        One-line summary.
    values : list of (str, str)
        Key/value pairs, already text (build them with :func:`value_pairs`).
    hardware_id : str
        The device reported on (``wire.HW_*``).
    """

    name: str
    level: int
    message: str
    values: list[tuple[str, str]] = field(default_factory=list)
    hardware_id: str = ""


#: significant digits of a number's text in a status value
NUMBER_DIGITS = 6


def number_text(x, digits: int = NUMBER_DIGITS) -> str | None:
    """A number as plain text (``%.6g``), or None when it is non-finite or not a number.

    Parameters
    ----------
    x : float-like
        The value.
    digits : int
        Significant digits.
    """
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return f"{x:.{digits}g}" if math.isfinite(x) else None


def value_pairs(pairs: Iterable[tuple[str, object]]) -> list[tuple[str, str]]:
    """``[(key, str)]`` of ``(key, value)`` pairs.

    Strings are kept, booleans become ``true``/``false``, integers are written exactly,
    other numbers by :func:`number_text`; a None or non-finite value leaves its pair out.
    """
    out: list[tuple[str, str]] = []
    append = out.append
    for k, v in pairs:
        t = type(v)
        # exact types first: the common cases without the isinstance chain (the statuses
        # go out once per second of stream time, 100 times a wall second at 100x)
        if isinstance(v, str):
            append((k, v))
        elif isinstance(v, float) and t is float:
            if math.isfinite(v):
                append((k, f"{v:.{NUMBER_DIGITS}g}"))
        elif t is int:
            append((k, str(v)))
        elif isinstance(v, (bool, np.bool_)):
            append((k, "true" if v else "false"))
        elif isinstance(v, (int, np.integer)):
            append((k, str(int(v))))
        elif v is not None:
            n = number_text(v)
            if n is not None:
                append((k, n))
    return out
