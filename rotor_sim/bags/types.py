"""Message types: the ``msg/*.msg`` search path, the typestore (ROS 2 Jazzy + the package's
record types) and the message factory."""
from __future__ import annotations

import functools
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from .errors import BagError

PACKAGE = "sh60_rotor"
#: the package's record types (``msg/<Name>.msg``)
CUSTOM_TYPE_NAMES = ("HarmonicFeatures", "HumsVerdict", "RtbSolution", "UsageReport")
HARMONIC_FEATURES = "sh60_rotor/msg/HarmonicFeatures"
HUMS_VERDICT = "sh60_rotor/msg/HumsVerdict"
RTB_SOLUTION = "sh60_rotor/msg/RtbSolution"
USAGE_REPORT = "sh60_rotor/msg/UsageReport"
#: suggested topics of the record types in a feature log / evaluation export / RTB log
FEATURES_TOPIC = "/hums/features"
VERDICT_TOPIC = "/hums/verdict"
RTB_SOLUTION_TOPIC = "/hums/rtb_solution"
USAGE_TOPIC = "/hums/usage"
RECORD_TYPE_TOPICS = {FEATURES_TOPIC: HARMONIC_FEATURES, VERDICT_TOPIC: HUMS_VERDICT,
                      RTB_SOLUTION_TOPIC: RTB_SOLUTION, USAGE_TOPIC: USAGE_REPORT}

#: the python package directory (``rotor_sim/``)
_PKG_DIR = Path(__file__).resolve().parents[1]


def msg_search_path() -> list[Path]:
    """Directories searched for ``msg/*.msg``, first match wins: ``$SH60_ROTOR_MSG_DIR``,
    the source tree, ``<prefix>/share/sh60_rotor/msg`` of each ``AMENT_PREFIX_PATH`` entry
    and of this interpreter's prefix (pip/colcon installs)."""
    dirs = []
    if os.environ.get("SH60_ROTOR_MSG_DIR"):
        dirs.append(Path(os.environ["SH60_ROTOR_MSG_DIR"]))
    dirs.append(_PKG_DIR.parent / "msg")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    for p in prefixes:
        dirs.append(Path(p) / "share" / PACKAGE / "msg")
    if len(_PKG_DIR.parents) > 3:        # colcon: <prefix>/lib/pythonX.Y/site-packages
        dirs.append(_PKG_DIR.parents[3] / "share" / PACKAGE / "msg")
    out: list[Path] = []
    for d in dirs:
        if d not in out:
            out.append(d)
    return out


def custom_msg_files() -> dict[str, Path]:
    """``'sh60_rotor/msg/<Name>'`` -> the ``.msg`` file found for it."""
    found = {}
    for name in CUSTOM_TYPE_NAMES:
        for d in msg_search_path():
            f = d / f"{name}.msg"
            if f.is_file():
                found[f"{PACKAGE}/msg/{name}"] = f
                break
    return found


@functools.cache
def typestore() -> Typestore:
    """ROS 2 Jazzy standard types (pinned) + the package's record types (cached)."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    files = custom_msg_files()
    missing = [f"{PACKAGE}/msg/{n}" for n in CUSTOM_TYPE_NAMES
               if f"{PACKAGE}/msg/{n}" not in files]
    if missing:
        raise BagError(f"message definition(s) {', '.join(missing)} not found in "
                       + ", ".join(str(d) for d in msg_search_path()))
    types = {}
    for name, f in files.items():
        types.update(get_types_from_msg(f.read_text(), name))
    ts.register(types)
    return ts


_NUMPY = {"bool": "bool", "byte": "uint8", "char": "uint8", "int8": "int8", "uint8": "uint8",
          "int16": "int16", "uint16": "uint16", "int32": "int32", "uint32": "uint32",
          "int64": "int64", "uint64": "uint64", "float32": "float32", "float64": "float64"}


def _default(spec: Any, ts: Typestore) -> Any:
    """The zero value of a field of rosbags field spec ``(node type, details)``."""
    node, sub = spec
    node = int(node)
    if node == 1:                                   # base type
        t = sub[0]
        return "" if t == "string" else (False if t == "bool" else
                                         (0.0 if t.startswith("float") else 0))
    if node == 2:                                   # nested message
        return new_message(sub, ts=ts)
    (inner, length) = sub
    if int(inner[0]) == 1 and inner[1][0] in _NUMPY:
        return np.zeros(length if node == 3 else 0, dtype=_NUMPY[inner[1][0]])
    return [_default(inner, ts) for _ in range(length)] if node == 3 else []


def new_message(msgtype: str, ts: Typestore | None = None, **fields: Any) -> Any:
    """A rosbags message of ``msgtype`` with ``fields`` set and every other field at its
    zero value (nested messages too); numeric sequences given as lists become numpy arrays
    of the field's dtype. E.g. ``new_message(HUMS_VERDICT, kind="healthy",
    blades=[], confidence=0.97, header=new_message("std_msgs/msg/Header", stamp=...))``."""
    ts = ts or typestore()
    if msgtype not in ts.fielddefs:
        raise BagError(f"unknown message type {msgtype!r}")
    values = {}
    names = set()
    for name, spec in ts.fielddefs[msgtype][1]:
        names.add(name)
        if name in fields:
            v = fields[name]
            node, sub = spec
            if int(node) in (3, 4) and int(sub[0][0]) == 1 and sub[0][1][0] in _NUMPY:
                v = np.asarray(v, dtype=_NUMPY[sub[0][1][0]])
            values[name] = v
        else:
            values[name] = _default(spec, ts)
    extra = set(fields) - names
    if extra:
        raise BagError(f"{msgtype} has no field(s) {', '.join(sorted(extra))}")
    return ts.types[msgtype](**values)


def time_msg(t_ns: int, ts: Typestore | None = None) -> Any:
    """builtin_interfaces/Time of ``t_ns``."""
    return new_message("builtin_interfaces/msg/Time", ts=ts, sec=int(t_ns) // 1_000_000_000,
                       nanosec=int(t_ns) % 1_000_000_000)


def to_plain(msg: Any) -> Any:
    """A rosbags message as plain Python (dicts, lists, numbers, str), e.g. to compare or
    to export to JSON."""
    if hasattr(msg, "__dataclass_fields__"):
        fd = typestore().fielddefs.get(getattr(msg, "__msgtype__", ""))
        names = [f[0] for f in fd[1]] if fd else [k for k in msg.__dataclass_fields__
                                                   if k != "__msgtype__"]
        return {k: to_plain(getattr(msg, k)) for k in names}      # constants left out
    if hasattr(msg, "tolist"):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [to_plain(x) for x in msg]
    return msg
