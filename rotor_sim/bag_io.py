"""rosbag2 bags of the rotor streams, written and read with ``rosbags`` (no ROS imports).

Bags are rosbag2 format version 9, MCAP storage by default (as in Jazzy; zstd chunk
compression, which ``ros2 bag play`` reads transparently) or sqlite3 on request, so a
real ``ros2 bag play`` replays them. Live topics use standard types only; the package's
own record types (``msg/*.msg``: ``sh60_rotor/msg/HarmonicFeatures``,
``sh60_rotor/msg/HumsVerdict``) are registered from their ``.msg`` files.

Reading (what ``rotor_evaluate`` and the HUMS feature log use)::

    from rotor_sim import bag_io
    for m in bag_io.read_bag("bags/torsion_crack"):         # time order, decoded
        m.topic, m.msgtype, m.t_ns, m.msg                    # rosbags message objects
    truth = bag_io.ground_truth("bags/torsion_crack")       # the sim's recorded truth
    truth.label, truth.onset_ns, truth.at(t_ns).faults

Decoded messages are rosbags dataclasses with the rclpy field names (numeric arrays are
numpy arrays; ``DiagnosticStatus.level`` is an ``int``, ``bytes`` in rclpy). Feeding the
ROS-free HUMS core::

    for m in bag_io.read_bag(path, bag_io.ROTOR_TOPICS):
        if m.topic == bag_io.TIP_STATE:
            core.add_tip_state(m.t_ns, m.msg.name, m.msg.position, m.msg.velocity)
        ...

Every problem with a bag is a :class:`BagError` whose text is one line (missing path,
truncated or corrupt file, no rotor topics, a rotor topic of the wrong type, unknown
message type), for CLI tools to print without a traceback.

Surviving a kill: :meth:`BagWriter.flush` (``rotor_record`` calls it every second) writes
the open MCAP chunk to the file; a recording whose writer died (no ``metadata.yaml``, no
MCAP summary/footer, a truncated last record) is rebuilt by :func:`reindex`
(``rotor_record --reindex BAG``) from every complete record, losing only what was not
flushed yet.

Bag time is the ``header.stamp`` of each message (``/clock``: its ``clock`` value), in
ns; ``ros2 bag play`` replays in that order.
"""
from __future__ import annotations

import functools
import os
import struct
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from . import wire

PACKAGE = "sh60_rotor"

# topics and their types: aliases of the wire contract (rotor_sim.wire), the one definition
HUB_WRENCH = wire.HUB_WRENCH
TIP_STATE = wire.TIP_STATE
BLADE_LOADS = wire.BLADE_LOADS
DIAGNOSTICS = wire.DIAGNOSTICS
CLOCK = wire.CLOCK
#: the sim's data topics -> type (a bag must hold at least one of them)
ROTOR_TOPICS = wire.ROTOR_TOPICS
#: what ``rotor_record`` records by default
RECORD_TOPICS = wire.RECORD_TOPICS
#: the package's record types (``msg/<Name>.msg``)
CUSTOM_TYPE_NAMES = ("HarmonicFeatures", "HumsVerdict")
HARMONIC_FEATURES = "sh60_rotor/msg/HarmonicFeatures"
HUMS_VERDICT = "sh60_rotor/msg/HumsVerdict"
#: suggested topics of the record types in a feature log / evaluation export
FEATURES_TOPIC = "/hums/features"
VERDICT_TOPIC = "/hums/verdict"
RECORD_TYPE_TOPICS = {FEATURES_TOPIC: HARMONIC_FEATURES, VERDICT_TOPIC: HUMS_VERDICT}

from .wire import SIM_NODE, TASK_TRUTH, status_name  # noqa: E402

#: DiagnosticStatus name of the ground truth of a sim node with the default name; readers
#: match any node's by task (:func:`rotor_sim.truth.is_truth_status`)
TRUTH_STATUS = status_name(SIM_NODE, TASK_TRUTH)

STORAGES = ("mcap", "sqlite3")
COMPRESSIONS = ("zstd", "none")


class BagError(Exception):
    """A user-facing problem with a bag; ``str(e)`` is one line."""

    def __init__(self, message):
        super().__init__(" ".join(str(message).split()))


# ------------------------------------------------------------------------------ types
def msg_search_path() -> list[Path]:
    """Directories searched for ``msg/*.msg``, first match wins: ``$SH60_ROTOR_MSG_DIR``,
    the source tree, ``<prefix>/share/sh60_rotor/msg`` of each ``AMENT_PREFIX_PATH`` entry
    and of this interpreter's prefix (pip/colcon installs)."""
    dirs = []
    if os.environ.get("SH60_ROTOR_MSG_DIR"):
        dirs.append(Path(os.environ["SH60_ROTOR_MSG_DIR"]))
    dirs.append(Path(__file__).resolve().parents[1] / "msg")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    for p in prefixes:
        dirs.append(Path(p) / "share" / PACKAGE / "msg")
    here = Path(__file__).resolve().parent     # colcon: <prefix>/lib/pythonX.Y/site-packages
    if len(here.parents) > 3:
        dirs.append(here.parents[3] / "share" / PACKAGE / "msg")
    out = []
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
def typestore():
    """ROS 2 Jazzy standard types (pinned) + the package's record types (cached)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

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


def _default(spec, ts):
    import numpy as np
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


def new_message(msgtype: str, ts=None, **fields):
    """A rosbags message of ``msgtype`` with ``fields`` set and every other field at its
    zero value (nested messages too); numeric sequences given as lists become numpy arrays
    of the field's dtype. E.g. ``new_message(HUMS_VERDICT, kind="healthy",
    blades=[], confidence=0.97, header=new_message("std_msgs/msg/Header", stamp=...))``."""
    import numpy as np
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


def time_msg(t_ns: int, ts=None):
    """builtin_interfaces/Time of ``t_ns``."""
    return new_message("builtin_interfaces/msg/Time", ts=ts, sec=int(t_ns) // 1_000_000_000,
                       nanosec=int(t_ns) % 1_000_000_000)


def _leading_time(msgtype: str, ts=None) -> bool:
    """Whether the type's first field is a std_msgs/Header or builtin_interfaces/Time
    (then the CDR payload starts with the stamp)."""
    ts = ts or typestore()
    fd = ts.fielddefs.get(msgtype)
    if not fd or not fd[1]:
        return False
    _, (node, ref) = fd[1][0]
    return node == 2 and ref in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


def cdr_stamp_ns(data) -> int:
    """The leading ``builtin_interfaces/Time`` (``header.stamp``, ``Clock.clock``) of a
    CDR payload, in ns. Only meaningful for types whose first field is a Header or Time."""
    if len(data) < 12:
        raise BagError(f"CDR payload of {len(data)} bytes is too short to hold a stamp")
    fmt = "<iI" if data[1] == 1 else ">iI"
    sec, nsec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nsec


def deserialize_cdr(data, msgtype: str, ts=None):
    """Decode a CDR payload, tolerating trailing bytes.

    rclpy / Fast-CDR payloads can carry more than 3 bytes after the last field (e.g. a
    JointState whose last sequence is empty), which ``Typestore.deserialize_cdr`` refuses
    as a size mismatch; the fields decode correctly, so the tail is ignored here. A
    payload shorter than its fields still raises."""
    ts = ts or typestore()
    if len(data) < 4 or bytes(data[:2]) not in (b"\x00\x00", b"\x00\x01"):
        raise ValueError("invalid or unsupported CDR encapsulation")
    md = ts.get_msgdef(msgtype)
    func = md.deserialize_cdr_le if data[1] else md.deserialize_cdr_be
    try:
        msg, pos = func(memoryview(data)[4:], 0, md.cls, ts)
    except Exception as e:  # noqa: BLE001 - struct/unicode errors, rosbags SerdeError
        raise ValueError(f"cannot decode {msgtype}: {e}") from None
    if pos + 4 > len(data):
        raise ValueError(f"{msgtype} payload truncated")
    return msg


def canonical_cdr(data, msgtype: str) -> bytes:
    """Re-serialise a CDR payload with rosbags: same values, zeroed alignment padding, the
    length padded with zeros to a multiple of 4 (as a DDS transport delivers it).

    rclpy's ``serialize_message`` leaves padding bytes after strings uninitialised (and
    may add a tail), so the same message can serialise to different bytes; the dataset
    stores canonical bytes to be byte-for-byte reproducible."""
    ts = typestore()
    out = bytes(ts.serialize_cdr(deserialize_cdr(data, msgtype, ts), msgtype))
    return out + b"\x00" * (-len(out) % 4)   # DDS delivers payloads padded to 4 bytes


def stamp_ns(msg) -> int | None:
    """``header.stamp`` (or ``clock`` / ``stamp``) of a message object in ns, else None."""
    for path in (("header", "stamp"), ("clock",), ("stamp",)):
        obj = msg
        try:
            for a in path:
                obj = getattr(obj, a)
            return int(obj.sec) * 1_000_000_000 + int(getattr(obj, "nanosec", 0))
        except AttributeError:
            continue
    return None


# ------------------------------------------------------------------------------ QoS
def qos(reliability: str = "reliable", durability: str = "volatile",
        history: str = "keep_last", depth: int = 10):
    """A rosbags ``Qos`` (what ``metadata.yaml`` stores as offered_qos_profiles)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    zero = QosTime(0, 0)
    return Qos(QosHistory[history.upper()], int(depth), QosReliability[reliability.upper()],
               QosDurability[durability.upper()], zero, zero, QosLiveliness.AUTOMATIC, zero,
               False)


def sim_offered_qos() -> dict:
    """The rotor_sim_node publishers' QoS per topic (data: reliable keep-last 100;
    /diagnostics and /clock: reliable keep-last 10; all volatile)."""
    data = [qos(depth=100)]
    return {HUB_WRENCH: data, TIP_STATE: data, BLADE_LOADS: data,
            DIAGNOSTICS: [qos(depth=10)], CLOCK: [qos(depth=10)]}


def qos_summary(profiles) -> str:
    """``reliable/volatile/keep_last(100)`` of the first profile ('' when none)."""
    if not profiles:
        return ""
    q = profiles[0]
    return (f"{q.reliability.name.lower()}/{q.durability.name.lower()}/"
            f"{q.history.name.lower()}({q.depth})")


# ------------------------------------------------------------------------------ writing
class BagWriter:
    """Writes a rosbag2 bag (version 9). Use as a context manager.

    ``storage``: ``mcap`` (default) or ``sqlite3``; ``compression``: ``zstd`` (MCAP chunk
    compression, the default for MCAP; for sqlite3 per-message zstd) or ``none``.
    :meth:`write` takes CDR bytes (e.g. ``rclpy.serialization.serialize_message``) or a
    rosbags message object; the bag time defaults to the message's stamp. The bag is
    always closed (index, summary, metadata.yaml) when the ``with`` block ends, also on
    an exception, so nothing written is lost.
    """

    def __init__(self, path, *, storage: str = "mcap", compression: str | None = None,
                 custom_data: dict | None = None):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f"unknown storage {storage!r}; valid: {', '.join(STORAGES)}")
        if compression is None:
            compression = "zstd" if storage == "mcap" else "none"
        if compression not in COMPRESSIONS:
            raise BagError(f"unknown compression {compression!r}; valid: "
                           + ", ".join(COMPRESSIONS))
        if self.path.exists():
            raise BagError(f"{self.path} exists already; choose a new output path")
        self.storage = storage
        self.compression = compression
        self.ts = typestore()
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._w = Writer(self.path, version=9, storage_plugin=plugin)
        if compression == "zstd":
            mode = CompressionMode.STORAGE if storage == "mcap" else CompressionMode.MESSAGE
            self._w.set_compression(mode, CompressionFormat.ZSTD)
        for k, v in (custom_data or {}).items():
            self._w.set_custom_data(str(k), str(v))
        self._conns = {}
        self._stamped = {}
        self.counts: dict[str, int] = {}
        self._open = False
        self.closed = False

    def open(self):
        try:
            self._w.open()
        except Exception as e:          # noqa: BLE001 - e.g. a parent that is a file
            raise BagError(f"cannot create bag {self.path}: {e}") from None
        self._open = True
        return self

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def topics(self) -> dict:
        return {t: c.msgtype for t, c in self._conns.items()}

    def add_topic(self, topic: str, msgtype: str, offered_qos=None):
        """Declare ``topic`` (once) with its type and offered QoS profiles (a list of
        rosbags ``Qos``; default: the sim's profile for its topics, else reliable/10)."""
        if topic in self._conns:
            return self._conns[topic]
        if msgtype not in self.ts.fielddefs:
            raise BagError(f"unknown message type {msgtype!r} for topic {topic}")
        if offered_qos is None:
            offered_qos = sim_offered_qos().get(topic, [qos()])
        conn = self._w.add_connection(topic, msgtype, typestore=self.ts,
                                      offered_qos_profiles=list(offered_qos))
        self._conns[topic] = conn
        self._stamped[topic] = _leading_time(msgtype, self.ts)
        self.counts[topic] = 0
        return conn

    def write(self, topic: str, data, t_ns: int | None = None, msgtype: str | None = None):
        """Write one message: ``data`` CDR bytes or a rosbags message object."""
        if topic not in self._conns:
            if msgtype is None:
                msgtype = RECORD_TOPICS.get(topic) or getattr(data, "__msgtype__", None)
            if msgtype is None:
                raise BagError(f"topic {topic} not declared (add_topic) and its type unknown")
            self.add_topic(topic, msgtype)
        conn = self._conns[topic]
        if not isinstance(data, (bytes, bytearray, memoryview)):
            if t_ns is None:
                t_ns = stamp_ns(data)
            data = self.ts.serialize_cdr(data, conn.msgtype)
        elif t_ns is None and self._stamped[topic]:
            t_ns = cdr_stamp_ns(data)
        if t_ns is None:
            raise BagError(f"no bag time for a {conn.msgtype} message on {topic}: pass t_ns")
        self._w.write(conn, int(t_ns), bytes(data))
        self.counts[topic] += 1

    def flush(self, fsync: bool = False):
        """Push everything written so far to the file: MCAP closes the open chunk (a
        complete, compressed chunk record followed by its message indexes) and flushes the
        file object to the OS; sqlite3 commits. What was flushed survives a SIGKILL of the
        process (``fsync``: also a power loss) and is recovered by :func:`reindex`.

        rosbags 0.11.9's MCAP writer closes a chunk only when it exceeds 1 MiB and offers
        no flush; its storage plugin's ``close_chunk()`` is what its own ``close`` calls."""
        st = getattr(self._w, "storage", None)
        if st is None:
            return
        if self.storage == "mcap":
            if hasattr(st, "close_chunk") and st.chunk.bio.tell():
                st.close_chunk()
            bio = getattr(st, "bio", None)
            if bio is not None:
                bio.flush()
                if fsync:
                    os.fsync(bio.fileno())
        else:
            conn = getattr(st, "conn", None)
            if conn is not None:
                conn.commit()

    def close(self):
        if self.closed or not self._open:
            return
        self.closed = True
        try:
            self._w.close()
        except Exception as e:  # noqa: BLE001
            raise BagError(f"closing {self.path} failed: {e}") from None


# ------------------------------------------------------------------------------ recovery
_MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass
class ReindexResult:
    """What :func:`reindex` recovered."""

    path: Path
    storage: str
    counts: dict                      # topic -> messages in the rebuilt bag
    rewritten: bool                   # the storage file was rebuilt from its records
    dropped_bytes: int = 0            # incomplete tail (or unreadable records) left out
    bad_chunks: int = 0               # complete chunk records that failed to decode
    was_complete: bool = False        # the storage file had its summary and footer

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def line(self) -> str:
        what = ("rebuilt the storage file from its complete records"
                if self.rewritten else "storage file kept")
        tail = (f", {self.dropped_bytes} bytes of an incomplete tail dropped"
                if self.dropped_bytes else "")
        bad = f", {self.bad_chunks} unreadable chunk(s) skipped" if self.bad_chunks else ""
        return (f"{self.path}: reindexed ({self.storage}): {self.message_count} messages on "
                f"{len(self.counts)} topic(s); {what}{tail}{bad}; metadata.yaml written")


def _u16(b, o):
    return struct.unpack_from("<H", b, o)[0]


def _u32(b, o):
    return struct.unpack_from("<I", b, o)[0]


def _u64(b, o):
    return struct.unpack_from("<Q", b, o)[0]


def _mcap_string(b, o):
    n = _u32(b, o)
    if o + 4 + n > len(b):
        raise ValueError("string exceeds its record")
    return bytes(b[o + 4:o + 4 + n]).decode(), o + 4 + n


def _mcap_bytes(b, o):
    n = _u32(b, o)
    if o + 4 + n > len(b):
        raise ValueError("byte array exceeds its record")
    return bytes(b[o + 4:o + 4 + n]), o + 4 + n


def _mcap_records(buf):
    """(op, body) of the records in ``buf`` (a chunk's content); ValueError when one
    overruns the buffer."""
    o, n = 0, len(buf)
    while o < n:
        if o + 9 > n:
            raise ValueError("record header exceeds the chunk")
        op, size = buf[o], _u64(buf, o + 1)
        if o + 9 + size > n:
            raise ValueError("record exceeds the chunk")
        yield op, memoryview(buf)[o + 9:o + 9 + size]
        o += 9 + size


def scan_mcap(path, on_schema, on_channel, on_message) -> dict:
    """Read the complete records of an MCAP file front to back, also one whose writer
    was killed (no summary, no footer, a truncated last record).

    Calls ``on_schema(id, name, encoding, data)``, ``on_channel(id, schema_id, topic,
    message_encoding, metadata_bytes)`` and ``on_message(channel_id, log_time, data)`` in
    file order (a schema and a channel come before their messages). Returns ``{'footer':
    bool, 'end': offset after the last complete record, 'size': file size, 'bad_chunks':
    n, 'metadata': {name: {key: value}}}``."""
    from rosbags.rosbag2.storage_mcap import decompress

    path = Path(path)
    size = path.stat().st_size
    out = {"footer": False, "end": 0, "size": size, "bad_chunks": 0, "metadata": {}}

    def inner(op, body):
        if op == 0x03:
            sid = _u16(body, 0)
            name, o = _mcap_string(body, 2)
            enc, o = _mcap_string(body, o)
            data, o = _mcap_bytes(body, o)
            on_schema(sid, name, enc, data.decode())
        elif op == 0x04:
            cid, sid = _u16(body, 0), _u16(body, 2)
            topic, o = _mcap_string(body, 4)
            enc, o = _mcap_string(body, o)
            meta, o = _mcap_bytes(body, o)
            on_channel(cid, sid, topic, enc, meta)
        elif op == 0x05:
            if len(body) < 22:
                raise ValueError("message record too short")
            on_message(_u16(body, 0), _u64(body, 6), bytes(body[22:]))

    with path.open("rb") as f:
        head = f.read(8)
        if len(head) < 8 and _MCAP_MAGIC.startswith(head):
            raise BagError(f"{path}: empty MCAP file: nothing was written to it before its "
                           "writer stopped")
        if head != _MCAP_MAGIC:
            raise BagError(f"{path}: not an MCAP file (bad magic)")
        pos = 8
        while True:
            hdr = f.read(9)
            if len(hdr) < 9:
                break                                    # end of a killed writer's file
            op, n = hdr[0], _u64(hdr, 1)
            if pos + 9 + n > size:
                break                                    # truncated last record
            body = f.read(n)
            if len(body) < n:
                break
            if op == 0x02:                               # footer: the file is complete
                out["footer"] = True
                pos += 9 + n
                break
            if op == 0x0F:                               # data end: the summary follows
                pos += 9 + n
                out["end"] = pos
                out["footer"] = f.read()[-8:] == _MCAP_MAGIC
                pos = size if out["footer"] else pos
                break
            if op == 0x06:
                try:
                    start, end, usize, crc = struct.unpack_from("<QQQI", body, 0)
                    comp, o = _mcap_string(body, 28)
                    csize = _u64(body, o)
                    raw = decompress(bytes(body[o + 8:o + 8 + csize]), comp, usize, crc)
                    recs = list(_mcap_records(raw))
                except Exception:  # noqa: BLE001 - a damaged chunk: skip it
                    out["bad_chunks"] += 1
                else:
                    for rop, rbody in recs:
                        inner(rop, rbody)
            elif op == 0x0C:                             # metadata record
                try:
                    name, o = _mcap_string(body, 0)
                    kv_len, o = _u32(body, o), o + 4
                    end, kv = o + kv_len, {}
                    while o < end:
                        k, o = _mcap_string(body, o)
                        v, o = _mcap_string(body, o)
                        kv[k] = v
                    out["metadata"][name] = kv
                except Exception:  # noqa: BLE001
                    pass
            elif op in (0x03, 0x04, 0x05):
                inner(op, body)
            pos += 9 + n
            out["end"] = pos
    out["end"] = max(out["end"], pos if out["footer"] else out["end"])
    return out


def _digest(msgtype: str, msgdef: str) -> str:
    """RIHS01 hash of a recorded type: ours when our definition is the recorded one,
    else one computed from the recorded definition (a stable stand-in when it cannot)."""
    import hashlib

    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = typestore()
    if msgtype in ts.fielddefs:
        try:
            if ts.generate_msgdef(msgtype, ros_version=2)[0] == msgdef:
                return ts.hash_rihs01(msgtype)
        except Exception:  # noqa: BLE001
            pass
    try:
        own = get_typestore(Stores.ROS2_JAZZY)
        parts = msgdef.split("=" * 80 + "\n")
        types = get_types_from_msg(parts[0], msgtype)
        for part in parts[1:]:
            head, _, body = part.partition("\n")
            if head.startswith("MSG: "):
                name = head[5:].strip()
                if name.count("/") == 1:
                    name = name.replace("/", "/msg/")
                types.update(get_types_from_msg(body, name))
        own.register(types)
        return own.hash_rihs01(msgtype)
    except Exception:  # noqa: BLE001
        return "RIHS01_" + hashlib.sha256(msgdef.encode()).hexdigest()


def _storage_files(bag: Path) -> list:
    return sorted(f for f in bag.iterdir() if f.is_file() and f.suffix in (".mcap", ".db3"))


def _old_custom_data(bag: Path) -> dict:
    try:
        from ruamel.yaml import YAML
        doc = YAML(typ="safe").load((bag / "metadata.yaml").read_text())
        return {str(k): str(v) for k, v in
                (doc["rosbag2_bagfile_information"].get("custom_data") or {}).items()}
    except Exception:  # noqa: BLE001 - missing or invalid metadata
        return {}


def reindex(path, *, log=None) -> ReindexResult:
    """Rebuild a bag whose recording did not end cleanly (``rotor_record --reindex BAG``,
    as ``ros2 bag reindex``): a missing or invalid ``metadata.yaml``, an MCAP file
    without summary or footer, a truncated last record.

    MCAP: every complete record is read front to back (:func:`scan_mcap`; an incomplete
    tail and chunks that fail to decode are left out), the messages are written to a new
    MCAP file (same name, zstd chunks) which then replaces the old one atomically, and
    ``metadata.yaml`` is written. sqlite3: the committed messages are counted and
    ``metadata.yaml`` is written (the database is left as it is). The bag's
    ``custom_data`` is kept when the old metadata or the MCAP still has it, and
    ``reindexed_by`` is added."""
    import shutil

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.rosbag2.storage_mcap import get_qos

    bag = Path(path)
    if bag.is_file() and bag.suffix in (".mcap", ".db3"):
        bag = bag.parent
    if not bag.exists():
        raise BagError(f"no bag at {bag}: the path does not exist")
    if not bag.is_dir():
        raise BagError(f"{bag} is not a bag directory")
    files = _storage_files(bag)
    if not files:
        raise BagError(f"{bag}: nothing to reindex: no .mcap or .db3 file in it")
    if len(files) > 1:
        raise BagError(f"{bag}: {len(files)} storage files ({', '.join(f.name for f in files)});"
                       " only single-file bags are reindexed")
    src = files[0]
    custom = _old_custom_data(bag)
    if src.suffix == ".db3":
        return _reindex_sqlite(bag, src, custom)

    tmp_parent = bag / ".reindex.tmp"
    shutil.rmtree(tmp_parent, ignore_errors=True)
    tmp_parent.mkdir()
    tmp = tmp_parent / src.stem
    w = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    schemas, conns, counts = {}, {}, {}
    ts = typestore()
    try:
        w.open()

        def on_schema(sid, name, enc, data):
            schemas[sid] = (name, enc, data)

        def on_channel(cid, sid, topic, enc, meta):
            if cid in conns:
                return
            name, _, data = schemas.get(sid, (None, None, ""))
            if name is None:
                return                       # schema lost with a damaged chunk
            msgdef = data or (ts.generate_msgdef(name, ros_version=2)[0]
                              if name in ts.fielddefs else "")
            conns[cid] = w.add_connection(topic, name, msgdef=msgdef,
                                          rihs01=_digest(name, msgdef),
                                          serialization_format=enc or "cdr",
                                          offered_qos_profiles=get_qos(meta))
            counts.setdefault(topic, 0)

        def on_message(cid, t, data):
            c = conns.get(cid)
            if c is not None:
                w.write(c, t, data)
                counts[c.topic] += 1

        scan = scan_mcap(src, on_schema, on_channel, on_message)
        meta = scan["metadata"].get("rosbag2", {}).get("serialized_metadata")
        if meta and not custom:
            try:
                from ruamel.yaml import YAML
                doc = YAML(typ="safe").load(meta)
                custom = {str(k): str(v) for k, v in (doc.get("custom_data") or {}).items()}
            except Exception:  # noqa: BLE001
                pass
        for k, v in custom.items():
            w.set_custom_data(k, v)
        w.set_custom_data("reindexed_by", "rotor_record --reindex")
        w.close()
        os.replace(tmp / src.name, src)
        os.replace(tmp / "metadata.yaml", bag / "metadata.yaml")
    except BagError:
        raise
    except Exception as e:  # noqa: BLE001
        raise BagError(f"{bag}: reindexing failed: {_one_line(e)}") from None
    finally:
        shutil.rmtree(tmp_parent, ignore_errors=True)
    res = ReindexResult(bag, "mcap", counts, True, max(0, scan["size"] - scan["end"]),
                        scan["bad_chunks"], scan["footer"])
    if log:
        log(res.line())
    return res


def _reindex_sqlite(bag: Path, src: Path, custom: dict) -> ReindexResult:
    import sqlite3
    from io import StringIO

    from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
    from ruamel.yaml import YAML
    try:
        db = sqlite3.connect(f"file:{src}", uri=True)     # rolls back a hot journal
        topics = db.execute("SELECT id, name, type, serialization_format, "
                            "offered_qos_profiles, type_description_hash FROM topics "
                            "ORDER BY id").fetchall()
        counts = dict(db.execute("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id"))
        t0, t1, n = db.execute("SELECT MIN(timestamp), MAX(timestamp), COUNT(*) "
                               "FROM messages").fetchone()
        db.close()
    except sqlite3.Error as e:
        raise BagError(f"{bag}: cannot read {src.name}: {_one_line(e)}") from None
    t0, t1 = (int(t0), int(t1)) if n else (2**63 - 1, 0)
    dur = max(0, t1 - t0)
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    custom = dict(custom, reindexed_by="rotor_record --reindex")
    doc = {"rosbag2_bagfile_information": {
        "version": 9, "storage_identifier": "sqlite3", "relative_file_paths": [src.name],
        "duration": {"nanoseconds": dur}, "starting_time": {"nanoseconds_since_epoch": t0},
        "message_count": int(n),
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": mt, "serialization_format": fmt,
                                "offered_qos_profiles": dump_qos_v9(parse_qos(q or [])),
                                "type_description_hash": h},
             "message_count": int(counts.get(tid, 0))}
            for tid, name, mt, fmt, q, h in topics],
        "compression_format": "", "compression_mode": "",
        "files": [{"path": src.name, "starting_time": {"nanoseconds_since_epoch": t0},
                   "duration": {"nanoseconds": dur}, "message_count": int(n)}],
        "custom_data": custom, "ros_distro": "rosbags"}}
    text = StringIO()
    yaml.dump(doc, text)
    tmp = bag / "metadata.yaml.tmp"
    tmp.write_text(text.getvalue())
    os.replace(tmp, bag / "metadata.yaml")
    return ReindexResult(bag, "sqlite3", {name: int(counts.get(tid, 0))
                                          for tid, name, *_ in topics}, False)


# ------------------------------------------------------------------------------ reading
class BagMessage(NamedTuple):
    """One message of a bag: topic, type, bag time (ns) and the decoded message (or CDR
    bytes when read with ``raw=True``)."""

    topic: str
    msgtype: str
    t_ns: int
    msg: object


@dataclass(frozen=True)
class TopicSummary:
    topic: str
    msgtype: str
    count: int
    offered_qos: tuple = ()

    @property
    def qos(self) -> str:
        return qos_summary(self.offered_qos)


@dataclass(frozen=True)
class BagInfo:
    path: Path
    storage: str
    topics: dict                      # topic -> TopicSummary
    message_count: int
    start_ns: int                     # first message (0 if empty)
    end_ns: int                       # last message (0 if empty)
    custom_data: dict = field(default_factory=dict)
    files: tuple = ()
    size_bytes: int = 0

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9 if self.message_count else 0.0

    @property
    def counts(self) -> dict:
        return {t: s.count for t, s in self.topics.items()}


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _resolve(path) -> Path:
    p = Path(path)
    if not p.exists():
        raise BagError(f"no bag at {p}: the path does not exist")
    if p.is_file() and p.suffix in (".mcap", ".db3") and (p.parent / "metadata.yaml").is_file():
        return p.parent                      # a storage file of a bag directory
    if p.is_file() and p.name == "metadata.yaml":
        return p.parent
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        if any(p.glob("*/metadata.yaml")):
            raise BagError(f"{p} is a directory of bags, not a bag: name one of "
                           + ", ".join(sorted(d.parent.name for d in p.glob("*/metadata.yaml"))))
        if _storage_files(p):
            raise BagError(f"{p}: no metadata.yaml in it (the recording did not end "
                           f"cleanly?): run `rotor_record --reindex {p}` to rebuild it")
        raise BagError(f"{p} is not a rosbag2 bag: no metadata.yaml in it")
    if p.is_file() and p.suffix not in (".mcap", ".db3"):
        raise BagError(f"{p} is not a rosbag2 bag (expected a bag directory, .mcap or .db3)")
    return p


class BagReader:
    """A rosbag2 bag opened for reading (context manager).

    Raises :class:`BagError` (one line) for a missing path, a truncated or corrupt bag,
    (``require_rotor_topics``) a bag without any of :data:`ROTOR_TOPICS`, and
    (``strict_types``) a connection whose type is neither a ROS 2 Jazzy standard type
    nor a ``sh60_rotor`` record type and is not defined in the bag, and
    (``check_rotor_types``, default: as ``require_rotor_topics``) a rotor topic recorded
    with another type than :data:`ROTOR_TOPICS` gives it. A bag whose recording did not
    end cleanly (no ``metadata.yaml``, an MCAP file without footer) is refused with a
    hint to run ``rotor_record --reindex BAG`` (:func:`reindex`); it is not modified here.
    """

    def __init__(self, path, *, require_rotor_topics: bool = True, strict_types: bool = True,
                 check_rotor_types: bool | None = None):
        self.path = _resolve(path)
        self.require_rotor_topics = require_rotor_topics
        self.check_rotor_types = (require_rotor_topics if check_rotor_types is None
                                  else check_rotor_types)
        self.strict_types = strict_types
        self._reader = None
        self._stores = {}
        self.info: BagInfo | None = None

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
        return False

    def open(self):
        from rosbags.rosbag2 import Reader

        try:
            r = Reader(self.path)
            r.open()
        except Exception as e:  # noqa: BLE001 - rosbags raises many kinds here
            hint = (f"; run `rotor_record --reindex {self.path}` to recover what is complete"
                    if self.path.is_dir() and _storage_files(self.path) else "")
            raise BagError(f"{self.path}: not a readable bag (truncated or corrupt?): "
                           f"{_one_line(e)}{hint}") from None
        self._reader = r
        try:
            self._check(r)
        except BaseException:
            self.close()
            raise
        return self

    def close(self):
        if self._reader is not None:
            try:
                self._reader.close()
            except Exception:  # noqa: BLE001
                pass
            self._reader = None

    def _store_for(self, conn):
        """The typestore that decodes ``conn`` (ours, or one built from the bag's own
        definition when ours lacks the type or differs from the recorded one)."""
        from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

        ts = typestore()
        if conn.msgtype in ts.fielddefs:
            if not conn.digest or ts.hash_rihs01(conn.msgtype) == conn.digest:
                return ts
        fmt = getattr(conn.msgdef.format, "name", "NONE")
        data = conn.msgdef.data if conn.msgdef else ""
        if fmt == "NONE" or not data.strip():
            return None
        try:
            own = get_typestore(Stores.EMPTY)
            if fmt == "MSG":
                own.register(get_types_from_msg(data, conn.msgtype))
            else:
                own.register(get_types_from_idl(data))
            if conn.msgtype not in own.fielddefs:
                return None
            return own
        except Exception:  # noqa: BLE001 - an unparsable embedded definition
            return None

    def _check(self, r):
        conns = r.connections
        for c in conns:
            store = self._store_for(c)
            if store is None and self.strict_types:
                ours = c.msgtype.startswith(PACKAGE + "/")
                why = (f"not one of the package's record types ({', '.join(CUSTOM_TYPE_NAMES)})"
                       if ours else "not a ROS 2 Jazzy standard type nor a sh60_rotor type")
                raise BagError(f"{self.path}: unknown message type {c.msgtype!r} on topic "
                               f"{c.topic} ({why}, and the bag carries no definition)")
            self._stores[c.id] = store
        topics = {}
        for c in conns:
            prev = topics.get(c.topic)
            q = tuple(getattr(c.ext, "offered_qos_profiles", ()) or ())
            if prev is None:
                topics[c.topic] = TopicSummary(c.topic, c.msgtype, c.msgcount, q)
            else:
                topics[c.topic] = TopicSummary(c.topic, prev.msgtype, prev.count + c.msgcount,
                                               prev.offered_qos or q)
        if self.check_rotor_types:
            wrong = [f"{t} is {s.msgtype} (expected {ROTOR_TOPICS[t]})"
                     for t, s in topics.items() if t in ROTOR_TOPICS
                     and s.msgtype != ROTOR_TOPICS[t]]
            if wrong:
                raise BagError(f"{self.path}: wrong message type on rotor topic(s): "
                               + "; ".join(wrong))
        if self.require_rotor_topics and not set(topics) & set(ROTOR_TOPICS):
            listed = ", ".join(sorted(topics)) or "none"
            raise BagError(f"{self.path}: no rotor topics in the bag (expected "
                           f"{', '.join(ROTOR_TOPICS)}; it has: {listed})")
        count = r.message_count
        start = r.start_time if count else 0
        end = (r.end_time - 1) if count else 0
        storage = "sqlite3" if any(self.path.glob("*.db3")) or self.path.suffix == ".db3" \
            else "mcap"
        files = tuple(sorted(f.name for f in (self.path.iterdir() if self.path.is_dir()
                                              else [self.path])))
        size = sum(f.stat().st_size for f in (self.path.iterdir() if self.path.is_dir()
                                              else [self.path]) if f.is_file())
        meta = getattr(r.storage, "metadata", None)
        custom = dict(getattr(meta, "custom", None) or {}) if meta is not None else {}
        self.info = BagInfo(self.path, storage, topics, count, start, end, custom, files, size)

    @property
    def topics(self) -> dict:
        return self.info.topics

    def messages(self, topics: Iterable[str] | None = None, *, raw: bool = False,
                 start_ns: int | None = None, stop_ns: int | None = None
                 ) -> Iterator[BagMessage]:
        """Messages of ``topics`` (default all) in bag-time order: ``BagMessage(topic,
        msgtype, t_ns, msg)``; ``raw``: ``msg`` is the CDR ``bytes``. ``stop_ns`` excluded."""
        if self._reader is None:
            raise BagError(f"{self.path}: bag is not open")
        wanted = None if topics is None else set(topics)
        conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        it = self._reader.messages(connections=conns, start=start_ns, stop=stop_ns)
        while True:
            try:
                conn, t, data = next(it)
            except StopIteration:
                return
            except Exception as e:  # noqa: BLE001 - corrupt chunk, truncated db, ...
                raise BagError(f"{self.path}: bag is corrupt (reading failed): "
                               f"{_one_line(e)}") from None
            if raw:
                yield BagMessage(conn.topic, conn.msgtype, t, bytes(data))
                continue
            store = self._stores.get(conn.id)
            if store is None:
                raise BagError(f"{self.path}: cannot decode {conn.msgtype} on {conn.topic}")
            try:
                msg = deserialize_cdr(data, conn.msgtype, store)
            except Exception as e:  # noqa: BLE001
                raise BagError(f"{self.path}: corrupt {conn.msgtype} message on {conn.topic} "
                               f"at t={t} ns: {_one_line(e)}") from None
            yield BagMessage(conn.topic, conn.msgtype, t, msg)


def read_bag(path, topics: Iterable[str] | None = None, *, raw: bool = False,
             require_rotor_topics: bool = True, start_ns: int | None = None,
             stop_ns: int | None = None) -> Iterator[BagMessage]:
    """Messages of a bag in bag-time order (see :meth:`BagReader.messages`). The bag is
    checked (and :class:`BagError` raised) on the first ``next()``."""
    with BagReader(path, require_rotor_topics=require_rotor_topics) as r:
        yield from r.messages(topics, raw=raw, start_ns=start_ns, stop_ns=stop_ns)


def bag_info(path, *, require_rotor_topics: bool = False) -> BagInfo:
    """Topics, types, counts, QoS, time span and size of a bag (checks it opens)."""
    with BagReader(path, require_rotor_topics=require_rotor_topics) as r:
        return r.info


def to_plain(msg):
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


# ------------------------------------------------------------------------------ ground truth
# the records, the keys and the parser: rotor_sim.truth (one codec for the node and here)
from .truth import (  # noqa: E402,F401
    FaultTruth,
    GroundTruth,
    TruthSegment,
    is_truth_status,
    parse_truth_status,
)


def truth_from_diagnostics(arrays: Iterable) -> GroundTruth:
    """Ground truth from DiagnosticArray messages (rosbags or rclpy objects, in time
    order) or ``BagMessage``s of ``/diagnostics``; statuses other than a sim's ground truth
    (matched by task, :func:`rotor_sim.truth.is_truth_status`: old ``rotor_sim: ground
    truth`` and new ``rotor_sim_node: ground truth`` alike; e.g. HUMS verdicts) are ignored."""
    segs = []
    for a in arrays:
        if isinstance(a, BagMessage):
            a = a.msg
        t = stamp_ns(a) or 0
        for s in a.status:
            if not is_truth_status(s.name):
                continue
            seg = parse_truth_status(s, t)
            last = segs[-1] if segs else None
            if last is not None and (last.configuration, last.start_ns, last.faults) == \
                    (seg.configuration, seg.start_ns, seg.faults):
                continue
            segs.append(seg)
    segs.sort(key=lambda s: s.start_ns)
    return GroundTruth(tuple(segs))


def ground_truth(source) -> GroundTruth:
    """The sim's ground truth of a bag (path) or of DiagnosticArray messages.

    Raises :class:`BagError` when a bag has no ground-truth status (task ``ground truth``)."""
    if isinstance(source, (str, os.PathLike)):
        truth = truth_from_diagnostics(read_bag(source, [DIAGNOSTICS]))
        if not truth.segments:
            raise BagError(f"{source}: no '{TRUTH_STATUS}' status on {DIAGNOSTICS}: "
                           "not recorded from rotor_sim_node")
        return truth
    return truth_from_diagnostics(source)
