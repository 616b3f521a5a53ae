"""Writer processes forked beside the replay: their signals and how they ended."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import traceback
from typing import Optional

from .atomic import OutputError
from .memory import keep_freed_memory


#
# The CSV writer and the figures run in forked children. They never print: Ctrl-C is the
# parent's to handle (it then kills its children and removes their temporaries), SIGTERM ends a
# child at once and quietly, and a child says how it ended through a pipe, which the parent
# turns into one line (:func:`child_outcome`).

STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def start_child(process) -> None:
    """Start a forked child with SIGINT and SIGTERM blocked.

    So neither reaches the child before it has set its own handlers (:func:`child_setup`); the
    parent gets any that came meanwhile as soon as the child has started.
    """
    if not hasattr(signal, "pthread_sigmask"):
        process.start()
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        process.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def kill_child(process, conn) -> None:
    """Kill a writer child whose output is given up, wait for it, and close its pipe.

    First the child, then its file: a child still writing would write the file again.
    """
    process.kill()
    process.join()
    conn.close()


def child_setup() -> None:
    """Set up a forked child: ignore Ctrl-C, die quietly on SIGTERM; keep the memory it frees.

    The first thing in a forked child: its own signal handlers, not the parent's, which it
    inherited; and :func:`~mos_monitor.io.memory.keep_freed_memory`, as the replay's command
    does, since a child made by a caller of :func:`~mos_monitor.replay.run` may not have it.
    """
    keep_freed_memory()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def failure(exc: BaseException) -> tuple:
    """Return a child's failure as plain data: a write error (disk full, permissions) or a bug.

    A child that writes another output besides its own adds that output's name and path to a
    write error's tuple (:func:`child_outcome` names it then).
    """
    if isinstance(exc, OSError):
        return ("oserror", exc.strerror or str(exc))
    return ("bug", "".join(traceback.format_exception(exc)))


class ChildError(RuntimeError):
    """A bug in a child process (exit 1); the message holds the child's traceback."""


def child_outcome(status: Optional[tuple], exitcode: Optional[int], what: str,
                  path: Path) -> None:
    """Raise for a child that did not end well.

    :class:`OutputError` for a write error or a child killed, KeyboardInterrupt for one stopped by
    SIGINT/SIGTERM (the run is being stopped), :class:`ChildError` for a bug.
    """
    if status is not None and status[0] == "ok":
        return
    if status is not None and status[0] == "oserror":
        if len(status) == 4:           # another output than the child's own (see failure)
            what, path = status[2], status[3]
        raise OutputError(f"{path}: cannot write the {what}: {status[1]}")
    if status is not None:
        raise ChildError(f"the {what} process failed:\n{status[1]}")
    if exitcode is not None and -exitcode in STOP_SIGNALS:
        # stopped with the rest of its process group: the run is being stopped (and the
        # parent's own signal, still to come, must not cut its cleanup short)
        STOP.stopping()
        raise Terminated if -exitcode == signal.SIGTERM else KeyboardInterrupt
    how = (f"was killed by {signal.Signals(-exitcode).name}" if exitcode is not None
           and exitcode < 0 else f"ended unexpectedly (exit code {exitcode})")
    raise OutputError(f"{path}: the {what} process {how}; the {what} was not written")


class Terminated(KeyboardInterrupt):
    """SIGTERM: handled like Ctrl-C (exit 130), and said so."""


class StopSignals:
    """The handler of SIGINT and SIGTERM in the replay's main process (installed by :func:`main`).

    The first one raises (KeyboardInterrupt, :class:`Terminated`), so that unfinished outputs are
    discarded on the way out; the next one is ignored, so that this cleanup (kill the children,
    remove the temporaries: bounded) is not cut short and leaves nothing behind; a third ends the
    process at once (temporaries may then remain). Children set their own handlers
    (:func:`child_setup`, :func:`_worker_init`).
    """

    def __init__(self) -> None:
        self.signum: Optional[int] = None
        self.ignored = 0
        self.prog, self.exit_code = "replay", 130

    def __call__(self, signum, frame) -> None:
        if self.signum is None:
            self.signum = signum
            raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt
        self.ignored += 1
        if self.ignored >= 2:
            os.write(2, f"{self.prog}: stopped at once; temporary files (.*.tmp-*) may remain "
                        "in the output folder\n".encode())
            os._exit(self.exit_code)

    def stopping(self) -> None:
        """Ignore the signals still to come: the run is stopping, for whatever reason."""
        if self.signum is None:
            self.signum = 0

    def install(self, prog: str, exit_code: int) -> tuple:
        """Install for program ``prog``; return the previous handlers (for :meth:`restore`).

        A third signal ends the program with ``exit_code``.
        """
        self.prog, self.exit_code = prog, exit_code
        self.signum = None
        self.ignored = 0
        return signal.signal(signal.SIGINT, self), signal.signal(signal.SIGTERM, self)

    @staticmethod
    def restore(previous: tuple) -> None:
        signal.signal(signal.SIGINT, previous[0])
        signal.signal(signal.SIGTERM, previous[1])


STOP = StopSignals()


def stopped(exc: BaseException) -> str:
    return "stopped by SIGTERM" if isinstance(exc, Terminated) else "interrupted"
