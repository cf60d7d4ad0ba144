"""MCAP checksums: writing them (:class:`CrcMcapWriter`, :func:`add_crcs`) and checking them
(:func:`check_mcap`).

The MCAP format (https://mcap.dev/spec) carries three CRC-32 checksums (zlib's CRC-32, the
one of the spec); a value of 0 means "not computed":

* each Chunk record's ``uncompressed_crc``: the CRC-32 of the chunk's uncompressed
  records, i.e. of every message byte it holds;
* the Data End record's ``data_section_crc``: the CRC-32 of every byte of the file from
  the leading magic up to the Data End record (as the ``mcap`` library computes it);
* the Footer's ``summary_crc``: the CRC-32 of the summary section up to and including the
  Footer's ``summary_offset_start`` field.

rosbags 0.11.9's MCAP writer writes all three as 0 (its reader checks a non-zero chunk
CRC); :class:`CrcMcapWriter` is its storage writer with all three computed as the
records are written. :func:`check_mcap` verifies a file independently of rosbags (the
reader's check before any message is read, :class:`rotor_sim.bags.reader.BagReader`).
"""
from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionMode, StoragePlugin
from rosbags.rosbag2.storage_mcap import DECOMPRESSORS, McapWriter

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_CHUNK, OP_CHUNK_INDEX, OP_DATA_END = 0x01, 0x02, 0x06, 0x08, 0x0F
#: record header: opcode (uint8) and body length (uint64)
RECORD_HEADER = 9
#: offset of ``uncompressed_crc`` in a Chunk record's body: message_start_time,
#: message_end_time, uncompressed_size (3 x uint64) come first
CHUNK_CRC_OFFSET = 24
#: Footer record (opcode, length, summary_start, summary_offset_start, summary_crc) + magic
FOOTER_BYTES = RECORD_HEADER + 8 + 8 + 4 + len(MAGIC)
#: Data End record: opcode, length and its one field, data_section_crc (uint32)
DATA_END_BYTES = RECORD_HEADER + 4


def crc32(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """The MCAP CRC-32 (zlib's) of ``data``, continuing from ``crc``."""
    return zlib.crc32(data, crc) & 0xFFFFFFFF


# ------------------------------------------------------------------------------ writing
class _CrcFile:
    """A binary file written front to back that keeps the CRC-32 of everything written.

    :meth:`patch_at` replaces 4 bytes at an absolute offset when they are written (a chunk
    CRC known before its record is written); after :meth:`hold` the rest is kept in memory
    and written by :meth:`close` with the Data End and Footer CRCs filled in."""

    def __init__(self, f: BinaryIO) -> None:
        self._f = f
        self._pos = 0
        self._crc = 0
        self._patch: tuple[int, bytes] | None = None
        self._held: bytearray | None = None
        self._held_at = 0
        self._crc_at_hold = 0

    def write(self, data: Any) -> int:
        b = memoryview(data).cast("B")
        if self._patch is not None:
            at, value = self._patch
            if self._pos <= at < self._pos + len(b):
                k = at - self._pos
                if k + len(value) > len(b):
                    raise ValueError("a CRC field split across writes")
                patched = bytearray(b)
                patched[k:k + len(value)] = value
                b = memoryview(patched)
                self._patch = None
        n = len(b)
        if self._held is not None:
            self._held += b
        else:
            self._crc = crc32(b, self._crc)
            self._f.write(b)
        self._pos += n
        return n

    def tell(self) -> int:
        return self._pos

    def patch_at(self, offset: int, value: bytes) -> None:
        self._patch = (offset, value)

    def hold(self) -> None:
        """Keep what follows (metadata, Data End, summary, footer) until :meth:`close`."""
        self._held = bytearray()
        self._held_at = self._pos
        self._crc_at_hold = self._crc

    def flush(self) -> None:
        self._f.flush()

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        try:
            if self._held is not None:
                self._f.write(self._seal(self._held))
                self._held = None
        finally:
            self._f.close()

    def _seal(self, buf: bytearray) -> bytearray:
        """``buf`` (the file from the metadata record to its end) with the data-section
        and summary CRCs filled in."""
        base = self._held_at
        if len(buf) < FOOTER_BYTES or bytes(buf[-len(MAGIC):]) != MAGIC:
            return buf                                     # not a complete file: as it is
        foot = len(buf) - FOOTER_BYTES
        summary_start = struct.unpack_from("<Q", buf, foot + RECORD_HEADER)[0]
        data_end = summary_start - DATA_END_BYTES - base
        if data_end < 0 or buf[data_end] != OP_DATA_END:
            return buf
        data_crc = crc32(memoryview(buf)[:data_end], self._crc_at_hold)
        struct.pack_into("<I", buf, data_end + RECORD_HEADER, data_crc)
        s = summary_start - base
        summary_crc = crc32(memoryview(buf)[s:len(buf) - len(MAGIC) - 4])
        struct.pack_into("<I", buf, len(buf) - len(MAGIC) - 4, summary_crc)
        return buf


class CrcMcapWriter(McapWriter):
    """rosbags' MCAP storage writer with the chunk, data-section and summary CRC-32s
    written (the file is otherwise byte for byte rosbags')."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        # the magic and header record were written by the parent: carry them into the CRC
        self.bio.flush()
        head = self.path.read_bytes()
        crc_file = _CrcFile(self.bio)                    # type: ignore[arg-type]
        crc_file._pos, crc_file._crc = len(head), crc32(head)
        self.bio = crc_file                              # type: ignore[assignment]

    def close_chunk(self) -> None:
        bio: Any = self.bio
        with self.chunk.bio.getbuffer() as records:
            crc = crc32(records)
        bio.patch_at(bio.tell() + RECORD_HEADER + CHUNK_CRC_OFFSET, struct.pack("<I", crc))
        super().close_chunk()

    def close(self, version: int, metadata: str) -> None:
        if self.chunk.bio.tell():
            self.close_chunk()
        bio: Any = self.bio
        bio.hold()
        super().close(version, metadata)


class CrcWriter(Writer):
    """rosbags' rosbag2 :class:`~rosbags.rosbag2.Writer` whose MCAP files carry CRCs."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: CrcMcapWriter}


def add_crcs(path: str | os.PathLike[str]) -> int:
    """Fill in the zero CRCs of a complete MCAP file in place (chunks, data section,
    summary); nothing else of the file changes. Returns the number of chunk CRCs
    written. Raises ``ValueError`` for a file that is not complete or whose chunks do not
    decode (nothing is written then)."""
    p = Path(path)
    buf = bytearray(p.read_bytes())
    if bytes(buf[:8]) != MAGIC or bytes(buf[-8:]) != MAGIC or len(buf) < 8 + FOOTER_BYTES:
        raise ValueError(f"{p}: not a complete MCAP file")
    foot = len(buf) - FOOTER_BYTES
    summary_start = struct.unpack_from("<Q", buf, foot + RECORD_HEADER)[0]
    data_end = summary_start - DATA_END_BYTES
    if buf[data_end] != OP_DATA_END:
        raise ValueError(f"{p}: no Data End record before the summary")
    n = 0
    for off, op, body in _records(buf, 8, data_end):
        if op != OP_CHUNK:
            continue
        raw = _chunk_data(body)
        at = off + RECORD_HEADER + CHUNK_CRC_OFFSET
        old = struct.unpack_from("<I", buf, at)[0]
        if old not in (0, crc32(raw)):
            raise ValueError(f"{p}: chunk at offset {off} has a wrong CRC already")
        struct.pack_into("<I", buf, at, crc32(raw))
        n += 1
    struct.pack_into("<I", buf, data_end + RECORD_HEADER, crc32(memoryview(buf)[:data_end]))
    struct.pack_into("<I", buf, len(buf) - len(MAGIC) - 4,
                     crc32(memoryview(buf)[summary_start:len(buf) - len(MAGIC) - 4]))
    tmp = p.with_name(p.name + ".crc.tmp")
    tmp.write_bytes(bytes(buf))
    os.replace(tmp, p)
    return n


# ------------------------------------------------------------------------------ checking
def _records(buf: bytes | bytearray, start: int, end: int
             ) -> Iterator[tuple[int, int, memoryview]]:
    """(offset, op, body) of the records of ``buf[start:end]``; ValueError on a record
    that overruns ``end``."""
    o = start
    view = memoryview(buf)
    while o < end:
        if o + RECORD_HEADER > end:
            raise ValueError(f"record header at offset {o} overruns its section")
        op, n = buf[o], struct.unpack_from("<Q", buf, o + 1)[0]
        if o + RECORD_HEADER + n > end:
            raise ValueError(f"record at offset {o} overruns its section")
        yield o, op, view[o + RECORD_HEADER:o + RECORD_HEADER + n]
        o += RECORD_HEADER + n


def _chunk_fields(body: memoryview) -> tuple[int, int, int, int, str, memoryview]:
    """start, end, uncompressed size, CRC, compression and compressed bytes of a chunk."""
    start, end, usize, crc = struct.unpack_from("<QQQI", body, 0)
    n = struct.unpack_from("<I", body, 28)[0]
    if 32 + n + 8 > len(body):
        raise ValueError("compression name overruns the chunk")
    comp = bytes(body[32:32 + n]).decode()
    csize = struct.unpack_from("<Q", body, 32 + n)[0]
    data = body[40 + n:]
    if csize != len(data):
        raise ValueError(f"compressed size {csize} != the {len(data)} bytes of the record")
    return start, end, usize, crc, comp, data


def _chunk_data(body: memoryview) -> bytes:
    """The uncompressed records of a chunk (its size checked, not its CRC)."""
    _, _, usize, _, comp, data = _chunk_fields(body)
    if comp not in DECOMPRESSORS:
        raise ValueError(f"unknown chunk compression {comp!r}")
    raw = DECOMPRESSORS[comp](bytes(data), usize)
    if len(raw) != usize:
        raise ValueError(f"decompressed to {len(raw)} bytes, the chunk says {usize}")
    return raw


@dataclass(frozen=True)
class DamagedChunk:
    """A chunk that fails its check: its file, 1-based position among the file's chunks
    (``index`` of ``of``), file offset, bag-time range (ns, as the index gives it) and why."""

    file: Path
    index: int
    of: int
    offset: int
    start_ns: int
    end_ns: int
    reason: str

    def line(self) -> str:
        return (f"{self.file.name} chunk {self.index} of {self.of} (offset {self.offset}, "
                f"bag time {self.start_ns * 1e-9:.6f}-{self.end_ns * 1e-9:.6f} s, "
                f"{self.start_ns}-{self.end_ns} ns): {self.reason}")


@dataclass
class McapCheck:
    """What :func:`check_mcap` found in one file.

    ``chunks``: the chunks of the summary's index; ``with_crc``: those carrying a chunk
    CRC; ``damaged``: the chunks that fail (CRC mismatch, undecodable, outside the file, or
    their record disagreeing with the index); ``summary``: ``ok``, ``no crc`` or
    ``damaged: ...``; ``data_section``: ``ok``, ``no crc`` or ``mismatch``."""

    file: Path
    chunks: int = 0
    with_crc: int = 0
    damaged: list[DamagedChunk] = field(default_factory=list)
    summary: str = "ok"
    data_section: str = "ok"

    @property
    def ok(self) -> bool:
        return not self.damaged and not self.summary.startswith("damaged")

    def problems(self) -> list[str]:
        out = [] if not self.summary.startswith("damaged") else [
            f"{self.file.name}: summary (index) {self.summary}"]
        return out + [d.line() for d in self.damaged]


def check_mcap(path: str | os.PathLike[str]) -> McapCheck:
    """Check a complete MCAP file's CRCs and chunks without trusting any of them.

    The summary's CRC is checked first; each chunk the summary's index lists is then read
    from its offset, its record compared with the index (time range, sizes, compression),
    decompressed, its records' framing walked and its CRC compared (when it has one). The
    data-section CRC is compared too (``data_section``); every message byte is already
    covered by its chunk's CRC, so it names damage outside the chunks (message indexes,
    the metadata record). A file without a footer is not checked here (the reader refuses
    it and ``rotor_record --reindex`` rebuilds it)."""
    p = Path(path)
    buf = p.read_bytes()
    res = McapCheck(p)
    if len(buf) < 8 + FOOTER_BYTES or buf[-8:] != MAGIC or buf[:8] != MAGIC:
        res.summary = "damaged: no footer"
        return res
    foot = len(buf) - FOOTER_BYTES
    if buf[foot] != OP_FOOTER:
        res.summary = "damaged: no footer record"
        return res
    summary_start, _, summary_crc = struct.unpack_from("<QQI", buf, foot + RECORD_HEADER)
    if not 8 <= summary_start <= foot:
        res.summary = f"damaged: summary offset {summary_start} outside the file"
        return res
    if summary_crc == 0:
        res.summary = "no crc"
    elif crc32(buf[summary_start:len(buf) - len(MAGIC) - 4]) != summary_crc:
        res.summary = "damaged: summary CRC mismatch"
        return res
    data_end = summary_start - DATA_END_BYTES
    if data_end >= 8 and buf[data_end] == OP_DATA_END:
        data_crc = struct.unpack_from("<I", buf, data_end + RECORD_HEADER)[0]
        res.data_section = ("no crc" if data_crc == 0
                            else "ok" if crc32(buf[:data_end]) == data_crc else "mismatch")
    else:
        res.data_section = "no crc"
        data_end = summary_start
    index = []
    try:
        for _, op, body in _records(buf, summary_start, foot):
            if op == OP_CHUNK_INDEX:
                start, end, off, length = struct.unpack_from("<QQQQ", body, 0)
                n = struct.unpack_from("<I", body, 32)[0]
                o = 36 + n + 8
                cn = struct.unpack_from("<I", body, o)[0]
                comp = bytes(body[o + 4:o + 4 + cn]).decode()
                csize, usize = struct.unpack_from("<QQ", body, o + 4 + cn)
                index.append((start, end, off, length, comp, csize, usize))
    except (ValueError, struct.error, UnicodeDecodeError) as e:
        res.summary = f"damaged: {e}"
        return res
    res.chunks = len(index)
    for k, (start, end, off, length, comp, csize, usize) in enumerate(index, 1):
        def bad(reason: str, k: int = k, off: int = off, start: int = start,
                end: int = end) -> None:
            res.damaged.append(DamagedChunk(p, k, len(index), off, start, end, reason))
        if off + length > data_end or length < RECORD_HEADER or buf[off] != OP_CHUNK or \
                struct.unpack_from("<Q", buf, off + 1)[0] != length - RECORD_HEADER:
            bad("no chunk record at the indexed offset")
            continue
        body = memoryview(buf)[off + RECORD_HEADER:off + length]
        try:
            c_start, c_end, c_usize, crc, c_comp, data = _chunk_fields(body)
            if (c_start, c_end, c_usize, c_comp, len(data)) != (start, end, usize, comp,
                                                                csize):
                bad("the chunk record disagrees with the index")
                continue
            raw = _chunk_data(body)
        except Exception as e:  # noqa: BLE001 - any decoding failure is damage
            bad(f"does not decode ({type(e).__name__}: {' '.join(str(e).split())})")
            continue
        if crc:
            res.with_crc += 1
            if crc32(raw) != crc:
                bad("CRC mismatch")
                continue
        try:
            for _ in _records(raw, 0, len(raw)):
                pass
        except ValueError as e:
            bad(f"records do not frame: {e}")
    return res
