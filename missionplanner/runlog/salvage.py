"""The salvage reader: what a damaged log still holds, record by record."""

from __future__ import annotations

import io
import struct
import zlib
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Header, Message, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import MCAP0_MAGIC as _MAGIC

from missionplanner.runlog.model import _decode, _Decoded


def _read_salvage(data: bytes) -> tuple[_Decoded, list[str], dict[str, int] | None]:
    """Every message that can still be read, record by record; a damaged chunk is skipped by its length.
    Returns the messages, the problems met (with byte offsets) and, when the summary is intact, the
    message count per topic the file should hold.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from missionplanner.runlog import RunLogWriter
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = pathlib.Path(tmp.name) / "run.mcap"
    >>> with RunLogWriter(path) as log:
    ...     log.log_selection(method="knee", index=2)
    >>> data = path.read_bytes()
    >>> messages, problems, expected = _read_salvage(data)
    >>> {topic: len(m) for topic, m in messages.items()}, problems, expected
    ({'/run/selection': 1, '/run/status': 1}, [], {'/run/selection': 1, '/run/status': 1})

    Cut inside its only chunk, the file keeps no message and no summary to count the lost ones:

    >>> messages, problems, expected = _read_salvage(data[:300])
    >>> messages, expected
    ({}, None)
    >>> problems  # doctest: +ELLIPSIS
    ['record at byte ... (opcode 0x06) runs past the end of the file (truncated, or a corrupt length)']
    >>> tmp.cleanup()
    """
    out: _Decoded = {}
    problems: list[str] = []
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    expected: dict[str, int] | None = None
    if not data.startswith(_MAGIC):
        return out, ["bad magic at byte 0"], None
    try:  # an intact summary repeats every schema and channel, whichever chunk held them
        summary = make_reader(io.BytesIO(data)).get_summary()
        if summary is not None:
            schemas.update(summary.schemas)
            channels.update(summary.channels)
            if summary.statistics is not None:
                expected = {summary.channels[cid].topic: n
                            for cid, n in summary.statistics.channel_message_counts.items()
                            if cid in summary.channels}
    except Exception:  # noqa: BLE001 - no usable summary: rely on the records met in the data section
        pass
    orphans = 0

    def take(rec: Any, target: _Decoded) -> None:
        nonlocal orphans
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None:
                orphans += 1  # its channel record sat in a damaged chunk
                return
            _decode(schemas.get(ch.schema_id), ch, rec, target)

    readers = {0x01: Header.read, 0x03: Schema.read, 0x04: Channel.read, 0x06: Chunk.read, 0x0F: DataEnd.read}
    pos = len(_MAGIC)
    while True:
        if pos + 9 > len(data):
            problems.append(f"file ends at byte {len(data)} before the data section end (truncated)")
            break
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body_at, end = pos + 9, pos + 9 + length
        if end > len(data):
            problems.append(f"record at byte {pos} (opcode 0x{opcode:02x}) runs past the end of the file "
                            "(truncated, or a corrupt length)")
            break
        body = ReadDataStream(io.BytesIO(data[body_at:end]))
        try:
            if opcode == 0x05:  # a message outside chunks
                take(Message.read(body, length), out)
            elif opcode in readers:
                rec = readers[opcode](body)
                if isinstance(rec, Chunk):
                    found: _Decoded = {}  # all of a chunk or none of it
                    for inner in breakup_chunk(rec, validate_crc=True):
                        take(inner, found)
                    for topic, msgs in found.items():
                        out.setdefault(topic, []).extend(msgs)
                elif isinstance(rec, DataEnd):
                    if rec.data_section_crc and zlib.crc32(data[:pos]) != rec.data_section_crc:
                        problems.append("data section CRC mismatch")
                    break  # the rest is the summary: copies and indexes only
                else:
                    take(rec, out)
            elif opcode == 0x00 or opcode > 0x10:
                raise ValueError("unknown record type")
        except Exception as exc:  # noqa: BLE001 - damage inside one record: note it, go on
            problems.append(f"damaged record at byte {pos} (opcode 0x{opcode:02x}): {exc or type(exc).__name__}")
        pos = end
    if orphans:
        problems.append(f"{orphans} messages of channels whose definition was lost")
    return out, problems, expected
