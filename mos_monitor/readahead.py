"""Read a storage file with rosbags in a forked child process, handing messages over in batches.

rosbags parses each message in Python (about 5 µs); read in a child process, that work runs on
another core while the consumer computes, and what is left to the consumer is unpickling a batch
(under 1 µs a message). Used by :mod:`mos_monitor.bagread` where forking is possible and safe:
otherwise the file is read in the consumer's process, with the same result.
"""

from __future__ import annotations

import multiprocessing
import operator
import os
import signal
import sys
import threading
from collections import Counter
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Iterator, Union

from rosbags.rosbag2 import Reader

__all__ = ["ENABLED", "End", "available", "last_and_tied", "read", "yielded"]

ENABLED = True                    # tests switch it off to read in the consumer's process
BATCH_BYTES = 1 << 20             # payload bytes per batch: ~1 MiB, like an MCAP chunk

Message = tuple[str, str, int, bytes]


@dataclass
class End:
    """The last word of the reading process: why rosbags stopped early ("" if it did not)."""

    error: str = ""


def available() -> bool:
    """Tell whether reading ahead can help (another core) and is safe here.

    Safe: the fork start method exists, this process may have children (not a daemonic
    ``--jobs`` worker), it runs no other Python thread, and no ROS context (whose DDS threads a
    child must not inherit in the middle of their work). Native threads of numerical libraries
    (OpenBLAS) are fork-aware; the child runs rosbags only.
    """
    if not ENABLED or "fork" not in multiprocessing.get_all_start_methods():
        return False
    if multiprocessing.current_process().daemon or threading.active_count() > 1:
        return False
    rclpy = sys.modules.get("rclpy")
    if rclpy is not None and getattr(rclpy, "ok", lambda: False)():
        return False
    try:
        return len(os.sched_getaffinity(0)) > 1
    except (AttributeError, OSError):
        return (os.cpu_count() or 1) > 1


def read(path: Path, ids: list[int]) -> Iterator[Union[tuple[list[Message], Counter], End]]:
    """Yield the messages of the connections ``ids`` of ``path`` in batches, then an :class:`End`.

    Each batch is (messages as ``(topic, msgtype, log_time, raw)``, messages per topic), in the
    order rosbags reads them. Stopping early ends the child process.
    """
    context = multiprocessing.get_context("fork")
    receiver, sender = context.Pipe(duplex=False)
    child = context.Process(target=_child, args=(path, set(ids), sender), daemon=True,
                            name="mos-bag-reader")
    child.start()
    sender.close()
    try:
        while True:
            try:
                item = receiver.recv()
            except EOFError:
                yield End("the reading process ended unexpectedly")
                return
            yield item
            if isinstance(item, End):
                return
    finally:
        receiver.close()
        if child.is_alive():
            child.terminate()
        child.join(5.0)


def last_and_tied(batch: list[Message], last: int, tied: int) -> tuple[int, int]:
    """Return the log time of the last message so far, and how many messages have it.

    ``last`` and ``tied`` are those of the batches before ``batch``.
    """
    end = batch[-1][2]
    k = len(batch)
    while k and batch[k - 1][2] == end:
        k -= 1
    run = len(batch) - k
    return end, run + tied if k == 0 and end == last else run


def yielded(batch: list[Message], rest: int) -> Counter:
    """Count per topic the messages of ``batch`` handed on when ``rest`` of them were left."""
    return Counter(map(operator.itemgetter(0), batch[:len(batch) - rest]))


def _child(path: Path, ids: set[int], sender: Connection) -> None:
    """Read ``path`` with rosbags and send batches, then an :class:`End`.

    Stops quietly when the consumer is gone.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)        # Ctrl-C is for the consumer to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    end = End()
    batch: list[Message] = []
    counts: Counter = Counter()
    size = 0
    try:
        try:
            with Reader(path) as reader:
                conns = [c for c in reader.connections if c.id in ids]
                for conn, log_time, raw in reader.messages(connections=conns):
                    batch.append((conn.topic, conn.msgtype, log_time, raw))
                    counts[conn.topic] += 1
                    size += len(raw)
                    if size >= BATCH_BYTES:
                        sender.send((batch, counts))
                        batch, counts, size = [], Counter(), 0
        except Exception as exc:  # rosbags stopped at something it cannot read
            end.error = f"{type(exc).__name__}: {exc}"
        sender.send((batch, counts))
        sender.send(end)
    except (OSError, EOFError):
        pass                                           # the consumer stopped reading
    finally:
        sender.close()
