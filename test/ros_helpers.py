"""Shared helpers of the ROS tests: the node in its own process, and a test-side rclpy node.

* :func:`node_env` / :class:`NodeProcess` start ``mos_monitor`` the way a user does, in its own
  process, with this venv's own Python (the re-exec trap of the PyPI wheels: never another
  venv's interpreter), the repository on PYTHONPATH and the session's ROS_DOMAIN_ID (set by
  conftest.py).
* :class:`TestRos` is a test-side node spun manually with a SingleThreadedExecutor
  (``spin_until``), with publishers and collecting subscriptions.
* Message builders (:func:`odometry`, :func:`trigger`) and :func:`parse_diagnostics`.
* :func:`params_file_values`: what the node reads from a params file (rcl reads it).

Robustness on a loaded 2-core machine: wait for discovery in both directions before publishing,
generous timeouts, and never rely on DDS ordering across topics (publish the platform sample,
give it a few ms, then the CoM sample of the same stamp).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

REPO = Path(__file__).resolve().parents[1]
VENV_PYTHON = Path(sys.prefix) / "bin" / "python"
READY_MARK = "ready:"


# -- the node in its own process -------------------------------------------------------------

def node_env(extra: Optional[Mapping[str, str]] = None, pythonpath: Optional[str] = None
             ) -> dict[str, str]:
    """Environment for a node subprocess: this session's DDS isolation, unbuffered logs."""
    env = dict(os.environ)
    path = pythonpath if pythonpath is not None else str(REPO)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (path, env.get("PYTHONPATH", "")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    if env.get("ROS_LOCALHOST_ONLY") == "0":
        # deprecated in Jazzy (rcl warns on every start); ROS_AUTOMATIC_DISCOVERY_RANGE rules
        del env["ROS_LOCALHOST_ONLY"]
    if extra:
        env.update(extra)
    return env


def nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{"subject.height": 1.8}`` → ``{"subject": {"height": 1.8}}``."""
    out: dict[str, Any] = {}
    for name, value in flat.items():
        parts = name.split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


def write_params(path: Path, flat: Mapping[str, Any], node_name: str = "mos_monitor") -> Path:
    """Write a ``--params-file`` for ``node_name``.

    Written as JSON (valid YAML) so that every string is quoted: rcl reads a bare ``y`` as a
    boolean.
    """
    path.write_text(json.dumps({node_name: {"ros__parameters": nest(flat)}}, indent=1))
    return path


@functools.lru_cache(maxsize=None)
def _params_file_values(path: str) -> tuple:
    from mos_monitor.ros import rosconfig
    return tuple(rosconfig.read(["test", "--ros-args", "--params-file", path]).values.items())


def params_file_values(path: Path | str) -> dict[str, Any]:
    """Return every parameter value node ``mos_monitor`` gets from the params file ``path``.

    Read by rcl as the node and the replay read it (:func:`mos_monitor.ros.rosconfig.read`).
    """
    return {k: (list(v) if isinstance(v, list) else v)
            for k, v in _params_file_values(str(path))}


class NodeProcess:
    """``mos_monitor`` in its own process; stderr and stdout go to files under ``workdir``."""

    def __init__(self, cmd: Sequence[str], workdir: Path, env: Optional[dict] = None) -> None:
        workdir.mkdir(parents=True, exist_ok=True)
        self.cmd = list(cmd)
        self.stdout_path = workdir / "node.stdout"
        self.stderr_path = workdir / "node.stderr"
        self._out = open(self.stdout_path, "wb")
        self._err = open(self.stderr_path, "wb")
        self.proc = subprocess.Popen(self.cmd, stdout=self._out, stderr=self._err,
                                     stdin=subprocess.DEVNULL, env=env or node_env())

    @classmethod
    def module(cls, workdir: Path, ros_args: Sequence[str] = (), *, executor: Optional[str] = None,
               env: Optional[dict] = None) -> "NodeProcess":
        """``python -m mos_monitor.ros.node [--executor K] --ros-args ...`` from the repository."""
        cmd = [str(VENV_PYTHON), "-m", "mos_monitor.ros.node"]
        if executor:
            cmd += ["--executor", executor]
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        return cls(cmd, workdir, env)

    def output(self) -> str:
        """Return stdout and stderr so far (rcutils logs go to stderr)."""
        self._out.flush()
        self._err.flush()
        return (self.stdout_path.read_text(errors="replace")
                + self.stderr_path.read_text(errors="replace"))

    def wait_ready(self, timeout: float = 30.0) -> None:
        """Wait for the node's 'ready:' log line; fail with its output if it exits first."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if READY_MARK in self.output():
                return
            if self.proc.poll() is not None:
                raise AssertionError(f"node exited with {self.proc.returncode}:\n{self.output()}")
            time.sleep(0.05)
        raise AssertionError(f"node not ready after {timeout} s:\n{self.output()}")

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> tuple[int, float]:
        """Send ``sig``; return (exit code, seconds until the process ended)."""
        if self.proc.poll() is not None:
            return self.proc.returncode, 0.0
        start = time.monotonic()
        self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait(5)
            raise AssertionError(f"node ignored signal {sig} for {timeout} s:\n{self.output()}")
        return rc, time.monotonic() - start

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
        self._out.close()
        self._err.close()


# -- the test side ----------------------------------------------------------------------------

def reliable_qos(depth: int = 100, transient_local: bool = False):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                                  else DurabilityPolicy.VOLATILE))


@dataclass
class Collector:
    """Messages received on one topic, with their receive times (time.monotonic)."""

    topic: str
    messages: list = field(default_factory=list)
    times: list = field(default_factory=list)
    subscription: Any = None

    def __call__(self, msg: Any) -> None:
        self.messages.append(msg)
        self.times.append(time.monotonic())

    def __len__(self) -> int:
        return len(self.messages)

    @property
    def last(self) -> Any:
        return self.messages[-1]


class TestRos:
    """A test-side rclpy node, spun manually (SingleThreadedExecutor, this thread only)."""

    __test__ = False  # not a pytest class

    def __init__(self, name: str = "mos_monitor_test") -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        self.node = Node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()

    # spinning
    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.01))

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 10.0,
                   what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.005)

    # endpoints
    def publisher(self, msg_type: Any, topic: str, qos: Any = None):
        return self.node.create_publisher(msg_type, topic, qos or reliable_qos(10))

    def collect(self, msg_type: Any, topic: str, qos: Any = None) -> Collector:
        c = Collector(topic)
        c.subscription = self.node.create_subscription(msg_type, topic, c, qos or reliable_qos())
        return c

    def wait_matched(self, publishers: Iterable[Any] = (), collectors: Iterable[Collector] = (),
                     timeout: float = 20.0) -> None:
        """Wait for discovery in both directions.

        Every publisher has a subscriber and every subscription a publisher; then a short settle
        for the remote side's matching.
        """
        publishers, collectors = list(publishers), list(collectors)

        def matched() -> bool:
            return (all(p.get_subscription_count() > 0 for p in publishers)
                    and all(c.subscription.get_publisher_count() > 0 for c in collectors))

        def missing() -> str:
            return ", ".join([p.topic_name for p in publishers if p.get_subscription_count() == 0]
                             + [c.topic for c in collectors
                                if c.subscription.get_publisher_count() == 0])

        try:
            self.spin_until(matched, timeout, "discovery")
        except AssertionError:
            raise AssertionError(f"no match after {timeout} s for: {missing()}") from None
        self.spin_for(0.3)


# -- messages ---------------------------------------------------------------------------------

def stamp_msg(stamp_ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)


def odometry(stamp_ns: int, position: Sequence[float], velocity: Sequence[float] = (0, 0, 0),
             frame_id: str = "world"):
    from nav_msgs.msg import Odometry
    msg = Odometry()
    msg.header.stamp = stamp_msg(stamp_ns)
    msg.header.frame_id = frame_id
    p, v = msg.pose.pose.position, msg.twist.twist.linear
    p.x, p.y, p.z = (float(c) for c in position)
    v.x, v.y, v.z = (float(c) for c in velocity)
    msg.pose.pose.orientation.w = 1.0
    return msg


def trigger(stamp_ns: int, profile: str = ""):
    from std_msgs.msg import Header
    return Header(stamp=stamp_msg(stamp_ns), frame_id=profile)


@dataclass
class Status:
    level: int
    message: str
    values: dict


def parse_diagnostics(array: Any) -> dict[str, Status]:
    """Parse a DiagnosticArray into {status name: Status(level, message, {key: value})}."""
    return {s.name: Status(s.level[0] if isinstance(s.level, bytes) else int(s.level),
                           s.message, {kv.key: kv.value for kv in s.values})
            for s in array.status}
