"""``play``: a bag played in real time into the live node gives replay's numbers, bit for bit.

The node runs in its own process (as users run it), ``play`` in another, and this test process
listens to the node's outputs over DDS. Every CoM sample of the bag must come out of the node,
with the stamp of the bag's sample, and its margins must be replay's exactly: DDS does not
order messages across topics, but the node computes each CoM sample with the platform state
at the CoM's own stamp, waiting for its platform partner when the CoM arrives first, so the
arrival order changes nothing. The bags record each instant's CoM and platform messages in
varying order; one has a 1 kHz platform stream off the mocap's ticks.
"""

from __future__ import annotations

import csv
import subprocess
import time

import numpy as np
import pytest

from ros_helpers import (
    REPO, VENV_PYTHON, NodeProcess, TestRos, node_env, reliable_qos,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow]

BAG = REPO / "bags" / "small_backward"


def run_replay(bag, out) -> list[dict]:
    proc = subprocess.run(
        [str(VENV_PYTHON), "-m", "mos_monitor.replay", str(bag), "-o", str(out), "--no-figure",
         "-q"], env=node_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    with open(out / f"{bag.name}.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def fast_platform_bag(tmp_path_factory):
    from mos_monitor import simulate as sim
    trial = sim.simulate_trial("large_backward", seed=3, duration=3.5, platform_rate_hz=1000.0,
                               platform_phase=0.00037)
    return sim.write_trial_bag(trial, tmp_path_factory.mktemp("fast") / "fast_platform")


@pytest.mark.parametrize("which", ["sample bag", "1 kHz platform"])
def test_play_into_the_live_node_matches_replay(ros_context, tmp_path, which, request):
    bag = BAG if which == "sample bag" else request.getfixturevalue("fast_platform_bag")
    rows = run_replay(bag, tmp_path / "replay")
    assert len(rows) > 400
    from geometry_msgs.msg import PointStamped
    from std_msgs.msg import Float64

    node = NodeProcess.module(tmp_path / "node")
    ros = TestRos("play_test")
    try:
        node.wait_ready()
        qos = reliable_qos(depth=2000)
        xcom = ros.collect(PointStamped, "/mos_monitor/xcom", qos)
        margins = {(model, name): ros.collect(Float64, f"/mos_monitor/{model}/margin/{name}", qos)
                   for model in ("nsh", "hof", "sh") for name in ("forward", "backward", "min")}
        ros.wait_matched(collectors=[xcom, *margins.values()])
        play = subprocess.Popen(
            [str(VENV_PYTHON), "-m", "mos_monitor.play", str(bag), "--rate", "2.0",
             "--wait-for-subscribers", "20", "--topics", "/com", "/platform", "/trial_start"],
            env=node_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while play.poll() is None and time.monotonic() < deadline:
            ros.spin_for(0.05)
        out, err = play.communicate(timeout=10)
        assert play.returncode == 0, err
        assert "published" in out
        ros.spin_until(lambda: len(xcom) >= len(rows) and all(
            len(c) >= len(rows) for c in margins.values()), 20, "every sample out of the node")
    finally:
        ros.close()
        node.stop()
        node.close()

    # every CoM sample of the bag came out, once, with its own stamp
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in xcom.messages]
    assert stamps == [int(r["stamp_ns"]) for r in rows]
    for (model, name), collector in margins.items():
        got = np.array([m.data for m in collector.messages])
        want = np.array([float(r[f"{model}_margin_{name}"]) for r in rows])
        differ = np.flatnonzero(got != want)
        assert differ.size == 0, (f"{collector.topic}: {differ.size} samples differ from "
                                  f"replay's, the first at {differ[:1]}")


def run_play(*args, timeout=60) -> subprocess.CompletedProcess:
    return subprocess.run([str(VENV_PYTHON), "-m", "mos_monitor.play", *map(str, args)],
                          env=node_env(), capture_output=True, text=True, timeout=timeout)


def test_play_publishes_clock_with_log_times_and_skips_the_start_offset(ros_context):
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Header

    from mos_monitor import cdr
    from mos_monitor.bagread import open_bag
    with open_bag(BAG) as bag:
        log = [(topic, ns, raw) for topic, _, ns, raw in bag.messages()]
    start = log[0][1]
    trigger_ns = next(ns for topic, ns, _ in log if topic == "/trial_start")
    offset = (trigger_ns - start) * 1e-9 + 0.5          # start half a second after the trigger
    played = [(ns, raw) for topic, ns, raw in log if topic == "/com" and ns >= start + offset * 1e9]
    expected = [cdr.decode_odometry(raw)[0] for _, raw in played]      # the header stamps
    log_times = [ns for ns, _ in played]
    ros = TestRos("play_clock_test")
    try:
        clock = ros.collect(Clock, "/clock", reliable_qos(depth=5000))
        trig = ros.collect(Header, "/trial_start", reliable_qos(depth=10))
        com = ros.collect(Odometry, "/com", reliable_qos(depth=5000))
        play = subprocess.Popen(
            [str(VENV_PYTHON), "-m", "mos_monitor.play", str(BAG), "--clock", "--rate", "8",
             "--start-offset", repr(offset), "--topics", "/trial_start", "/com",
             "--wait-for-subscribers", "20", "--quiet"],
            env=node_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        begin = time.monotonic()
        while play.poll() is None and time.monotonic() - begin < 60:
            ros.spin_for(0.05)
        assert play.wait(10) == 0, play.stderr.read()
        ros.spin_until(lambda: len(com) >= len(expected), 10, "the CoM messages")
        ros.spin_for(0.2)
    finally:
        ros.close()
    assert len(trig) == 0, "the trigger lies before the start offset"
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in com.messages]
    assert stamps == expected
    ticks = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clock.messages]
    assert ticks == log_times           # one /clock per played message, at its log time


def test_play_refuses_missing_topics_and_unreadable_bags(tmp_path):
    r = run_play(BAG, "--topics", "/mocap/com")
    assert r.returncode == 4
    assert "has no topic /mocap/com" in r.stderr and "/com" in r.stderr
    assert "Traceback" not in r.stderr
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag at all")
    r = run_play(junk)
    assert r.returncode == 4 and "Traceback" not in r.stderr
    for option, value in (("--rate", "0"), ("--rate", "nan"), ("--start-offset", "nan"),
                          ("--start-offset", "-1"), ("--wait-for-subscribers", "inf")):
        r = run_play(BAG, option, value)
        assert r.returncode == 2 and option in r.stderr and "Traceback" not in r.stderr


def test_play_stops_cleanly_on_sigint(tmp_path):
    import signal
    proc = subprocess.Popen([str(VENV_PYTHON), "-m", "mos_monitor.play", str(BAG), "--rate",
                             "0.1"], env=node_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    assert proc.poll() is None, proc.stderr.read()
    start = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=10)
    assert time.monotonic() - start < 1.5
    assert proc.returncode == 0, err
    assert "Traceback" not in err
