"""Open a rosbag2 bag and read its messages as raw CDR bytes: rosbags for every healthy file,
:mod:`mos_monitor.salvage` for an MCAP that is cut off or damaged.

One API for every consumer (the replay tool, the real-time ``play`` tool)::

    with open_bag("bags/small_backward") as bag:   # a bag directory, a .mcap or a .db3 file
        bag.topics                                 # {"/com": TopicInfo(...), ...}
        for topic, msgtype, log_time_ns, raw in bag.messages({"/com", "/platform"}):
            ...                                    # raw: CDR bytes (encapsulation header first)
        print(bag.report.summary())                # what was read, lost, and where it stopped
"""

from __future__ import annotations

import heapq
import itertools
import operator
import os
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Iterable, Iterator, Optional, Protocol, Sequence

import yaml
from rosbags.rosbag2 import Reader

from . import salvage
from .salvage import ChunkLoss

if sys.version_info >= (3, 14):  # pragma: no cover
    from compression import zstd
else:
    from backports import zstd  # rosbags' own zstd dependency

__all__ = [
    "Bag", "BagError", "ChunkLoss", "ReadReport", "TopicInfo", "discover_bags", "open_bag",
]

Message = tuple[str, str, int, bytes]       # topic, msgtype, log_time_ns, raw CDR
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"            # a CDR payload starts with 0x00, never with this
_STORAGE_SUFFIXES = (".mcap", ".db3")
_SPLIT = re.compile(r"^(?P<stem>.*)_(?P<index>\d+)\.(mcap|db3)(\.zstd)?$")


class BagError(Exception):
    """The input cannot be read at all; the message says which file, why, and what to do."""


@dataclass
class TopicInfo:
    """A topic of the bag.

    Attributes:
        name: topic name.
        msgtype: ROS type, e.g. ``nav_msgs/msg/Odometry``.
        encoding: message encoding (``cdr`` for rosbag2).
        count: messages the bag holds for it (from its index, or counted by the salvage
            survey); None if unknown.
    """

    name: str
    msgtype: str
    encoding: str = "cdr"
    count: Optional[int] = None


@dataclass
class ReadReport:
    """What reading a bag gave, filled by :func:`open_bag` and while :meth:`Bag.messages` runs.

    Attributes:
        path: the bag.
        mode: ``indexed`` (every file read by rosbags through its index), ``scan`` (some file
            read front to back: salvage, or a file rosbags cannot read) or ``sqlite3``.
        messages: messages yielded per topic (all topics the iteration selected).
        expected: messages the bag holds per topic according to its index, the salvage survey,
            or its ``metadata.yaml`` if that lists more; compare with ``messages``.
        first_ns, last_ns: first and last log time yielded.
        stopped_at: (file, byte offset) where reading of a file stopped early, or None.
        stop_reason: why it stopped there.
        file_sizes: size in bytes of each file read front to back.
        losses: chunks that could not be read.
        problems: every other irregularity that may have cost messages, as text.
        notes: irregularities that cost nothing (e.g. a damaged summary section whose data
            section was read in full), as text.
        complete: True when nothing was lost: every file read to its end, no chunk lost, no
            problem.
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
    notes: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return self.stopped_at is None and not self.losses and not self.problems

    def summary(self) -> str:
        """A few lines for a person: counts, span, losses, where it stopped, notes."""
        total = sum(self.messages.values())
        span = ""
        if self.first_ns is not None and self.last_ns is not None:
            span = (f", log time {self.first_ns} .. {self.last_ns} ns "
                    f"({(self.last_ns - self.first_ns) * 1e-9:.3f} s)")
        lines = [f"read {total} messages ({self.mode}){span}"]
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
        lines.extend("  lost " + loss.describe() for loss in self.losses)
        lines.extend("  " + text for text in self.problems + self.notes)
        return "\n".join(lines)

    def add_survey(self, found: salvage.Survey, size: int) -> None:
        """Take in what a salvage survey of one file found."""
        self.file_sizes[found.file] = size
        self.losses.extend(found.losses)
        self.problems.extend(found.problems)
        if found.stopped_at is not None:
            if self.stopped_at is None:
                self.stopped_at, self.stop_reason = (found.file, found.stopped_at), found.stop_reason
            else:
                self.problems.append(f"{found.file}: reading stopped at byte {found.stopped_at}: "
                                     f"{found.stop_reason}")


# -- the storage files of a bag -------------------------------------------------------------------

class _Source(Protocol):
    """One storage file of a bag, opened for reading."""

    mode: str
    channels: list[tuple[str, str, str, int]]      # topic, msgtype, encoding, message count
    span: Optional[tuple[int, int]]                # first and last log time, if any message

    def messages(self, wanted: Optional[set[str]], report: ReadReport) -> Iterator[Message]:
        """The file's messages on the wanted topics (all if None), ascending in log time; counts
        them per topic in ``report.messages`` and widens the report's log-time span."""

    def close(self) -> None:
        """Release the file."""


class _RosbagsFile:
    """A storage file that rosbags reads: a ``.db3``, or an MCAP whose summary passed
    :func:`salvage.check`. Should rosbags still fail on a chunk the check cannot see (a bad
    CRC), the rest of the file is read by salvage from where rosbags stopped."""

    def __init__(self, path: Path, name: str, verdict: Optional[salvage.Verdict]) -> None:
        self.path, self.name, self.verdict = path, name, verdict
        self.mode = "sqlite3" if verdict is None else "indexed"
        self.reader = Reader(path)
        self.reader.open()
        try:
            conns = self.reader.connections
            if verdict is not None:
                _agree(conns, verdict)
            self.channels = [(c.topic, c.msgtype, c.ext.serialization_format, c.msgcount)
                             for c in conns]
            self.span = ((self.reader.start_time, self.reader.end_time - 1)
                         if self.reader.message_count else None)
        except BaseException:
            self.reader.close()
            raise

    def messages(self, wanted: Optional[set[str]], report: ReadReport) -> Iterator[Message]:
        conns = [c for c in self.reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        counts = report.messages
        first, last, tied = None, -1, 0
        try:
            for conn, log_time, raw in self.reader.messages(connections=conns):
                counts[conn.topic] += 1
                if log_time != last:             # rosbags yields in ascending log time
                    if first is None:
                        first = log_time
                    last, tied = log_time, 0
                tied += 1
                yield conn.topic, conn.msgtype, log_time, raw
        except Exception as exc:  # rosbags stops at a chunk it cannot decode
            _saw(report, first, last)
            first = None
            if self.mode == "sqlite3":
                report.problems.append(f"{self.name}: reading stopped after log time {last} ns "
                                       f"({type(exc).__name__}: {exc})")
                return
            report.notes.append(f"{self.name}: rosbags stopped after log time {last} ns "
                                f"({exc}); the rest was read front to back")
            found = salvage.survey(self.path, self.name, self.verdict.channels)
            report.add_survey(found, os.path.getsize(self.path))
            yield from _salvaged(self.path, found, wanted, report, after=(last, tied))
        finally:
            _saw(report, first, last)

    def close(self) -> None:
        self.reader.close()


def _agree(conns: list, verdict: salvage.Verdict) -> None:
    """Raise ValueError unless rosbags' connections are the checked summary's channels."""
    by_id = {c.id: c for c in conns}
    for cid, channel in verdict.channels.items():
        conn, count = by_id.get(cid), verdict.counts.get(cid, 0)
        if conn is None:
            if count:
                raise ValueError(f"rosbags does not list channel {cid} ({channel.topic})")
        elif (conn.topic, conn.msgcount) != (channel.topic, count) or (
                channel.msgtype and conn.msgtype != channel.msgtype):
            raise ValueError(f"rosbags reads channel {cid} as {conn.topic} ({conn.msgtype}, "
                             f"{conn.msgcount} messages), the summary says {channel.topic} "
                             f"({channel.msgtype}, {count} messages)")


def _salvaged(path: Path, found: salvage.Survey, wanted: Optional[set[str]], report: ReadReport,
              after: Optional[tuple[int, int]] = None) -> Iterator[Message]:
    names = {cid: (ch.topic, ch.msgtype) for cid, ch in found.channels.items()
             if wanted is None or ch.topic in wanted}
    counts = report.messages
    first = last = None
    try:
        for log_time, cid, data in salvage.read(path, found, set(names), after):
            topic, msgtype = names[cid]
            counts[topic] += 1
            if first is None:
                first = last = log_time
            first, last = min(first, log_time), max(last, log_time)
            yield topic, msgtype, log_time, data
    finally:
        _saw(report, first, last)


def _saw(report: ReadReport, first: Optional[int], last: Optional[int]) -> None:
    """Widen the report's log-time span by [first, last] (nothing if first is None)."""
    if first is not None and last is not None:
        report.first_ns = first if report.first_ns is None else min(report.first_ns, first)
        report.last_ns = last if report.last_ns is None else max(report.last_ns, last)


class _SalvagedFile:
    """An MCAP read front to back by :mod:`mos_monitor.salvage`: cut off, damaged, or outside
    what rosbags reads (no index, messages outside chunks)."""

    mode = "scan"

    def __init__(self, path: Path, name: str, why: str, damaged: bool,
                 report: ReadReport) -> None:
        self.path = path
        try:
            self.found = salvage.survey(path, name)
        except salvage.Unreadable as exc:
            raise BagError(f"{name}: {exc}") from None
        found = self.found
        report.add_survey(found, os.path.getsize(path))
        whole = found.stopped_at is None and not found.losses and not found.problems
        if damaged:
            (report.notes if whole else report.problems).append(
                f"{name}: {why}; read its data section front to back"
                + ("; nothing was lost" if whole else ""))
        else:
            report.notes.append(f"{name}: read front to back: {why}")
        self.channels = [(ch.topic, ch.msgtype, ch.encoding, found.counts.get(cid, 0))
                         for cid, ch in found.channels.items()]
        self.span = found.span

    def messages(self, wanted: Optional[set[str]], report: ReadReport) -> Iterator[Message]:
        return _salvaged(self.path, self.found, wanted, report)

    def close(self) -> None:
        pass


def _open_file(path: Path, name: str, report: ReadReport) -> _Source:
    """Open one storage file with the reader that can read it."""
    if path.suffix == ".db3":
        try:
            return _RosbagsFile(path, name, None)
        except Exception as exc:
            raise BagError(f"{name}: cannot read this SQLite3 file ({exc}); a damaged SQLite3 "
                           "bag cannot be salvaged here (try sqlite3's .recover)") from None
    try:
        verdict = salvage.check(path)
    except salvage.Unreadable as exc:
        raise BagError(f"{name}: {exc}") from None
    if verdict.trusted:
        if verdict.reason:
            report.problems.append(f"{name}: {verdict.reason}")
        try:
            return _RosbagsFile(path, name, verdict)
        except Exception as exc:  # rosbags refuses the file or reads it differently
            return _SalvagedFile(path, name, f"rosbags cannot read it ({exc})", False, report)
    return _SalvagedFile(path, name, verdict.reason, verdict.damaged, report)


# -- the bag --------------------------------------------------------------------------------------

class Bag:
    """An opened bag (see :func:`open_bag`): iterate :meth:`messages`, then read :attr:`report`."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.report = ReadReport(str(path))
        self.topics: dict[str, TopicInfo] = {}
        self._sources: list[_Source] = []
        self._inflate = False        # payloads may be zstd frames (rosbag2 compression mode message)
        self._tmp: Optional[tempfile.TemporaryDirectory] = None
        self._opened: tuple = ()

    def _add(self, source: _Source) -> None:
        self._sources.append(source)
        for topic, msgtype, encoding, count in source.channels:
            msgtype = "" if msgtype == "__schemaless__" else msgtype
            info = self.topics.get(topic)
            if info is None:
                self.topics[topic] = TopicInfo(topic, msgtype, encoding, count)
            else:
                if msgtype and info.msgtype != msgtype:
                    self.report.problems.append(
                        f"topic {topic} appears with two types: {info.msgtype} and {msgtype}")
                info.count = (info.count or 0) + count

    def messages(self, topics: Optional[Iterable[str]] = None) -> Iterator[Message]:
        """Yield ``(topic, msgtype, log_time_ns, raw)`` for the chosen topics (default: all), in
        ascending log time (equal log times in file order; messages that a file holds outside
        chunks, in the order it holds them). The report is reset and filled as it runs."""
        wanted = None if topics is None else set(topics)
        report = self.report
        report.losses, report.problems, report.notes, report.stopped_at, report.stop_reason = (
            list(self._opened[0]), list(self._opened[1]), list(self._opened[2]),
            *self._opened[3:])
        report.messages = {t: 0 for t in self.topics if wanted is None or t in wanted}
        report.first_ns = report.last_ns = None
        streams = [s.messages(wanted, report) for s in self._sources]
        if self._inflate:
            streams = [self._inflated(s) for s in streams]
        if len(streams) == 1:
            merged: Iterator[Message] = streams[0]
        elif _sequential([s.span for s in self._sources]):
            merged = itertools.chain(*streams)
        else:
            merged = heapq.merge(*streams, key=operator.itemgetter(2))
        yield from merged
        short = {t: n for t, n in report.messages.items() if n < report.expected.get(t, n)}
        if short and report.mode == "indexed" and not report.losses:
            # rosbags skipped what it could not parse inside a chunk: find out where
            for source in self._sources:
                if isinstance(source, _RosbagsFile) and source.mode == "indexed":
                    report.losses.extend(salvage.survey(source.path, source.name,
                                                        source.verdict.channels).losses)
            report.problems.extend(f"{t}: read {n} messages, the index lists "
                                   f"{report.expected[t]}" for t, n in sorted(short.items()))

    def _inflated(self, source: Iterator[Message]) -> Iterator[Message]:
        """Payloads decompressed where they are zstd frames (rosbag2's message compression)."""
        bad = 0
        try:
            for topic, msgtype, log_time, raw in source:
                if raw[:4] == ZSTD_MAGIC:
                    try:
                        raw = zstd.decompress(raw)
                    except zstd.ZstdError:
                        bad += 1
                        self.report.messages[topic] -= 1
                        continue
                yield topic, msgtype, log_time, raw
        finally:
            if bad:
                self.report.problems.append(f"{bad} compressed messages could not be "
                                            "decompressed (skipped)")

    def close(self) -> None:
        for source in self._sources:
            source.close()
        self._sources = []
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> "Bag":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _sequential(spans: list[Optional[tuple[int, int]]]) -> bool:
    """True if each file's messages all come at or after the previous files' (no merge needed)."""
    latest = None
    for span in spans:
        if span is None:
            continue
        if latest is not None and span[0] < latest:
            return False
        latest = span[1] if latest is None else max(latest, span[1])
    return True


# -- opening --------------------------------------------------------------------------------------

def _split_key(path: Path) -> tuple[str, int]:
    """(stem, split index) of a storage file: ``trial_3.mcap.zstd`` -> ("trial", 3)."""
    m = _SPLIT.match(path.name)
    if m:
        return m.group("stem"), int(m.group("index"))
    name = path.name[:-5] if path.name.endswith(".zstd") else path.name
    return name.rsplit(".", 1)[0], -1


def _read_metadata(path: Path) -> tuple[Optional[dict], str]:
    """The ``rosbag2_bagfile_information`` of a bag directory, or (None, why not)."""
    meta = path / "metadata.yaml"
    if not meta.is_file():
        return None, "no metadata.yaml (the recorder did not shut down cleanly, or the bag " \
                     "was copied without it)"
    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        if not isinstance(info, dict):
            raise TypeError("not a mapping")
        return info, ""
    except Exception as exc:
        return None, f"metadata.yaml is unreadable ({type(exc).__name__})"


def _storage_files(path: Path, report: ReadReport) -> tuple[list[Path], dict[str, int], str]:
    """(storage files, message counts per topic from metadata.yaml, compression mode)."""
    if path.is_file():
        return [path], {}, ""
    info, why = _read_metadata(path)
    if info is None:
        report.notes.append(f"{path}: {why}; its files were read directly")
        files = sorted((p for p in path.iterdir() if p.is_file() and _is_storage(p)),
                       key=_split_key)
        if not files:
            raise BagError(f"{path}: a directory with no .mcap or .db3 files and no usable "
                           "metadata.yaml; not a rosbag2 bag (pass a bag directory, a .mcap or "
                           "a .db3 file)")
        return files, {}, ""
    files = []
    for rel in info.get("relative_file_paths") or []:
        file = path / PurePath(str(rel)).name
        plain = file.with_suffix("") if file.suffix == ".zstd" else file
        if file.exists() or plain.exists():
            files.append(file if file.exists() else plain)   # a crash before file compression
        else:
            report.problems.append(f"{file}: listed in metadata.yaml but missing")
    if not files:
        raise BagError(f"{path}: none of the files its metadata.yaml lists exist")
    counts = {}
    for entry in info.get("topics_with_message_count") or []:
        try:
            counts[entry["topic_metadata"]["name"]] = int(entry["message_count"])
        except (KeyError, TypeError, ValueError):
            pass
    return files, counts, str(info.get("compression_mode") or "").lower()


def _is_storage(path: Path) -> bool:
    name = path.name[:-5] if path.name.endswith(".zstd") else path.name
    return name.endswith(_STORAGE_SUFFIXES)


def _plain(file: Path, bag: Bag) -> tuple[Path, str]:
    """A path rosbags and salvage can read for ``file`` (decompressed if it is a ``.zstd`` of
    rosbag2's file compression; given a ``.mcap`` name if it has none), and its name for people."""
    if file.suffix != ".zstd" and file.suffix in _STORAGE_SUFFIXES:
        return file, str(file)
    if bag._tmp is None:
        bag._tmp = tempfile.TemporaryDirectory(prefix="mos_bag_")
    tmp = Path(bag._tmp.name)
    if file.suffix != ".zstd":                      # an MCAP under another name
        link = tmp / (file.name + ".mcap")
        link.symlink_to(file.resolve())
        return link, str(file)
    out = tmp / file.with_suffix("").name
    if out.suffix not in _STORAGE_SUFFIXES:
        out = out.with_name(out.name + ".mcap")
    try:
        why = _decompress_file(file, out)
    except OSError as exc:
        raise BagError(f"{file}: cannot decompress it into {tmp} ({exc.strerror}); make room "
                       "there or point TMPDIR elsewhere") from None
    if why:
        bag.report.problems.append(f"{file}: the zstd-compressed file is {why}; salvaging the "
                                   f"{out.stat().st_size} bytes it gave")
    return out, f"{file} (decompressed)"


def _decompress_file(src: Path, dst: Path) -> str:
    """Decompress the zstd file ``src`` into ``dst`` as far as it goes; "" if whole, else what
    is wrong (everything before the damage is written)."""
    with src.open("rb") as fin, dst.open("wb") as fout:
        inflater, partial = zstd.ZstdDecompressor(), False
        for block in iter(lambda: fin.read(1 << 20), b""):
            while block:
                try:
                    fout.write(inflater.decompress(block))
                except zstd.ZstdError as exc:
                    return f"damaged ({exc})"
                if inflater.eof:                      # a frame ends; another may follow
                    block, inflater, partial = inflater.unused_data, zstd.ZstdDecompressor(), False
                else:
                    block, partial = b"", True
    return "cut off (its last zstd frame is incomplete)" if partial else ""


def open_bag(path: str | os.PathLike[str]) -> Bag:
    """Open a rosbag2 bag directory, a bare ``.mcap`` file, or a SQLite3 ``.db3`` file.

    Every storage file is read by rosbags, unless it is an MCAP that is cut off, damaged, or
    outside what rosbags reads: that one is surveyed and read front to back
    (:mod:`mos_monitor.salvage`). Compression modes ``file`` and ``message`` are undone here, so
    that a bag directory without ``metadata.yaml`` (rosbag2 writes it on a clean shutdown only)
    is read the same.

    Raises:
        BagError: the path does not exist, or nothing in it can be read.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    bag = Bag(path)
    report = bag.report
    try:
        files, metadata_counts, compression = _storage_files(path, report)
        # rosbag2's message compression: said by metadata.yaml, or unknown without it
        bag._inflate = compression == "message" or not (path / "metadata.yaml").is_file()
        for file in files:
            plain, name = _plain(file, bag)
            bag._add(_open_file(plain, name, report))
        if not bag.topics:
            raise BagError(f"{path}: no topics could be read (no channel records before the "
                           "damage, or an empty recording)")
        modes = {s.mode for s in bag._sources}
        report.mode = "scan" if "scan" in modes else "sqlite3" if modes == {"sqlite3"} \
            else "indexed"
        report.expected = {t: i.count for t, i in bag.topics.items() if i.count is not None}
        if report.mode == "scan":
            # what the recorder wrote, if its metadata.yaml survived: more than was readable
            for topic, count in metadata_counts.items():
                if count > report.expected.get(topic, 0):
                    report.expected[topic] = count
        bag._opened = (list(report.losses), list(report.problems), list(report.notes),
                       report.stopped_at, report.stop_reason)
    except BaseException:
        bag.close()
        raise
    return bag


# -- finding bags ---------------------------------------------------------------------------------

def _is_bag_dir(path: Path) -> bool:
    if (path / "metadata.yaml").is_file():
        return True
    files = [p for p in path.glob("*") if p.is_file() and _is_storage(p)]
    return bool(files) and all(_split_key(p)[0] == path.name for p in files)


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
        elif entry.suffix in _STORAGE_SUFFIXES and entry.is_file():
            found.append(entry)
    return found
