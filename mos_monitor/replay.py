"""``replay``: run recorded trials through the live node's computation, offline.

Synopsis::

    replay BAG [BAG ...] [-o DIR] [--params-file FILE] [-r NAME:=TOPIC ...] [-p NAME:=VALUE ...]
           [--profile NAME] [--force] [--jobs N] [--copy-inputs] [--no-figure] [--all-figures]
           [--csv-detail] [--quiet] [--ros-args ... [--]]

``BAG`` is a rosbag2 bag directory, a bare ``.mcap`` (or ``.db3``) file, or a directory that
holds bags (all of them are replayed, in sorted order). Every message of the input topics goes,
in log-time order, to one :class:`~mos_monitor.monitor.Monitor` — the object the live node
drives from its callbacks — so the numbers are the node's numbers. See the README's "Replay" section for
the outputs, the CSV columns and the exit codes; in short, per bag ``<stem>`` in ``DIR``:

* ``<stem>_mos/`` — a rosbag2 MCAP bag with the node's output topics (log time = the CoM
  sample's stamp), and the input topics too with ``--copy-inputs``;
* ``<stem>.csv`` — one row per computed CoM sample, every model;
* ``<stem>_summary.csv`` / ``<stem>_summary.txt`` — per trial, the paper's Table 4 layout;
* ``<stem>.png`` — the first trial drawn like Fig. 2A (every trial with ``--all-figures``);

and, for more than one bag, ``summary.csv`` / ``summary.txt`` over all of them.

Exit codes: 0 ok; 2 usage or configuration error; 3 an input was damaged or cut off and was
salvaged partially (outputs written for what was read); 4 an input is unusable (missing,
empty, not a bag, a required topic missing or of the wrong type, no trigger, nothing
computable); 5 an output exists (use ``--force``) or cannot be written, or another replay
holds the output folder (:class:`OutputLock`); 1 an internal error
(a bug: the traceback is printed); 130 interrupted (Ctrl-C, SIGTERM). With several bags the
highest code wins.

Speed: the messages are read raw (:mod:`mos_monitor.bagread`), only the needed fields are
decoded (:mod:`mos_monitor.cdr`), each sample becomes one packed float64 vector; every 2048
samples the CSV lines are formatted in a forked child process (``%.17g``, on the other core)
and the output bag's messages, fixed-size records, are packed with numpy into one chunk of the
rosbags MCAP writer that :class:`~mos_monitor.bagwrite.BagWriter` opens (falling back to one
``write_raw`` per message if that writer's internals ever change); figures are drawn in forked
children too. Memory is bounded: nothing grows with the length of the bag except counters and
one summary record per trial (see the README, "Replay").
"""

from __future__ import annotations

import argparse
import collections
import math
import os
import secrets
import shlex
import signal
import socket
import struct
import sys
import time
import traceback
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import numpy as np

from . import cdr
from .bagread import BagError, discover_bags, open_bag
from .model import MODELS, ConfigurationError
from .monitor import FAULTS, Monitor
from .outputs import (
    BOS_FRAME, POINT, POLYGON, Layout, OutMsg, bos_corners, encode, output_messages,
)
from .rosconfig import describe, params_files, read, split_ros_args
from .settings import MonitorSettings, build_settings, package_config_dir
from .summary import TrialResult, TrialTracker, format_table, write_csv

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_SALVAGED, EXIT_UNUSABLE, EXIT_OUTPUT = 0, 1, 2, 3, 4, 5
EXIT_INTERRUPTED = 130

#: Ground-truth step onsets written by the simulator (std_msgs/Header, stamp = foot-off).
SIM_STEP_TOPIC = "/sim/step"
#: The input topics by role, as the node names them (resolved by rcl: remaps, namespace).
INPUT_TOPICS = {"com": "com", "platform": "platform", "trial_start": "trial_start",
                "bos_markers": "bos_markers", "sim step": SIM_STEP_TOPIC}
#: Input types per role.
ODOMETRY = "nav_msgs/msg/Odometry"
HEADER = "std_msgs/msg/Header"
#: CoM samples per output chunk (and per CSV write).
BATCH = 2048
#: Samples kept from before a trial's start, for its figure.
RING = 2048
#: Figures drawn at once in child processes (--all-figures on a long bag).
MAX_FIGURE_CHILDREN = 2

_PROG = "replay"


class UsageError(Exception):
    """Bad command line or configuration (exit 2)."""


class InputError(Exception):
    """An input bag that cannot be used (exit 4)."""


class OutputError(Exception):
    """An output that exists or cannot be written (exit 5)."""


# -- the output bag -------------------------------------------------------------------------------

class _ChunkPacker:
    """Builds MCAP chunks of fixed-size message records with numpy and hands them to the
    rosbags MCAP storage writer that a BagWriter opened (its file, chunk list and counters).

    One sample = one record per output message, always the same bytes except the stamps and
    values, so a chunk of n samples is an (n × row) byte array: a template row broadcast,
    then one strided assignment per variable field. The message index of each channel is
    arithmetic (row offset + record offset). Input messages copied through (``--copy-inputs``)
    are appended as raw records to the same chunk.
    """

    def __init__(self, bag, messages: list[OutMsg], copy_topics: Sequence[str]) -> None:
        writer = bag.rosbags_writer                    # rosbags Writer
        storage = writer.storage                       # rosbags McapWriter
        self.bag, self.writer, self.storage = bag, writer, storage
        self.ids = [bag.connection_id(m.topic) for m in messages]
        self.topics = [m.topic for m in messages]
        self.copy_ids = {t: bag.connection_id(t) for t in copy_topics}
        self.compression = storage.compression
        self.compressor = storage.compressor
        template = bytearray()
        fields = []      # (byte offset, kind, source)
        rec_offsets = []
        for m, cid in zip(messages, self.ids):
            data = encode(m, 0, _ZeroVec())
            start = len(template)
            rec_offsets.append(start)
            template += struct.pack("<BQHIQQ", 0x05, 22 + len(data), cid, 0, 0, 0) + data
            fields.append((start + 15, "stamps", None))
            d = start + 31
            if m.kind == "f64":
                fields.append((d + 4, "f64", m.src))
            elif m.kind == "bool":
                fields.append((d + 4, "u8", m.src))
            else:
                fields.append((d + 4, "sec", None))
                fields.append((d + 8, "nsec", None))
                head = cdr.header_size(BOS_FRAME)
                if m.kind == "point":
                    base = d + head + ((4 - head) & 7)
                    for j, src in enumerate(m.src):
                        self._const_or_field(template, fields, base + 8 * j, src, "f64")
                else:
                    base = d + head + ((-head) & 3) + 4
                    for j, (sx, sy) in enumerate(bos_corners(m.src)):
                        self._const_or_field(template, fields, base + 12 * j, sx, "f32")
                        self._const_or_field(template, fields, base + 12 * j + 4, sy, "f32")
        self.row = len(template)
        self.template = np.frombuffer(bytes(template), dtype=(np.void, self.row))[0]
        # one structured dtype over the whole row: each variable field typed at its (unaligned)
        # offset, so that filling a field for n samples is one strided 1-D copy
        types = {"stamps": "<u8", "f64": "<f8", "f32": "<f4", "u8": "u1", "sec": "<i4",
                 "nsec": "<u4"}
        names, formats, offsets, self.fields = [], [], [], []
        for k, (offset, kind, src) in enumerate(fields):
            if kind == "stamps":       # log time and publish time, both the sample's stamp
                for j in (0, 8):
                    names.append(f"f{len(names)}")
                    formats.append("<u8")
                    offsets.append(offset + j)
                    self.fields.append((names[-1], kind, src))
                continue
            names.append(f"f{len(names)}")
            formats.append(types[kind])
            offsets.append(offset)
            self.fields.append((names[-1], kind, src))
        self.dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                               "itemsize": self.row})
        self.rec_offsets = np.array(rec_offsets, dtype=np.uint64)
        self.raw = bytearray()
        self.raw_index: dict[int, list[tuple[int, int]]] = collections.defaultdict(list)
        self.raw_min = 2**63 - 1
        self.raw_max = 0
        self._flushed_pending = False

    @staticmethod
    def _const_or_field(template: bytearray, fields: list, offset: int, src, kind: str) -> None:
        if isinstance(src, int):
            fields.append((offset, kind, src))
        else:
            fmt = "<d" if kind == "f64" else "<f"
            struct.pack_into(fmt, template, offset, float(src))

    @staticmethod
    def compatible(bag) -> bool:
        """True if ``bag`` (a BagWriter) exposes the rosbags internals this packer uses."""
        writer = getattr(bag, "rosbags_writer", None)
        storage = getattr(writer, "storage", None)
        chunk = getattr(storage, "chunk", None)
        return (type(storage).__name__ == "McapWriter"
                and all(hasattr(storage, a) for a in ("bio", "chunks", "channel_stats",
                                                     "message_start_time", "message_end_time",
                                                     "close_chunk", "compression", "compressor"))
                and all(hasattr(chunk, a) for a in ("bio", "msgs", "message_start_time",
                                                   "message_end_time"))
                and all(hasattr(writer, a) for a in ("counts", "min_timestamp", "max_timestamp"))
                and getattr(writer, "compression_mode", None) is not None
                and getattr(writer.compression_mode, "name", "") in ("NONE", "STORAGE"))

    def add_batch(self, stamps: np.ndarray, values: np.ndarray) -> None:
        """One chunk of samples: stamps (uint64, ns) and their vectors (one row each)."""
        self.flush(stamps, values)

    def copy(self, topic: str, log_time: int, raw: bytes) -> None:
        cid = self.copy_ids[topic]
        self.raw_index[cid].append((log_time, len(self.raw)))
        self.raw += struct.pack("<BQHIQQ", 0x05, 22 + len(raw), cid, 0, log_time, log_time)
        self.raw += raw
        if log_time < self.raw_min:
            self.raw_min = log_time
        if log_time > self.raw_max:
            self.raw_max = log_time
        if len(self.raw) > (1 << 20):
            self.flush()

    def _pack_samples(self, stamps: np.ndarray, values: np.ndarray) -> bytes:
        n = len(stamps)
        arr = np.empty(n, dtype=self.dtype)
        arr.view((np.void, self.row))[:] = self.template
        sec = nsec = None
        for name, kind, src in self.fields:
            if kind == "stamps":
                arr[name] = stamps
            elif kind == "f64" or kind == "f32":
                arr[name] = values[:, src]
            elif kind == "u8":
                arr[name] = values[:, src] != 0.0
            elif kind == "sec":
                if sec is None:
                    sec = (stamps // 1_000_000_000).astype("<i4")
                arr[name] = sec
            elif kind == "nsec":
                if nsec is None:
                    nsec = (stamps % 1_000_000_000).astype("<u4")
                arr[name] = nsec
        return arr.tobytes()

    def flush(self, stamps: Optional[np.ndarray] = None,
              values: Optional[np.ndarray] = None) -> None:
        """Write one chunk: the samples given (if any) and the copied input messages so far."""
        n = 0 if stamps is None else len(stamps)
        if not n and not self.raw:
            return
        storage, writer = self.storage, self.writer
        if not self._flushed_pending:
            # rosbags keeps the schema and channel records in its pending chunk: write it first
            # so that they precede every message (a chunk without messages has times 0, 0)
            pending = storage.chunk
            if pending.bio.tell():
                if not pending.msgs:
                    pending.message_start_time = pending.message_end_time = 0
                storage.close_chunk()
            self._flushed_pending = True
        index: list[tuple[int, bytes]] = []
        parts = []
        start, end = 2**63 - 1, 0
        counts: dict[int, int] = collections.Counter()
        if n:
            parts.append(self._pack_samples(stamps, values))
            # min/max, not first/last: after a monitor restart the stamps go back in a batch
            start, end = int(stamps.min()), int(stamps.max())
            rows = np.arange(n, dtype=np.uint64) * np.uint64(self.row)
            entries = np.empty((n, 2), dtype="<u8")
            entries[:, 0] = stamps
            for cid, off in zip(self.ids, self.rec_offsets):
                entries[:, 1] = rows + off
                index.append((cid, entries.tobytes()))
                counts[cid] += n
        base = sum(len(p) for p in parts)
        if self.raw:
            parts.append(bytes(self.raw))
            start, end = min(start, self.raw_min), max(end, self.raw_max)
            for cid, items in self.raw_index.items():
                index.append((cid, b"".join(struct.pack("<QQ", t, base + o) for t, o in items)))
                counts[cid] += len(items)
        records = b"".join(parts)
        data = self.compressor(records) if self.compression else records
        comp = self.compression.encode()
        body = (struct.pack("<QQQI", start, end, len(records), zlib.crc32(records))
                + struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(data)))
        bio = storage.bio
        chunk_start = bio.tell()
        bio.write(struct.pack("<BQ", 0x06, len(body) + len(data)))
        bio.write(body)
        bio.write(data)
        chunk_end = bio.tell()
        offsets = []
        merged: dict[int, list[bytes]] = collections.defaultdict(list)
        for cid, entries in index:
            merged[cid].append(entries)
        for cid in sorted(merged):
            entries = b"".join(merged[cid])
            offsets.append((cid, bio.tell()))
            bio.write(struct.pack("<BQHI", 0x07, 6 + len(entries), cid, len(entries)))
            bio.write(entries)
        rec = BytesIO()
        rec.write(struct.pack("<QQQQ", start, end, chunk_start, chunk_end - chunk_start))
        rec.write(struct.pack("<I", 10 * len(offsets)))
        for cid, off in offsets:
            rec.write(struct.pack("<HQ", cid, off))
        rec.write(struct.pack("<Q", bio.tell() - chunk_end))
        rec.write(struct.pack("<I", len(comp)) + comp)
        rec.write(struct.pack("<QQ", len(data), len(records)))
        storage.chunks.append(rec)
        storage.message_start_time = min(storage.message_start_time, start)
        storage.message_end_time = max(storage.message_end_time, end)
        writer.min_timestamp = min(writer.min_timestamp, start)
        writer.max_timestamp = max(writer.max_timestamp, end)
        by_id = {cid: topic for topic, cid in zip(self.topics, self.ids)}
        by_id.update({cid: topic for topic, cid in self.copy_ids.items()})
        for cid, c in counts.items():
            storage.channel_stats[cid] = storage.channel_stats.get(cid, 0) + c
            writer.counts[cid] = writer.counts.get(cid, 0) + c
            self.bag.counts[by_id[cid]] = self.bag.counts.get(by_id[cid], 0) + c
        self.raw = bytearray()
        self.raw_index = collections.defaultdict(list)
        self.raw_min, self.raw_max = 2**63 - 1, 0


class _ZeroVec:
    """A vector that is 0.0 everywhere (to lay out a record's template)."""

    def __getitem__(self, index: int) -> float:
        return 0.0


class OutputBag:
    """The replay's output bag: a :class:`~mos_monitor.bagwrite.BagWriter` plus the fast
    chunk packer (or, if the packer cannot attach, one ``write_raw`` per message)."""

    def __init__(self, path: Path, *, force: bool, messages: list[OutMsg],
                 copy_topics: dict[str, str], fast: bool = True) -> None:
        from .bagwrite import BagWriter, BagWriteError, OutputExistsError
        try:
            self.bag = BagWriter(path, force=force)
        except OutputExistsError as exc:
            raise OutputError(str(exc)) from None
        except (BagWriteError, OSError) as exc:
            raise OutputError(f"{path}: cannot write the output bag: {exc}") from None
        self.messages = messages
        self.copy_topics = set(copy_topics)
        try:
            for m in messages:
                self.bag.add_topic(m.topic, m.msgtype, transient_local=(m.kind == "bool"))
            for topic, msgtype in copy_topics.items():
                self.bag.add_topic(topic, msgtype)
        except Exception as exc:
            self.bag.abort()
            raise OutputError(f"{path}: cannot declare the output topics: {exc}") from None
        self.packer = _ChunkPacker(self.bag, messages, list(copy_topics)) \
            if fast and _ChunkPacker.compatible(self.bag) else None
        self.fast = self.packer is not None

    def add_batch(self, stamps: np.ndarray, values: np.ndarray) -> None:
        """A batch of samples: stamps (uint64 ns) and their vectors (float64 rows)."""
        if self.packer is not None:
            self.packer.add_batch(stamps, values)
            return
        for stamp, vec in zip(stamps.tolist(), values.tolist()):
            for m in self.messages:
                self.bag.write_raw(m.topic, stamp, encode(m, stamp, vec))

    def copy(self, topic: str, log_time: int, raw: bytes) -> None:
        if self.packer is not None:
            self.packer.copy(topic, log_time, raw)
        else:
            self.bag.write_raw(topic, log_time, raw)

    def close(self) -> Path:
        if self.packer is not None:
            self.packer.flush()
        return self.bag.close()

    def abort(self) -> None:
        self.bag.abort()


# -- atomic files ---------------------------------------------------------------------------------

class AtomicFile:
    """A file written under a temporary sibling name and renamed into place by
    :meth:`commit`, so that a crash never leaves a half-written file under the real name."""

    def __init__(self, path: Path, *, force: bool, binary: bool = False) -> None:
        self.path = path
        self.force = force
        if path.exists() and not force:
            raise OutputError(f"{path} exists already; not overwriting it (use --force)")
        self.tmp = path.parent / f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self.f = open(self.tmp, "wb" if binary else "w", encoding=None if binary else "utf-8",
                          newline=None if binary else "")
        except OSError as exc:
            raise OutputError(f"{path}: cannot write: {exc.strerror}") from None

    def prepare(self) -> None:
        """Write out what is buffered (where a full disk shows); nothing is renamed yet."""
        if self.f.closed:
            return
        try:
            self.f.close()
        except OSError as exc:
            self.abort()
            raise OutputError(f"{self.path}: cannot write: {exc.strerror or exc}") from None

    def commit(self) -> Path:
        self.prepare()
        if self.force:
            os.replace(self.tmp, self.path)
            return self.path
        try:
            # a hard link is created only if the name is free: unlike a check before a rename,
            # nothing that appears meanwhile can be replaced
            os.link(self.tmp, self.path)
        except FileExistsError:
            self.abort()
            raise OutputError(f"{self.path} appeared meanwhile; not overwriting it (use --force)"
                              ) from None
        except OSError:   # a file system without hard links: check, then rename
            if self.path.exists():
                self.abort()
                raise OutputError(f"{self.path} appeared meanwhile; not overwriting it (use "
                                  "--force)") from None
            os.replace(self.tmp, self.path)
            return self.path
        os.unlink(self.tmp)
        return self.path

    def abort(self) -> None:
        try:
            self.f.close()
        except OSError:               # its last bytes could not be written: it goes anyway
            pass
        try:
            self.tmp.unlink()
        except FileNotFoundError:
            pass


class OutputLock:
    """One replay at a time per output folder: an exclusive ``flock`` on ``DIR/.replay.lock``.

    A second replay into the same folder is refused at once (:class:`OutputError`, exit 5),
    naming the run that holds it, instead of mixing outputs or replacing them between the other
    run's check and its rename. The kernel releases the lock when its holder ends, however it
    ends (even SIGKILL), so a stale lock file never blocks anything: only a held lock does.
    The file holds a line about its holder (pid, host, start time, command line) and is removed
    when the run ends.
    """

    NAME = ".replay.lock"

    def __init__(self, directory: Path, command: Sequence[str]) -> None:
        self.directory = directory
        self.path = directory / self.NAME
        self.command = [str(a) for a in command]
        self.fd: Optional[int] = None

    def acquire(self) -> "OutputLock":
        try:
            import fcntl
        except ImportError:           # not a POSIX system: no lock
            return self
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            while True:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
                    os.close(fd)
                    raise OutputError(
                        f"{self.directory} is in use by another replay "
                        f"({holder or 'it has not said which yet'}); not mixing outputs with it: "
                        "wait until it ends, or choose another -o DIR") from None
                try:
                    # the previous holder removes the file as it ends: a lock taken on the
                    # removed file is no lock; take the new one
                    if os.path.samestat(os.fstat(fd), os.stat(self.path)):
                        break
                except FileNotFoundError:
                    pass
                os.close(fd)
            started = time.strftime("%Y-%m-%d %H:%M:%S")
            info = (f"pid {os.getpid()} on {socket.gethostname()}, started {started}: "
                    f"{shlex.join([_PROG, *self.command])}")
            os.ftruncate(fd, 0)
            os.write(fd, info.encode() + b"\n")
        except OSError as exc:
            raise OutputError(f"{self.directory}: cannot use it as the output folder: "
                              f"{exc.strerror or exc}") from None
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is None:
            return
        fd, self.fd = self.fd, None
        try:
            os.unlink(self.path)      # while still holding it: see acquire
        except OSError:
            pass
        os.close(fd)


def format_csv_rows(fmt: str, fmt_no_trial: str, columns: Sequence[int], stamps: np.ndarray,
                    times: np.ndarray, trials: np.ndarray, values: np.ndarray) -> str:
    """CSV lines of a batch of samples. ``times`` is NaN where no trial was running (the
    ``t_trial_s`` field is then empty). Floats as ``%.17g`` (they read back bit-exact)."""
    rows = values[:, columns].tolist()
    out = []
    append = out.append
    for stamp, t, trial, row in zip(stamps.tolist(), times.tolist(), trials.tolist(), rows):
        if t == t:
            append(fmt % (stamp, t, *row, trial))
        else:
            append(fmt_no_trial % (stamp, "", *row, trial))
    return "".join(out)


# -- child processes ------------------------------------------------------------------------------
#
# The CSV writer and the figures run in forked children. They never print: Ctrl-C is the
# parent's to handle (it then kills its children and removes their temporaries), SIGTERM ends a
# child at once and quietly, and a child says how it ended through a pipe, which the parent
# turns into one line (:func:`_child_outcome`).

_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _start_child(process) -> None:
    """Start a forked child with SIGINT and SIGTERM blocked, so that neither reaches the child
    before it has set its own handlers (:func:`_child_signals`); the parent gets any that came
    meanwhile as soon as the child has started."""
    if not hasattr(signal, "pthread_sigmask"):
        process.start()
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        process.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _child_signals() -> None:
    """First thing in a forked child: ignore Ctrl-C, die quietly on SIGTERM (not the parent's
    handler, which it inherited)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)


def _failure(exc: BaseException) -> tuple:
    """A child's failure as plain data: a write error (disk full, permissions) or a bug."""
    if isinstance(exc, OSError):
        return ("oserror", exc.strerror or str(exc))
    return ("bug", "".join(traceback.format_exception(exc)))


class ChildError(RuntimeError):
    """A bug in a child process (exit 1); the message holds the child's traceback."""


def _child_outcome(status: Optional[tuple], exitcode: Optional[int], what: str, path: Path
                   ) -> None:
    """Raise for a child that did not end well: :class:`OutputError` for a write error or a
    child killed, KeyboardInterrupt for one stopped by SIGINT/SIGTERM (the run is being
    stopped), :class:`ChildError` for a bug."""
    if status is not None and status[0] == "ok":
        return
    if status is not None and status[0] == "oserror":
        raise OutputError(f"{path}: cannot write the {what}: {status[1]}")
    if status is not None:
        raise ChildError(f"the {what} process failed:\n{status[1]}")
    if exitcode is not None and -exitcode in _STOP_SIGNALS:
        # stopped with the rest of its process group: the run is being stopped (and the
        # parent's own signal, still to come, must not cut its cleanup short)
        _STOP.stopping()
        raise Terminated if -exitcode == signal.SIGTERM else KeyboardInterrupt
    how = (f"was killed by {signal.Signals(-exitcode).name}" if exitcode is not None
           and exitcode < 0 else f"ended unexpectedly (exit code {exitcode})")
    raise OutputError(f"{path}: the {what} process {how}; the {what} was not written")


def _csv_child(conn, parent_end, path: str, header: str, fmt: str, fmt_no_trial: str,
               columns: list[int]) -> None:
    """The CSV formatter process: batches in, lines to ``path``; says 'ok' or the error."""
    _child_signals()
    # the forked child holds a copy of the parent's end of the pipe: close it, so that recv()
    # sees end-of-file (and the child ends) if the parent dies without saying goodbye
    parent_end.close()
    try:
        with open(path, "w", encoding="utf-8", newline="") as f:
            f.write(header)
            while True:
                item = conn.recv()
                if item is None:
                    break
                f.write(format_csv_rows(fmt, fmt_no_trial, columns, *item))
        status = ("ok",)
    except EOFError:              # the parent is gone: nobody to tell
        return
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, never printed here
        status = _failure(exc)
    try:
        conn.send(status)
    except OSError:
        pass


class CsvSink:
    """The per-sample CSV, written batch by batch under a temporary name.

    Formatting floats is the most expensive step of the replay after the Monitor itself
    (~0.35 µs per number), so where a child process can be forked the batches are formatted
    and written there, on the other core, while the bag streams on; otherwise (no fork, or
    inside a --jobs worker) here. The bytes are the same either way.
    """

    def __init__(self, path: Path, *, force: bool, layout: Layout, parallel: bool) -> None:
        self.file = AtomicFile(path, force=force)
        header = layout.csv_header()
        self.fmt, self.fmt_no_trial, self.columns = layout.csv_format()
        self.child = None
        self.conn = None
        if parallel:
            import multiprocessing
            if "fork" in multiprocessing.get_all_start_methods() and \
                    not multiprocessing.current_process().daemon:
                ctx = multiprocessing.get_context("fork")
                parent, child = ctx.Pipe()
                self.file.f.close()
                # the child gets only the CSV's value columns, in CSV order
                self.child = ctx.Process(target=_csv_child, daemon=True, args=(
                    child, parent, str(self.file.tmp), header, self.fmt, self.fmt_no_trial,
                    list(range(len(self.columns)))))
                _start_child(self.child)
                child.close()
                self.conn = parent
        if self.child is None:
            self.file.f.write(header)

    def add_batch(self, stamps: np.ndarray, times: np.ndarray, trials: np.ndarray,
                  values: np.ndarray) -> None:
        if self.conn is not None:
            try:
                self.conn.send((stamps, times, trials, values[:, self.columns]))
                return
            except (BrokenPipeError, EOFError, OSError):
                self._finish()      # raises with the child's reason
        self.file.f.write(format_csv_rows(self.fmt, self.fmt_no_trial, self.columns, stamps,
                                          times, trials, values))

    def _finish(self) -> None:
        if self.child is None:
            return
        child, conn = self.child, self.conn
        status = None
        try:
            conn.send(None)
        except (BrokenPipeError, EOFError, OSError):
            pass
        try:
            status = conn.recv()     # 'ok', or the error the child sent before it ended
        except (EOFError, OSError):
            pass
        child.join()
        self.child = self.conn = None
        conn.close()
        _child_outcome(status, child.exitcode, "CSV", self.file.path)

    def prepare(self) -> None:
        """Every row written (the child has ended well); nothing is renamed yet."""
        self._finish()
        self.file.prepare()

    def commit(self) -> Path:
        self.prepare()
        return self.file.commit()

    def abort(self) -> None:
        if self.child is not None:
            self.child.kill()
            self.child.join()
            self.child = None
            self.conn.close()
        self.file.abort()


# -- one bag --------------------------------------------------------------------------------------

@dataclass
class Job:
    """Everything a worker needs to replay one bag (picklable)."""

    bag: str
    stem: str
    out_dir: str
    overrides: dict
    topics: dict       # name as the node writes it -> resolved topic (rosconfig.read)
    profile: Optional[str]
    force: bool
    copy_inputs: bool
    figure: bool
    all_figures: bool
    csv_detail: bool = False
    fast_writer: bool = True
    parallel_csv: bool = True


@dataclass
class BagResult:
    """What replaying one bag gave."""

    bag: str
    stem: str
    code: int = EXIT_OK
    lines: list[str] = field(default_factory=list)
    trials: list[TrialResult] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    samples: int = 0
    computed: int = 0
    seconds: float = 0.0


def output_paths(out_dir: Path, stem: str, figure: bool) -> dict[str, Path]:
    """The per-bag outputs (figures beyond the first trial are named at run time)."""
    paths = {"bag": out_dir / f"{stem}_mos", "csv": out_dir / f"{stem}.csv",
             "summary_csv": out_dir / f"{stem}_summary.csv",
             "summary_txt": out_dir / f"{stem}_summary.txt"}
    if figure:
        paths["figure"] = out_dir / f"{stem}.png"
    return paths


class _Figure:
    """Collects one trial's series for its figure."""

    def __init__(self, tracker: TrialTracker, settings: MonitorSettings, layout: Layout,
                 ring_com, ring_platform) -> None:
        from . import figure
        self.figure = figure
        self.tracker = tracker
        profile = tracker.profile
        self.selection = figure.select_side(profile, layout.axes)
        a = layout.axes.index(self.selection.axis)
        self.idx = [(layout.plus if self.selection.upper else layout.minus)(k, a)
                    for k in range(len(MODELS))]
        self.lab = settings.lab_axes[self.selection.axis]
        self.window = figure.plot_window(profile)
        self.com = figure.Series(1 + len(MODELS))
        self.platform = figure.Series(2)
        start = tracker.start_ns
        lo, hi = self.window
        for stamp, vec in ring_com:
            t = (stamp - start) * 1e-9
            if lo <= t <= hi:
                self.add_com(t, vec)
        for stamp, vel in ring_platform:
            self.add_platform(stamp, vel)

    def add_com(self, t: float, vec: list) -> None:
        i0, i1, i2 = self.idx
        self.com.append((t, vec[i0], vec[i1], vec[i2]))

    def add_platform(self, stamp: int, vel) -> None:
        t = (stamp - self.tracker.start_ns) * 1e-9
        lo, hi = self.window
        if lo - 0.1 <= t <= hi + 0.1:
            i, s = self.lab
            self.platform.append((t, s * vel[i]))

    def render(self, path: Path, result: TrialResult, bag: str) -> None:
        predicted = {m: result.models[m].t_step_predicted for m in MODELS}
        title = (f"{bag}, trial {result.trial}: {result.profile or 'no profile (static BoS)'}"
                 f" — {self.selection.direction} margin")
        self.figure.render(path, title=title, profile=self.tracker.profile,
                           selection=self.selection, com=self.com.array(),
                           platform=self.platform.array(), predicted=predicted,
                           observed_step=result.t_observed_step, window=self.window)


def _check_topics(bag, roles: dict[str, tuple[str, tuple[str, ...], bool]]) -> None:
    """Raise InputError naming the topic if a required one is missing or has a wrong type."""
    known = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(bag.topics.items())) or "none"
    for role, (topic, types, required) in roles.items():
        info = bag.topics.get(topic)
        if info is None:
            if required:
                raise InputError(
                    f"no topic {topic} ({role}) in the bag; it has: {known}. Remap with "
                    f"-r {role}:=/the/topic")
            continue
        if info.msgtype not in types:
            raise InputError(f"topic {topic} ({role}) has type {info.msgtype or '(no schema)'}, "
                             f"expected {' or '.join(types)}")
        if info.encoding and info.encoding != "cdr":
            raise InputError(f"topic {topic} ({role}) is encoded as {info.encoding!r}, not cdr")
        if required and info.count == 0:
            raise InputError(f"topic {topic} ({role}) has no messages")


def replay_bag(job: Job) -> BagResult:
    """Replay one bag; never raises for bad input (the code and lines say what happened)."""
    result = BagResult(job.bag, job.stem)
    t_start = time.perf_counter()
    try:
        _replay(job, result)
    except (InputError, BagError) as exc:
        result.code = EXIT_UNUSABLE
        result.lines.append(f"{job.bag}: unusable: {exc}")
    except OutputError as exc:
        result.code = EXIT_OUTPUT
        result.lines.append(f"{job.bag}: {exc}")
    except ConfigurationError as exc:
        result.code = EXIT_USAGE
        result.lines.append(f"{job.bag}: invalid configuration: {exc.field}: {exc.reason}")
    except OSError as exc:      # disk full, permissions, ... (bad input data is a BagError)
        where = Path(exc.filename) if isinstance(exc.filename, str) else None
        writing = where is None or _inside(where, Path(job.out_dir))
        result.code = EXIT_OUTPUT if writing else EXIT_UNUSABLE
        result.lines.append(f"{job.bag}: cannot {'write the outputs' if writing else 'read'}: "
                            f"{exc.strerror or exc}" + (f" ({where})" if where else ""))
    result.seconds = time.perf_counter() - t_start
    return result


def _replay(job: Job, result: BagResult) -> None:
    overrides = dict(job.overrides)
    settings = build_settings(overrides)
    com_type = POINT if settings["com.msg_type"] == "point" else ODOMETRY
    topics = {role: job.topics[name] for role, name in INPUT_TOPICS.items()
              if name != SIM_STEP_TOPIC}
    step_topic = job.topics[SIM_STEP_TOPIC]
    onset_platform = settings["onset.source"] == "platform"
    out_dir = Path(job.out_dir)
    paths = output_paths(out_dir, job.stem, job.figure)

    with open_bag(job.bag) as bag:
        report = bag.report
        trigger = bag.topics.get(topics["trial_start"])
        has_trigger = trigger is not None and trigger.count != 0
        _check_topics(bag, {
            "com": (topics["com"], (com_type,), True),
            "platform": (topics["platform"], (ODOMETRY,), True),
            "trial_start": (topics["trial_start"], (HEADER,), False),
            "bos_markers": (topics["bos_markers"], (POLYGON,), False),
            "sim step": (step_topic, (HEADER,), False),
        })
        if not has_trigger and not (onset_platform and settings.profile is not None):
            raise InputError(
                f"no trigger: topic {topics['trial_start']} is missing or empty, so the "
                "perturbation schedule has no time zero. Remap it (-r trial_start:=/topic), or "
                "detect the onset from the platform: --profile NAME -p onset.source:=platform")
        if not report.complete:
            result.lines.append(f"{job.bag}: the input is damaged; salvaging:")
        messages = output_messages(settings, Layout.of(settings, job.csv_detail),
                                   job.topics.__getitem__)
        copy_topics = {}
        if job.copy_inputs:
            from .bagwrite import typestore
            known = typestore().types
            for t, info in sorted(bag.topics.items()):
                if info.msgtype in known and info.encoding in ("cdr", ""):
                    copy_topics[t] = info.msgtype
                else:
                    kind = info.msgtype or "no schema"
                    result.lines.append(f"  --copy-inputs: not copying {t} ({kind}, "
                                        f"{info.encoding}): not a ROS 2 Jazzy CDR type")
        for t in copy_topics:
            if t in {m.topic for m in messages}:
                raise InputError(f"--copy-inputs: input topic {t} is also an output topic")
        writers: list = []
        try:
            out = OutputBag(paths["bag"], force=job.force, messages=messages,
                            copy_topics=copy_topics, fast=job.fast_writer)
            writers.append(out)
            csv = CsvSink(paths["csv"], force=job.force,
                          layout=Layout.of(settings, job.csv_detail), parallel=job.parallel_csv)
            writers.append(csv)
            stats = _stream(job, settings, bag, topics, step_topic, out, csv, result, writers)
        except BaseException:
            for w in writers:
                w.abort()
            raise
        # -- what was read ------------------------------------------------------------------
        bad = stats["undecodable"]
        lost = not report.complete or bad
        if lost:
            result.lines.extend("  " + line for line in report.summary().splitlines())
            for topic, n in bad.items():
                result.lines.append(f"  {topic}: {n} message{'s' if n != 1 else ''} could not "
                                    "be decoded (skipped)")
        if result.computed == 0:
            for w in writers:
                w.abort()
            raise InputError("no CoM sample could be computed" + _fault_text(stats["monitor"]))
        if lost:
            for trial in result.trials:
                note = "input salvaged: see the replay's report"
                trial.note = f"{trial.note}; {note}" if trial.note else note
            _rewrite_summaries(writers, result.trials)
        outputs = []
        try:
            # first every output complete (children done, buffers written: where a full disk
            # or a failed child shows), then the renames, so that a bag's outputs are put in
            # place together or not at all (the output bag writes its last bytes as it closes)
            for w in writers:
                if not isinstance(w, OutputBag):
                    w.prepare()
            for w in writers:
                outputs.append(w.close() if isinstance(w, OutputBag) else w.commit())
        except BaseException:
            # an output could not be put in place (it appeared meanwhile, the disk filled):
            # remove the temporaries of those not yet committed; the ones already renamed
            # are complete files and stay, and the message lists them
            for w in writers[len(outputs):]:
                w.abort()
            result.outputs.extend(str(p) for p in outputs)
            raise
        result.outputs.extend(str(p) for p in outputs)
        if lost:
            result.code = EXIT_SALVAGED
    rejected = result.samples - result.computed
    line = (f"{job.bag}: {result.samples} CoM samples, {result.computed} computed"
            f"{f', {rejected} rejected' if rejected else ''}; {len(result.trials)} trial"
            f"{'s' if len(result.trials) != 1 else ''}")
    result.lines.insert(0, line)
    if rejected:
        result.lines.append("  rejected:" + _fault_text(stats["monitor"]))
    if not out.fast:
        result.lines.append("  note: output bag written message by message (the fast packer "
                            "could not attach to this rosbags version)")


def _rewrite_summaries(writers: list, trials: list[TrialResult]) -> None:
    """Write the (not yet committed) per-bag summary files again, e.g. with notes added."""
    for w in writers:
        if isinstance(w, AtomicFile) and w.path.name.endswith("_summary.csv"):
            w.f.seek(0)
            w.f.truncate()
            write_csv(w.f, trials)
        elif isinstance(w, AtomicFile) and w.path.name.endswith("_summary.txt"):
            w.f.seek(0)
            w.f.truncate()
            w.f.write(format_table(trials) + "\n")


def _figure_child(conn, fig: "_Figure", path: Path, res: TrialResult, stem: str) -> None:
    """A figure process: draws one figure into ``path``, says 'ok' or the error."""
    _child_signals()
    try:
        fig.render(path, res, stem)
        status = ("ok",)
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, never printed here
        status = _failure(exc)
    try:
        conn.send(status)
    except OSError:
        pass


class FigureOutput:
    """One figure PNG, drawn under a temporary name and committed like an :class:`AtomicFile`.

    Where a child process can be forked it is drawn there, so that matplotlib runs on the other
    core while the bag streams on; otherwise (no fork, or inside a --jobs worker, which may not
    have children) here. A write error is an :class:`OutputError` naming the figure.
    """

    def __init__(self, path: Path, *, force: bool) -> None:
        self.file = AtomicFile(path, force=force, binary=True)
        self.file.f.close()
        self.path = path
        self.child = None
        self.conn = None

    @property
    def running(self) -> bool:
        return self.child is not None and self.child.exitcode is None

    def draw(self, fig: "_Figure", res: TrialResult, stem: str) -> None:
        import multiprocessing
        if "fork" in multiprocessing.get_all_start_methods() and \
                not multiprocessing.current_process().daemon:
            ctx = multiprocessing.get_context("fork")
            self.conn, sender = ctx.Pipe(duplex=False)
            self.child = ctx.Process(target=_figure_child, daemon=True,
                                     args=(sender, fig, self.file.tmp, res, stem))
            _start_child(self.child)
            sender.close()
            return
        try:
            fig.render(self.file.tmp, res, stem)
        except OSError as exc:
            raise OutputError(f"{self.path}: cannot write the figure: "
                              f"{exc.strerror or exc}") from None

    def wait(self) -> None:
        """Wait until the figure is drawn; raise if it could not be."""
        if self.child is None:
            return
        try:
            status = self.conn.recv()
        except (EOFError, OSError):
            status = None           # ended without a word: killed
        self.child.join()
        child, self.child = self.child, None
        self.conn.close()
        _child_outcome(status, child.exitcode, "figure", self.path)

    def prepare(self) -> None:
        self.wait()

    def commit(self) -> Path:
        self.wait()
        return self.file.commit()

    def abort(self) -> None:
        if self.child is not None:
            # first the child, then its file: a child still drawing would write it again
            self.child.kill()
            self.child.join()
            self.child = None
            self.conn.close()
        self.file.abort()


def _fault_text(monitor: Monitor) -> str:
    parts = []
    for name, fault in monitor.faults.items():
        if fault.count:
            detail = f" ({fault.last_detail})" if fault.last_detail else ""
            parts.append(f" {fault.count} × {name}: {FAULTS[name]}{detail}")
    return ";".join(parts) if parts else ""


def _stream(job: Job, settings: MonitorSettings, bag, topics: dict, step_topic: str,
            out: OutputBag, csv: "CsvSink", result: BagResult, writers: list) -> dict:
    """The hot loop: every message, in order, through one Monitor."""
    run = _Run(job, settings, out, csv, writers)
    run.stream(bag, topics, step_topic)
    result.samples, result.computed = run.samples, run.computed
    result.trials.extend(run.results)
    result.lines.extend(run.lines)
    # the per-bag summary files, next to the CSV
    out_dir = Path(job.out_dir)
    summary_csv = AtomicFile(out_dir / f"{job.stem}_summary.csv", force=job.force)
    writers.append(summary_csv)
    write_csv(summary_csv.f, result.trials)
    if result.trials:
        summary_txt = AtomicFile(out_dir / f"{job.stem}_summary.txt", force=job.force)
        writers.append(summary_txt)
        summary_txt.f.write(format_table(result.trials) + "\n")
    return {"undecodable": run.undecodable, "monitor": run.monitor}


@dataclass(eq=False)
class _OpenTrial:
    """A trial of the bag whose summary (and figure) is still being collected."""

    trial: Any                       # the Monitor's TrialState
    tracker: TrialTracker
    wants_figure: bool
    figure: Optional["_Figure"] = None


class _Run:
    """One bag through one :class:`Monitor`: the message loop and what it keeps meanwhile.

    The Monitor emits each computed CoM sample (:meth:`_on_sample`), possibly a little after
    the sample's own message (it waits for its platform partner), always in stamp order and
    tagged with the trial it belongs to. A trial is registered when the Monitor begins it
    (:meth:`_check_trial`) and finished when a sample of a later trial is emitted, or at the
    end of the bag: so a trial whose samples were all rejected still has its summary row.
    """

    COM, PLATFORM, TRIGGER, MARKERS, STEP = 1, 2, 3, 4, 5

    def __init__(self, job: Job, settings: MonitorSettings, out: OutputBag, csv: "CsvSink",
                 writers: list) -> None:
        self.job, self.settings, self.out, self.csv, self.writers = (
            job, settings, out, csv, writers)
        self.layout = layout = Layout.of(settings, job.csv_detail)
        self.monitor = Monitor(settings, self._on_sample)
        self.primary = MODELS[settings.primary]
        self.min_index = [layout.min(k) for k in range(len(MODELS))]
        self.step_index = [layout.step(k) for k in range(len(MODELS))]
        self.build = layout.build
        self.pack = struct.Struct(f"<{layout.size}d").pack  # the vector as float64 (flags 0/1)
        self.figure_on = job.figure
        self.out_dir = Path(job.out_dir)
        self.b_stamps: list[int] = []
        self.b_times: list[float] = []
        self.b_trials: list[int] = []
        self.b_packed: list[bytes] = []
        self.ring_com: collections.deque = collections.deque(maxlen=RING)
        self.ring_platform: collections.deque = collections.deque(maxlen=RING)
        self.open: list[_OpenTrial] = []
        self.seen_trial = self.monitor.trial
        self.count = 0
        self.steps: list[int] = []
        self.last_trigger: Optional[tuple[str, int]] = None
        self.lines: list[str] = []
        self.figures: list[FigureOutput] = []
        self.results: list[TrialResult] = []
        self.samples = self.computed = 0
        self.undecodable: dict[str, int] = collections.Counter()

    # -- trials ---------------------------------------------------------------------------------

    def _check_trial(self) -> None:
        """Register the Monitor's current trial if it is new (after any call that may begin
        one)."""
        trial = self.monitor.trial
        if trial is self.seen_trial:
            return
        self.seen_trial = trial
        if trial.start_ns is None and not trial.suppressed:
            return          # back to no trial (a reset): nothing to summarize
        self.count += 1
        note = ""
        start = trial.start_ns
        if trial.suppressed:
            name, stamp = self.last_trigger or ("", 0)
            note = f"trigger names unknown profile {name!r}: margins suppressed"
            start = stamp
        elif trial.profile is None:
            note = "no profile armed (trigger without a name): static BoS (Δ = 0), NSh equals Hof"
        else:
            idle = [a for a, sch in trial.profile.axes.items()
                    if not sch.is_empty and a not in self.settings.axes]
            if idle:
                note = (f"the profile moves the {' and '.join(idle)} axis, which is not enabled "
                        "(axes.enabled): its margins are not computed")
        tracker = TrialTracker(self.job.stem, self.count, start, trial.profile, self.primary,
                               note, self.min_index, self.step_index)
        for s in self.steps:
            tracker.observe_step(s)
        wants = self.figure_on and not trial.suppressed and (
            self.count == 1 or self.job.all_figures)
        self.open.append(_OpenTrial(trial, tracker, wants))

    def _figure_of(self, entry: _OpenTrial) -> Optional["_Figure"]:
        """The trial's figure collector, made (from the recent samples) when first needed."""
        if entry.figure is None and entry.wants_figure:
            entry.figure = _Figure(entry.tracker, self.settings, self.layout, self.ring_com,
                                   self.ring_platform)
        return entry.figure

    def _finish(self, entry: _OpenTrial) -> None:
        entry.tracker.rejected = entry.trial.rejected
        res = entry.tracker.finish()
        self.results.append(res)
        fig = self._figure_of(entry)
        if fig is None:
            return
        name = f"{self.job.stem}.png" if res.trial == 1 else \
            f"{self.job.stem}_trial{res.trial}.png"
        out = FigureOutput(self.out_dir / name, force=self.job.force)
        self.writers.append(out)
        running = [f for f in self.figures if f.running]
        if len(running) >= MAX_FIGURE_CHILDREN:     # bounded: wait for the oldest
            running[0].wait()
        out.draw(fig, res, self.job.stem)
        self.figures.append(out)

    # -- samples --------------------------------------------------------------------------------

    def _on_sample(self, sample) -> None:
        """One computed CoM sample (the Monitor's ``emit``)."""
        trial = sample.trial
        open_ = self.open
        while open_ and open_[0].trial.number < trial.number:
            self._finish(open_.pop(0))      # no more samples of an earlier trial will come
        entry = open_[0] if open_ and open_[0].trial is trial else None
        self.computed += 1
        vec = self.build(sample)
        t = sample.t_trial
        stamp = sample.stamp_ns
        self.b_stamps.append(stamp)
        self.b_times.append(math.nan if t is None else t)
        self.b_trials.append(entry.tracker.index if entry is not None else 0)
        self.b_packed.append(self.pack(*vec))
        if len(self.b_packed) >= BATCH:
            self.flush_batch()
        if entry is not None and t is not None:
            entry.tracker.add(t, vec)
            fig = self._figure_of(entry)
            if fig is not None and fig.window[0] <= t <= fig.window[1]:
                fig.add_com(t, vec)
        if self.figure_on:
            self.ring_com.append((stamp, vec))

    def flush_batch(self) -> None:
        if not self.b_packed:
            return
        size = self.layout.size
        stamps = np.array(self.b_stamps, dtype="<u8")
        values = np.frombuffer(b"".join(self.b_packed), dtype="<f8").reshape(
            len(self.b_packed), size)
        self.out.add_batch(stamps, values)
        self.csv.add_batch(stamps, np.array(self.b_times),
                           np.array(self.b_trials, dtype=np.int64), values)
        self.b_stamps.clear()
        self.b_times.clear()
        self.b_trials.clear()
        self.b_packed.clear()

    # -- the loop -------------------------------------------------------------------------------

    def stream(self, bag, topics: dict, step_topic: str) -> None:
        """Every message of the bag, in log-time order (the log time is the receive time)."""
        COM, PLATFORM, TRIGGER, MARKERS, STEP = (self.COM, self.PLATFORM, self.TRIGGER,
                                                 self.MARKERS, self.STEP)
        kinds = {topics["com"]: COM, topics["platform"]: PLATFORM,
                 topics["trial_start"]: TRIGGER, topics["bos_markers"]: MARKERS,
                 step_topic: STEP}
        out, monitor, undecodable = self.out, self.monitor, self.undecodable
        copy_set = out.copy_topics
        read = (set(kinds) & set(bag.topics)) | copy_set
        point_input = self.settings["com.msg_type"] == "point"
        com_decode = cdr.decode_point_stamped if point_input else cdr.decode_odometry
        decode_odometry = cdr.decode_odometry
        on_com, on_platform = monitor.on_com, monitor.on_platform
        copy = out.copy if self.job.copy_inputs else None
        figure_on = self.figure_on
        ring_platform = self.ring_platform
        profile_override = self.job.profile
        for topic, _msgtype, log_time, raw in bag.messages(read):
            if copy is not None and topic in copy_set:
                copy(topic, log_time, raw)
            kind = kinds.get(topic)
            if kind == COM:
                self.samples += 1
                try:
                    if point_input:
                        stamp, frame, pos = com_decode(raw)
                        vel = None
                    else:
                        stamp, frame, pos, vel = com_decode(raw)
                except cdr.CdrError:
                    undecodable[topic] += 1
                    continue
                on_com(stamp, frame, pos, vel, log_time)
                if monitor.trial is not self.seen_trial:
                    self._check_trial()
            elif kind == PLATFORM:
                try:
                    stamp, frame, pos, vel = decode_odometry(raw)
                except cdr.CdrError:
                    undecodable[topic] += 1
                    continue
                on_platform(stamp, frame, pos, vel, log_time)
                if monitor.trial is not self.seen_trial:
                    self._check_trial()
                if figure_on:
                    ring_platform.append((stamp, vel))
                    for entry in self.open:
                        if entry.figure is not None:
                            entry.figure.add_platform(stamp, vel)
            elif kind == TRIGGER:
                try:
                    stamp, name = cdr.decode_header(raw)
                except cdr.CdrError:
                    undecodable[topic] += 1
                    continue
                self.last_trigger = (name, stamp)
                refused = monitor.faults["trigger_implausible"].count
                ok = monitor.on_trial_start(stamp, "" if profile_override else name, log_time)
                self._check_trial()
                if not ok and monitor.faults["trigger_implausible"].count > refused:
                    self.lines.append(f"  trigger at {stamp} ns refused: "
                                      f"{monitor.faults['trigger_implausible'].last_detail}")
                elif not ok and monitor.trial.suppressed:
                    self.lines.append(
                        f"  trigger at {stamp} ns names unknown profile {name!r}; margins "
                        "suppressed until the next trigger (use --profile NAME to override)")
                elif not ok:
                    self.lines.append(
                        f"  trigger at {stamp} ns ignored: "
                        f"{monitor.faults['onset_undetectable'].last_detail} "
                        "(lower onset.velocity_threshold or use onset.source trigger)")
            elif kind == MARKERS:
                try:
                    stamp, frame, points = cdr.decode_polygon_stamped(raw)
                except cdr.CdrError:
                    undecodable[topic] += 1
                    continue
                monitor.on_bos_markers(stamp, frame, points)
            elif kind == STEP:
                try:
                    stamp, _ = cdr.decode_header(raw)
                except cdr.CdrError:
                    undecodable[topic] += 1
                    continue
                self.steps.append(stamp)
                if len(self.steps) > 100:     # bounded: only recent steps can fall in a new trial
                    del self.steps[:-100]
                if self.open:
                    self.open[-1].tracker.observe_step(stamp)
        monitor.flush()                       # nothing waiting is lost at the end of the bag
        self._check_trial()
        while self.open:
            self._finish(self.open.pop(0))
        self.flush_batch()
        for fig in self.figures:
            fig.wait()


# -- the command line -----------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # exit 2 with one line, no traceback
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=_PROG, description=(
        "Replay rosbag2 bags through the mos_monitor computation: margins of stability of "
        "every model per CoM sample (CSV + output bag), a per-trial summary like Table 4 of "
        "Inkol & Vallis (2019), and a figure like its Fig. 2A."),
        epilog="Exit codes: 0 ok, 2 usage/configuration, 3 input salvaged partially, 4 input "
               "unusable, 5 output exists or unwritable or the output folder is in use by another "
               "replay, 1 internal error, 130 interrupted (Ctrl-C, SIGTERM). "
               "The node's own command line is accepted too: --ros-args --params-file F "
               "-r a:=b -p name:=value [--].")
    p.add_argument("bags", nargs="+", metavar="BAG",
                   help="rosbag2 bag directory, .mcap/.db3 file, or a folder of bags")
    p.add_argument("-o", "--out", default="replay_out", metavar="DIR",
                   help="output directory (default: ./replay_out)")
    p.add_argument("--params-file", action="append", default=[], metavar="FILE",
                   help="parameters YAML of the node (default: the package's "
                        "config/mos_monitor.yaml); may be repeated, later files win")
    p.add_argument("-r", "--remap", action="append", default=[], metavar="NAME:=TOPIC",
                   help="remap an input or output topic, e.g. -r com:=/mocap/com")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="set a parameter (YAML value), e.g. -p model:=sh")
    p.add_argument("--profile", metavar="NAME",
                   help="perturbation profile of every trial (default: each trigger's frame_id)")
    p.add_argument("--force", action="store_true", help="replace existing outputs")
    p.add_argument("-j", "--jobs", type=int, default=1, metavar="N",
                   help="bags processed in parallel (default 1)")
    p.add_argument("--copy-inputs", action="store_true",
                   help="copy the input bag's topics into the output bag")
    p.add_argument("--no-figure", action="store_true", help="do not draw figures")
    p.add_argument("--all-figures", action="store_true",
                   help="draw every trial (<stem>_trial<N>.png), not only the first")
    p.add_argument("--csv-detail", action="store_true",
                   help="also write each model's xcom and adjusted BoS bounds to the CSV")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the summary table "
                   "and errors")
    return p


def parse_args(argv: Sequence[str]) -> tuple[argparse.Namespace, list[str]]:
    """The replay's own options, and the command line for rcl: ``args[0]`` the program, then
    the ``--ros-args`` sections as given (so that they mean what they mean to the node); when
    no params file is given at all, the package's ``config/mos_monitor.yaml`` first."""
    ros, rest = split_ros_args(list(argv))
    args = build_parser().parse_args(rest)
    if args.jobs < 1:
        raise UsageError("--jobs must be at least 1")
    rcl_args = [_PROG]
    if not args.params_file and not params_files(ros):
        rcl_args += ["--ros-args", "--params-file",
                     str(package_config_dir() / "mos_monitor.yaml"), "--"]
    return args, rcl_args + ros


def own_ros_args(args: argparse.Namespace) -> list[str]:
    """The replay's own ``-r``, ``--params-file`` and ``-p``, as the node's own ROS arguments
    (``cli_args``): rcl applies a node's own arguments over the process's, so they override
    the ``--ros-args`` sections; among them, files in order and then ``-p``."""
    own = [t for r in args.remap for t in ("-r", r)]
    own += [t for f in args.params_file for t in ("--params-file", f)]
    own += [t for p in args.param for t in ("-p", p)]
    return ["--ros-args", *own] if own else []


def configuration(args: argparse.Namespace, rcl_args: Sequence[str]) -> tuple[dict, dict]:
    """Parameter values (rcl's, then ``--profile``) and the resolved topic names, as plain data.

    Read exactly as the node reads them (:func:`mos_monitor.rosconfig.read`); the ROS context
    is shut down when this returns, before any ``--jobs`` worker or child is forked.
    """
    def topic_names(settings: MonitorSettings) -> list[str]:
        names = list(INPUT_TOPICS.values())
        output_messages(settings, Layout.of(settings, args.csv_detail),
                        lambda name: names.append(name) or name)
        return names

    config = read(rcl_args, topic_names, own_ros_args(args))
    values = dict(config.values)
    if args.profile is not None:
        values["profile"] = args.profile
    build_settings(values)  # --profile must name a profile
    return values, dict(config.topics)


def _inside(path: Path, directory: Path) -> bool:
    try:
        path.resolve().relative_to(directory.resolve())
        return True
    except ValueError:
        return False


def _unique_stems(bags: Sequence[Path]) -> list[str]:
    """Output stems, one per bag, all different (``a``, ``a_2``, ...) and never ``summary``
    (the name of the all-bags summary)."""
    stems: list[str] = []
    taken = {"summary"}
    for bag in bags:
        stem = bag.stem if bag.is_file() else bag.name
        candidate, k = stem, 1
        while candidate in taken:
            k += 1
            candidate = f"{stem}_{k}"
        taken.add(candidate)
        stems.append(candidate)
    return stems


def run(argv: Sequence[str], stdout=None, stderr=None) -> int:
    """The whole command; returns the exit code."""
    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr

    def err(text: str) -> None:
        print(f"{_PROG}: {text}", file=stderr)

    try:
        args, rcl_args = parse_args(argv)
        overrides, topics = configuration(args, rcl_args)
    except UsageError as exc:
        err(f"error: {exc}")
        err("usage: replay BAG [BAG ...] [-o DIR] [--params-file F] [-r NAME:=TOPIC] "
            "[-p NAME:=VALUE] [--profile NAME] [--force] [--jobs N] [--copy-inputs] "
            "[--no-figure]  (replay --help)")
        return EXIT_USAGE
    except ConfigurationError as exc:
        err(f"invalid configuration: {describe(exc)}")
        return EXIT_USAGE
    out_dir = Path(args.out)
    try:
        bags = []
        for arg in args.bags:
            found = discover_bags([arg])
            if len(found) > 1 or found[0] != Path(arg):
                # a folder: never take the outputs of an earlier run inside it for inputs
                found = [b for b in found if not _inside(b, out_dir)]
            bags.extend(found)
    except BagError as exc:
        err(str(exc))
        return EXIT_UNUSABLE
    if not bags:
        err(f"no bags to replay in {', '.join(args.bags)} (outputs under -o {out_dir} are never "
            "taken for inputs)")
        return EXIT_UNUSABLE
    stems = _unique_stems(bags)
    try:
        lock = OutputLock(out_dir, argv).acquire()
    except OutputError as exc:
        err(str(exc))
        return EXIT_OUTPUT
    try:
        return _replay_all(args, bags, stems, out_dir, overrides, topics, stdout, stderr, err)
    finally:
        lock.release()


def _replay_all(args: argparse.Namespace, bags: list[Path], stems: list[str], out_dir: Path,
                overrides: dict, topics: dict, stdout, stderr, err: Callable[[str], None]
                ) -> int:
    """The bags into ``out_dir`` (whose lock this run holds); returns the exit code."""
    figure = not args.no_figure
    if not args.force:
        existing = [str(p) for stem in stems for p in output_paths(out_dir, stem, figure).values()
                    if p.exists()]
        if figure and args.all_figures:
            existing += [str(p) for stem in stems for p in sorted(
                out_dir.glob(f"{stem}_trial*.png"))]
        if len(bags) > 1:
            existing += [str(out_dir / n) for n in ("summary.csv", "summary.txt")
                         if (out_dir / n).exists()]
        if existing:
            err("outputs exist already (use --force to replace them): " + ", ".join(existing))
            return EXIT_OUTPUT
    jobs = [Job(str(b), s, str(out_dir), overrides, topics, args.profile, args.force,
                args.copy_inputs, figure, args.all_figures, args.csv_detail)
            for b, s in zip(bags, stems)]
    results: list[BagResult] = []
    try:
        if args.jobs > 1 and len(jobs) > 1:
            import multiprocessing
            ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux")
                                              else "spawn")
            # the workers start with SIGINT and SIGTERM blocked, until _worker_init has set
            # their own handlers (the pool's threads keep them blocked too: Python handles
            # signals in the main thread only)
            blocked = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS) \
                if hasattr(signal, "pthread_sigmask") else None

            def unblock() -> None:      # inside the with: a signal now ends the pool too
                if blocked is not None:
                    signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
            try:
                pool = ctx.Pool(min(args.jobs, len(jobs)), initializer=_worker_init)
            except BaseException:
                unblock()
                raise
            with pool:
                unblock()
                for res in pool.imap(replay_bag, jobs):     # input order, whatever finishes first
                    _print_result(res, args.quiet, stdout, stderr)
                    results.append(res)
        else:
            for job in jobs:
                res = replay_bag(job)
                _print_result(res, args.quiet, stdout, stderr)
                results.append(res)
    except KeyboardInterrupt as exc:
        # serial bags clean up after themselves; --jobs workers are killed by the pool, so
        # their temporary files are removed here
        _STOP.stopping()
        _remove_temporaries(out_dir, stems)
        err(f"{_stopped(exc)}; outputs of unfinished bags were discarded")
        return EXIT_INTERRUPTED
    trials = [t for r in results for t in r.trials]
    code = max((r.code for r in results), default=EXIT_OK)
    if trials:
        print("", file=stdout)
        print(format_table(trials), file=stdout)
    if len(results) > 1:
        try:
            csv_out = AtomicFile(out_dir / "summary.csv", force=args.force)
            write_csv(csv_out.f, trials)
            txt_out = AtomicFile(out_dir / "summary.txt", force=args.force)
            txt_out.f.write((format_table(trials) if trials else "no trials") + "\n")
            csv_out.commit()
            txt_out.commit()
            if not args.quiet:
                print(f"\nsummary of {len(results)} bags: {out_dir / 'summary.csv'}, "
                      f"{out_dir / 'summary.txt'}", file=stdout)
        except OutputError as exc:
            err(str(exc))
            code = max(code, EXIT_OUTPUT)
    return code


def _print_result(res: BagResult, quiet: bool, stdout, stderr) -> None:
    stream = stderr if res.code not in (EXIT_OK,) else stdout
    lines = res.lines if not quiet or res.code != EXIT_OK else []
    stdout.flush()
    for line in lines:
        print(line, file=stream)
    stream.flush()
    if res.outputs and not quiet:
        print("  wrote " + ", ".join(res.outputs), file=stdout)


def _worker_init() -> None:
    """--jobs workers: Ctrl-C is the parent's to handle; SIGTERM (the pool ending them) kills
    them quietly, and the parent removes what they left (:func:`_remove_temporaries`)."""
    _child_signals()


def _remove_temporaries(out_dir: Path, stems: Sequence[str]) -> None:
    """Remove the temporary outputs (``.<name>.tmp-*``) of the given stems under ``out_dir``."""
    import shutil
    if not out_dir.is_dir():
        return
    for stem in stems:
        for tmp in out_dir.glob(f".{stem}*.tmp-*"):
            if tmp.is_dir():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                tmp.unlink(missing_ok=True)


class Terminated(KeyboardInterrupt):
    """SIGTERM: handled like Ctrl-C (exit 130), and said so."""


class _StopSignals:
    """The handler of SIGINT and SIGTERM in the replay's main process (installed by
    :func:`main`): the first one raises (KeyboardInterrupt, :class:`Terminated`), so that
    unfinished outputs are discarded on the way out; the next one is ignored, so that this
    cleanup (kill the children, remove the temporaries: bounded) is not cut short and leaves
    nothing behind; a third ends the process at once (temporaries may then remain). Children
    set their own handlers (:func:`_child_signals`, :func:`_worker_init`)."""

    def __init__(self) -> None:
        self.signum: Optional[int] = None
        self.ignored = 0

    def __call__(self, signum, frame) -> None:
        if self.signum is None:
            self.signum = signum
            raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt
        self.ignored += 1
        if self.ignored >= 2:
            os.write(2, f"{_PROG}: stopped at once; temporary files (.*.tmp-*) may remain in "
                        "the output folder\n".encode())
            os._exit(EXIT_INTERRUPTED)

    def stopping(self) -> None:
        """The run is stopping (for whatever reason): ignore the signals still to come."""
        if self.signum is None:
            self.signum = 0

    def install(self) -> tuple:
        """Install; returns the previous handlers (for :meth:`restore`)."""
        self.signum = None
        self.ignored = 0
        return signal.signal(signal.SIGINT, self), signal.signal(signal.SIGTERM, self)

    @staticmethod
    def restore(previous: tuple) -> None:
        signal.signal(signal.SIGINT, previous[0])
        signal.signal(signal.SIGTERM, previous[1])


_STOP = _StopSignals()


def _stopped(exc: BaseException) -> str:
    return "stopped by SIGTERM" if isinstance(exc, Terminated) else "interrupted"


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Console entry point ``replay``."""
    args = list(sys.argv[1:] if argv is None else argv)
    previous = _STOP.install()
    try:
        return run(args)
    except KeyboardInterrupt as exc:
        print(f"{_PROG}: {_stopped(exc)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception:  # a bug, not a user error: say so, with the traceback
        print(f"{_PROG}: internal error (please report it with the traceback below)",
              file=sys.stderr)
        traceback.print_exc()
        return EXIT_INTERNAL
    finally:
        _STOP.restore(previous)


if __name__ == "__main__":
    sys.exit(main())
