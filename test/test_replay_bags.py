"""Helpers for the replay and bagread tests: small synthetic trial bags (no simulator needed).

A trial: the platform follows the planned schedule of a profile exactly (integrated
analytically); the CoM, relative to the platform, sways gently and is thrown opposite to the
platform's first acceleration, a little more than the static BoS allows for the large
profiles. Written with rosbags' Writer (rosbag2 MCAP, Jazzy types); Odometry bytes are packed
here directly so that long bags are quick to make.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
import struct
from typing import Optional, Sequence

import numpy as np
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from mos_monitor.io import cdr
from mos_monitor.model import load_profiles
from mos_monitor.model import planned_velocity

REPO = Path(__file__).resolve().parents[1]
TS = get_typestore(Stores.ROS2_JAZZY)
PROFILES = load_profiles(REPO / "config" / "perturbations.yaml")
T0 = 1_718_000_000_000_000_000


def odometry_cdr(stamp_ns: int, frame: str, child: str, pos: Sequence[float],
                 vel: Sequence[float]) -> bytes:
    """nav_msgs/Odometry bytes (little-endian CDR, zero orientation/covariance)."""
    head = cdr.encode_header(stamp_ns, frame)
    c = child.encode() + b"\x00"
    body = head + b"\x00" * ((-len(head)) & 3) + struct.pack("<I", len(c)) + c
    body += b"\x00" * ((4 - len(body)) & 7)
    return (body + struct.pack("<3d", *pos) + struct.pack("<4d", 0.0, 0.0, 0.0, 1.0)
            + b"\x00" * 288 + struct.pack("<3d", *vel) + b"\x00" * 24 + b"\x00" * 288)


def sha256(path: Path) -> str:
    """Checksum of a file, or of every file of a directory (sorted)."""
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for p in files:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def write_trial_bag(path: Path, profile: str = "small_backward", *, trials: int = 1,
                    trial_s: float = 8.0, lead_s: float = 1.0, rate_hz: float = 100.0,
                    com_topic: str = "/com", platform_topic: str = "/platform",
                    trigger_topic: Optional[str] = "/trial_start",
                    trigger_name: Optional[str] = None,
                    frame: str = "world", step_at: Optional[float] = None,
                    compression: bool = False, com_type: str = "nav_msgs/msg/Odometry",
                    extra: Sequence[tuple[str, str, int, bytes]] = (), seed: int = 1) -> Path:
    """Write a rosbag2 MCAP bag with ``trials`` back-to-back trials of ``profile``.

    Returns the bag directory. Topics: com (Odometry), platform (Odometry), trial_start
    (Header, frame_id = ``trigger_name`` or the profile name), /sim/step (Header) when
    ``step_at`` (trial time) is given, plus ``extra`` (topic, type, log time, raw) messages.
    """
    prof = PROFILES[profile]
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    axis_index = {"sagittal": 0, "frontal": 1}
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compression:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    conns = {}

    def conn(topic, msgtype):
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, msgtype, typestore=TS)
        return conns[topic]

    c_com = conn(com_topic, com_type)
    c_plat = conn(platform_topic, "nav_msgs/msg/Odometry")
    c_trig = conn(trigger_topic, "std_msgs/msg/Header") if trigger_topic else None
    c_step = conn("/sim/step", "std_msgs/msg/Header") if step_at is not None else None
    base = np.array([1.5, 0.8, 0.12])
    offset = np.zeros(3)
    first = prof.start or 0.0
    for k in range(trials):
        trig_ns = T0 + int(round((lead_s + k * trial_s) * 1e9))
        if c_trig is not None:
            name = prof.name if trigger_name is None else trigger_name
            writer.write(c_trig, trig_ns, cdr.encode_header(trig_ns, name))
        if c_step is not None:
            s_ns = trig_ns + int(round(step_at * 1e9))
            writer.write(c_step, s_ns, cdr.encode_header(s_ns, "step"))
        start = -lead_s if k == 0 else 0.0
        t = np.arange(start, trial_s - 1e-9, dt)
        vel_axes = planned_velocity(prof, t)
        pos_axes = {a: np.concatenate(([0.0], np.cumsum((v[1:] + v[:-1]) / 2 * dt)))
                    for a, v in vel_axes.items()}
        sway = 0.02 + 0.003 * np.sin(2 * np.pi * 0.3 * t + k)
        dsway = 0.003 * 2 * np.pi * 0.3 * np.cos(2 * np.pi * 0.3 * t + k)
        for i, tt in enumerate(t):
            stamp = trig_ns + int(round(tt * 1e9))
            pp = base + offset
            pv = np.zeros(3)
            for a, v in vel_axes.items():
                pp[axis_index[a]] += pos_axes[a][i]
                pv[axis_index[a]] = v[i]
            rel = np.array([sway[i], 0.0, 0.9])
            relv = np.array([dsway[i], 0.0, 0.0])
            for a, sched in prof.axes.items():
                j = axis_index[a]
                p1 = sched.pulses[0].accel if sched.pulses else 0.0
                u = tt - first
                if u > 0:   # thrown opposite to the first acceleration, then back
                    bump = -p1 * 0.11 * u * math.exp(1 - u / 0.35) / 0.35
                    dbump = -p1 * 0.11 * math.exp(1 - u / 0.35) / 0.35 * (1 - u / 0.35)
                    rel[j] += bump
                    relv[j] += dbump
            noise = rng.normal(0.0, 1e-4, 3)
            cpos = pp + rel + noise
            cvel = pv + relv
            writer.write(c_plat, stamp, odometry_cdr(stamp, frame, "platform", pp, pv))
            if com_type == "nav_msgs/msg/Odometry":
                writer.write(c_com, stamp, odometry_cdr(stamp, frame, "com", cpos, cvel))
            else:
                writer.write(c_com, stamp, cdr.encode_point_stamped(stamp, frame, cpos))
        for a in pos_axes:
            offset[axis_index[a]] += pos_axes[a][-1]
    for topic, msgtype, log_ns, raw in extra:
        writer.write(conn(topic, msgtype), log_ns, raw)
    writer.close()
    return path


def mcap_file(bag: Path) -> Path:
    """Return the .mcap file of a bag directory written by :func:`write_trial_bag`."""
    return next(bag.glob("*.mcap"))
