"""Benchmark of the bag replay: CoM samples per second against a plain rosbags reader.

Run:  ./mos python bench/bench_replay.py [--repeat-trials N] [--repeats R]
                                         [--bag BAG] [--profile] [--no-rss]

What is measured, in one process and one run (best of R, the three alternating; and each
replay's time over the baseline run just before it, whose median and range show the drift of
the machine's speed):

* **baseline** — a plain script: rosbags ``AnyReader`` over the bag, ``typestore.deserialize_cdr``
  of every ``/com`` and ``/platform`` message, nothing else (typestore creation and bag opening
  included, imports not);
* **replay** — ``replay.run([BAG, -o TMP, -q])`` in-process: every output (output bag, CSV,
  per-trial summary CSV and text, the figure of the first trial), from argument parsing to the
  renamed files; and the same with ``--no-figure``.

One "sample" is one CoM message. Target: replay no slower than the baseline (time ratio
replay/baseline <= 1.0). The figures are printed as plain lines with PASS/FAIL; the exit code is
0 whatever the result (timings depend on the machine).

The bag: ``bags/small_backward`` (the simulator's sample trial; made with ``simulate`` if it is
missing) tiled ``N`` times back to back (default 100 trials, 86 100 CoM samples at 100 Hz): each
copy's log times and header stamps shifted by the trial length, zstd chunks like the simulator
writes. ``--bag`` benchmarks a bag of your own instead.

Memory (unless ``--no-rss``): peak RSS (``ru_maxrss``) of a fresh ``python -m mos_monitor.replay``
process on the 1x tile and on a 10x tile, to show that memory does not grow with the bag.

``--profile`` adds a cProfile of one replay (top functions by own time).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
from pathlib import Path
import pstats
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402

from mos_monitor import replay  # noqa: E402
from mos_monitor.io.bagread import open_bag  # noqa: E402

STAMPED = {"nav_msgs/msg/Odometry", "std_msgs/msg/Header", "geometry_msgs/msg/PointStamped",
           "geometry_msgs/msg/PolygonStamped"}


def source_bag(tmp: Path) -> Path:
    """Return the simulator's small backward trial (made in ``tmp`` if bags/ does not have it)."""
    path = REPO / "bags" / "small_backward"
    if path.exists():
        return path
    path = tmp / "small_backward"
    subprocess.run([sys.executable, "-m", "mos_monitor.simulate", "small_backward", "-o",
                    str(path), "--quiet"], check=True, cwd=REPO)
    return path


def tile(src: Path, dst: Path, copies: int) -> int:
    """Write ``copies`` back-to-back copies of ``src`` into the bag ``dst``.

    Return the CoM count.
    """
    with open_bag(src) as bag:
        msgs = list(bag.messages())
        topics = {t: i.msgtype for t, i in bag.topics.items()}
    t0 = min(m[2] for m in msgs)
    span = max(m[2] for m in msgs) - t0 + 10_000_000
    ts = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    conns = {t: writer.add_connection(t, m, typestore=ts) for t, m in topics.items()}
    com = 0
    for k in range(copies):
        shift = k * span
        for topic, msgtype, log_time, raw in msgs:
            if shift and msgtype in STAMPED and raw[:2] == b"\x00\x01":
                sec, nsec = struct.unpack_from("<iI", raw, 4)
                sec, nsec = divmod(sec * 1_000_000_000 + nsec + shift, 1_000_000_000)
                raw = raw[:4] + struct.pack("<iI", sec, nsec) + raw[12:]
            writer.write(conns[topic], log_time + shift, raw)
            com += topic == "/com"
    writer.close()
    return com


def baseline(bag: Path) -> tuple[int, float]:
    """Read with the plain reader; return (CoM samples, seconds)."""
    t = time.perf_counter()
    ts = get_typestore(Stores.ROS2_JAZZY)
    n = 0
    with AnyReader([bag], default_typestore=ts) as reader:
        conns = [c for c in reader.connections if c.topic in ("/com", "/platform")]
        for conn, _, raw in reader.messages(connections=conns):
            ts.deserialize_cdr(raw, conn.msgtype)
            n += conn.topic == "/com"
    return n, time.perf_counter() - t


def run_replay(bag: Path, out: Path, extra: list[str]) -> float:
    shutil.rmtree(out, ignore_errors=True)
    sink = io.StringIO()
    t = time.perf_counter()
    code = replay.run([str(bag), "-o", str(out), "-q", *extra], stdout=sink, stderr=sink)
    dt = time.perf_counter() - t
    if code != 0:
        raise SystemExit(f"replay failed with exit code {code}:\n{sink.getvalue()}")
    return dt


def peak_rss_mb(bag: Path, out: Path) -> float:
    """Peak RSS of a fresh replay process, MB."""
    shutil.rmtree(out, ignore_errors=True)
    code = ("import resource, sys; from mos_monitor import replay; "
            f"c = replay.run([{str(bag)!r}, '-o', {str(out)!r}, '-q'], "
            "stdout=open(__import__('os').devnull, 'w')); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(c)")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=REPO)
    if res.returncode != 0:
        raise SystemExit(f"replay subprocess failed ({res.returncode}):\n{res.stderr}")
    return int(res.stdout.strip().splitlines()[-1]) / 1024.0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat-trials", type=int, default=100, metavar="N",
                   help="copies of the sample trial in the benchmark bag (default 100)")
    p.add_argument("--repeats", type=int, default=3, metavar="R", help="best of R (default 3)")
    p.add_argument("--bag", type=Path, help="benchmark this bag instead of a tiled sample trial")
    p.add_argument("--profile", action="store_true", help="print a cProfile of one replay")
    p.add_argument("--no-rss", action="store_true", help="skip the peak-RSS measurement")
    args = p.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="bench_replay_") as tmpdir:
        tmp = Path(tmpdir)
        if args.bag is not None:
            bag = args.bag
        else:
            src = source_bag(tmp)
            bag = tmp / f"tiled_{args.repeat_trials}"
            t = time.perf_counter()
            n = tile(src, bag, args.repeat_trials)
            print(f"bag: {args.repeat_trials} x {src.name} = {n} CoM samples "
                  f"({time.perf_counter() - t:.1f} s to write)")
        out = tmp / "out"
        best = dict.fromkeys(("baseline", "replay", "replay --no-figure"), float("inf"))
        samples = 0
        baseline(bag)                                   # warm the page cache and imports
        run_replay(bag, out, ["--no-figure"])
        paired: dict[str, list[float]] = {"replay": [], "replay --no-figure": []}
        for _ in range(args.repeats):
            samples, base = baseline(bag)
            best["baseline"] = min(best["baseline"], base)
            for name, extra in (("replay", []), ("replay --no-figure", ["--no-figure"])):
                dt = run_replay(bag, out, extra)
                best[name] = min(best[name], dt)
                paired[name].append(dt / base)
        print(f"CoM samples: {samples}")
        for name, dt in best.items():
            print(f"  {name:<20} {dt:8.3f} s  {samples / dt:10.0f} samples/s")
        for name in ("replay", "replay --no-figure"):
            ratio = best[name] / best["baseline"]
            verdict = "PASS" if ratio <= 1.0 else "FAIL"
            # each replay against the baseline run just before it: the machine's speed drifts
            # between minutes, so these show the spread that one best-of ratio hides
            pairs = sorted(paired[name])
            print(f"  ratio {name}/baseline = {ratio:.2f}  (target <= 1.0: {verdict}); "
                  f"paired runs: median {statistics.median(pairs):.2f}, "
                  f"{pairs[0]:.2f}-{pairs[-1]:.2f}")

        if args.profile:
            prof = cProfile.Profile()
            shutil.rmtree(out, ignore_errors=True)
            prof.enable()
            replay.run([str(bag), "-o", str(out), "-q"], stdout=io.StringIO())
            prof.disable()
            s = io.StringIO()
            pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(18)
            print(s.getvalue())

        if not args.no_rss and args.bag is None:
            one, ten = tmp / "tiled_1", tmp / "tiled_10"
            tile(src, one, 1)
            tile(src, ten, 10)
            r1 = peak_rss_mb(one, tmp / "rss1")
            r10 = peak_rss_mb(ten, tmp / "rss10")
            print(f"peak RSS: 1x bag {r1:.1f} MB, 10x bag {r10:.1f} MB, difference "
                  f"{r10 - r1:+.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
