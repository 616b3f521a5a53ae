"""Trial simulator: a nonlinear inverted pendulum on a moving platform, recorded as a bag.

What is simulated (per axis, sagittal and frontal independently, each a planar pendulum):

* **Body**: a point mass m (body mass without the feet) at distance ℓ from the ankle, angle θ
  from the vertical (positive = forward / left), on a platform whose origin is under the ankle
  and which moves with the planned acceleration ẍb(t) of a profile from
  ``config/perturbations.yaml`` (trial time 0 = the trigger). In the platform frame, with full
  sin/cos terms (no small-angle approximation)::

      mℓ²θ̈ = mgℓ·sinθ − m·ẍb·ℓ·cosθ + τ

* **Ankle torque from the CoP** (``torque_model``):

  - ``"shear"`` (default): the exact moment balance of a rigid foot about the ankle
    (Appendix B, Eq. A.7 without linearisation), τ = −μ·Fz − h·Fx + ½h·m_f·ẍb, with the
    vertical and horizontal ground reaction forces of the moving system
    Fz = m(g + z̈c) + m_f·g and Fx = m(ẍb + ẍc) + m_f·ẍb (the foot's CoM is taken under the
    ankle at height h/2). Linearised with m_f = 0 this is exactly the Sh model (Eq. 16); with
    feet it differs from Eq. 16 only by the feet's weight in Fz (the CoP term × (1 + m_f/m)).
  - ``"no_shear"``: the paper's Eq. 3, τ = −μ·m·g. Linearised, this is exactly Eq. 5 (NSh).

* **Controller**: a delayed PD on the sensed sway (CoM position and velocity relative to the
  ankle, from θ and θ̇ ``delay`` seconds ago; default 150 ms), no feedforward and no knowledge
  of the platform, driving the CoP through a first-order activation lag (60 ms) and a limit on
  how fast the CoP can move (0.3 m/s, i.e. how fast ankle torque builds up); the CoP saturates
  at the toe and heel (μ ∈ [μmin, μmax], frontal: the lateral foot edges). The quiet-stance
  CoM is 6 cm in front of the ankle. A small coloured (Ornstein–Uhlenbeck, 2 mm, 0.5 s) noise
  on the CoP command gives a realistic quiet sway, so the state at perturbation onset varies
  with the seed.

* **Stepping**: at every motion-capture sample (10 ms) from the perturbation onset on, the simulated person asks whether the
  ankle strategy can still recover: the true nonlinear state is integrated forward with the CoP
  held at the boundary in the fall direction and the (actual, known) platform acceleration; if
  the CoM would topple over that boundary anyway, the state is unrecoverable. (This oracle is
  the simulated truth; the NSh margin is its linearised analytical counterpart, which is what
  makes the simulator a fair test of the monitor's step prediction.) The step then starts
  (foot-off, the recorded *step onset*) ``reaction`` seconds later (default 150 ms); the
  stepping foot lands ``swing`` seconds after that (default 300 ms) in the fall direction, placed
  so that the extrapolated CoM lies over the middle of the new foot (step length 0.15–0.80 m);
  from then on the pendulum pivots about the new ankle (the CoM keeps its position, the velocity
  component along the new leg is lost at foot contact), the base of support spans both feet,
  the CoP may move to the new foot at once, and the controller brings the CoM back between the
  feet. Only one step per axis is simulated.

The point mass sits at Hof's equivalent pendulum length ℓ = 1.24 × leg length (1.15 m for
1.75 m), so the simulated CoM height above the platform (h + ℓ ≈ 1.22 m) is higher than a real
CoM; only the horizontal motion matters to the margins.

Why the small perturbations give only modest negative Hof margins (about −1 to −3 cm against
the paper's −4.8 and −3.7 cm): an ankle-strategy pendulum whose CoP does not move at all
reaches γ ≈ x0 + 0.16 m by the end of the small backward acceleration pulse (x0 = quiet-stance
CoM, 0.06 m), i.e. Hof ξ+ ≈ −2 cm at best with the toe at 0.20 m; any response reduces it. The
paper's subjects moved more than an inverted pendulum can (hip and trunk motion).

Motion capture (what the bag holds, 100 Hz by default, lab frame: x = forward, y = left,
z = up; the platform frame is parallel to the lab frame with its origin under the ankle):

* ``/com`` (nav_msgs/msg/Odometry, frame ``world``, child ``com``): CoM position with seeded
  Gaussian noise (1 mm per axis) and a CoM velocity as a lab pipeline provides it: the backward
  difference of the noisy positions low-pass filtered by a 2nd-order Butterworth at 6 Hz (the
  paper's cut-off). ``velocity_filter="causal"`` (default) runs the filter forward only, as a
  real-time pipeline must (about 40 ms of lag at low frequency);
  ``velocity_filter="zero_phase"`` runs it forward and backward (filtfilt, like the paper's
  offline processing) on central differences.
* ``/platform`` (nav_msgs/msg/Odometry, child ``platform``): the exact integrated platform
  position and velocity plus small noise (0.1 mm, 1 mm/s).
* ``/trial_start`` (std_msgs/msg/Header): once, at trial time 0, stamp = trigger, frame_id =
  the profile name; logged 2 ms after its stamp.
* ``/sim/step`` (std_msgs/msg/Header): once if the person steps, stamp = step onset (foot-off),
  frame_id ``"step"``. This is the simulated truth the step prediction is checked against.

All stamps are epoch nanoseconds (trigger of the first trial at :data:`TRIGGER_STAMP_NS`). The
log time is when a lab's recorder would have received the message: each CoM and platform
message up to 0.5 ms after its stamp, independently (``arrival_jitter``), so the order of an
instant's two messages varies as with two independent drivers. ``--platform-rate`` and
``--platform-phase`` give the platform stream its own rate and ticks (exact kinematics at every
platform stamp). The recording starts ``lead`` s (1 s) before the trigger and ends ``tail``
s (5 s) after the profile's last acceleration. ``repeat`` trials are recorded back to back, each
with its own trigger; the platform continues from where the previous trial left it.

Reproducible: everything random comes from ``numpy.random.SeedSequence([seed, trial_index])``;
the same seed gives the same arrays and byte-identical messages.

Command line (``simulate`` console script, or ``python -m mos_monitor.simulate``)::

    simulate small_backward -o out/sb --seed 7
    simulate large_backward -o out/lb10 --repeat 10 --force
    simulate --sample-bags bags/ --force        # regenerate the shipped sample bags
    simulate --list
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Optional, Sequence, Union

import numpy as np

from .model import (
    AXES, G, AxisSchedule, Bounds, ConfigurationError, PerturbationProfile, Subject,
    all_constants, axis_margins, load_profiles,
)

# ---------------------------------------------------------------------------------------------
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

_REPO = Path(__file__).resolve().parents[1]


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
    """Static foot bounds per axis in the platform frame (toe/heel, left/right edge), m."""
    return {
        "sagittal": Bounds(BOS_FORWARD, BOS_BACKWARD),
        "frontal": Bounds(BOS_LEFT, BOS_RIGHT),
    }


@dataclass(frozen=True)
class ControllerParams:
    """The balance controller of the simulated person.

    Attributes:
        delay: neural delay of the feedback, s.
        kp: position gain, dimensionless: CoP shift per CoM shift (must exceed 1 for stability).
        kd: velocity gain, s: CoP shift per CoM velocity.
        activation: time constant of the CoP (muscle activation) lag, s.
        reference: quiet-stance CoM position relative to the ankle per axis, m.
        cop_noise: standard deviation of the coloured noise on the CoP command, m.
        cop_noise_tau: correlation time of that noise, s.
        cop_rate_limit: fastest CoP movement, m/s (the rate at which ankle torque can be
            built up); it slows the response to a sudden perturbation but not quiet sway.
    """

    delay: float = 0.15
    kp: float = 1.3
    kd: float = 0.45
    activation: float = 0.06
    reference: Mapping[str, float] = field(
        default_factory=lambda: {"sagittal": 0.06, "frontal": 0.0}
    )
    cop_noise: float = 0.002
    cop_noise_tau: float = 0.5
    cop_rate_limit: float = 0.3


@dataclass(frozen=True)
class SteppingParams:
    """When and how the simulated person steps.

    Attributes:
        enabled: False keeps the feet in place whatever happens (the person may fall).
        reaction: unrecoverable state → foot-off (step onset), s.
        swing: foot-off → foot contact, s.
        min_length, max_length: limits of the step length, m. Within them the stepping foot
            is placed so that the extrapolated CoM (x + v/ω relative to the platform, at foot
            contact) lies over the middle of the new foot (Hof 2008: foot placement follows the
            XcoM); the swing adapts on line.
        fall_angle: |θ| beyond which the person has fallen; the simulation freezes the body, rad.
    """

    enabled: bool = True
    reaction: float = 0.15
    swing: float = 0.30
    min_length: float = 0.15
    max_length: float = 0.80
    fall_angle: float = 1.0


@dataclass
class SimulatedTrial:
    """One simulated trial: what the motion capture recorded and the simulated truth.

    Arrays have one row per motion-capture sample (``n``); 3-vectors are lab x, y, z (m, m/s).
    Per-axis truth arrays have columns in :data:`~mos_monitor.model.AXES` order
    (sagittal, frontal), in the platform frame.

    Attributes:
        profile: the perturbation that was simulated (after any ``axis`` remapping).
        profile_name: the name of the profile; the ``trial_start`` frame_id.
        trigger_frame_id: what ``/trial_start`` carries as frame_id (the profile name, or ""
            when the schedule was moved to another axis and no longer matches the named one).
        seed, trial_index: where the randomness came from.
        subject, bounds: the person and the static foot bounds used.
        t: trial time of each sample, s (0 = trigger).
        stamps_ns: epoch stamp of each sample, ns (int64).
        trigger_ns: epoch stamp of the trigger, ns.
        com_position, com_velocity: measured CoM in the lab frame (noisy / filtered), (n, 3).
        platform_position, platform_velocity: measured platform origin, lab frame, (n, 3).
        true_com_position, true_com_velocity: CoM relative to the platform origin, exact, (n, 2).
        true_platform_position, true_platform_velocity: exact platform displacement from its
            start and velocity, (n, 2).
        platform_accel: the platform acceleration actually applied, (n, 2).
        cop: true centre of pressure in the platform frame, (n, 2).
        platform_stamps_ns: stamps of the ``/platform`` stream, ns (int64, m): the mocap's
            ``stamps_ns`` unless the platform has its own rate or phase.
        platform_stream_position, platform_stream_velocity: what ``/platform`` carries (lab
            frame, noisy), (m, 3); equal to ``platform_position``/``platform_velocity`` when
            the platform stream is on the mocap's ticks.
        com_log_ns, platform_log_ns: when each message was logged (received), ns; after its
            stamp by up to ``arrival_jitter``.
        trigger_log_ns: when the trigger was logged, ns.
        step_onset_s, step_onset_ns: foot-off of the step (trial time, epoch ns), or None.
        step_axis, step_direction: the axis and sign (+1 forward/left) of the step, or None.
        step_decision_s: when the state became unrecoverable, s, or None.
        foot_contact_s: when the stepping foot landed, s, or None.
        fell: the body passed ``fall_angle`` (should not happen with stepping enabled).
    """

    profile: PerturbationProfile
    profile_name: str
    trigger_frame_id: str
    seed: int
    trial_index: int
    subject: Subject
    bounds: dict[str, Bounds]
    torque_model: str
    velocity_filter: str
    rate_hz: float
    t: np.ndarray
    stamps_ns: np.ndarray
    trigger_ns: int
    com_position: np.ndarray
    com_velocity: np.ndarray
    platform_position: np.ndarray
    platform_velocity: np.ndarray
    true_com_position: np.ndarray
    true_com_velocity: np.ndarray
    true_platform_position: np.ndarray
    true_platform_velocity: np.ndarray
    platform_accel: np.ndarray
    cop: np.ndarray
    platform_stamps_ns: np.ndarray
    platform_stream_position: np.ndarray
    platform_stream_velocity: np.ndarray
    com_log_ns: np.ndarray
    platform_log_ns: np.ndarray
    trigger_log_ns: int
    step_onset_s: Optional[float] = None
    step_onset_ns: Optional[int] = None
    step_axis: Optional[str] = None
    step_direction: Optional[int] = None
    step_decision_s: Optional[float] = None
    foot_contact_s: Optional[float] = None
    fell: bool = False

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def stepped(self) -> bool:
        return self.step_onset_s is not None

    def measured_relative(self, axis: str) -> tuple[np.ndarray, np.ndarray]:
        """Measured CoM position and velocity relative to the platform on ``axis`` (m, m/s),
        as the live node computes them (CoM minus platform, lab axis of ``axis``)."""
        k = LAB_AXIS[axis]
        return (self.com_position[:, k] - self.platform_position[:, k],
                self.com_velocity[:, k] - self.platform_velocity[:, k])


# ---------------------------------------------------------------------------------------------
# Dynamics of one planar pendulum.


class _Pendulum:
    """θ̈ of the planar pendulum about a pivot (the ankle), CoP μ relative to the pivot."""

    __slots__ = ("ell", "h", "r", "shear")

    def __init__(self, ell: float, h: float, feet_ratio: float, shear: bool) -> None:
        self.ell = ell
        self.h = h
        self.r = feet_ratio  # m_f / m
        self.shear = shear

    def accel(self, th: float, dth: float, mu: float, a: float) -> float:
        ell = self.ell
        s = math.sin(th)
        c = math.cos(th)
        if not self.shear:
            # mℓ²θ̈ = mgℓ sinθ − m a ℓ cosθ − μ m g   (Eq. 3)
            return (G * s - a * c) / ell - G * mu / (ell * ell)
        h, r = self.h, self.r
        w2 = dth * dth
        num = (G * ell * s - a * ell * c - mu * G * (1.0 + r) + mu * ell * w2 * c
               - h * a * (1.0 + 0.5 * r) + h * ell * w2 * s)
        den = ell * ell - mu * ell * s + h * ell * c
        return num / den

    def rk4(self, th: float, dth: float, mu: float, a: float, dt: float) -> tuple[float, float]:
        f = self.accel
        k1v = f(th, dth, mu, a)
        k2x = dth + 0.5 * dt * k1v
        k2v = f(th + 0.5 * dt * dth, k2x, mu, a)
        k3x = dth + 0.5 * dt * k2v
        k3v = f(th + 0.5 * dt * k2x, k3x, mu, a)
        k4x = dth + dt * k3v
        k4v = f(th + dt * k3x, k4x, mu, a)
        return (th + dt / 6.0 * (dth + 2.0 * k2x + 2.0 * k3x + k4x),
                dth + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v))

    def equilibrium_cop(self, th: float) -> float:
        """The CoP that holds the pendulum still at θ on a still platform."""
        if not self.shear:
            return self.ell * math.sin(th)
        return self.ell * math.sin(th) / (1.0 + self.r)


def open_loop_response(
    t: Sequence[float] | np.ndarray,
    *,
    x0: float,
    v0: float = 0.0,
    cop: float = 0.0,
    schedule: AxisSchedule = AxisSchedule(),
    subject: Optional[Subject] = None,
    torque_model: str = "shear",
) -> tuple[np.ndarray, np.ndarray]:
    """The simulator's nonlinear pendulum with the CoP held at ``cop`` (no controller).

    Starting at trial time ``t[0]`` from CoM position ``x0`` (m) and velocity ``v0`` (m/s)
    relative to the ankle, on a platform following ``schedule``; returns the CoM position and
    velocity relative to the ankle at the (increasing) times ``t``, integrated with RK4 in
    steps of at most :data:`SIM_DT`. For tiny sway and ``torque_model="no_shear"`` this is the
    linear NSh model (Eq. 5, :func:`~mos_monitor.model.com_trajectory` with Ω = ω, K = 1); with
    ``"shear"`` and massless feet it is the linear Sh model (Eq. 16 with ω1, c2² = 1).
    """
    if torque_model not in TORQUE_MODELS:
        raise ConfigurationError(
            "torque_model", f"unknown {torque_model!r}; expected one of {TORQUE_MODELS}")
    subject = subject or default_subject()
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) == 0 or np.any(np.diff(t) < 0):
        raise ValueError("t must be a non-empty increasing 1-D array")
    ell = subject.ell
    feet = subject.feet_mass / subject.body_mass
    pend = _Pendulum(ell, subject.ankle_height, feet, torque_model == "shear")
    if abs(x0) >= ell:
        raise ValueError("x0 must be shorter than the pendulum")
    th = math.asin(x0 / ell)
    dth = v0 / (ell * math.cos(th))
    xs = np.empty(len(t))
    vs = np.empty(len(t))
    xs[0], vs[0] = x0, v0
    for i in range(1, len(t)):
        span = t[i] - t[i - 1]
        n = max(1, int(math.ceil(span / SIM_DT - 1e-9)))
        h = span / n
        mids = t[i - 1] + (np.arange(n) + 0.5) * h
        acc = schedule.accel(mids)
        for a in acc:
            th, dth = pend.rk4(th, dth, cop, float(a), h)
        xs[i] = ell * math.sin(th)
        vs[i] = ell * math.cos(th) * dth
    return xs, vs


def _recoverable(
    pend: _Pendulum, th: float, dth: float, k0: int, direction: int, cop_limit: float,
    accel: np.ndarray, k_end: int, sim_dt: float, stride: int = 5, horizon: float = 4.0,
) -> bool:
    """Can the ankle strategy still stop a fall in ``direction`` from (θ, θ̇) at step ``k0``?

    The CoP (relative to the pivot) is held at ``cop_limit``, the boundary in the fall direction,
    and the platform follows ``accel`` (per simulation step) from ``k0`` on. Recoverable when,
    once the platform has stopped accelerating (step ``k_end``), the CoM moves back from the
    boundary or has not passed the balance point of the held CoP.
    """
    dt = sim_dt * stride
    k = k0
    n_acc = len(accel)
    k_max = k0 + int(horizon / sim_dt)
    s = direction
    while True:
        if abs(th) > 1.2:
            return False
        if k >= k_end:
            v = s * dth
            beyond = s * pend.accel(th, 0.0, cop_limit, 0.0) > 0.0
            if v <= 0.0 and not beyond:
                return True
            if v >= 0.0 and beyond:
                return False
        if k >= k_max:
            return True  # balanced on the edge for seconds: call it recoverable
        a = accel[min(k + stride // 2, n_acc - 1)] if k < k_end else 0.0
        th, dth = pend.rk4(th, dth, cop_limit, a, dt)
        k += stride


@dataclass
class _AxisResult:
    x: np.ndarray          # CoM relative to the platform origin, per sample
    v: np.ndarray
    z_drop: np.ndarray     # ℓ − CoM height above the ankle (for z), per sample
    cop: np.ndarray
    step_decision: Optional[float] = None
    step_onset: Optional[float] = None
    foot_contact: Optional[float] = None
    step_direction: Optional[int] = None
    onset_k: Optional[int] = None     # simulation step indices of the step events
    decision_k: Optional[int] = None
    contact_k: Optional[int] = None
    fell: bool = False


def _simulate_axis(
    axis: str, schedule: AxisSchedule, subject: Subject, bounds: Bounds,
    ctrl: ControllerParams, stepping: SteppingParams, torque_model: str,
    t_start: float, n_steps: int, sample_every: int, rng: np.random.Generator,
) -> tuple[_AxisResult, np.ndarray]:
    """Integrate one axis from ``t_start`` for ``n_steps`` of :data:`SIM_DT`.

    Returns the per-sample result and the per-step platform acceleration.
    """
    dt = SIM_DT
    ell = subject.ell
    pend = _Pendulum(ell, subject.ankle_height, subject.feet_mass / subject.body_mass,
                     torque_model == "shear")
    omega = math.sqrt(G / ell)
    # Platform acceleration at the middle of each step (exact for pulses on the ms grid).
    t_mid = t_start + (np.arange(n_steps) + 0.5) * dt
    accel = schedule.accel(t_mid)
    k_sched_start = n_steps if schedule.start is None else max(
        0, int(math.floor((schedule.start - t_start) / dt)))
    k_sched_end = 0 if schedule.end is None else int(math.ceil((schedule.end - t_start) / dt))
    k_sched_end = max(k_sched_end, 0)

    # Coloured noise on the CoP command (exact OU discretisation).
    phi = math.exp(-dt / ctrl.cop_noise_tau)
    innov = rng.standard_normal(n_steps) * ctrl.cop_noise * math.sqrt(1.0 - phi * phi)
    noise = np.empty(n_steps)
    level = rng.standard_normal() * ctrl.cop_noise
    for k in range(n_steps):
        level = phi * level + innov[k]
        noise[k] = level

    nd = max(0, int(round(ctrl.delay / dt)))
    alpha = -math.expm1(-dt / ctrl.activation) if ctrl.activation > 0 else 1.0
    rate_max = ctrl.cop_rate_limit * dt if ctrl.cop_rate_limit > 0 else math.inf
    x_ref = float(ctrl.reference.get(axis, 0.0))
    pivot = 0.0                      # pivot (ankle) position in the platform frame
    lo, hi = bounds.lower, bounds.upper   # CoP bounds in the platform frame
    th = math.asin(max(-0.9, min(0.9, x_ref / ell)))
    dth = 0.0
    mu = pend.equilibrium_cop(th)    # CoP relative to the pivot
    cop_ref = mu                     # CoP command at the reference posture (relative to pivot)
    ref_rel = x_ref                  # controller reference, relative to the pivot

    hist_x = np.empty(n_steps + 1)
    hist_v = np.empty(n_steps + 1)
    n_samples = n_steps // sample_every + 1
    out_x = np.empty(n_samples)
    out_v = np.empty(n_samples)
    out_zd = np.empty(n_samples)
    out_cop = np.empty(n_samples)
    res = _AxisResult(out_x, out_v, out_zd, out_cop)
    decision_k = onset_k = contact_k = None
    direction = 0
    frozen = False

    for k in range(n_steps + 1):
        s_th, c_th = math.sin(th), math.cos(th)
        x_rel = ell * s_th
        v_rel = ell * c_th * dth
        hist_x[k] = pivot + x_rel   # platform frame, so that a pivot change does not jump
        hist_v[k] = v_rel
        if k % sample_every == 0:
            j = k // sample_every
            out_x[j] = pivot + x_rel
            out_v[j] = v_rel
            out_zd[j] = subject.ell - ell * c_th
            out_cop[j] = pivot + mu
        if k == n_steps:
            break
        # -- stepping ---------------------------------------------------------------------
        if stepping.enabled and decision_k is None and not frozen and k >= k_sched_start \
                and k % sample_every == 0:
            gamma = x_rel + v_rel / omega
            d = 1 if gamma >= ref_rel else -1
            limit = (hi if d > 0 else lo) - pivot
            if not _recoverable(pend, th, dth, k, d, limit, accel, k_sched_end, dt):
                decision_k = k
                direction = d
                onset_k = k + int(round(stepping.reaction / dt))
                contact_k = onset_k + int(round(stepping.swing / dt))
        if contact_k is not None and k == contact_k and not frozen:
            gamma_abs = pivot + x_rel + v_rel / omega
            foot_mid = 0.5 * (bounds.upper + bounds.lower)
            length = direction * (gamma_abs - foot_mid - pivot)
            length = min(max(length, stepping.min_length), stepping.max_length)
            old_pivot = pivot
            new_pivot = pivot + direction * length
            rate_max = math.inf   # weight transfer to the new foot is not torque-rate limited
            # CoM (relative to the old pivot, height above the ankle) and its velocity.
            cx, cz = x_rel, ell * c_th
            vx, vz = v_rel, -ell * s_th * dth
            cx_new = old_pivot + cx - new_pivot
            ell = math.hypot(cx_new, cz)
            pend.ell = ell
            th = math.atan2(cx_new, cz)
            # Keep the velocity component tangent to the new leg (inelastic foot contact).
            dth = (vx * math.cos(th) - vz * math.sin(th)) / ell
            pivot = new_pivot
            if direction > 0:
                hi = bounds.upper + new_pivot
            else:
                lo = bounds.lower + new_pivot
            # Stand with the CoM between the feet.
            ref_rel = 0.5 * (old_pivot + new_pivot) + (x_ref if axis == "sagittal" else 0.0) \
                - new_pivot
            cop_ref = pend.equilibrium_cop(math.asin(max(-0.9, min(0.9, ref_rel / ell))))
            mu = mu + old_pivot - new_pivot
            omega = math.sqrt(G / ell)
        # -- control ----------------------------------------------------------------------
        kd_ = k - nd
        xd = (hist_x[kd_] if kd_ >= 0 else hist_x[0]) - pivot
        vd = hist_v[kd_] if kd_ >= 0 else 0.0
        command = cop_ref + ctrl.kp * (xd - ref_rel) + ctrl.kd * vd + noise[k]
        command = min(max(command, lo - pivot), hi - pivot)
        step_mu = alpha * (command - mu)
        if step_mu > rate_max:
            step_mu = rate_max
        elif step_mu < -rate_max:
            step_mu = -rate_max
        mu += step_mu
        mu = min(max(mu, lo - pivot), hi - pivot)
        # -- dynamics ---------------------------------------------------------------------
        if not frozen:
            th, dth = pend.rk4(th, dth, mu, float(accel[k]), dt)
            if abs(th) > stepping.fall_angle:
                frozen = True
                res.fell = True
                dth = 0.0

    if decision_k is not None and onset_k <= n_steps:
        res.onset_k, res.decision_k, res.contact_k = onset_k, decision_k, contact_k
        res.step_decision = t_start + decision_k * dt
        res.step_onset = t_start + onset_k * dt
        res.foot_contact = t_start + contact_k * dt
        res.step_direction = direction
    return res, accel


# ---------------------------------------------------------------------------------------------
# A whole trial.


def _resolve_profile(
    profile: Union[str, PerturbationProfile],
    profiles: Union[None, str, Path, Mapping[str, PerturbationProfile]],
) -> PerturbationProfile:
    if isinstance(profile, PerturbationProfile):
        return profile
    if profiles is None or isinstance(profiles, (str, Path)):
        table = load_profiles(profiles if profiles is not None else default_profiles_path())
    else:
        table = dict(profiles)
    if profile not in table:
        raise ConfigurationError(
            "profile", f"unknown profile {profile!r}; known profiles: {', '.join(sorted(table))}"
        )
    return table[profile]


def _apply_axis(profile: PerturbationProfile, axis: Optional[str]) -> tuple[PerturbationProfile, bool]:
    """The profile to simulate when ``axis`` is requested; True if it is the named profile."""
    if axis is None:
        return profile, True
    if axis not in AXES:
        raise ConfigurationError("axis", f"unknown axis {axis!r}; expected one of {AXES}")
    moved = [a for a in AXES if not profile.axis(a).is_empty]
    if moved == [axis]:
        return profile, True
    if not moved:
        return profile, True
    schedule = profile.axis(axis) if axis in moved else profile.axis(moved[0])
    return PerturbationProfile(profile.name, {axis: schedule}, profile.description), False


def _rate_steps(rate_hz: float) -> int:
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ConfigurationError("rate_hz", f"must be a positive number, got {rate_hz!r}")
    steps = round(1.0 / (rate_hz * SIM_DT))
    if steps < 1 or abs(steps * SIM_DT * rate_hz - 1.0) > 1e-9:
        raise ConfigurationError(
            "rate_hz", f"{rate_hz} Hz is not a whole number of {SIM_DT * 1e3:g} ms simulation "
            "steps; use e.g. 50, 100, 200, 250, 500 or 1000 Hz")
    return int(steps)


def _lowpass_velocity(pos: np.ndarray, rate_hz: float, kind: str) -> np.ndarray:
    """CoM velocity from noisy positions: 2nd-order Butterworth at 6 Hz on the derivative."""
    from scipy import signal

    b, a = signal.butter(2, VELOCITY_CUTOFF_HZ / (0.5 * rate_hz))
    if kind == "causal":
        deriv = np.empty_like(pos)
        deriv[1:] = np.diff(pos, axis=0) * rate_hz
        deriv[0] = deriv[1] if len(pos) > 1 else 0.0
        zi = signal.lfilter_zi(b, a)
        out = np.empty_like(pos)
        for j in range(pos.shape[1]):
            out[:, j], _ = signal.lfilter(b, a, deriv[:, j], zi=zi * deriv[0, j])
        return out
    if kind == "zero_phase":
        deriv = np.gradient(pos, 1.0 / rate_hz, axis=0)
        return signal.filtfilt(b, a, deriv, axis=0)
    raise ConfigurationError(
        "velocity_filter", f"unknown filter {kind!r}; expected one of {VELOCITY_FILTERS}")


def simulate_trial(
    profile: Union[str, PerturbationProfile],
    *,
    seed: int = 0,
    trial_index: int = 0,
    subject: Optional[Subject] = None,
    bounds: Optional[Mapping[str, Bounds]] = None,
    profiles: Union[None, str, Path, Mapping[str, PerturbationProfile]] = None,
    axis: Optional[str] = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    lead: float = DEFAULT_LEAD_S,
    tail: float = DEFAULT_TAIL_S,
    duration: Optional[float] = None,
    controller: Optional[ControllerParams] = None,
    stepping: Optional[SteppingParams] = None,
    torque_model: str = "shear",
    velocity_filter: str = "causal",
    com_noise: float = COM_NOISE_M,
    platform_noise: tuple[float, float] = (PLATFORM_POS_NOISE_M, PLATFORM_VEL_NOISE_MPS),
    trigger_ns: int = TRIGGER_STAMP_NS,
    lab_origin: Sequence[float] = LAB_PLATFORM_ORIGIN,
    platform_rate_hz: Optional[float] = None,
    platform_phase: float = 0.0,
    arrival_jitter: float = ARRIVAL_JITTER_S,
) -> SimulatedTrial:
    """Simulate one perturbation trial (pure function of its arguments).

    Args:
        profile: a profile name from ``profiles`` (default: config/perturbations.yaml) or a
            :class:`PerturbationProfile`.
        seed: seed of all randomness (process noise, measurement noise); >= 0.
        trial_index: index within a session; mixed into the seed.
        subject: the person (default 1.75 m, 70 kg, Winter's tables).
        bounds: static foot bounds per axis (default toe 0.20, heel −0.06, edges ±0.15 m).
        profiles: profiles file or mapping used to resolve a profile name.
        axis: simulate the perturbation on this axis (default: the axes the profile moves).
            A profile that moves only the other axis is moved over; then the trial_start
            frame_id is "" because the named profile no longer describes the trial.
        rate_hz: motion-capture rate (a whole number of 1 ms steps per sample).
        lead: recording before the trigger, s.
        tail: recording after the profile's last acceleration, s.
        duration: recording after the trigger, s (overrides ``tail``).
        controller, stepping: the person's balance behaviour (defaults: see the classes).
        torque_model: ``"shear"`` (exact foot moment balance) or ``"no_shear"`` (Eq. 3).
        velocity_filter: ``"causal"`` or ``"zero_phase"`` (see the module docstring).
        com_noise: CoM position noise, m; platform_noise: (position m, velocity m/s).
        trigger_ns: epoch stamp of the trigger, ns.
        lab_origin: lab position of the platform origin at the start, m.
        platform_rate_hz: rate of the ``/platform`` stream, Hz (default: the mocap's, on the
            same ticks). Any rate: the platform kinematics are exact at any instant.
        platform_phase: offset of the platform's ticks from the mocap's, s (e.g. 0.00037:
            the two drivers' stamps never coincide).
        arrival_jitter: each CoM and platform message is logged up to this long after its
            stamp, s (0: every message at its stamp, platform before CoM).

    Raises:
        ConfigurationError: an unknown profile, axis, model or filter, or a bad number.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigurationError("seed", f"must be a non-negative integer, got {seed!r}")
    if torque_model not in TORQUE_MODELS:
        raise ConfigurationError(
            "torque_model", f"unknown {torque_model!r}; expected one of {TORQUE_MODELS}")
    if velocity_filter not in VELOCITY_FILTERS:
        raise ConfigurationError(
            "velocity_filter", f"unknown {velocity_filter!r}; expected one of {VELOCITY_FILTERS}")
    for name, value in (("lead", lead), ("tail", tail), ("arrival_jitter", arrival_jitter),
                        ("platform_phase", abs(platform_phase))):
        if not (value >= 0 and math.isfinite(value)):
            raise ConfigurationError(name, f"must be a finite number >= 0, got {value!r}")
    named = _resolve_profile(profile, profiles)
    sim_profile, same = _apply_axis(named, axis)
    subject = subject or default_subject()
    bounds = dict(bounds) if bounds is not None else default_bounds()
    for a in AXES:
        if a not in bounds:
            raise ConfigurationError(f"bos.{a}", "no bounds given")
    ctrl = controller or ControllerParams()
    step_params = stepping or SteppingParams()

    every = _rate_steps(rate_hz)
    period_ns = every * 1_000_000
    end = sim_profile.end if sim_profile.end is not None else 0.0
    t_last = float(duration) if duration is not None else end + tail
    if not (t_last > 0 and math.isfinite(t_last)):
        raise ConfigurationError("duration", f"must be a finite number > 0, got {duration!r}")
    k_first = -int(round(lead * rate_hz))
    k_last = int(math.floor(t_last * rate_hz + 1e-9))
    n_rec = k_last - k_first + 1
    n_warm = int(round(WARMUP_S * rate_hz))
    n_total = n_warm + n_rec
    n_steps = (n_total - 1) * every
    t_start_ns = (k_first - n_warm) * period_ns
    t_start = t_start_ns * 1e-9

    ss = np.random.SeedSequence([int(seed), int(trial_index)])
    rng_axes = [np.random.default_rng(s) for s in ss.spawn(len(AXES))]
    rng_meas = np.random.default_rng(np.random.SeedSequence([int(seed), int(trial_index), 1]))

    results = {}
    accels = {}
    for a, rng in zip(AXES, rng_axes):
        results[a], accels[a] = _simulate_axis(
            a, sim_profile.axis(a), subject, bounds[a], ctrl, step_params, torque_model,
            t_start, n_steps, every, rng)

    # Exact platform kinematics per axis from the applied (per-step constant) acceleration.
    plat_x = np.zeros((n_total, 2))
    plat_v = np.zeros((n_total, 2))
    plat_a = np.zeros((n_total, 2))
    dt = SIM_DT
    for j, a in enumerate(AXES):
        acc = accels[a]
        v_steps = np.concatenate(([0.0], np.cumsum(acc) * dt))
        x_steps = np.concatenate(([0.0], np.cumsum(v_steps[:-1] * dt + 0.5 * acc * dt * dt)))
        plat_x[:, j] = x_steps[::every]
        plat_v[:, j] = v_steps[::every]
        plat_a[:, j] = np.concatenate((acc, [0.0]))[::every]

    rel_x = np.stack([results[a].x for a in AXES], axis=1)
    rel_v = np.stack([results[a].v for a in AXES], axis=1)
    cop = np.stack([results[a].cop for a in AXES], axis=1)
    z_rel = subject.ankle_height + subject.ell - results["sagittal"].z_drop \
        - results["frontal"].z_drop

    origin = np.asarray(lab_origin, dtype=float)
    plat_lab = np.zeros((n_total, 3))
    plat_lab[:, :2] = plat_x
    plat_lab += origin
    plat_vel_lab = np.zeros((n_total, 3))
    plat_vel_lab[:, :2] = plat_v
    com_lab = plat_lab.copy()
    com_lab[:, 0] += rel_x[:, 0]
    com_lab[:, 1] += rel_x[:, 1]
    com_lab[:, 2] += z_rel

    com_meas = com_lab + rng_meas.standard_normal((n_total, 3)) * com_noise
    com_vel_meas = _lowpass_velocity(com_meas, rate_hz, velocity_filter)
    plat_meas = plat_lab + rng_meas.standard_normal((n_total, 3)) * platform_noise[0]
    plat_vel_meas = plat_vel_lab + rng_meas.standard_normal((n_total, 3)) * platform_noise[1]

    rec = slice(n_warm, n_total)
    ks = np.arange(k_first, k_last + 1, dtype=np.int64)
    t = ks * (period_ns * 1e-9)
    stamps = int(trigger_ns) + ks * period_ns

    # The /platform stream: the mocap's samples, or its own rate and phase (exact kinematics).
    phase_ns = int(round(platform_phase * 1e9))
    if platform_rate_hz is None and phase_ns == 0:
        p_stamps, p_pos, p_vel = stamps, plat_meas[rec], plat_vel_meas[rec]
    else:
        p_rate = rate_hz if platform_rate_hz is None else platform_rate_hz
        if not (p_rate > 0 and math.isfinite(p_rate)):
            raise ConfigurationError("platform_rate_hz",
                                     f"must be a positive number, got {platform_rate_hz!r}")
        p_period = 1e9 / p_rate
        # one tick before the first CoM stamp and one after the last, so that both are
        # bracketed
        j = np.arange(-1, int(math.ceil((stamps[-1] - stamps[0]) / p_period)) + 2)
        p_stamps = stamps[0] + phase_ns + np.round(j * p_period).astype(np.int64)
        offset = p_stamps - int(trigger_ns) - t_start_ns       # ns since the first sim step
        p_lab = np.zeros((len(p_stamps), 3))
        p_vlab = np.zeros((len(p_stamps), 3))
        for a_i, a in enumerate(AXES):
            p_lab[:, a_i], p_vlab[:, a_i] = _platform_at(accels[a], offset)
        p_lab += origin
        rng_plat = np.random.default_rng(np.random.SeedSequence([int(seed), int(trial_index), 3]))
        p_pos = p_lab + rng_plat.standard_normal(p_lab.shape) * platform_noise[0]
        p_vel = p_vlab + rng_plat.standard_normal(p_vlab.shape) * platform_noise[1]
    rng_arrival = np.random.default_rng(np.random.SeedSequence([int(seed), int(trial_index), 2]))
    jitter_ns = int(round(arrival_jitter * 1e9))
    com_log = stamps + rng_arrival.integers(0, jitter_ns + 1, len(stamps))
    platform_log = p_stamps + rng_arrival.integers(0, jitter_ns + 1, len(p_stamps))
    event_delay_ns = int(round(EVENT_LOG_DELAY_S * 1e9))

    trial = SimulatedTrial(
        profile=sim_profile, profile_name=named.name,
        trigger_frame_id=named.name if same else "", seed=int(seed),
        trial_index=int(trial_index), subject=subject, bounds=bounds,
        torque_model=torque_model, velocity_filter=velocity_filter, rate_hz=float(rate_hz),
        t=t, stamps_ns=stamps, trigger_ns=int(trigger_ns),
        com_position=com_meas[rec], com_velocity=com_vel_meas[rec],
        platform_position=plat_meas[rec], platform_velocity=plat_vel_meas[rec],
        true_com_position=rel_x[rec], true_com_velocity=rel_v[rec],
        true_platform_position=plat_x[rec], true_platform_velocity=plat_v[rec],
        platform_accel=plat_a[rec], cop=cop[rec],
        platform_stamps_ns=p_stamps, platform_stream_position=p_pos,
        platform_stream_velocity=p_vel, com_log_ns=com_log, platform_log_ns=platform_log,
        trigger_log_ns=int(trigger_ns) + event_delay_ns,
        fell=any(r.fell for r in results.values()),
    )
    stepped = [(r.onset_k, a, r) for a, r in results.items() if r.onset_k is not None]
    if stepped:
        _, a, r = min(stepped, key=lambda item: item[0])
        onset_ns_trial = t_start_ns + r.onset_k * 1_000_000
        trial.step_onset_s = onset_ns_trial * 1e-9
        trial.step_onset_ns = int(trigger_ns) + onset_ns_trial
        trial.step_axis = a
        trial.step_direction = r.step_direction
        trial.step_decision_s = (t_start_ns + r.decision_k * 1_000_000) * 1e-9
        trial.foot_contact_s = (t_start_ns + r.contact_k * 1_000_000) * 1e-9
    return trial


def _platform_at(accel: np.ndarray, offset_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact platform displacement and velocity on one axis at ``offset_ns`` after the first
    simulation step, for the per-step constant accelerations ``accel`` (m/s², one per step)."""
    dt = SIM_DT
    v_steps = np.concatenate(([0.0], np.cumsum(accel) * dt))
    x_steps = np.concatenate(([0.0], np.cumsum(v_steps[:-1] * dt + 0.5 * accel * dt * dt)))
    step_ns = int(round(dt * 1e9))
    k = np.clip(offset_ns // step_ns, 0, len(accel) - 1)
    tau = (offset_ns - k * step_ns) * 1e-9
    a = accel[k]
    return x_steps[k] + v_steps[k] * tau + 0.5 * a * tau * tau, v_steps[k] + a * tau


def simulate_session(
    profile: Union[str, PerturbationProfile], *, repeat: int = 1, seed: int = 0, **kwargs,
) -> list[SimulatedTrial]:
    """``repeat`` trials of one profile back to back (for long bags and benchmarks).

    Trial ``i`` uses ``SeedSequence([seed, i])``; its trigger comes one trial length after the
    previous one (the recordings abut: the next trial's first sample is one sample period after
    the previous trial's last), and the platform starts where the previous trial left it.
    Other keyword arguments are those of :func:`simulate_trial`.
    """
    if isinstance(repeat, bool) or not isinstance(repeat, (int, np.integer)) or repeat < 1:
        raise ConfigurationError("repeat", f"must be an integer >= 1, got {repeat!r}")
    if "trial_index" in kwargs:
        raise TypeError("simulate_session numbers the trials itself; do not pass trial_index")
    trigger = int(kwargs.pop("trigger_ns", TRIGGER_STAMP_NS))
    origin = np.asarray(kwargs.pop("lab_origin", LAB_PLATFORM_ORIGIN), dtype=float)
    if not isinstance(profile, PerturbationProfile):
        profile = _resolve_profile(profile, kwargs.get("profiles"))
    trials = []
    for i in range(int(repeat)):
        trial = simulate_trial(profile, seed=seed, trial_index=i, trigger_ns=trigger,
                               lab_origin=tuple(origin), **kwargs)
        trials.append(trial)
        period_ns = int(trial.stamps_ns[1] - trial.stamps_ns[0]) if trial.n > 1 else 10_000_000
        trigger = int(trial.stamps_ns[-1]) + period_ns + (trial.trigger_ns - int(trial.stamps_ns[0]))
        origin = origin.copy()
        origin[:2] += trial.true_platform_position[-1]
    return trials


# ---------------------------------------------------------------------------------------------
# Bags.


def _odometry(types, stamp_ns: int, child: str, pos: np.ndarray, vel: np.ndarray,
              pose_cov: np.ndarray, twist_cov: np.ndarray):
    from .bagwrite import header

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

    Raises:
        mos_monitor.bagwrite.OutputExistsError: ``path`` exists and ``force`` is false.
    """
    from .bagwrite import BagWriter, header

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
    """Decode a bag written by :func:`write_trial_bag` (directory or bare ``.mcap``)."""
    from rosbags.highlevel import AnyReader

    from .bagwrite import typestore

    def stamp(h) -> int:
        return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)

    data: dict[str, list] = {"/com": [], "/platform": []}
    trial_starts: list[tuple[int, str]] = []
    steps: list[tuple[int, str]] = []
    log_times: dict[str, list[int]] = {}
    frames: dict[str, set[tuple[str, str]]] = {"/com": set(), "/platform": set()}
    with AnyReader([Path(path)], default_typestore=typestore()) as reader:
        msgtypes = {c.topic: c.msgtype for c in reader.connections}
        for conn, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            log_times.setdefault(conn.topic, []).append(int(log_time))
            if conn.topic in data:
                p = msg.pose.pose.position
                v = msg.twist.twist.linear
                data[conn.topic].append((stamp(msg.header), p.x, p.y, p.z, v.x, v.y, v.z))
                frames[conn.topic].add((msg.header.frame_id, msg.child_frame_id))
            elif conn.topic == "/trial_start":
                trial_starts.append((stamp(msg), msg.frame_id))
            elif conn.topic == "/sim/step":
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


# ---------------------------------------------------------------------------------------------
# Margins of a simulated trial (the paper's Table 4 layout).


@dataclass(frozen=True)
class ModelSummary:
    """One model's ξmin over a trial, m (see :func:`trial_summary`)."""

    model: str
    xi_min: float
    t_min: float
    xi_at_step: Optional[float]


@dataclass(frozen=True)
class TrialSummary:
    profile: str
    axes: tuple[str, ...]
    source: str
    step_onset_s: Optional[float]
    models: dict[str, ModelSummary]


def perturbed_axes(profile: PerturbationProfile) -> tuple[str, ...]:
    """The axes a profile moves (sagittal if it moves none)."""
    axes = tuple(a for a in AXES if not profile.axis(a).is_empty)
    return axes or ("sagittal",)


def trial_summary(trial: SimulatedTrial, source: str = "measured") -> TrialSummary:
    """ξmin per model (hof, nsh, sh) over the trial, as in the paper's Table 4.

    ξmin = min over the perturbed axes of min(ξ+, ξ−), computed with
    :func:`~mos_monitor.model.axis_margins` on the CoM relative to the platform, minimised over
    trial time [0, step onset] for a trial with a step, [0, end] otherwise. ``xi_at_step`` is the
    value at the last sample at or before the step onset.

    Args:
        source: ``"measured"`` (the noisy, filtered motion capture, what a monitor sees) or
            ``"true"`` (the simulated state).
    """
    if source not in ("measured", "true"):
        raise ValueError(f"source must be 'measured' or 'true', got {source!r}")
    axes = perturbed_axes(trial.profile)
    onset = trial.step_onset_s
    window = (trial.t >= 0.0) & ((trial.t <= onset + 1e-9) if onset is not None else True)
    idx = np.flatnonzero(window)
    models = {}
    for name, consts in all_constants(trial.subject).items():
        per_axis = []
        for a in axes:
            if source == "true":
                j = AXES.index(a)
                x, v = trial.true_com_position[:, j], trial.true_com_velocity[:, j]
            else:
                x, v = trial.measured_relative(a)
            per_axis.append(axis_margins(trial.t, x, v, trial.bounds[a], trial.profile.axis(a),
                                         consts).min)
        xi = np.min(per_axis, axis=0)
        k = idx[np.argmin(xi[idx])]
        models[name] = ModelSummary(name, float(xi[k]), float(trial.t[k]),
                                    float(xi[idx[-1]]) if onset is not None else None)
    return TrialSummary(trial.profile_name, axes, source, onset, models)


def format_summary(summaries: Iterable[TrialSummary]) -> str:
    """A Table-4-like text table (cm)."""
    lines = [f"{'trial':<16} {'axes':<9} {'step onset':>10}  "
             + "  ".join(f"{m + ' ξmin':>9}" for m in ("hof", "nsh", "sh"))
             + "   (cm; at step for trials with a step)"]
    for s in summaries:
        onset = "-" if s.step_onset_s is None else f"{s.step_onset_s:.2f} s"
        vals = []
        for m in ("hof", "nsh", "sh"):
            ms = s.models[m]
            vals.append(f"{(ms.xi_at_step if ms.xi_at_step is not None else ms.xi_min) * 100:+9.1f}")
        lines.append(f"{s.profile:<16} {','.join(a[0] for a in s.axes):<9} {onset:>10}  "
                     + "  ".join(vals))
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Command line.


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # never exit from inside parse_args
        raise _UsageError(message)


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="simulate",
        description="Simulate platform-perturbation trials (nonlinear inverted pendulum with a "
                    "delayed ankle controller that steps when it cannot recover) and write them "
                    "as rosbag2 MCAP bags with /com, /platform, /trial_start and /sim/step.",
        epilog="examples:\n"
               "  simulate small_backward -o out/sb --seed 7\n"
               "  simulate large_backward -o out/lb10 --repeat 10\n"
               "  simulate --sample-bags bags/ --force   (regenerate the shipped sample bags)\n"
               "  simulate --list",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("profile", nargs="?", metavar="PROFILE",
                   help="name of a profile in the profiles file (see --list)")
    p.add_argument("-o", "--output", metavar="OUTDIR", help="bag directory to create")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--force", action="store_true", help="replace existing output")
    p.add_argument("--profiles", metavar="FILE",
                   help="perturbation profiles file (default config/perturbations.yaml)")
    p.add_argument("--axis", choices=AXES,
                   help="axis to perturb (default: the axes the profile moves)")
    p.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="N trials back to back, each with its own trigger (default 1)")
    p.add_argument("--duration", type=float, metavar="S",
                   help=f"recording after each trigger, s (default: profile end + "
                        f"{DEFAULT_TAIL_S:g} s)")
    p.add_argument("--height", type=float, default=DEFAULT_HEIGHT,
                   help=f"body height, m (default {DEFAULT_HEIGHT})")
    p.add_argument("--mass", type=float, default=DEFAULT_MASS,
                   help=f"body mass, kg (default {DEFAULT_MASS})")
    p.add_argument("--torque-model", choices=TORQUE_MODELS, default="shear",
                   help="CoP-torque relation of the simulated body (default shear)")
    p.add_argument("--velocity-filter", choices=VELOCITY_FILTERS, default="causal",
                   help="CoM velocity filter of the simulated mocap pipeline (default causal)")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"motion-capture rate, a divisor of 1000 (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--platform-rate", type=float, metavar="HZ",
                   help="rate of the /platform stream (default: the mocap's, same ticks)")
    p.add_argument("--platform-phase", type=float, default=0.0, metavar="MS",
                   help="offset of the platform's ticks from the mocap's, ms (default 0)")
    p.add_argument("--arrival-jitter", type=float, default=ARRIVAL_JITTER_S * 1e3, metavar="MS",
                   help="each CoM and platform message is logged up to this long after its "
                        f"stamp, ms (default {ARRIVAL_JITTER_S * 1e3:g}: the order of an "
                        "instant's two messages varies)")
    p.add_argument("--no-compression", action="store_true",
                   help="write uncompressed MCAP chunks (default: zstd)")
    p.add_argument("--sample-bags", metavar="DIR",
                   help="regenerate the shipped sample bags "
                        f"({', '.join(SAMPLE_BAGS)}) into DIR")
    p.add_argument("--list", action="store_true", help="list the profiles and exit")
    p.add_argument("-q", "--quiet", action="store_true", help="do not print the margin table")
    return p


def sample_bag_trials(profiles=None) -> dict[str, SimulatedTrial]:
    """The trials of the shipped sample bags (directory name → trial), all defaults."""
    return {name: simulate_trial(profile, seed=seed, profiles=profiles)
            for name, (profile, seed) in SAMPLE_BAGS.items()}


def write_sample_bags(directory: Union[str, Path], *, force: bool = False,
                      profiles=None) -> dict[str, SimulatedTrial]:
    """Regenerate the shipped sample bags into ``directory``; returns the trials.

    Nothing is written if any of the bags exists and ``force`` is false.
    """
    from .bagwrite import OutputExistsError

    directory = Path(directory)
    if not force:
        for name in SAMPLE_BAGS:
            if (directory / name).exists():
                raise OutputExistsError(directory / name)
    trials = sample_bag_trials(profiles)
    for name, trial in trials.items():
        write_trial_bag(trial, directory / name, force=force)
    return trials


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Console script ``simulate``; returns the exit code (2 for usage errors)."""
    from .bagwrite import BagWriteError, OutputExistsError

    parser = _build_parser()
    try:
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
        modes = sum([args.profile is not None, args.sample_bags is not None, args.list])
        if modes != 1:
            raise _UsageError("give exactly one of PROFILE, --sample-bags DIR or --list")
        if args.profile is not None and not args.output:
            raise _UsageError("PROFILE needs an output bag directory: -o OUTDIR")
        if args.sample_bags is not None and (
                args.output or args.repeat != 1 or args.axis or args.duration is not None
                or args.platform_rate is not None or args.platform_phase
                or args.rate != DEFAULT_RATE_HZ):
            raise _UsageError("--sample-bags takes only a directory (and --force, --profiles); "
                              "the sample bags have fixed settings")
        if args.seed < 0:
            raise _UsageError(f"--seed must be >= 0, got {args.seed}")
        if args.repeat < 1:
            raise _UsageError(f"--repeat must be >= 1, got {args.repeat}")
        profiles = load_profiles(args.profiles or default_profiles_path())

        if args.list:
            for name, prof in profiles.items():
                axes = ",".join(perturbed_axes(prof))
                print(f"{name:<16} {axes:<9} {prof.description}")
            return 0

        if args.sample_bags is not None:
            trials = write_sample_bags(args.sample_bags, force=args.force, profiles=profiles)
            if not args.quiet:
                for name in trials:
                    print(f"wrote {Path(args.sample_bags) / name}")
                print(format_summary(trial_summary(t) for t in trials.values()))
            return 0

        if args.profile not in profiles:
            raise ConfigurationError(
                "profile", f"unknown profile {args.profile!r}; known profiles: "
                f"{', '.join(profiles)}")
        out = Path(args.output)
        if (out.exists() or out.is_symlink()) and not args.force:
            raise OutputExistsError(out)
        subject = Subject.from_measurements(args.height, args.mass)
        trials = simulate_session(
            args.profile, repeat=args.repeat, seed=args.seed, profiles=profiles,
            subject=subject, axis=args.axis, duration=args.duration,
            torque_model=args.torque_model, velocity_filter=args.velocity_filter,
            rate_hz=args.rate, platform_rate_hz=args.platform_rate,
            platform_phase=args.platform_phase * 1e-3, arrival_jitter=args.arrival_jitter * 1e-3)
        if trials[0].trigger_frame_id == "" and not args.quiet:
            print(f"note: profile {args.profile} was moved to the {args.axis} axis; "
                  "/trial_start carries an empty frame_id (arm the profile yourself)",
                  file=sys.stderr)
        write_trial_bag(trials, out, force=args.force,
                        compression=None if args.no_compression else "zstd")
        if not args.quiet:
            print(f"wrote {out} ({len(trials)} trial{'s' if len(trials) > 1 else ''})")
            print(format_summary(trial_summary(t) for t in trials))
        return 0
    except _UsageError as exc:
        parser.print_usage(sys.stderr)
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 2
    except OutputExistsError as exc:
        print(f"simulate: error: {exc.path} exists already; pass --force to replace it",
              file=sys.stderr)
        return 2
    except ConfigurationError as exc:
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 2
    except (BagWriteError, OSError) as exc:
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
