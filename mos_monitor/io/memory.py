"""How the replay's processes keep the memory they free (glibc's malloc; elsewhere nothing).

The replay allocates and frees the same large blocks again and again: every zstd chunk the
reader decompresses (a few MB), every batch of samples for the CSV and the output bag (about
0.7 MB), every pickled batch the CSV process receives. glibc's malloc gives blocks that large
back to the kernel when they are freed, and the next one costs the kernel a page fault for
each of its 4 KiB pages, about 100 000 faults and a tenth of the CPU time on the 100-trial
benchmark bag (``bench/bench_replay.py``; docs/performance.md). With the thresholds below the
freed blocks stay in the process and are reused: the process's peak memory grows by at most
about the largest block, and nothing else changes.
"""

from __future__ import annotations

import ctypes
import sys

#: glibc's ``mallopt`` parameters (malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3

#: blocks up to this size come from the heap, not from their own mapping (bytes); glibc caps it
#: at 32 MiB on 64-bit systems
MMAP_THRESHOLD = 32 * 1024 * 1024
#: free memory at the top of the heap kept rather than given back (bytes)
TRIM_THRESHOLD = 128 * 1024 * 1024


def keep_freed_memory() -> bool:
    """Make this process keep and reuse the large blocks it frees; return whether it could.

    Only on Linux with glibc (``mallopt``); elsewhere, or if the call fails, False and
    nothing changes. Call it once, at the start of a process (the replay's command, each of
    its forked writers); it lasts as long as the process.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        # the symbols already loaded (the C library's among them), without looking for a file
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):       # not glibc (e.g. musl has no mallopt)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    # mallopt returns 1 on success, 0 on error
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and \
        bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
