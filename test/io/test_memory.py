"""keep_freed_memory: large blocks freed and allocated again cost no new page faults."""

from __future__ import annotations

import subprocess
import sys

import pytest

from mos_monitor.io import memory

# In a fresh interpreter: allocate three blocks (4, 1 and 3 MiB, zeroed: touched, as decompressed
# chunks and batches are), free them, 40 times over; print the minor page faults this took (2048
# per cycle where the blocks are mapped anew, as glibc does by default with this pattern)
CYCLES = """
import resource, sys
sys.path.insert(0, {root!r})
from mos_monitor.io.memory import keep_freed_memory
kept = keep_freed_memory() if {keep} else None
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
def cycle():
    blocks = [bytearray(size << 20) for size in (4, 1, 3)]
    del blocks
cycle()
before = faults()
for _ in range(40):
    cycle()
print(kept, faults() - before)
"""


def _faults(keep: bool) -> tuple[str, int]:
    root = str(__import__("pathlib").Path(memory.__file__).resolve().parents[2])
    res = subprocess.run([sys.executable, "-c", CYCLES.format(root=root, keep=keep)],
                         capture_output=True, text=True, check=True)
    kept, count = res.stdout.split()
    return kept, int(count)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_freed_blocks_are_reused_without_page_faults():
    kept, without = _faults(False)
    if without < 40 * 1024:
        pytest.skip(f"this malloc reuses the freed blocks anyway ({without} faults)")
    kept, with_ = _faults(True)
    assert kept == "True"
    assert with_ < 1024, (with_, without)       # not even one block mapped anew


def test_elsewhere_nothing_changes(monkeypatch):
    monkeypatch.setattr(memory.sys, "platform", "darwin")
    assert memory.keep_freed_memory() is False
    monkeypatch.setattr(memory.sys, "platform", "linux")

    class NoMallopt:                 # a C library without mallopt (musl)

        def __init__(self, name):
            pass

    monkeypatch.setattr(memory.ctypes, "CDLL", NoMallopt)
    assert memory.keep_freed_memory() is False
