"""readahead's bookkeeping: where a resumed reader must go on, what a stopped consumer took."""

from __future__ import annotations

from collections import Counter

from hypothesis import given
from hypothesis import strategies as st

from mos_monitor import readahead

times = st.lists(st.integers(0, 3), min_size=1, max_size=12).map(sorted)


@given(times, st.lists(st.integers(1, 5), min_size=1, max_size=4))
def test_last_and_tied_counts_the_run_at_the_last_log_time(stamps, cuts):
    msgs = [("/t", "x", t, b"") for t in stamps]
    last, tied, start = -1, 0, 0
    for size in cuts + [len(msgs)]:
        batch = msgs[start:start + size]
        if not batch:
            break
        last, tied = readahead.last_and_tied(batch, last, tied)
        start += size
        seen = [m[2] for m in msgs[:start]]
        assert last == seen[-1] and tied == seen.count(seen[-1])


def test_yielded_counts_the_messages_handed_on():
    batch = [("/a", "x", 1, b""), ("/b", "x", 2, b""), ("/a", "x", 3, b""), ("/b", "x", 4, b"")]
    assert readahead.yielded(batch, 1) == Counter({"/a": 2, "/b": 1})
    assert readahead.yielded(batch, 0) == Counter({"/a": 2, "/b": 2})


def test_a_reader_that_dies_is_taken_over_where_it_stopped(write_rosbag2, sample_messages,
                                                           tmp_path, monkeypatch):
    """The child sends two batches and dies: salvage reads the rest, nothing twice."""
    import os

    from mos_monitor.bagread import open_bag

    real = readahead._child

    def dying(path, ids, sender):
        class Two:
            def __init__(self):
                self.sent = 0

            def send(self, item):
                if self.sent == 2:
                    os._exit(1)
                self.sent += 1
                sender.send(item)

            def close(self):
                sender.close()
        real(path, ids, Two())

    monkeypatch.setattr(readahead, "_child", dying)
    monkeypatch.setattr(readahead, "available", lambda: True)
    monkeypatch.setattr(readahead, "BATCH_BYTES", 50_000)
    bag = write_rosbag2(tmp_path / "trial", sample_messages, chunk_size=48 * 1024)
    with open_bag(bag) as b:
        got = list(b.messages())
        report = b.report
    assert got == sample_messages
    assert report.complete and any("ended unexpectedly" in n for n in report.notes)
