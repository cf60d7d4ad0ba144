"""Fill in the MCAP CRCs of existing bags in place, and prove nothing else changed.

::

    .venv/bin/python tools/add_bag_crcs.py bags/*/        # the committed dataset

For each bag (a directory with one ``.mcap`` file) whose chunks carry no CRC:
:func:`rotor_sim.bags.integrity.add_crcs` writes each chunk's ``uncompressed_crc``, the
data-section CRC and the summary CRC (4 bytes each; the messages are not rewritten, no
physics is run). It then checks, and exits 1 on any difference:

* the file has the same size and differs from the original only inside those CRC fields;
* writing the same messages again with :class:`rotor_sim.bag_io.BagWriter` (the
  connections in the bag's order with their offered QoS, the same ``custom_data``) gives
  this very file and ``metadata.yaml``, byte for byte: the bag is what the product's
  writer writes today;
* every message (topic, type, bag time, CDR bytes), every connection (topic, type,
  definition, type hash, offered QoS) and the ``custom_data`` read back identical with
  the package's reader;
* :func:`~rotor_sim.bags.integrity.check_mcap` finds every chunk with a matching CRC and
  the summary and data-section CRCs right, and the independent ``mcap`` library reads
  every message with its CRC validation on (chunks and data section).

``metadata.yaml`` is not touched.
"""
from __future__ import annotations

import argparse
import struct
import sys
import tempfile
from pathlib import Path

from rotor_sim import bag_io
from rotor_sim.bags.integrity import (
    CHUNK_CRC_OFFSET,
    DATA_END_BYTES,
    FOOTER_BYTES,
    MAGIC,
    RECORD_HEADER,
    add_crcs,
    check_mcap,
)


def _content(bag: Path) -> tuple[list, list, dict]:
    with bag_io.BagReader(bag, require_rotor_topics=False) as r:
        assert r.info is not None and r._reader is not None
        conns = [(c.id, c.topic, c.msgtype, c.msgdef.data, c.digest,
                  bag_io.qos_summary(getattr(c.ext, "offered_qos_profiles", ())))
                 for c in r._reader.connections]
        msgs = [(m.topic, m.msgtype, m.t_ns, m.msg) for m in r.messages(raw=True)]
        return msgs, conns, dict(r.info.custom_data)


def _crc_fields(data: bytes) -> set[int]:
    """Byte offsets of the file's CRC fields (chunks, Data End, Footer)."""
    out: set[int] = set()
    foot = len(data) - FOOTER_BYTES
    summary_start = struct.unpack_from("<Q", data, foot + RECORD_HEADER)[0]
    data_end = summary_start - DATA_END_BYTES
    o = 8
    while o < data_end:
        op, n = data[o], struct.unpack_from("<Q", data, o + 1)[0]
        if op == 0x06:
            out.update(range(o + RECORD_HEADER + CHUNK_CRC_OFFSET,
                             o + RECORD_HEADER + CHUNK_CRC_OFFSET + 4))
        o += RECORD_HEADER + n
    out.update(range(data_end + RECORD_HEADER, data_end + RECORD_HEADER + 4))
    out.update(range(len(data) - len(MAGIC) - 4, len(data) - len(MAGIC)))
    return out


def _rewritten(bag: Path, tmp: Path) -> tuple[bytes, bytes]:
    """The storage file and metadata.yaml BagWriter writes for the bag's messages."""
    out = tmp / bag.name
    with bag_io.BagReader(bag, require_rotor_topics=False) as r, \
            bag_io.BagWriter(out, custom_data=r.info.custom_data if r.info else None) as w:
        assert r._reader is not None
        for c in r._reader.connections:
            w.add_topic(c.topic, c.msgtype, list(getattr(c.ext, "offered_qos_profiles", ())))
        for m in r.messages(raw=True):
            w.write(m.topic, m.msg, m.t_ns)
    return (out / f"{bag.name}.mcap").read_bytes(), (out / "metadata.yaml").read_bytes()


def _independent(f: Path) -> int:
    from mcap.reader import make_reader
    with f.open("rb") as fh:
        return sum(1 for _ in make_reader(fh, validate_crcs=True).iter_messages())


def process(bag: Path) -> list[str]:
    """Add the CRCs of one bag and check it; the problems found (empty: all good)."""
    (f,) = sorted(bag.glob("*.mcap"))
    before = f.read_bytes()
    if check_mcap(f).with_crc:
        print(f"{bag.name:<24} has chunk CRCs already; left as it is")
        return []
    msgs, conns, custom = _content(bag)
    meta = (bag / "metadata.yaml").read_bytes()
    n = add_crcs(f)
    after = f.read_bytes()
    problems = []
    if len(after) != len(before):
        problems.append(f"{f}: size changed {len(before)} -> {len(after)}")
    else:
        changed = {i for i, (a, b) in enumerate(zip(before, after)) if a != b}
        outside = changed - _crc_fields(after)
        if outside:
            problems.append(f"{f}: {len(outside)} byte(s) changed outside the CRC fields")
    if _content(bag) != (msgs, conns, custom):
        problems.append(f"{bag}: messages, connections or custom_data differ")
    if (bag / "metadata.yaml").read_bytes() != meta:
        problems.append(f"{bag}: metadata.yaml changed")
    c = check_mcap(f)
    if not (c.ok and c.with_crc == c.chunks == n and c.summary == "ok"
            and c.data_section == "ok"):
        problems.append(f"{f}: check after: {c}")
    with tempfile.TemporaryDirectory() as tmp:
        if _rewritten(bag, Path(tmp)) != (after, meta):
            problems.append(f"{bag}: BagWriter writes another file for these messages")
    if _independent(f) != len(msgs):
        problems.append(f"{f}: the mcap library reads another message count")
    print(f"{bag.name:<24} {len(msgs):>6} messages, {len(conns)} connections, {n} chunk "
          f"CRCs + data section + summary; {'OK' if not problems else 'FAILED'}")
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bags", nargs="+", type=Path, help="bag directories")
    args = ap.parse_args(argv)
    problems = [p for bag in args.bags for p in process(bag)]
    for p in problems:
        print(p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
