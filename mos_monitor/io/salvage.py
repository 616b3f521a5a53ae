"""Read an MCAP file that is cut off or damaged front to back, keeping every intact chunk.

:func:`survey` finds what a file holds that can be read, :func:`read` reads it; both parse
records with the ``mcap`` library. The record helpers here are shared with
:mod:`mos_monitor.io.mcapcheck`. Files are only ever opened for reading.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import heapq
import io
import os
from pathlib import Path
import struct
from typing import BinaryIO, Iterator, Optional

from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, McapRecord, Message, MessageIndex, Schema
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream, StreamReader

__all__ = ["ChannelInfo", "ChunkLoss", "Survey", "Unreadable", "read", "survey"]

MAGIC = b"\x89MCAP0\r\n"
HEAD = struct.Struct("<BQ")                # every record: opcode, length


class Unreadable(Exception):
    """Nothing of the file can be read (not an MCAP, empty, no header)."""


@dataclass
class ChunkLoss:
    """A chunk (or part of one) that could not be read.

    Attributes
    ----------
    file
        The file's name.
    offset
        Byte offset of the chunk record.
    reason
        Why it could not be read.
    start_ns
        The first log time the chunk's header gives for its messages, ns, or None when the
        header is damaged too.
    end_ns
        The last log time the chunk's header gives, ns, or None.
    kept
        Messages of the chunk that were intact and are kept.
    after_ns
        The last log time read before the chunk (in file order), ns, or None: where the loss
        lies in time when the chunk's header does not say.
    lost
        Per topic, the log times (ns) of the messages lost with the chunk, as the message
        index records that follow the chunk list them; None when there are none to tell (cut
        off, damaged, or a file written without message indexes): then the chunk may have
        held messages of any topic.

    """

    file: str
    offset: int
    reason: str
    start_ns: Optional[int] = None
    end_ns: Optional[int] = None
    kept: int = 0
    after_ns: Optional[int] = None
    lost: Optional[dict[str, tuple[int, ...]]] = None

    @property
    def time_ns(self) -> Optional[int]:
        """Return the earliest log time the lost messages can have, ns (None: unknown)."""
        return self.start_ns if self.start_ns is not None else self.after_ns

    def may_hold(self, topic: str) -> tuple[int, ...] | None:
        """Return the log times of the lost messages on ``topic``, ns.

        None if the chunk may have held an unknown number of them (no message index tells).
        """
        if self.lost is None:
            return None
        return self.lost.get(topic, ())

    def describe(self) -> str:
        """Say in one line where the chunk is, which log times it held, why, what was kept."""
        span = ""
        if self.start_ns is not None and self.end_ns is not None:
            span = f", log time {self.start_ns} .. {self.end_ns} ns"
        elif self.after_ns is not None:
            span = f", after log time {self.after_ns} ns"
        kept = f"; {self.kept} of its messages kept" if self.kept else ""
        held = ""
        if self.lost:
            held = "; lost " + ", ".join(f"{len(t)} × {topic}" for topic, t in
                                         sorted(self.lost.items()))
        return f"{self.file}: chunk at byte {self.offset}{span}: {self.reason}{kept}{held}"


@dataclass(frozen=True)
class ChannelInfo:
    """A channel as the data section declares it, with its schema's name as the message type."""

    channel_id: int
    topic: str
    msgtype: str
    encoding: str


def open_mcap(path: Path) -> tuple[BinaryIO, int, int, str]:
    """Open an MCAP file for reading: (file, size, offset of its first data record, profile).

    Raises
    ------
    Unreadable
        No such readable file, or not an MCAP with a header record.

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
        head = f.read(HEAD.size)
        if len(head) < HEAD.size or head[0] != Opcode.HEADER:
            raise Unreadable("MCAP magic but no header record; nothing to read")
        length = HEAD.unpack(head)[1]
        data_start = len(MAGIC) + HEAD.size + length
        if data_start > size:
            raise Unreadable("the MCAP header record is cut off; nothing to read")
        record = parse_record(head + f.read(length))
        profile = record.profile if isinstance(record, Header) else ""
        return f, size, data_start, profile
    except BaseException:
        f.close()
        raise


def parse_record(record: bytes) -> Optional[McapRecord]:
    """Parse one whole record (opcode, length, body) with the mcap library."""
    return next(iter(StreamReader(io.BytesIO(record), skip_magic=True, emit_chunks=True).records),
                None)


def record_head(f: BinaryIO, pos: int, end: int) -> tuple[int, int]:
    """Return (opcode, length) of the record at ``pos``; (-1, 0) if fewer than 9 bytes remain."""
    f.seek(pos)
    head = f.read(HEAD.size) if pos + HEAD.size <= end else b""
    return HEAD.unpack(head) if len(head) == HEAD.size else (-1, 0)


def chunk_records(chunk: Chunk, messages: bool = True) -> tuple[list[McapRecord], str]:
    """Return the records of a chunk, and what was wrong with it ("" when it is intact).

    The records are its schemas, channels and (if ``messages``) messages; the chunk's CRC is
    checked. A record with an opcode that does not belong in a chunk is skipped by its length,
    as rosbags and mcap skip it, and reported; a record whose framing is broken ends the chunk
    there (the records before it are kept).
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


def read_chunk(f: BinaryIO, offset: int, messages: bool = True) -> tuple[
        Optional[Chunk], list[McapRecord], str]:
    """Return (chunk, its records, what was wrong) for the chunk record at ``offset``."""
    opcode, length = record_head(f, offset, offset + HEAD.size)
    record = f.read(length) if opcode == Opcode.CHUNK else b""
    if len(record) != length or opcode != Opcode.CHUNK:
        return None, [], "no complete chunk record at this offset"
    try:
        chunk = parse_record(HEAD.pack(opcode, length) + record)
    except Exception as exc:
        return None, [], f"chunk header damaged ({exc})"
    if not isinstance(chunk, Chunk):
        return None, [], "chunk header damaged"
    return (chunk, *chunk_records(chunk, messages))


def schema_name(schemas: dict[int, Schema], channel: Channel) -> str:
    """Return the name of a channel's schema (its ROS message type), "" if it has none."""
    schema = schemas.get(channel.schema_id)
    return schema.name if schema is not None else ""


# -- reading front to back ------------------------------------------------------------------------

@dataclass
class _Segment:
    """A readable part of the data section: a chunk, or a run of messages outside chunks."""

    offset: int
    start_ns: int
    end_offset: int = 0          # for a run: the offset after its last message
    chunk: bool = True


@dataclass
class Survey:
    """One front-to-back pass over an MCAP file (see :func:`survey`).

    Attributes
    ----------
    file
        The file.
    channels
        The channels its data section declares, by id.
    counts
        Readable messages per channel id.
    span
        First and last log time of the readable messages, or None.
    losses
        Chunks (or parts of chunks) that could not be read.
    problems
        Other irregularities, as text (e.g. messages on undeclared channels).
    stopped_at
        Byte offset where reading stopped before the end of the data section, or
        None if it reached the data-end record.
    stop_reason
        Why it stopped there.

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
    """Read an MCAP file front to back once, to find what of it can be read.

    That is its channels, how many messages each holds that can be read, which chunks are lost
    and where reading stops. Reading stops at the first record that is cut off or whose
    framing is broken; a chunk that fails to decompress, fails its CRC or holds a broken record
    is reported and skipped (the messages of it that are intact are kept), and reading goes on
    with the next record.

    Parameters
    ----------
    path
        The file.
    name
        The file's name in the survey's texts (default: ``path``).
    known
        Channels as a checked summary declares them, for messages whose declaration in
        the data section is lost (it was in a damaged chunk).

    Raises
    ------
    Unreadable
        The file is not an MCAP with a header record.

    """
    f, size, pos, _ = open_mcap(path)
    out = Survey(name or str(path))
    schemas: dict[int, Schema] = {}
    declared: dict[int, Channel] = {}
    times: list[int] = []
    run: Optional[_Segment] = None
    # the message index records after a lost chunk: what it held, by channel id
    loss: Optional[ChunkLoss] = None
    index: dict[int, dict[int, list[int]]] = {}          # id(loss) -> channel -> log times
    lost_kept: dict[int, Counter] = {}                    # id(loss) -> (channel, time) kept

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
            opcode, length = record_head(f, pos, size)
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
            if pos + HEAD.size + length > size:
                out.stopped_at = pos
                out.stop_reason = (f"the record at this offset (opcode {opcode:#04x}, {length} "
                                   "bytes) runs past the end of the file: the recording was "
                                   "cut off")
                break
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                break
            if opcode == Opcode.MESSAGE_INDEX:
                if loss is not None:
                    try:
                        entry = parse_record(HEAD.pack(opcode, length) + f.read(length))
                    except Exception:
                        entry = None
                    if isinstance(entry, MessageIndex):
                        index.setdefault(id(loss), {})[entry.channel_id] = [
                            t for t, _ in entry.records]
                pos += HEAD.size + length
                continue
            loss = None
            if opcode == Opcode.MESSAGE:
                try:
                    message = parse_record(HEAD.pack(opcode, length) + f.read(length))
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
                    run.end_offset = pos + HEAD.size + length
                pos += HEAD.size + length
                continue
            run = None
            if opcode == Opcode.CHUNK:
                chunk, records, why = read_chunk(f, pos)
                kept = take(records)
                if kept:
                    out.segments.append(_Segment(pos, min(m.log_time for m in kept)))
                if why:
                    loss = ChunkLoss(
                        out.file, pos, why, chunk.message_start_time if chunk else None,
                        chunk.message_end_time if chunk else None, kept=len(kept),
                        after_ns=max(times) if times else None)
                    out.losses.append(loss)
                    lost_kept[id(loss)] = Counter((m.channel_id, m.log_time) for m in kept)
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                try:
                    take([parse_record(HEAD.pack(opcode, length) + f.read(length))])
                except Exception:
                    out.problems.append(f"{out.file}: damaged schema/channel record at byte {pos}")
            pos += HEAD.size + length
    out.channels = {cid: ChannelInfo(cid, ch.topic, schema_name(schemas, ch),
                                     ch.message_encoding) for cid, ch in declared.items()}
    for cid in out.counts.keys() - out.channels.keys() & (known or {}).keys():
        out.channels[cid] = known[cid]         # declared in a lost chunk; the summary knows it
    undeclared = sum(n for cid, n in out.counts.items() if cid not in out.channels)
    if undeclared:
        out.problems.append(f"{out.file}: {undeclared} messages on undeclared channels "
                            "(skipped)")
    out.counts = {cid: n for cid, n in out.counts.items() if cid in out.channels}
    for lost in out.losses:
        if id(lost) in index:
            lost.lost = _lost_messages(index[id(lost)], lost_kept[id(lost)], out.channels)
    out.span = (min(times), max(times)) if times else None
    return out


def _lost_messages(index: dict[int, list[int]], kept: Counter,
                   channels: dict[int, ChannelInfo]) -> dict[str, tuple[int, ...]]:
    """Per topic, the log times a lost chunk's message index lists and that were not kept."""
    out: dict[str, tuple[int, ...]] = {}
    for cid, times in index.items():
        left = Counter(kept)
        lost = []
        for t in sorted(times):
            if left[(cid, t)]:
                left[(cid, t)] -= 1
            else:
                lost.append(t)
        if lost:
            topic = channels[cid].topic if cid in channels else f"(channel {cid})"
            out[topic] = tuple(lost)
    return out


def read(path: Path, found: Survey, channels: set[int],
         after: Optional[tuple[int, int]] = None) -> Iterator[tuple[int, int, bytes]]:
    """Yield ``(log_time, channel id, data)`` for the readable messages that a survey found.

    In ascending log time over the chunks (equal times in file order); messages outside chunks
    in the order the file holds them.

    Parameters
    ----------
    path
        The file.
    found
        Its survey.
    channels
        Channel ids to read.
    after
        (log time, n): leave out every message before that log time and the first ``n``
        at it (to go on where another reader of the same file stopped).

    """
    with open(path, "rb") as f:
        def chunk(seg: _Segment):
            yield seg.start_ns, seg.offset, -1, 0, b""          # nothing read until needed
            _, records, _ = read_chunk(f, seg.offset)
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
                    _, length = record_head(g, pos, seg.end_offset)
                    m = parse_record(HEAD.pack(Opcode.MESSAGE, length) + g.read(length))
                    if m.channel_id in channels and m.channel_id in found.channels:
                        yield m.log_time, seg.offset, pos, m.channel_id, m.data
                    pos += HEAD.size + length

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
