"""Walking an MCAP file record by record, going on past damage.

``mcap``'s stream reader stops at the first fault, so one flipped byte in an early chunk lost
every later frame. Here each top-level record is read on its own: a chunk whose CRC or
decompression fails is skipped by its length, and when a length itself is damaged (or the file
was cut inside a record) the walk searches forward for the next chunk whose CRC checks out.
Records inside a good chunk are handed on as ``mcap`` decodes them.
"""

from __future__ import annotations

import io
import mmap
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

MAGIC_LEN = 8
_READERS: dict[int, Any] = {
    Opcode.HEADER: Header,
    Opcode.FOOTER: Footer,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.METADATA: Metadata,
    Opcode.DATA_END: DataEnd,
    Opcode.CHUNK: Chunk,
    Opcode.MESSAGE: Message,
}
# Index and summary records carry nothing a run needs: skipped by length.
_SKIPPED = {
    Opcode.MESSAGE_INDEX, Opcode.CHUNK_INDEX, Opcode.ATTACHMENT, Opcode.ATTACHMENT_INDEX,
    Opcode.STATISTICS, Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET,
}  # fmt: skip
MAX_CHUNK_RATIO = 1000
"""A chunk claiming to inflate more than this (plus 1 MiB) is damaged, not decompressed."""


@dataclass
class ScanResult:
    complete: bool = False
    error: str = ""
    damaged: list[tuple[int, str]] = field(default_factory=list)
    """(offset, what) of each stretch skipped."""


def _decode(op: int, content: bytes) -> list[Any]:
    cls = _READERS[op]
    stream = ReadDataStream(io.BytesIO(content))
    rec = cls.read(stream, len(content)) if cls is Message else cls.read(stream)
    if isinstance(rec, Chunk):
        if rec.uncompressed_crc == 0:
            raise ValueError("chunk without CRC")
        if rec.uncompressed_size > MAX_CHUNK_RATIO * len(rec.data) + 2**20:
            raise ValueError(f"chunk claims {rec.uncompressed_size} bytes uncompressed")
        return breakup_chunk(rec, validate_crc=True)
    return [rec]


def _chunk_at(mm: mmap.mmap, pos: int, size: int) -> tuple[int, list[Any]] | None:
    if pos + 9 > size or mm[pos] != Opcode.CHUNK:
        return None
    (length,) = struct.unpack_from("<Q", mm, pos + 1)
    end = pos + 9 + length
    if end > size or length < 40:
        return None
    try:
        return end, _decode(Opcode.CHUNK, mm[pos + 9 : end])
    except Exception:  # any decoder fault means "not a chunk here"
        return None


def _resync(mm: mmap.mmap, start: int, size: int) -> tuple[int, int, list[Any]] | None:
    """The next offset >= start holding a chunk whose CRC checks out, its end and records."""
    pos = start
    while True:
        pos = mm.find(bytes([Opcode.CHUNK]), pos, size)
        if pos < 0:
            return None
        got = _chunk_at(mm, pos, size)
        if got is not None:
            return pos, got[0], got[1]
        pos += 1


def scan(path: Path, handle: Callable[[Any], None]) -> ScanResult:
    """Call ``handle(record)`` on every record that can be read, in file order."""
    res = ScanResult()
    with open(path, "rb") as fh:
        size = fh.seek(0, io.SEEK_END)
        if size <= MAGIC_LEN:
            res.error = "no records after the magic bytes"
            return res
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            pos = MAGIC_LEN
            while True:
                if pos + 9 > size:
                    res.error = res.error or ("no footer" if pos >= size else "cut inside a record")
                    break
                op = mm[pos]
                (length,) = struct.unpack_from("<Q", mm, pos + 1)
                end = pos + 9 + length
                known = op in _READERS or op in _SKIPPED
                if not known or end > size:
                    what = "cut inside a record" if known else f"unknown record type 0x{op:02x}"
                    res.error = res.error or what
                    found = _resync(mm, pos + 1, size)
                    if found is None:
                        res.damaged.append((pos, what))
                        break
                    res.damaged.append((pos, what))
                    pos, end, records = found
                    for r in records:
                        handle(r)
                    pos = end
                    continue
                if op in _SKIPPED:
                    pos = end
                    continue
                try:
                    records = _decode(op, mm[pos + 9 : end])
                except Exception as exc:  # a damaged record, whatever the fault
                    what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                    res.damaged.append((pos, what))
                    res.error = res.error or what
                    pos = end
                    continue
                for r in records:
                    handle(r)
                if op == Opcode.FOOTER:
                    res.complete = not res.damaged
                    break
                pos = end
    return res
