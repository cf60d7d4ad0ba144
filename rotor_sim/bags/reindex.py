"""Recovering a bag whose writer died: :func:`scan_mcap` reads the complete records of an
MCAP file, :func:`reindex` rebuilds the storage file and ``metadata.yaml``
(``rotor_record --reindex BAG``)."""
from __future__ import annotations

import hashlib
import os
import shutil
import sqlite3
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from io import StringIO
from pathlib import Path
from typing import Any

from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import decompress, get_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

from .errors import BagError, one_line
from .integrity import CrcWriter
from .reader import PathLike, storage_files
from .types import typestore

_MCAP_MAGIC = b"\x89MCAP0\r\n"
#: what ``reindex`` adds to the bag's custom_data
_REINDEXED_BY = "rotor_record --reindex"


@dataclass
class ReindexResult:
    """What :func:`reindex` recovered."""

    path: Path
    storage: str
    counts: dict[str, int]            # topic -> messages in the rebuilt bag
    rewritten: bool                   # the storage file was rebuilt from its records
    dropped_bytes: int = 0            # incomplete tail (or unreadable records) left out
    bad_chunks: int = 0               # complete chunk records that failed to decode
    bad_chunk_lines: tuple = ()       # each: position, offset, bag-time range, why
    was_complete: bool = False        # the storage file had its summary and footer

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def line(self) -> str:
        what = ("rebuilt the storage file from its complete records"
                if self.rewritten else "storage file kept")
        tail = (f", {self.dropped_bytes} bytes of an incomplete tail dropped"
                if self.dropped_bytes else "")
        bad = (f", {self.bad_chunks} damaged chunk(s) left out ("
               + "; ".join(self.bad_chunk_lines) + ")") if self.bad_chunks else ""
        return (f"{self.path}: reindexed ({self.storage}): {self.message_count} messages on "
                f"{len(self.counts)} topic(s); {what}{tail}{bad}; metadata.yaml written")


# ------------------------------------------------------------------------------ MCAP scan
Buffer = bytes | memoryview


def _u16(b: Buffer, o: int) -> int:
    return struct.unpack_from("<H", b, o)[0]


def _u32(b: Buffer, o: int) -> int:
    return struct.unpack_from("<I", b, o)[0]


def _u64(b: Buffer, o: int) -> int:
    return struct.unpack_from("<Q", b, o)[0]


def _mcap_string(b: Buffer, o: int) -> tuple[str, int]:
    n = _u32(b, o)
    if o + 4 + n > len(b):
        raise ValueError("string exceeds its record")
    return bytes(b[o + 4:o + 4 + n]).decode(), o + 4 + n


def _mcap_bytes(b: Buffer, o: int) -> tuple[bytes, int]:
    n = _u32(b, o)
    if o + 4 + n > len(b):
        raise ValueError("byte array exceeds its record")
    return bytes(b[o + 4:o + 4 + n]), o + 4 + n


def _mcap_records(buf: bytes) -> Iterator[tuple[int, memoryview]]:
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


def scan_mcap(path: PathLike, on_schema: Callable[[int, str, str, str], None],
              on_channel: Callable[[int, int, str, str, bytes], None],
              on_message: Callable[[int, int, bytes], None]) -> dict[str, Any]:
    """Read the complete records of an MCAP file front to back, also one whose writer
    was killed (no summary, no footer, a truncated last record).

    Calls ``on_schema(id, name, encoding, data)``, ``on_channel(id, schema_id, topic,
    message_encoding, metadata_bytes)`` and ``on_message(channel_id, log_time, data)`` in
    file order (a schema and a channel come before their messages). A chunk whose CRC
    does not match (or that does not decode) is left out whole. Returns ``{'footer':
    bool, 'end': offset after the last complete record, 'size': file size, 'bad_chunks':
    n, 'bad_chunk_lines': [position, offset, bag-time range and why of each],
    'metadata': {name: {key: value}}}``."""
    path = Path(path)
    size = path.stat().st_size
    out: dict[str, Any] = {"footer": False, "end": 0, "size": size, "bad_chunks": 0,
                           "bad_chunk_lines": [], "metadata": {}}
    chunk_no = 0

    def inner(op: int, body: Buffer) -> None:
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
                chunk_no += 1
                start = end = 0
                try:
                    start, end, usize, crc = struct.unpack_from("<QQQI", body, 0)
                    comp, o = _mcap_string(body, 28)
                    csize = _u64(body, o)
                    raw = decompress(bytes(body[o + 8:o + 8 + csize]), comp, usize, crc)
                    recs = list(_mcap_records(raw))
                except Exception as e:  # noqa: BLE001 - a damaged chunk: skip it
                    out["bad_chunks"] += 1
                    out["bad_chunk_lines"].append(
                        f"chunk {chunk_no} at offset {pos}, bag time {start * 1e-9:.6f}-"
                        f"{end * 1e-9:.6f} s: {one_line(e)}")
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


# ------------------------------------------------------------------------------ rebuild
def _digest(msgtype: str, msgdef: str) -> str:
    """RIHS01 hash of a recorded type: ours when our definition is the recorded one,
    else one computed from the recorded definition (a stable stand-in when it cannot)."""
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


def _custom_data(doc: Any) -> dict[str, str]:
    return {str(k): str(v) for k, v in (doc.get("custom_data") or {}).items()}


def _old_custom_data(bag: Path) -> dict[str, str]:
    try:
        doc = YAML(typ="safe").load((bag / "metadata.yaml").read_text())
        return _custom_data(doc["rosbag2_bagfile_information"])
    except Exception:  # noqa: BLE001 - missing or invalid metadata
        return {}


def reindex(path: PathLike, *, log: Callable[[str], object] | None = None) -> ReindexResult:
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
    bag = Path(path)
    if bag.is_file() and bag.suffix in (".mcap", ".db3"):
        bag = bag.parent
    if not bag.exists():
        raise BagError(f"no bag at {bag}: the path does not exist")
    if not bag.is_dir():
        raise BagError(f"{bag} is not a bag directory")
    files = storage_files(bag)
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
    w = CrcWriter(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    schemas: dict[int, tuple[str, str, str]] = {}
    conns: dict[int, Connection] = {}
    counts: dict[str, int] = {}
    ts = typestore()
    try:
        w.open()

        def on_schema(sid: int, name: str, enc: str, data: str) -> None:
            schemas[sid] = (name, enc, data)

        def on_channel(cid: int, sid: int, topic: str, enc: str, meta: bytes) -> None:
            if cid in conns or sid not in schemas:
                return                       # a duplicate, or schema lost with a bad chunk
            name, _, data = schemas[sid]
            msgdef = data or (ts.generate_msgdef(name, ros_version=2)[0]
                              if name in ts.fielddefs else "")
            conns[cid] = w.add_connection(topic, name, msgdef=msgdef,
                                          rihs01=_digest(name, msgdef),
                                          serialization_format=enc or "cdr",
                                          offered_qos_profiles=get_qos(meta))
            counts.setdefault(topic, 0)

        def on_message(cid: int, t: int, data: bytes) -> None:
            c = conns.get(cid)
            if c is not None:
                w.write(c, t, data)
                counts[c.topic] += 1

        scan = scan_mcap(src, on_schema, on_channel, on_message)
        meta = scan["metadata"].get("rosbag2", {}).get("serialized_metadata")
        if meta and not custom:
            try:
                custom = _custom_data(YAML(typ="safe").load(meta))
            except Exception:  # noqa: BLE001
                pass
        for k, v in custom.items():
            w.set_custom_data(k, v)
        w.set_custom_data("reindexed_by", _REINDEXED_BY)
        w.close()
        os.replace(tmp / src.name, src)
        os.replace(tmp / "metadata.yaml", bag / "metadata.yaml")
    except BagError:
        raise
    except Exception as e:  # noqa: BLE001
        raise BagError(f"{bag}: reindexing failed: {one_line(e)}") from None
    finally:
        shutil.rmtree(tmp_parent, ignore_errors=True)
    res = ReindexResult(bag, "mcap", counts, True, max(0, scan["size"] - scan["end"]),
                        scan["bad_chunks"], tuple(scan["bad_chunk_lines"]), scan["footer"])
    if log:
        log(res.line())
    return res


def _reindex_sqlite(bag: Path, src: Path, custom: dict[str, str]) -> ReindexResult:
    """sqlite3: count the committed messages, write ``metadata.yaml`` (db left as is)."""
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
        raise BagError(f"{bag}: cannot read {src.name}: {one_line(e)}") from None
    t0, t1 = (int(t0), int(t1)) if n else (2**63 - 1, 0)
    dur = max(0, t1 - t0)
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    custom = dict(custom, reindexed_by=_REINDEXED_BY)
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

