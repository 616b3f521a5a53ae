"""Test-session setup shared by every test.

ROS tests talk over DDS. Each pytest session takes a ROS_DOMAIN_ID of its own (unless the caller
already set one, as .ci/run does) and limits discovery to this machine, so that parallel test
runs on one host never see each other's topics (docs/performance.md: 136 of 137 messages
crossed between two processes on the default domain).
"""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

if "ROS_DOMAIN_ID" not in os.environ:
    # 1..101 stays clear of 0 (the default every stray node uses) and of the high IDs whose
    # port numbers can collide with the ephemeral range.
    os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


@pytest.fixture(scope="session")
def repo() -> Path:
    """The repository root."""
    return REPO


@pytest.fixture(scope="session")
def profiles_file(repo: Path) -> Path:
    """The shipped perturbation profiles."""
    return repo / "config" / "perturbations.yaml"


@pytest.fixture(scope="session")
def ros_context():
    """rclpy initialised once in the test process (pytest keeps its own Ctrl-C handling)."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.signals import SignalHandlerOptions
    if not rclpy.ok():
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    yield rclpy
    rclpy.try_shutdown()
