"""MCAP files that rosbags cannot be trusted with: check a summary, read a damaged file front to back.

:func:`check` decides, cheaply and before any message is read, whether the summary section of
an MCAP describes its data section (then rosbags' reader, which trusts the summary, gets every
message). :func:`survey` and :func:`read` read a file front to back instead, with the ``mcap``
library's record parsers, keeping every intact chunk. Files are only ever opened for reading.
"""

from __future__ import annotations

import heapq
import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Iterator, Optional

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Header, McapRecord, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, get_chunk_data_stream
from mcap.summary import Summary

__all__ = ["ChannelInfo", "ChunkLoss", "Survey", "Unreadable", "Verdict", "check", "read",
           "survey"]

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")               # opcode, record length
_CHUNK_HEAD = struct.Struct("<QQQII")      # start, end, uncompressed size, crc, compression length
_INDEX_HEAD = struct.Struct("<HI")         # message index: channel id, length of its entries
_FOOTER_SIZE = 9 + 20 + len(MAGIC)
_SKIPPED = {Opcode.HEADER, Opcode.MESSAGE_INDEX, Opcode.CHUNK_INDEX, Opcode.ATTACHMENT,
            Opcode.ATTACHMENT_INDEX, Opcode.STATISTICS, Opcode.METADATA,
            Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET}


class Unreadable(Exception):
    """Nothing of the file can be read (not an MCAP, empty, no header)."""


class _Damaged(Exception):
    """The data section is damaged where the check had to read it."""


@dataclass
class ChunkLoss:
    """A chunk (or part of one) that could not be read."""

    file: str
    offset: int
    reason: str
    start_ns: Optional[int] = None
    end_ns: Optional[int] = None
    kept: int = 0

    def describe(self) -> str:
        """One line for a person: where, which log times, why, what was kept."""
        span = ""
        if self.start_ns is not None and self.end_ns is not None:
            span = f", log time {self.start_ns} .. {self.end_ns} ns"
        kept = f"; {self.kept} messages before the damage kept" if self.kept else ""
        return f"{self.file}: chunk at byte {self.offset}{span}: {self.reason}{kept}"


@dataclass(frozen=True)
class ChannelInfo:
    """A channel as the data section declares it, with its schema's name as the message type."""

    id: int
    topic: str
    msgtype: str
    encoding: str


def _open(path: Path) -> tuple[BinaryIO, int, int, str]:
    """Open an MCAP file: (file, size, offset of the first data record, profile).

    Raises:
        Unreadable: no such readable file, or not an MCAP with a header record.
    """
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise Unreadable(f"cannot open: {exc.strerror}") from None
    try:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise Unreadable("the file is empty (0 bytes); nothing to read")
        if f.read(len(MAGIC)) != MAGIC:
            raise Unreadable("not an MCAP file (it does not start with the MCAP magic)")
        head = f.read(_HEAD.size)
        if len(head) < _HEAD.size or head[0] != Opcode.HEADER:
            raise Unreadable("MCAP magic but no header record; nothing to read")
        length = _HEAD.unpack(head)[1]
        data_start = len(MAGIC) + _HEAD.size + length
        if data_start > size:
            raise Unreadable("the MCAP header record is cut off; nothing to read")
        record = _parse(head + f.read(length))
        profile = record.profile if isinstance(record, Header) else ""
        return f, size, data_start, profile
    except BaseException:
        f.close()
        raise


def _parse(record: bytes) -> Optional[McapRecord]:
    """One whole record (opcode, length, body) parsed by the mcap library."""
    return next(iter(StreamReader(io.BytesIO(record), skip_magic=True, emit_chunks=True).records),
                None)


def _head(f: BinaryIO, pos: int, end: int) -> tuple[int, int]:
    """(opcode, length) of the record at ``pos``, or (-1, 0) when fewer than 9 bytes remain."""
    f.seek(pos)
    head = f.read(_HEAD.size) if pos + _HEAD.size <= end else b""
    return _HEAD.unpack(head) if len(head) == _HEAD.size else (-1, 0)


def _chunk_records(chunk: Chunk, messages: bool = True) -> tuple[list[McapRecord], str]:
    """The schema, channel and (if ``messages``) message records of a chunk, and what was wrong
    with it ("" when the chunk is intact). The chunk's CRC is checked.

    A record with an opcode that does not belong in a chunk is skipped by its length, as rosbags
    and mcap skip it, and reported; a record whose framing is broken ends the chunk there (the
    records before it are kept).
    """
    if chunk.compression not in ("", "zstd", "lz4"):
        return [], f"unsupported chunk compression {chunk.compression!r}"
    try:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    except CRCValidationError:
        return [], "CRC mismatch (the chunk's bytes are damaged)"
    except Exception as exc:  # any decompressor error means the chunk is damaged
        return [], f"cannot decompress ({type(exc).__name__}: {exc})"
    if size != chunk.uncompressed_size:
        return [], f"decompressed to {size} bytes, expected {chunk.uncompressed_size}"
    out: list[McapRecord] = []
    skipped: list[str] = []
    try:
        while stream.count < size:
            at = stream.count
            opcode, length = stream.read1(), stream.read8()
            body = stream.count
            if body + length > size or (opcode == Opcode.MESSAGE and length < 22):
                raise ValueError(f"record at chunk byte {at} has a bad length")
            if opcode == Opcode.MESSAGE and messages:
                out.append(Message.read(stream, length))
            elif opcode == Opcode.SCHEMA:
                out.append(Schema.read(stream))
            elif opcode == Opcode.CHANNEL:
                out.append(Channel.read(stream))
            elif opcode != Opcode.MESSAGE and opcode < 0x80:
                skipped.append(f"{opcode:#04x} at chunk byte {at}")
            used = stream.count - body
            if used > length:
                raise ValueError(f"record at chunk byte {at} runs past its length")
            stream.read(length - used)
    except Exception as exc:  # a record that does not parse is damage, whatever the parser says
        return out, f"damaged record inside the chunk ({exc})"
    if skipped:
        return out, f"damaged record inside the chunk (opcode {', '.join(skipped)}; skipped)"
    return out, ""


def _read_chunk(f: BinaryIO, offset: int, messages: bool = True) -> tuple[
        Optional[Chunk], list[McapRecord], str]:
    """(chunk, its records, why reading stopped early) for the chunk record at ``offset``."""
    opcode, length = _head(f, offset, offset + _HEAD.size)
    record = f.read(length) if opcode == Opcode.CHUNK else b""
    if len(record) != length or opcode != Opcode.CHUNK:
        return None, [], "no complete chunk record at this offset"
    try:
        chunk = _parse(_HEAD.pack(opcode, length) + record)
    except Exception as exc:
        return None, [], f"chunk header damaged ({exc})"
    if not isinstance(chunk, Chunk):
        return None, [], "chunk header damaged"
    return (chunk, *_chunk_records(chunk, messages))


# -- the check ------------------------------------------------------------------------------------

@dataclass
class Verdict:
    """What :func:`check` found.

    Attributes:
        trusted: the summary describes the data section and every message lies in an indexed
            chunk: a reader that trusts the summary (rosbags) gets every message.
        reason: why not; when trusted, damage found outside the indexed chunks (what lay
            there, if anything, is lost); "" if none.
        damaged: the file is damaged (cut off, a summary that disagrees with the data); False
            for a file that is only outside what rosbags reads (unindexed, unchunked).
        channels: the summary's channels, by id (when trusted).
        counts: messages per channel id that the indexed chunks hold (when trusted).
        span: first and last log time of the indexed chunks (when trusted).
    """

    trusted: bool
    reason: str = ""
    damaged: bool = False
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    span: Optional[tuple[int, int]] = None


@dataclass
class _Walked:
    """The data section as its records' headers tell it."""

    chunks: dict[int, tuple] = field(default_factory=dict)      # offset -> header fields
    indexes: dict[int, dict[int, tuple[int, int, int]]] = field(default_factory=dict)
    loose: list[McapRecord] = field(default_factory=list)       # schemas/channels outside chunks
    loose_messages: int = 0
    broken: str = ""


def _walk_record(f: BinaryIO, pos: int, end: int, walked: _Walked, chunk: Optional[int]) -> int:
    """Read the header of the record at ``pos`` into ``walked``; return the next position, or -1
    at the end of the data section. ``chunk`` is the offset of the chunk the message indexes
    that follow belong to."""
    opcode, length = _head(f, pos, end)
    if opcode < 0 or pos + _HEAD.size + length > end:
        walked.broken = f"the record at byte {pos} runs past the data section"
        return -1
    if opcode == Opcode.DATA_END:
        return -1
    if opcode == Opcode.CHUNK:
        body = f.read(_CHUNK_HEAD.size)
        start, stop, usize, crc, clen = _CHUNK_HEAD.unpack(body)
        tail = f.read(clen + 8)
        if len(tail) != clen + 8:
            walked.broken = f"the chunk at byte {pos} is cut off"
            return -1
        walked.chunks[pos] = (_HEAD.size + length, start, stop, usize,
                              tail[:clen].decode("utf-8", "replace"),
                              struct.unpack_from("<Q", tail, clen)[0])
        walked.indexes[pos] = {}
    elif opcode == Opcode.MESSAGE_INDEX and chunk is not None:
        channel, entries = _INDEX_HEAD.unpack(f.read(_INDEX_HEAD.size))
        walked.indexes[chunk][channel] = (pos, entries // 16, _HEAD.size + length)
    elif opcode == Opcode.MESSAGE:
        walked.loose_messages += 1
    elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
        walked.loose.append(_parse(_HEAD.pack(opcode, length) + f.read(length)))
    elif opcode == 0 or Opcode.DATA_END < opcode < 0x80 or opcode == Opcode.FOOTER:
        walked.broken = f"invalid record opcode {opcode:#04x} at byte {pos}"
        return -1
    return pos + _HEAD.size + length


def _known_records(summary: Summary) -> dict[int, tuple[int, int, int, int]]:
    """The records the chunk index places in the data section: {offset: (chunk offset, channel
    id, message count, record size)}, channel id -1 for the chunks themselves."""
    out = {}
    for ci in summary.chunk_indexes:
        out[ci.chunk_start_offset] = (ci.chunk_start_offset, -1, 0, ci.chunk_length)
        ends = sorted((at, cid) for cid, at in ci.message_index_offsets.items())
        stops = [at for at, _ in ends[1:]] + [
            ci.chunk_start_offset + ci.chunk_length + ci.message_index_length]
        for (at, cid), stop in zip(ends, stops):
            out[at] = (ci.chunk_start_offset, cid, max(0, stop - at - 15) // 16, stop - at)
    return out


def _index_disagrees(summary: Summary, walked: _Walked) -> str:
    """How the chunk index disagrees with the walked data section ("" if it does not)."""
    for ci in summary.chunk_indexes:
        got = walked.chunks.get(ci.chunk_start_offset)
        if got is None:
            return f"the chunk index points at byte {ci.chunk_start_offset}, where no chunk is"
        want = (ci.chunk_length, ci.message_start_time, ci.message_end_time,
                ci.uncompressed_size, ci.compression, ci.compressed_size)
        if got != want:
            return f"the chunk index of the chunk at byte {ci.chunk_start_offset} disagrees with it"
        found = walked.indexes[ci.chunk_start_offset]
        if ci.message_index_offsets != {cid: at for cid, (at, _, _) in found.items()}:
            return (f"the message index offsets of the chunk at byte {ci.chunk_start_offset} "
                    "disagree with the message indexes after it")
        if found and (ci.message_index_length != sum(size for _, _, size in found.values())
                      or min(at for at, _, _ in found.values())
                      != ci.chunk_start_offset + ci.chunk_length):
            return f"the message index length of the chunk at byte {ci.chunk_start_offset} is wrong"
    if len(summary.chunk_indexes) != len(walked.chunks):
        return "the data section holds chunks that the chunk index does not list"
    return ""


def _counts(walked: _Walked) -> dict[int, int]:
    """Messages per channel id, as the message indexes count them."""
    counts: dict[int, int] = {}
    for found in walked.indexes.values():
        for cid, (_, n, _) in found.items():
            counts[cid] = counts.get(cid, 0) + n
    return counts


def _statistics_disagree(summary: Summary, walked: _Walked, counts: dict[int, int]) -> str:
    stats = summary.statistics
    if stats is not None and (
            {c: n for c, n in stats.channel_message_counts.items() if n} !=
            {c: n for c, n in counts.items() if n} or stats.message_count != sum(counts.values())
            or stats.chunk_count not in (0, len(walked.chunks))):
        return "the statistics disagree with the message indexes"
    return ""


def _declarations_disagree(f: BinaryIO, summary: Summary, walked: _Walked,
                           counts: dict[int, int]) -> str:
    """Compare the summary's schemas and channels with the data section's own records, reading
    chunks in file order until every channel with messages (which must be declared before its
    first message) has been seen."""
    unseen = {cid for cid, n in counts.items() if n}
    missing = unseen - set(summary.channels)
    if missing:
        return f"messages on channel {min(missing)}, which the summary does not declare"
    seen_schemas: dict[int, Schema] = {}

    def compare(record: McapRecord) -> str:
        if isinstance(record, Schema):
            seen_schemas[record.id] = record
            if record.id in summary.schemas and summary.schemas[record.id] != record:
                return f"schema {record.id} is {record.name!r} in the data section, " \
                       f"{summary.schemas[record.id].name!r} in the summary"
        elif isinstance(record, Channel):
            mine = summary.channels.get(record.id)
            if mine is not None and mine != record:
                return f"channel {record.id} is {record.topic!r} in the data section, " \
                       f"{mine.topic!r} in the summary"
            if record.schema_id and record.schema_id not in seen_schemas:
                return f"channel {record.id} is declared before its schema"
            unseen.discard(record.id)
        return ""

    for record in walked.loose:
        if record is not None and (why := compare(record)):
            return why
    for offset in sorted(walked.chunks):
        if not unseen:
            break
        chunk, records, why = _read_chunk(f, offset, messages=False)
        if why:
            raise _Damaged(f"the chunk at byte {offset} is damaged ({why})")
        for record in records:
            if why := compare(record):
                return why
        if unseen & set(walked.indexes[offset]):
            return f"channel {min(unseen & set(walked.indexes[offset]))} has messages before " \
                   "its declaration"
    for cid in counts:
        sid = summary.channels[cid].schema_id
        if sid and (sid not in summary.schemas or seen_schemas.get(sid) != summary.schemas[sid]):
            return f"schema {sid} of channel {cid} differs between the summary and the data"
    return ""


def check(path: Path) -> Verdict:
    """Decide whether the summary of an MCAP file can be trusted, without reading its messages.

    The chunk index, message indexes and statistics are compared with the headers of the data
    section's records; the summary's schemas and channels with the data section's own
    declarations (in the first chunks). Cheap: a few bytes per record, plus the chunks that
    declare channels.

    Raises:
        Unreadable: the file is not an MCAP with a header record.
    """
    f, size, data_start, profile = _open(path)
    with f:
        f.seek(size - len(MAGIC))
        if size < data_start + _FOOTER_SIZE or f.read() != MAGIC:
            return Verdict(False, "no MCAP end magic (the file is cut off or was never closed)",
                           damaged=True)
        f.seek(size - _FOOTER_SIZE)
        record = f.read(_FOOTER_SIZE - len(MAGIC))
        footer = _parse(record) if record[0] == Opcode.FOOTER else None
        if not isinstance(footer, Footer):
            return Verdict(False, "the footer record is damaged", damaged=True)
        if footer.summary_start == 0:
            return Verdict(False, "the file has no summary section (unindexed)")
        if not data_start <= footer.summary_start <= size - _FOOTER_SIZE:
            return Verdict(False, "the footer points outside the file", damaged=True)
        try:
            f.seek(0)
            summary = SeekingReader(f).get_summary()
        except Exception as exc:  # whatever a damaged summary makes the parser raise
            return Verdict(False, f"the summary section is damaged ({exc})", damaged=True)
        if summary is None:
            return Verdict(False, "the file has no summary section (unindexed)")
        walked, breaks = _Walked(), []
        known = _known_records(summary)
        pos, chunk = data_start, None
        while pos >= 0:
            try:
                nxt = _walk_record(f, pos, footer.summary_start, walked, chunk)
            except (struct.error, McapError, ValueError, UnicodeDecodeError) as exc:
                walked.broken, nxt = f"the record at byte {pos} is damaged ({exc})", -1
            if pos in walked.chunks:
                chunk = pos
            if walked.broken:
                # rosbags never reads a message index record: one that is broken is taken as
                # the summary describes it; then the walk goes on at the next record the
                # summary knows of
                breaks.append(walked.broken)
                walked.broken = ""
                if pos in known and known[pos][0] in walked.indexes:
                    owner, cid, count, size = known[pos]
                    walked.indexes[owner][cid] = (pos, count, size)
                nxt = next((at for at in sorted(known) if at > pos), -1)
                chunk = known[nxt][0] if nxt in known and known[nxt][1] >= 0 else None
            pos = nxt
        if walked.loose_messages:
            return Verdict(False, "messages lie outside chunks (rosbags reads only the chunks "
                           "of an indexed file, and unchunked files only in log-time order)")
        if profile != "ros2":
            return Verdict(False, f"MCAP profile {profile!r} (rosbags reads 'ros2' only)")
        if walked.chunks and not summary.chunk_indexes:
            return Verdict(False, "the summary has no chunk index")
        why = _index_disagrees(summary, walked)
        if not why:
            for offset, found in walked.indexes.items():
                if not found and any(isinstance(r, Message) for r in _read_chunk(f, offset)[1]):
                    return Verdict(False, f"the chunk at byte {offset} has no message index "
                                   "(rosbags would skip it)")
            counts = _counts(walked)
            try:
                why = (_statistics_disagree(summary, walked, counts)
                       or _declarations_disagree(f, summary, walked, counts))
            except _Damaged:
                # a chunk that declares channels is damaged: everything else agrees, so the
                # summary is trusted, and reading will find (and report) the lost chunk
                why = ""
        if why:
            return Verdict(False, f"the summary section disagrees with the data section: {why}",
                           damaged=True)
        channels = {cid: ChannelInfo(cid, ch.topic, _schema_name(summary.schemas, ch),
                                     ch.message_encoding) for cid, ch in summary.channels.items()}
        times = [t for ci in summary.chunk_indexes
                 for t in (ci.message_start_time, ci.message_end_time)]
        damage = (f"the data section is damaged outside the indexed chunks ({breaks[0]}); "
                  "the indexed chunks were read") if breaks else ""
        return Verdict(True, damage, bool(breaks), channels=channels, counts=counts,
                       span=(min(times), max(times)) if times else None)


def _schema_name(schemas: dict[int, Schema], channel: Channel) -> str:
    schema = schemas.get(channel.schema_id)
    return schema.name if schema is not None else ""


# -- reading front to back ------------------------------------------------------------------------

@dataclass
class _Segment:
    """A readable part of the data section: an intact chunk, or a run of messages outside chunks."""

    offset: int
    start_ns: int
    end_offset: int = 0          # for a run: the offset after its last message
    chunk: bool = True


@dataclass
class Survey:
    """One front-to-back pass over an MCAP file (see :func:`survey`).

    Attributes:
        file: the file.
        channels: the channels its data section declares, by id.
        counts: readable messages per channel id.
        span: first and last log time of the readable messages, or None.
        losses: chunks (or parts of chunks) that could not be read.
        problems: other irregularities, as text (e.g. messages on undeclared channels).
        stopped_at: byte offset where reading stopped before the end of the data section, or
            None if it reached the data-end record.
        stop_reason: why it stopped there.
    """

    file: str
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    span: Optional[tuple[int, int]] = None
    losses: list[ChunkLoss] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    stopped_at: Optional[int] = None
    stop_reason: str = ""
    segments: list[_Segment] = field(default_factory=list)


def survey(path: Path, name: Optional[str] = None,
           known: Optional[dict[int, ChannelInfo]] = None) -> Survey:
    """Read an MCAP file front to back once: its channels, how many messages each holds that can
    be read, which chunks are lost and where reading stops.

    Reading stops at the first record that is cut off or whose framing is broken; a chunk that
    fails to decompress, fails its CRC or holds a broken record is reported and skipped (its
    intact leading messages are kept), and reading goes on with the next record.

    Args:
        path: the file.
        name: the file's name in the survey's texts (default: ``path``).
        known: channels as a checked summary declares them, for messages whose declaration in
            the data section is lost (it was in a damaged chunk).

    Raises:
        Unreadable: the file is not an MCAP with a header record.
    """
    f, size, pos, _ = _open(path)
    out = Survey(name or str(path))
    schemas: dict[int, Schema] = {}
    declared: dict[int, Channel] = {}
    times: list[int] = []
    run: Optional[_Segment] = None

    def take(records: list[McapRecord]) -> list[Message]:
        kept = [r for r in records if isinstance(r, Message)]
        for r in records:
            if isinstance(r, Schema):
                schemas.setdefault(r.id, r)
            elif isinstance(r, Channel):
                declared.setdefault(r.id, r)
            else:
                out.counts[r.channel_id] = out.counts.get(r.channel_id, 0) + 1
        if kept:
            times.extend((min(m.log_time for m in kept), max(m.log_time for m in kept)))
        return kept

    with f:
        while True:
            opcode, length = _head(f, pos, size)
            if opcode < 0:
                out.stopped_at = pos
                out.stop_reason = (f"the file ends inside a record header ({size - pos} bytes "
                                   "left): the recording was cut off" if pos < size else
                                   "the file ends without a data-end record: the recording was "
                                   "cut off")
                break
            if opcode == 0 or Opcode.DATA_END < opcode < 0x80:
                out.stopped_at = pos
                out.stop_reason = f"invalid record opcode {opcode:#04x}: the file is damaged here"
                break
            if pos + _HEAD.size + length > size:
                out.stopped_at = pos
                out.stop_reason = (f"the record at this offset (opcode {opcode:#04x}, {length} "
                                   "bytes) runs past the end of the file: the recording was cut off")
                break
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                break
            if opcode == Opcode.MESSAGE:
                try:
                    message = _parse(_HEAD.pack(opcode, length) + f.read(length))
                except Exception:
                    message = None
                if not isinstance(message, Message) or length < 22:
                    out.stopped_at, out.stop_reason = pos, "a message record is damaged here"
                    break
                if take([message]):
                    if run is None:
                        run = _Segment(pos, message.log_time, chunk=False)
                        out.segments.append(run)
                    run.start_ns = min(run.start_ns, message.log_time)
                    run.end_offset = pos + _HEAD.size + length
                pos += _HEAD.size + length
                continue
            run = None
            if opcode == Opcode.CHUNK:
                chunk, records, why = _read_chunk(f, pos)
                kept = take(records)
                if kept:
                    out.segments.append(_Segment(pos, min(m.log_time for m in kept)))
                if why:
                    out.losses.append(ChunkLoss(
                        out.file, pos, why, chunk.message_start_time if chunk else None,
                        chunk.message_end_time if chunk else None, kept=len(kept)))
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                try:
                    take([_parse(_HEAD.pack(opcode, length) + f.read(length))])
                except Exception:
                    out.problems.append(f"{out.file}: damaged schema/channel record at byte {pos}")
            pos += _HEAD.size + length
    out.channels = {cid: ChannelInfo(cid, ch.topic, _schema_name(schemas, ch),
                                     ch.message_encoding) for cid, ch in declared.items()}
    for cid in out.counts.keys() - out.channels.keys() & (known or {}).keys():
        out.channels[cid] = known[cid]         # declared in a lost chunk; the summary knows it
    undeclared = sum(n for cid, n in out.counts.items() if cid not in out.channels)
    if undeclared:
        out.problems.append(f"{out.file}: {undeclared} messages on undeclared channels "
                            "(skipped)")
    out.counts = {cid: n for cid, n in out.counts.items() if cid in out.channels}
    out.span = (min(times), max(times)) if times else None
    return out


def read(path: Path, found: Survey, channels: set[int],
         after: Optional[tuple[int, int]] = None) -> Iterator[tuple[int, int, bytes]]:
    """Yield ``(log_time, channel id, data)`` for the readable messages of ``channels`` that
    :func:`survey` found, in ascending log time over the chunks (equal times in file order;
    messages outside chunks in the order the file holds them).

    Args:
        path: the file.
        found: its survey.
        channels: channel ids to read.
        after: (log time, n): leave out every message before that log time and the first ``n``
            at it (to go on where another reader of the same file stopped).
    """
    with open(path, "rb") as f:
        def chunk(seg: _Segment):
            yield seg.start_ns, seg.offset, -1, 0, b""          # nothing read until needed
            _, records, _ = _read_chunk(f, seg.offset)
            msgs = sorted((r for r in records if isinstance(r, Message)
                           and r.channel_id in channels and r.channel_id in found.channels),
                          key=lambda m: m.log_time)
            for k, m in enumerate(msgs):
                yield m.log_time, seg.offset, k, m.channel_id, m.data

        def run(seg: _Segment):
            yield seg.start_ns, seg.offset, -1, 0, b""
            pos = seg.offset
            with open(path, "rb") as g:
                while pos < seg.end_offset:
                    _, length = _head(g, pos, seg.end_offset)
                    m = _parse(_HEAD.pack(Opcode.MESSAGE, length) + g.read(length))
                    if m.channel_id in channels and m.channel_id in found.channels:
                        yield m.log_time, seg.offset, pos, m.channel_id, m.data
                    pos += _HEAD.size + length

        segments = sorted(found.segments, key=lambda s: (s.start_ns, s.offset))
        merged = heapq.merge(*((chunk if s.chunk else run)(s) for s in segments))
        skip_before, skip_at = after if after is not None else (-1, 0)
        for log_time, _, order, cid, data in merged:
            if order < 0 or log_time < skip_before:
                continue
            if log_time == skip_before and skip_at:
                skip_at -= 1
                continue
            yield log_time, cid, data
