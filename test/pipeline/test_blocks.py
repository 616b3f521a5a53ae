"""Samples evaluated in blocks (the replay) give what one at a time (the node) gives.

The Monitor evaluates up to ``block`` computed samples together and emits them when the block is
full, at :meth:`Monitor.settle` or at :meth:`Monitor.flush`. One stream with everything that
changes how a sample is computed — platform before and after the CoM, a trigger, new marker
bounds (a new evaluator within a block), a rejected sample, a trial ended by hand, a reset — fed
to a one-at-a-time Monitor and to block Monitors must give the same samples, bit for bit, in
the same order, with the same per-trial bookkeeping.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mos_monitor.model import MODELS
from mos_monitor.pipeline.monitor import Monitor
from mos_monitor.pipeline.outputs import Layout
from mos_monitor.pipeline.settings import build_settings
from mos_monitor.pipeline.trial import SampleBlock

BASE = 1_700_000_000_000_000_000
MS = 1_000_000
SETTINGS = {"profile": "large_backward", "bos.use_markers": True, "step.debounce_samples": 2,
            "axes.enabled": ["sagittal", "frontal"]}


def feed(m: Monitor, settle_every: int = 0) -> None:
    """One scripted stream of 300 CoM samples at 100 Hz (seeded), with every kind of event."""
    rng = np.random.default_rng(7)
    for k in range(300):
        t = BASE + k * 10 * MS
        plat = (t + 3 * MS, "world", (0.001 * k, 0.0, 0.0), (0.1, 0.0, 0.0))
        pos = (0.001 * k + rng.normal(0.0, 0.08), rng.normal(0.0, 0.03), 1.0)
        vel = (rng.normal(0.0, 0.4), rng.normal(0.0, 0.1), 0.0)
        if k % 3:                        # either order of the two independent drivers
            m.on_platform(*plat, recv_ns=t + 4 * MS)
            m.on_com(t, "world", pos, vel, recv_ns=t + 5 * MS)
        else:
            m.on_com(t, "world", pos, vel, recv_ns=t + 4 * MS)
            m.on_platform(*plat, recv_ns=t + 5 * MS)
        if k == 40:
            m.on_trial_start(t, "large_backward", recv_ns=t + 6 * MS)
        if k in (90, 93):                # new bounds: a new evaluator within a block
            m.on_bos_markers(t, "world", [(0.001 * k + 0.22 + 0.001 * (k - 90), 0.12, 0.0),
                                          (0.001 * k - 0.07, -0.13, 0.0)])
        if k == 120:
            m.on_com(t - 5 * MS, "world", pos, vel, recv_ns=t + 7 * MS)    # backwards: rejected
        if k == 160:
            m.end_trial()
        if k == 200:
            m.reset("by hand")
        if k == 230:
            m.on_trial_start(t, "large_backward", recv_ns=t + 6 * MS)
        if settle_every and k % settle_every == 0:
            m.settle()
    m.flush()


def one_at_a_time() -> tuple[Monitor, list]:
    out: list = []
    m = Monitor(build_settings(SETTINGS), out.append)
    feed(m)
    return m, out


def in_blocks(block: int, settle_every: int = 0) -> tuple[Monitor, list, list]:
    blocks: list[SampleBlock] = []
    m = Monitor(build_settings(SETTINGS), block=block, emit_block=blocks.append)
    feed(m, settle_every)
    return m, [s for b in blocks for s in b.samples()], blocks


def fields(sample) -> tuple:
    return (sample.stamp_ns, sample.t_trial, sample.position, sample.velocity, sample.values,
            sample.step, sample.primary, sample.trial.number)


@pytest.mark.parametrize("block, settle_every", [(1, 0), (7, 0), (64, 0), (1024, 0), (50, 13)])
def test_blocks_give_the_samples_of_one_at_a_time_bit_for_bit(block, settle_every):
    ref_monitor, ref = one_at_a_time()
    m, samples, blocks = in_blocks(block, settle_every)
    assert len(ref) > 250                       # the stream computes most of its samples
    assert any(s.t_trial is None for s in ref) and any(s.t_trial is not None for s in ref)
    assert any(any(s.step) for s in ref) and not all(any(s.step) for s in ref)
    assert [fields(s) for s in samples] == [fields(s) for s in ref]
    assert max(len(b) for b in blocks) <= block
    assert m.published == ref_monitor.published == len(ref)
    assert {k: f.count for k, f in m.faults.items()} == \
        {k: f.count for k, f in ref_monitor.faults.items()}
    assert m.faults["com_stamp_backwards"].count == 1
    trials = {s.trial.number: s.trial for s in ref}
    blocked = {s.trial.number: s.trial for s in samples}
    assert sorted(trials) == sorted(blocked) and len(trials) >= 3
    for n, trial in trials.items():
        other = blocked[n]
        assert (other.minimum, other.samples, other.first_step_ns, other.rejected) == \
            (trial.minimum, trial.samples, trial.first_step_ns, trial.rejected)


def test_a_block_waits_until_it_is_full_or_settled():
    blocks: list[SampleBlock] = []
    m = Monitor(build_settings({}), block=4, emit_block=blocks.append)
    for k in range(6):
        t = BASE + k * 10 * MS
        m.on_platform(t, "world", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        m.on_com(t, "world", (0.01 * k, 0.0, 1.0), (0.0, 0.0, 0.0))
    assert [len(b) for b in blocks] == [4]           # the fifth and sixth are pending
    assert m.published == 4
    m.settle()
    assert [len(b) for b in blocks] == [4, 2]
    assert blocks[1].stamps == [BASE + 40 * MS, BASE + 50 * MS]
    m.settle()                                       # nothing pending: nothing emitted
    assert len(blocks) == 2


def test_a_monitor_needs_exactly_one_way_to_emit_and_a_positive_block():
    settings = build_settings({})
    with pytest.raises(ValueError, match="either emit or emit_block"):
        Monitor(settings)
    with pytest.raises(ValueError, match="either emit or emit_block"):
        Monitor(settings, print, emit_block=print)
    with pytest.raises(ValueError, match="at least 1"):
        Monitor(settings, print, block=0)


def test_the_vectors_of_a_block_are_those_of_its_samples():
    """Layout.build_block: each row is build(sample), and its bytes are the packing's."""
    _, samples, blocks = in_blocks(64)
    layout = Layout.of(build_settings(SETTINGS))
    rows = np.concatenate([layout.build_block(b) for b in blocks])
    assert rows.dtype == np.dtype("<f8") and rows.shape == (len(samples), layout.size)
    for row, sample in zip(rows, samples):
        vec = layout.build(sample)
        assert row.tolist() == [float(x) for x in vec]
        assert row.tobytes() == layout.packing.pack(*vec)
    # the flags are where the layout says, as 0/1
    steps = rows[:, [layout.step(k) for k in range(len(MODELS))]]
    assert set(np.unique(steps)) <= {0.0, 1.0} and steps.max() == 1.0
    assert not np.isnan(rows).any() and all(math.isfinite(x) for x in rows[:, 0])
