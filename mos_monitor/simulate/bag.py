"""Simulated trials as rosbag2 MCAP bags, written as a lab records them, and read back.

Topics: ``/com``, ``/platform`` (nav_msgs/msg/Odometry, frame ``world``), ``/trial_start``
(std_msgs/msg/Header, once per trial, frame_id = the profile's name), ``/sim/step``
(std_msgs/msg/Header, once if the person steps: the simulated truth). The shipped sample bags
in ``bags/`` are :data:`~mos_monitor.simulate.defaults.SAMPLE_BAGS`, remade by
:func:`write_sample_bags` (``./mos simulate --sample-bags bags/ --force``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from .defaults import (
    COM_NOISE_M, PLATFORM_POS_NOISE_M, PLATFORM_VEL_NOISE_MPS, SAMPLE_BAGS, TOPICS,
)
from .trial import simulate_trial, SimulatedTrial


def _odometry(types, stamp_ns: int, child: str, pos: np.ndarray, vel: np.ndarray,
              pose_cov: np.ndarray, twist_cov: np.ndarray):
    from ..io.bagwrite import header

    Point = types["geometry_msgs/msg/Point"]
    Quaternion = types["geometry_msgs/msg/Quaternion"]
    Vector3 = types["geometry_msgs/msg/Vector3"]
    return types["nav_msgs/msg/Odometry"](
        header=header(stamp_ns, "world"),
        child_frame_id=child,
        pose=types["geometry_msgs/msg/PoseWithCovariance"](
            pose=types["geometry_msgs/msg/Pose"](
                position=Point(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            covariance=pose_cov,
        ),
        twist=types["geometry_msgs/msg/TwistWithCovariance"](
            twist=types["geometry_msgs/msg/Twist"](
                linear=Vector3(x=float(vel[0]), y=float(vel[1]), z=float(vel[2])),
                angular=Vector3(x=0.0, y=0.0, z=0.0),
            ),
            covariance=twist_cov,
        ),
    )


def _diag_cov(variances: Sequence[float]) -> np.ndarray:
    cov = np.zeros(36)
    for i, v in enumerate(variances):
        cov[7 * i] = v
    return cov


def write_trial_bag(
    trials: Union[SimulatedTrial, Sequence[SimulatedTrial]],
    path: Union[str, Path],
    *,
    force: bool = False,
    compression: Optional[str] = "zstd",
) -> Path:
    """Write one trial (or several, back to back) as a rosbag2 MCAP bag directory.

    Topics: ``/com``, ``/platform`` (nav_msgs/msg/Odometry), ``/trial_start``,
    ``/sim/step`` (std_msgs/msg/Header). Written as a lab records them: every message at its
    log (receive) time, in log-time order — each instant's CoM and platform messages in a
    varying order (``arrival_jitter`` of :func:`simulate_trial`), the trigger and the step a
    little after their stamps (:data:`EVENT_LOG_DELAY_S`).

    Raises
    ------
    mos_monitor.io.bagwrite.OutputExistsError
        ``path`` exists and ``force`` is false.

    """
    from ..io.bagwrite import BagWriter, header

    if isinstance(trials, SimulatedTrial):
        trials = [trials]
    trials = list(trials)
    if not trials:
        raise ValueError("no trials to write")
    with BagWriter(path, force=force, compression=compression) as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        first = trials[0]
        bag.set_custom_data("mos_monitor.simulate", ", ".join([
            f"profile={first.profile_name}", f"seed={first.seed}", f"trials={len(trials)}",
            f"torque_model={first.torque_model}", f"velocity_filter={first.velocity_filter}",
            f"height={first.subject.height:g}", f"mass={first.subject.total_mass:g}",
        ]))
        types = bag.types
        com_cov = _diag_cov([COM_NOISE_M ** 2] * 3)
        plat_cov = _diag_cov([PLATFORM_POS_NOISE_M ** 2] * 3)
        plat_twist_cov = _diag_cov([PLATFORM_VEL_NOISE_MPS ** 2] * 3)
        zero_cov = np.zeros(36)
        for trial in trials:
            # (log time, tie-break, kind, index): written in log-time order
            events = [(int(t), 1, "/com", k) for k, t in enumerate(trial.com_log_ns)]
            events += [(int(t), 0, "/platform", k) for k, t in enumerate(trial.platform_log_ns)]
            events.append((trial.trigger_log_ns, 2, "/trial_start", 0))
            if trial.step_onset_ns is not None:
                delay = trial.trigger_log_ns - trial.trigger_ns
                events.append((trial.step_onset_ns + delay, 3, "/sim/step", 0))
            events.sort()
            for log_ns, _, topic, k in events:
                if topic == "/com":
                    stamp = int(trial.stamps_ns[k])
                    msg = _odometry(types, stamp, "com", trial.com_position[k],
                                    trial.com_velocity[k], com_cov, zero_cov)
                elif topic == "/platform":
                    stamp = int(trial.platform_stamps_ns[k])
                    msg = _odometry(types, stamp, "platform", trial.platform_stream_position[k],
                                    trial.platform_stream_velocity[k], plat_cov, plat_twist_cov)
                elif topic == "/trial_start":
                    msg = header(trial.trigger_ns, trial.trigger_frame_id)
                else:
                    msg = header(trial.step_onset_ns, "step")
                bag.write(topic, log_ns, msg)
    return Path(path)


@dataclass
class TrialBag:
    """The decoded content of a simulated (or recorded) trial bag.

    ``com_*`` and ``platform_*`` arrays have one row per message in log-time order; stamps are
    the header stamps (ns). ``trial_starts`` and ``steps`` are (stamp ns, frame_id) lists.
    """

    com_stamps: np.ndarray
    com_position: np.ndarray
    com_velocity: np.ndarray
    platform_stamps: np.ndarray
    platform_position: np.ndarray
    platform_velocity: np.ndarray
    trial_starts: list[tuple[int, str]]
    steps: list[tuple[int, str]]
    msgtypes: dict[str, str]
    counts: dict[str, int]
    log_times: dict[str, list[int]]
    frames: dict[str, set[tuple[str, str]]]


def read_trial_bag(path: Union[str, Path]) -> TrialBag:
    """Decode a bag written by :func:`write_trial_bag` (directory or bare ``.mcap``).

    Every message whole: read by :mod:`mos_monitor.io.bagread`, decoded by rosbags' typestore.
    """
    from ..io.bagread import open_bag
    from ..io.bagwrite import typestore

    def stamp(h) -> int:
        return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)

    types = typestore()
    data: dict[str, list] = {"/com": [], "/platform": []}
    trial_starts: list[tuple[int, str]] = []
    steps: list[tuple[int, str]] = []
    log_times: dict[str, list[int]] = {}
    frames: dict[str, set[tuple[str, str]]] = {"/com": set(), "/platform": set()}
    with open_bag(path) as bag:
        msgtypes = {topic: info.msgtype for topic, info in bag.topics.items()}
        for topic, msgtype, log_time, raw in bag.messages():
            msg = types.deserialize_cdr(raw, msgtype)
            log_times.setdefault(topic, []).append(int(log_time))
            if topic in data:
                p = msg.pose.pose.position
                v = msg.twist.twist.linear
                data[topic].append((stamp(msg.header), p.x, p.y, p.z, v.x, v.y, v.z))
                frames[topic].add((msg.header.frame_id, msg.child_frame_id))
            elif topic == "/trial_start":
                trial_starts.append((stamp(msg), msg.frame_id))
            elif topic == "/sim/step":
                steps.append((stamp(msg), msg.frame_id))
    counts = {topic: len(log_times.get(topic, [])) for topic in msgtypes}

    def arrays(rows):
        if not rows:
            return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
        st = np.array([r[0] for r in rows], dtype=np.int64)
        arr = np.array([r[1:] for r in rows], dtype=float)
        return st, arr[:, :3], arr[:, 3:]

    cs, cp, cv = arrays(data["/com"])
    ps, pp, pv = arrays(data["/platform"])
    return TrialBag(cs, cp, cv, ps, pp, pv, trial_starts, steps, msgtypes, counts, log_times,
                    frames)


def sample_bag_trials(profiles=None) -> dict[str, SimulatedTrial]:
    """Return the trials of the shipped sample bags (directory name → trial), all defaults."""
    return {name: simulate_trial(profile, seed=seed, profiles=profiles)
            for name, (profile, seed) in SAMPLE_BAGS.items()}


def write_sample_bags(directory: Union[str, Path], *, force: bool = False,
                      profiles=None) -> dict[str, SimulatedTrial]:
    """Regenerate the shipped sample bags into ``directory``; returns the trials.

    Nothing is written if any of the bags exists and ``force`` is false.
    """
    from ..io.bagwrite import OutputExistsError

    directory = Path(directory)
    if not force:
        for name in SAMPLE_BAGS:
            if (directory / name).exists():
                raise OutputExistsError(directory / name)
    trials = sample_bag_trials(profiles)
    for name, trial in trials.items():
        write_trial_bag(trial, directory / name, force=force)
    return trials
