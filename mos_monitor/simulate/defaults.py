"""The simulator's defaults: the person, the feet, the lab, the recording (SI units)."""

from __future__ import annotations

from pathlib import Path

from ..model import Bounds, Subject

# Defaults. These match the live node's config/mos_monitor.yaml (subject.height, subject.mass,
# bos.forward/backward/left/right, lab x = forward, lab y = left).

#: Body height, m (``subject.height``).
DEFAULT_HEIGHT = 1.75
#: Total body mass including the feet, kg (``subject.mass``).
DEFAULT_MASS = 70.0
#: Ankle to toe, m (``bos.forward``, μmax of the sagittal axis).
BOS_FORWARD = 0.20
#: Ankle to heel, m, negative (``bos.backward``, μmin of the sagittal axis).
BOS_BACKWARD = -0.06
#: Left foot edge, m (``bos.left``, μmax of the frontal axis).
BOS_LEFT = 0.15
#: Right foot edge, m, negative (``bos.right``, μmin of the frontal axis).
BOS_RIGHT = -0.15
#: Lab axis of each model axis: lab x = forward (sagittal), lab y = left (frontal).
LAB_AXIS = {"sagittal": 0, "frontal": 1}

#: Motion-capture rate, Hz.
DEFAULT_RATE_HZ = 100.0
#: Recording before the trigger, s.
DEFAULT_LEAD_S = 1.0
#: Recording after the profile's last acceleration, s.
DEFAULT_TAIL_S = 5.0
#: Stamp of the (first) trial's trigger, ns since the epoch (2024-06-10T06:13:20Z).
TRIGGER_STAMP_NS = 1_718_000_000_000_000_000
#: Lab position of the platform origin (under the ankle) at the start, m.
LAB_PLATFORM_ORIGIN = (1.50, 0.80, 0.12)
#: Noise of the CoM positions, m (standard deviation per axis).
COM_NOISE_M = 0.001
#: Noise of the platform position (m) and velocity (m/s).
PLATFORM_POS_NOISE_M = 0.0001
PLATFORM_VEL_NOISE_MPS = 0.001
#: Low-pass cut-off of the CoM velocity, Hz (the paper's 6 Hz).
VELOCITY_CUTOFF_HZ = 6.0
#: Each CoM and platform message is logged (received) up to this long after its stamp,
#: uniformly at random and independently, so that which of an instant's two messages comes
#: first varies, as with two independent drivers, s.
ARRIVAL_JITTER_S = 0.0005
#: The trigger (and the simulated step) are logged this long after their stamps, s.
EVENT_LOG_DELAY_S = 0.002

#: Integration step of the dynamics, s.
SIM_DT = 0.001
#: Simulated settling time before the recording starts, s (not recorded).
WARMUP_S = 2.0

#: Topics of a simulated bag and their types.
TOPICS = {
    "/com": "nav_msgs/msg/Odometry",
    "/platform": "nav_msgs/msg/Odometry",
    "/trial_start": "std_msgs/msg/Header",
    "/sim/step": "std_msgs/msg/Header",
}

#: The shipped sample bags: directory name → (profile, seed).
SAMPLE_BAGS = {
    "small_forward": ("small_forward", 11),
    "small_backward": ("small_backward", 12),
    "large_forward": ("large_forward", 13),
    "large_backward": ("large_backward", 14),
    "large_left": ("large_left", 15),
}

TORQUE_MODELS = ("shear", "no_shear")
VELOCITY_FILTERS = ("causal", "zero_phase")

_REPO = Path(__file__).resolve().parents[2]


def default_profiles_path() -> Path:
    """``config/perturbations.yaml`` of the source tree, or of the installed share directory."""
    candidates = [_REPO / "config" / "perturbations.yaml"]
    try:  # installed with colcon: share/mos_monitor/config
        from ament_index_python.packages import get_package_share_directory  # type: ignore

        candidates.append(Path(get_package_share_directory("mos_monitor")) / "config"
                          / "perturbations.yaml")
    except Exception:
        pass
    for path in candidates:
        if path.is_file():
            return path
    return candidates[0]


def default_subject() -> Subject:
    """1.75 m, 70 kg, everything else from Winter's tables (ℓ = 1.24 × 0.53 × height)."""
    return Subject.from_measurements(DEFAULT_HEIGHT, DEFAULT_MASS)


def default_bounds() -> dict[str, Bounds]:
    """Return static foot bounds per axis in the platform frame (toe/heel, left/right edge), m."""
    return {
        "sagittal": Bounds(BOS_FORWARD, BOS_BACKWARD),
        "frontal": Bounds(BOS_LEFT, BOS_RIGHT),
    }
