"""Read the messages of a rosbag2 bag as raw CDR bytes — fast when it is healthy, salvaging
what can be salvaged when it is not.

One API for every consumer (the replay tool, the real-time ``play`` tool)::

    from mos_monitor.io.bagread import open_bag, BagError

    bag = open_bag("bags/small_backward")          # a bag directory or a bare .mcap
    print(bag.topics)                              # {"/com": TopicInfo(...), ...}
    for topic, msgtype, log_time_ns, raw in bag.messages({"/com", "/platform"}):
        ...                                        # raw: CDR bytes (encapsulation header first)
    print(bag.report.summary())                    # what was read, what was lost, where it stopped
    bag.close()

Message order:

* **healthy** (the MCAP has its summary section: chunk indexes and channels): ascending log
  time over the whole bag; messages with equal log time keep their file order. Chunks are read
  one at a time (a chunk is usually ≤ 1 MiB); where chunks overlap in time, only the
  overlapping ones are held at once (lazy k-way merge).
* **salvage** (no usable summary: a recording cut by a crash, an unindexed or damaged file):
  the records are read front to back; messages come chunk by chunk in file order, and within a
  chunk in log-time order. Reading stops at the first record that is incomplete (truncation)
  or whose framing is broken; a chunk that fails to decompress, fails its CRC or holds a broken
  record is reported and skipped (its intact leading messages are kept), and reading goes on
  with the next record.

What was recovered is in :attr:`Bag.report` (a :class:`ReadReport`): messages per topic, the
first and last log time, chunks lost and why, the byte offset where reading stopped and the
last good log time. In salvage mode :func:`open_bag` surveys the file once first (decompressing
chunks, not keeping them), so ``bag.topics`` and the expected counts are known before the
messages are iterated; a healthy bag is not surveyed (the summary has everything).

Readers: MCAP is parsed here directly (``struct.unpack_from`` over each decompressed chunk;
~1 µs per message, faster than rosbags' raw iteration), with zstd (``zstandard``) and lz4
(``lz4.frame``) chunk compression. A SQLite3 rosbag2 bag (``.db3``) is read with rosbags'
``Reader`` (no salvage). The input files are only ever opened for reading.

Errors: :class:`BagError` (nothing usable: missing path, empty file, not an MCAP/rosbag2 bag,
no readable data at all), always with a message naming the file and what is wrong.
"""

from __future__ import annotations

import collections
import heapq
import operator
import os
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Collection, Iterable, Iterator, Optional, Sequence

import yaml

__all__ = [
    "Bag", "BagError", "ChunkLoss", "ReadReport", "TopicInfo", "discover_bags", "open_bag",
]

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 0x07, 0x08, 0x0B, 0x0F

_REC = struct.Struct("<BQ")                 # opcode, record length
_MSG = struct.Struct("<BQHIQQ")             # opcode, length, channel, sequence, log, publish
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQI")        # start, end, uncompressed size, crc
_FOOTER = struct.Struct("<BQQQI")           # opcode, length, summary start, offset start, crc

Message = tuple[str, str, int, bytes]       # topic, msgtype, log_time_ns, raw CDR


class BagError(Exception):
    """The input cannot be read at all; the message says which file and why."""


@dataclass
class TopicInfo:
    """A topic of the bag.

    Attributes:
        name: topic name.
        msgtype: ROS type, e.g. ``nav_msgs/msg/Odometry`` (the MCAP schema name).
        encoding: message encoding (``cdr`` for rosbag2).
        count: messages the bag holds for it (from the summary, or counted by the survey);
            None if unknown.
    """

    name: str
    msgtype: str
    encoding: str = "cdr"
    count: Optional[int] = None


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
        span = ""
        if self.start_ns is not None and self.end_ns is not None:
            span = f", log time {self.start_ns} .. {self.end_ns} ns"
        kept = f"; {self.kept} messages before the damage kept" if self.kept else ""
        return f"{self.file}: chunk at byte {self.offset}{span}: {self.reason}{kept}"


@dataclass
class ReadReport:
    """What reading a bag gave. Filled while :meth:`Bag.messages` runs (and, in salvage mode,
    by the survey in :func:`open_bag`).

    Attributes:
        path: the bag.
        mode: ``indexed`` (healthy, summary used), ``scan`` (read front to back: salvage or an
            unindexed file) or ``sqlite3``.
        messages: messages yielded per topic (all topics the iteration selected).
        expected: messages the bag holds per topic according to its summary (indexed) or the
            survey (scan); compare with ``messages`` to see what was lost.
        first_ns, last_ns: first and last log time yielded.
        stopped_at: (file, byte offset) where reading of a file stopped early, or None.
        stop_reason: why it stopped there.
        file_sizes: size of each file in bytes.
        losses: chunks that could not be read.
        problems: every other irregularity, as text.
        complete: True when nothing was lost: every file read to its end, no chunk lost.
    """

    path: str
    mode: str = "indexed"
    messages: dict[str, int] = field(default_factory=dict)
    expected: dict[str, int] = field(default_factory=dict)
    first_ns: Optional[int] = None
    last_ns: Optional[int] = None
    stopped_at: Optional[tuple[str, int]] = None
    stop_reason: str = ""
    file_sizes: dict[str, int] = field(default_factory=dict)
    losses: list[ChunkLoss] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return self.stopped_at is None and not self.losses and not self.problems

    def summary(self) -> str:
        """A few lines for a person: counts, span, losses, where it stopped."""
        lines = []
        total = sum(self.messages.values())
        span = ""
        if self.first_ns is not None and self.last_ns is not None:
            span = (f", log time {self.first_ns} .. {self.last_ns} ns "
                    f"({(self.last_ns - self.first_ns) * 1e-9:.3f} s)")
        lines.append(f"read {total} messages ({self.mode}){span}")
        for topic in sorted(self.messages):
            exp = self.expected.get(topic)
            of = f" of {exp}" if exp is not None and exp != self.messages[topic] else ""
            lines.append(f"  {topic}: {self.messages[topic]}{of}")
        if self.stopped_at is not None:
            name, offset = self.stopped_at
            size = self.file_sizes.get(name)
            of = f" of {size}" if size is not None else ""
            last = f"; last good log time {self.last_ns} ns" if self.last_ns is not None else ""
            lines.append(f"  stopped at byte {offset}{of} of {name}: {self.stop_reason}{last}")
        for loss in self.losses:
            lines.append("  lost " + loss.describe())
        for problem in self.problems:
            lines.append("  " + problem)
        return "\n".join(lines)


# -- decompression --------------------------------------------------------------------------------

def _zstd_decompress():
    try:
        import zstandard
        dctx = zstandard.ZstdDecompressor()
        return lambda data, size: dctx.decompress(data, max_output_size=size)
    except ImportError:  # pragma: no cover - rosbags brings one of these
        try:
            from compression import zstd  # type: ignore[import-not-found]
        except ImportError:
            from backports import zstd  # type: ignore[import-not-found,no-redef]
        return lambda data, size: zstd.decompress(data)


def _lz4_decompress():
    import lz4.frame
    return lambda data, size: lz4.frame.decompress(data)


_DECOMPRESSORS = {}


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    fn = _DECOMPRESSORS.get(compression)
    if fn is None:
        if compression == "zstd":
            fn = _zstd_decompress()
        elif compression == "lz4":
            fn = _lz4_decompress()
        else:
            raise ValueError(f"unsupported chunk compression {compression!r}")
        _DECOMPRESSORS[compression] = fn
    return fn(data, size)


# -- MCAP parsing helpers -------------------------------------------------------------------------

class _Corrupt(ValueError):
    """A record that does not parse."""


def _string(buf, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise _Corrupt("string runs past its record")
    return bytes(buf[pos + 4:end]).decode("utf-8"), end


def _parse_schema(buf) -> tuple[int, str]:
    (sid,) = _U16.unpack_from(buf, 0)
    name, _ = _string(buf, 2)
    return sid, name


def _parse_channel(buf) -> tuple[int, int, str, str]:
    cid, sid = struct.unpack_from("<HH", buf, 0)
    topic, pos = _string(buf, 4)
    encoding, _ = _string(buf, pos)
    return cid, sid, topic, encoding


@dataclass
class _ChunkRef:
    offset: int
    length: int
    start: int
    end: int


@dataclass
class _McapSummary:
    schemas: dict[int, str]
    channels: dict[int, tuple[int, str, str]]
    chunks: list[_ChunkRef]
    counts: Optional[dict[int, int]]


class _McapFile:
    """One MCAP file, opened for reading only."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.name = str(path)
        try:
            self.f = open(path, "rb")
        except OSError as exc:
            raise BagError(f"{path}: cannot open: {exc.strerror}") from None
        self.size = os.fstat(self.f.fileno()).st_size
        if self.size == 0:
            self.close()
            raise BagError(f"{path}: the file is empty (0 bytes); nothing to read")
        head = self.f.read(8)
        if head != MAGIC:
            self.close()
            raise BagError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
        rec = self.f.read(9)
        if len(rec) < 9 or rec[0] != OP_HEADER:
            self.close()
            raise BagError(f"{path}: MCAP magic but no header record; nothing to read")
        (length,) = _U64.unpack_from(rec, 1)
        if 17 + length > self.size:
            self.close()
            raise BagError(f"{path}: the MCAP header record is cut off; nothing to read")
        header = self.f.read(length)
        try:
            self.profile, _ = _string(header, 0)
        except (struct.error, _Corrupt, UnicodeDecodeError):
            self.profile = ""
        self.data_start = 17 + length

    def close(self) -> None:
        f, self.f = getattr(self, "f", None), None
        if f is not None:
            f.close()

    def read_at(self, offset: int, size: int) -> bytes:
        self.f.seek(offset)
        return self.f.read(size)

    def summary(self) -> tuple[Optional[_McapSummary], str]:
        """The summary section, or (None, why not)."""
        if self.size < self.data_start + 37:
            return None, "the file is too short to hold a footer"
        tail = self.read_at(self.size - 37, 37)
        if tail[-8:] != MAGIC:
            return None, "no MCAP end magic (the file is cut off or was never closed)"
        op, length, summary_start, _, _ = _FOOTER.unpack_from(tail, 0)
        if op != OP_FOOTER or length != 20:
            return None, "the footer record is damaged"
        footer_start = self.size - 37
        if summary_start == 0:
            return None, "the file has no summary section (unindexed)"
        if not self.data_start <= summary_start <= footer_start:
            return None, "the footer points outside the file"
        buf = self.read_at(summary_start, footer_start - summary_start)
        schemas: dict[int, str] = {}
        channels: dict[int, tuple[int, str, str]] = {}
        chunks: list[_ChunkRef] = []
        counts: Optional[dict[int, int]] = None
        pos = 0
        try:
            while pos < len(buf):
                op, length = _REC.unpack_from(buf, pos)
                body = memoryview(buf)[pos + 9:pos + 9 + length]
                if len(body) != length:
                    raise _Corrupt("summary record runs past the footer")
                if op == OP_SCHEMA:
                    sid, name = _parse_schema(body)
                    schemas[sid] = name
                elif op == OP_CHANNEL:
                    cid, sid, topic, enc = _parse_channel(body)
                    channels[cid] = (sid, topic, enc)
                elif op == OP_CHUNK_INDEX:
                    start, end, offset, clen = struct.unpack_from("<QQQQ", body, 0)
                    chunks.append(_ChunkRef(offset, clen, start, end))
                elif op == OP_STATISTICS:
                    (n,) = _U32.unpack_from(body, 42)
                    counts = {}
                    for k in range(n // 10):
                        cid, count = struct.unpack_from("<HQ", body, 46 + 10 * k)
                        counts[cid] = count
                pos += 9 + length
        except (struct.error, _Corrupt, UnicodeDecodeError) as exc:
            return None, f"the summary section is damaged ({exc})"
        for ref in chunks:
            if not self.data_start <= ref.offset or ref.offset + ref.length > summary_start:
                return None, "a chunk index points outside the data section"
        if not chunks and (counts is None or sum(counts.values()) > 0):
            return None, "the summary has no chunk index"
        return _McapSummary(schemas, channels, chunks, counts), ""


def _overlapping(chunks: list) -> bool:
    """True if some chunk (sorted by start time) starts before an earlier one ends."""
    latest = -1
    for ref in chunks:
        if ref.start < latest:
            return True
        latest = max(latest, ref.end)
    return False


class _ChunkReader:
    """Messages of one chunk record (a bytes object holding the whole record)."""

    @staticmethod
    def parse(record: bytes, file: str, offset: int, wanted: Optional[Collection[int]],
              on_channel=None) -> tuple[list, Optional[ChunkLoss], int]:
        """→ (sorted [(log_time, order, channel, data)], loss or None, messages in chunk).

        ``wanted``: channel ids to keep (None: all). ``on_channel(cid, sid, topic, enc)`` and
        schema records inside the chunk are reported through ``on_channel`` (scan mode).
        """
        try:
            op, length = _REC.unpack_from(record, 0)
            if op != OP_CHUNK:
                raise _Corrupt(f"expected a chunk record, found opcode {op:#04x}")
            start, end, usize, crc = _CHUNK_HEAD.unpack_from(record, 9)
            compression, pos = _string(record, 37)
            (csize,) = _U64.unpack_from(record, pos)
            pos += 8
            data = record[pos:pos + csize]
            if len(data) != csize or pos + csize > 9 + length:
                raise _Corrupt("chunk data runs past its record")
        except (struct.error, _Corrupt, UnicodeDecodeError) as exc:
            return [], ChunkLoss(file, offset, f"chunk header damaged ({exc})"), 0
        try:
            raw = _decompress(compression, data, usize)
        except Exception as exc:  # any decompressor error means the chunk is damaged
            return [], ChunkLoss(file, offset, f"cannot decompress ({type(exc).__name__}: {exc})",
                                 start, end), 0
        if len(raw) != usize:
            return [], ChunkLoss(file, offset, f"decompressed to {len(raw)} bytes, expected "
                                 f"{usize}", start, end), 0
        if crc and zlib.crc32(raw) != crc:
            return [], ChunkLoss(file, offset, "CRC mismatch (the chunk's bytes are damaged)",
                                 start, end), 0
        out = []
        append = out.append
        unpack = _MSG.unpack_from
        pos, n = 0, len(raw)
        count = 0
        last = -1
        ordered = True
        loss = None
        try:
            while pos < n:
                if raw[pos] == OP_MESSAGE:
                    _, length, cid, _, log_time, _ = unpack(raw, pos)
                    stop = pos + 9 + length
                    if length < 22 or stop > n:
                        raise _Corrupt(f"message record at chunk byte {pos} has a bad length")
                    count += 1
                    if wanted is None or cid in wanted:
                        if log_time < last:
                            ordered = False
                        last = log_time
                        append((log_time, count, cid, raw[pos + 31:stop]))
                    pos = stop
                    continue
                op, length = _REC.unpack_from(raw, pos)
                stop = pos + 9 + length
                if op == 0 or stop > n:
                    raise _Corrupt(f"record at chunk byte {pos} (opcode {op:#04x}) is damaged")
                if on_channel is not None and op in (OP_SCHEMA, OP_CHANNEL):
                    body = raw[pos + 9:stop]
                    if op == OP_SCHEMA:
                        on_channel("schema", *_parse_schema(body))
                    else:
                        on_channel("channel", *_parse_channel(body))
                pos = stop
        except (struct.error, _Corrupt, UnicodeDecodeError) as exc:
            loss = ChunkLoss(file, offset, f"damaged record inside the chunk ({exc})", start,
                             end, kept=len(out))
        if not ordered:
            out.sort()
        return out, loss, count


# -- the bag --------------------------------------------------------------------------------------

class Bag:
    """An opened bag (see :func:`open_bag`). Iterate :meth:`messages`; then read :attr:`report`."""

    def __init__(self, path: Path, files: list[Path], storage: str, metadata_topics: dict) -> None:
        self.path = path
        self.files = files
        self.storage = storage
        self.report = ReadReport(str(path))
        self.topics: dict[str, TopicInfo] = {}
        self._mcaps: list[_McapFile] = []
        self._summaries: list[Optional[_McapSummary]] = []
        self._metadata_topics = metadata_topics
        self._rosbags = None
        self._survey_state: tuple = ([], None, "")

    # -- opening ---------------------------------------------------------------------------

    def _open_mcap(self) -> None:
        report = self.report
        modes = set()
        for path in self.files:
            if not path.exists():
                report.problems.append(f"{path}: listed in metadata.yaml but missing")
                continue
            mf = _McapFile(path)
            self._mcaps.append(mf)
            report.file_sizes[mf.name] = mf.size
            summary, why = mf.summary()
            self._summaries.append(summary)
            if summary is None:
                modes.add("scan")
                if "unindexed" not in why:
                    report.problems.append(f"{mf.name}: {why}; salvaging by reading it front to "
                                           "back")
            else:
                modes.add("indexed")
        if not self._mcaps:
            raise BagError(f"{self.path}: none of its files exist")
        report.mode = "scan" if "scan" in modes else "indexed"
        for mf, summary in zip(self._mcaps, self._summaries):
            if summary is not None:
                for cid, (sid, topic, enc) in summary.channels.items():
                    self._add_topic(topic, summary.schemas.get(sid, ""), enc,
                                    (summary.counts or {}).get(cid) if summary.counts is not None
                                    else None)
            else:
                self._survey(mf)
        if not self.topics:
            raise BagError(f"{self.path}: no topics could be read (no channel records "
                           "before the damage)")
        for info in self.topics.values():
            if info.count is not None:
                report.expected[info.name] = info.count
        if report.mode == "scan":
            # what the recorder wrote, if its metadata.yaml survived: more than was readable
            for topic, (_, count) in self._metadata_topics.items():
                if isinstance(count, int) and count > report.expected.get(topic, 0):
                    report.expected[topic] = count
        self._survey_state = (list(report.losses), report.stopped_at, report.stop_reason)

    def _add_topic(self, topic: str, msgtype: str, encoding: str, count: Optional[int]) -> None:
        info = self.topics.get(topic)
        if info is None:
            self.topics[topic] = TopicInfo(topic, msgtype, encoding, count)
        else:
            if info.msgtype != msgtype and msgtype:
                self.report.problems.append(
                    f"topic {topic} appears with two types: {info.msgtype} and {msgtype}")
            if count is not None:
                info.count = (info.count or 0) + count

    def _survey(self, mf: _McapFile) -> None:
        """Scan mode: find channels and count the readable messages of one file."""
        counts: dict[int, int] = {}
        channels: dict[int, tuple[int, str, str]] = {}
        schemas: dict[int, str] = {}
        for cid, item in self._scan(mf, None, schemas, channels, survey=True):
            counts[cid] = counts.get(cid, 0) + item
        for cid, (sid, topic, enc) in channels.items():
            self._add_topic(topic, schemas.get(sid, ""), enc, counts.get(cid, 0))

    # -- reading -----------------------------------------------------------------------------

    def messages(self, topics: Optional[Iterable[str]] = None) -> Iterator[Message]:
        """Yield ``(topic, msgtype, log_time_ns, raw)`` for the chosen topics (default: all).

        Healthy bags: in log-time order. Salvage: chunk by chunk in file order. The report is
        reset and filled as the iteration runs.
        """
        wanted = None if topics is None else set(topics)
        report = self.report
        report.messages = {t: 0 for t in self.topics if wanted is None or t in wanted}
        report.first_ns = report.last_ns = None
        # what the survey found stays; losses found while reading indexed files are added
        report.losses, report.stopped_at, report.stop_reason = self._survey_state
        report.losses = list(report.losses)
        if self.storage == "sqlite3":
            yield from self._sqlite_messages(wanted)
            return
        for mf, summary in zip(self._mcaps, self._summaries):
            if summary is None:
                yield from self._counted(self._scan_messages(mf, wanted))
                continue
            cmap = self._channel_map(summary.channels, summary.schemas, wanted)
            if not cmap:
                continue
            chunks = sorted(summary.chunks, key=lambda c: (c.start, c.offset))
            if _overlapping(chunks):
                yield from self._counted(self._merged(mf, chunks, cmap))
                continue
            # the common case: chunks in time order, one at a time, counted per chunk
            ids = set(cmap)
            counts = report.messages
            cid_of = operator.itemgetter(2)
            for ref in chunks:
                block = self._read_chunk(mf, ref, ids)
                if not block:
                    continue
                for cid, n in collections.Counter(map(cid_of, block)).items():
                    counts[cmap[cid][0]] += n
                if report.first_ns is None or block[0][0] < report.first_ns:
                    report.first_ns = block[0][0]
                if report.last_ns is None or block[-1][0] > report.last_ns:
                    report.last_ns = block[-1][0]
                for log_time, _, cid, data in block:
                    topic, msgtype = cmap[cid]
                    yield topic, msgtype, log_time, data
        if report.mode == "indexed":
            for topic, n in report.messages.items():
                exp = report.expected.get(topic)
                if exp is not None and n < exp and not report.losses:
                    report.problems.append(
                        f"{topic}: read {n} messages, the summary lists {exp}")

    def _counted(self, source: Iterator[Message]) -> Iterator[Message]:
        report = self.report
        counts = report.messages
        first = report.first_ns
        last = report.last_ns
        try:
            for item in source:
                counts[item[0]] += 1
                t = item[2]
                if first is None or t < first:
                    first = t
                if last is None or t > last:
                    last = t
                yield item
        finally:
            report.first_ns, report.last_ns = first, last

    def _channel_map(self, channels: dict[int, tuple[int, str, str]], schemas: dict[int, str],
                     wanted: Optional[set]) -> dict[int, tuple[str, str]]:
        out = {}
        for cid, (sid, topic, _enc) in channels.items():
            if wanted is None or topic in wanted:
                out[cid] = (topic, schemas.get(sid, ""))
        return out

    def _merged(self, mf: _McapFile, chunks: list, cmap: dict) -> Iterator[Message]:
        """Chunks that overlap in time: a lazy k-way merge (a chunk is read only when the merge
        reaches its start time)."""
        ids = set(cmap)

        def lazy(ref: _ChunkRef):
            yield (ref.start, ref.offset, -1, 0, b"")      # sentinel: nothing read yet
            for log_time, order, cid, data in self._read_chunk(mf, ref, ids):
                yield (log_time, ref.offset, order, cid, data)

        for log_time, _, order, cid, data in heapq.merge(*(lazy(r) for r in chunks)):
            if order < 0:
                continue
            topic, msgtype = cmap[cid]
            yield topic, msgtype, log_time, data

    def _read_chunk(self, mf: _McapFile, ref: _ChunkRef, ids: set) -> list:
        record = mf.read_at(ref.offset, ref.length)
        if len(record) != ref.length:
            self.report.losses.append(ChunkLoss(mf.name, ref.offset, "chunk cut off", ref.start,
                                                ref.end))
            return []
        out, loss, _ = _ChunkReader.parse(record, mf.name, ref.offset, ids)
        if loss is not None:
            if loss.start_ns is None:
                loss.start_ns, loss.end_ns = ref.start, ref.end
            self.report.losses.append(loss)
        return out

    def _scan_messages(self, mf: _McapFile, wanted: Optional[set]) -> Iterator[Message]:
        schemas: dict[int, str] = {}
        channels: dict[int, tuple[int, str, str]] = {}
        for cid, (log_time, data) in self._scan(mf, wanted, schemas, channels, survey=False):
            sid, topic, _ = channels[cid]
            yield topic, schemas.get(sid, ""), log_time, data

    def _scan(self, mf: _McapFile, wanted: Optional[set], schemas: dict, channels: dict,
              survey: bool):
        """Front-to-back read of one file.

        Yields (channel id, message count) when ``survey`` (one item per chunk/message), else
        (channel id, (log_time, data)) for the wanted topics. Records stop reasons and losses in
        the report (only in survey, or when no survey ran, so they are not reported twice).
        """
        report = self.report
        note = survey        # the survey reports losses; the message pass finds the same ones
        f = mf.f
        pos = mf.data_start
        size = mf.size
        ids: Optional[set] = None

        def on_record(kind, *fields):
            if kind == "schema":
                schemas[fields[0]] = fields[1]
            else:
                cid, sid, topic, enc = fields
                channels[cid] = (sid, topic, enc)

        def wanted_ids():
            return {cid for cid, (_, topic, _) in channels.items()
                    if wanted is None or topic in wanted}

        stop_reason = ""
        while True:
            if pos + 9 > size:
                if pos < size:
                    stop_reason = (f"the file ends inside a record header ({size - pos} bytes "
                                   "left): the recording was cut off")
                else:
                    stop_reason = "the file ends without a data-end record: the recording was cut off"
                break
            f.seek(pos)
            head = f.read(9)
            op, length = _REC.unpack_from(head, 0)
            if op == 0 or (op > OP_DATA_END and op < 0x80):
                stop_reason = f"invalid record opcode {op:#04x}: the file is damaged here"
                break
            if pos + 9 + length > size:
                stop_reason = (f"the record at this offset (opcode {op:#04x}, {length} bytes) runs "
                               f"past the end of the file: the recording was cut off")
                break
            if op == OP_DATA_END or op == OP_FOOTER:
                pos = None
                break
            if op == OP_CHUNK:
                record = head + f.read(length)
                before = len(channels)
                parsed, loss, count = _ChunkReader.parse(
                    record, mf.name, pos, None if survey else (ids or set()), on_record)
                if len(channels) != before or ids is None:
                    ids = wanted_ids()
                    if not survey:
                        # channels declared inside this very chunk: parse once more with them
                        parsed, loss, count = _ChunkReader.parse(record, mf.name, pos, ids)
                if loss is not None and note:
                    report.losses.append(loss)
                if survey:
                    for _, _, cid, _ in parsed:
                        yield cid, 1
                else:
                    for log_time, _, cid, data in parsed:
                        yield cid, (log_time, data)
            elif op == OP_MESSAGE:
                body = f.read(length)
                try:
                    cid, _, log_time, _ = struct.unpack_from("<HIQQ", body, 0)
                except struct.error:
                    stop_reason = "a message record is too short: the file is damaged here"
                    break
                if cid in channels:
                    if survey:
                        yield cid, 1
                    elif ids is not None and cid in ids:
                        yield cid, (log_time, body[22:])
                elif note:
                    report.problems.append(f"{mf.name}: message at byte {pos} on an undeclared "
                                           f"channel {cid}")
            elif op in (OP_SCHEMA, OP_CHANNEL):
                body = f.read(length)
                try:
                    on_record("schema" if op == OP_SCHEMA else "channel",
                              *(_parse_schema(body) if op == OP_SCHEMA else _parse_channel(body)))
                except (struct.error, _Corrupt, UnicodeDecodeError):
                    if note:
                        report.problems.append(f"{mf.name}: damaged schema/channel record at "
                                               f"byte {pos}")
                ids = wanted_ids()
            pos += 9 + length
        if pos is not None and note and report.stopped_at is None:
            report.stopped_at = (mf.name, pos)
            report.stop_reason = stop_reason

    def _sqlite_messages(self, wanted: Optional[set]) -> Iterator[Message]:
        reader = self._rosbags
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        yield from self._counted(
            (c.topic, c.msgtype, t, raw) for c, t, raw in reader.messages(connections=conns))

    def close(self) -> None:
        for mf in self._mcaps:
            mf.close()
        self._mcaps = []
        if self._rosbags is not None:
            self._rosbags.close()
            self._rosbags = None

    def __enter__(self) -> "Bag":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# -- finding the files of a bag -----------------------------------------------------------------

_SPLIT = re.compile(r"^(?P<stem>.*)_(?P<index>\d+)\.mcap$")


def _split_key(path: Path) -> tuple:
    m = _SPLIT.match(path.name)
    return (m.group("stem"), int(m.group("index"))) if m else (path.stem, -1)


def _read_metadata(path: Path) -> tuple[Optional[str], list[str], dict]:
    try:
        data = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        info = data["rosbag2_bagfile_information"]
        storage = info.get("storage_identifier")
        files = list(info.get("relative_file_paths") or [])
        topics = {t["topic_metadata"]["name"]: (t["topic_metadata"].get("type", ""),
                                                 t.get("message_count"))
                  for t in info.get("topics_with_message_count") or []}
        return storage, files, topics
    except Exception:
        return None, [], {}


def open_bag(path: str | os.PathLike[str]) -> Bag:
    """Open a rosbag2 bag directory, a bare ``.mcap`` file, or a SQLite3 ``.db3`` bag.

    A bag directory without ``metadata.yaml`` (rosbag2 writes it on a clean shutdown only) is
    read from its ``.mcap`` files. A damaged or cut-off MCAP is surveyed for salvage.

    Raises:
        BagError: the path does not exist, or nothing in it can be read.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    metadata_topics: dict = {}
    if path.is_file():
        if path.suffix == ".db3":
            return _open_sqlite(path.parent if (path.parent / "metadata.yaml").exists() else path)
        bag = Bag(path, [path], "mcap", {})
    else:
        storage, rel, metadata_topics = _read_metadata(path)
        if storage == "sqlite3" or (storage is None and list(path.glob("*.db3"))):
            return _open_sqlite(path)
        files = [path / r for r in rel] if rel else sorted(path.glob("*.mcap"), key=_split_key)
        if not files:
            raise BagError(f"{path}: a directory with no .mcap files and no usable metadata.yaml; "
                           "not a rosbag2 bag")
        bag = Bag(path, files, "mcap", metadata_topics)
        if not (path / "metadata.yaml").exists():
            bag.report.problems.append(
                f"{path}: no metadata.yaml (the recorder did not shut down cleanly)")
    try:
        bag._open_mcap()
    except BaseException:
        bag.close()
        raise
    return bag


def _open_sqlite(path: Path) -> Bag:
    from rosbags.rosbag2 import Reader
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:
        raise BagError(f"{path}: cannot read this SQLite3 bag: {exc}") from None
    bag = Bag(path, [path], "sqlite3", {})
    bag.report.mode = "sqlite3"
    bag._rosbags = reader
    for c in reader.connections:
        bag._add_topic(c.topic, c.msgtype, c.ext.serialization_format, c.msgcount)
        bag.report.expected[c.topic] = bag.topics[c.topic].count or 0
    return bag


def _is_bag_dir(path: Path) -> bool:
    if (path / "metadata.yaml").is_file():
        return True
    mcaps = list(path.glob("*.mcap"))
    return bool(mcaps) and all(_split_key(p)[0] == path.name for p in mcaps)


def discover_bags(paths: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """Expand arguments into bags: a bag directory or a ``.mcap``/``.db3`` file is one bag; any
    other directory is searched (recursively, sorted by name) for bags. The order is
    deterministic: arguments in order, each directory's bags sorted by path.

    Raises:
        BagError: an argument does not exist, or a directory holds no bag.
    """
    out: list[Path] = []
    for arg in paths:
        path = Path(arg)
        if not path.exists():
            raise BagError(f"{path}: no such file or directory")
        if path.is_file() or _is_bag_dir(path):
            out.append(path)
            continue
        found = _search(path)
        if not found:
            raise BagError(f"{path}: no rosbag2 bag (directory with metadata.yaml or .mcap file) "
                           "in this directory")
        out.extend(found)
    return out


def _search(directory: Path) -> list[Path]:
    found: list[Path] = []
    for entry in sorted(directory.iterdir()):
        if entry.name.startswith("."):
            continue                    # e.g. a writer's temporary .name.tmp-* directory
        if entry.is_dir():
            if _is_bag_dir(entry):
                found.append(entry)
            else:
                found.extend(_search(entry))
        elif entry.suffix in (".mcap", ".db3") and entry.is_file():
            found.append(entry)
    return found
