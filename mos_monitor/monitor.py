"""The per-sample pipeline shared by the live node and the bag replay (no ROS import).

Both drivers turn messages into plain numbers and call the same four methods of
:class:`Monitor` in arrival order:

* :meth:`Monitor.on_platform` — platform position/velocity in the lab frame;
* :meth:`Monitor.on_trial_start` — the trigger (time zero, optional profile name);
* :meth:`Monitor.on_bos_markers` — optional foot markers;
* :meth:`Monitor.on_com` — one CoM sample → one :class:`MonitorSample` (all three models), or
  ``None`` when the sample cannot be computed. The reason is then counted in
  :attr:`Monitor.faults` and shown in the diagnostics: a bad sample publishes nothing rather
  than a wrong number.

What it does with a CoM sample: moves it into the BoS (platform) frame with the platform state
interpolated at the CoM stamp (never with a platform sample further than ``platform.timeout``
away), projects it on the enabled axes, evaluates every model with
:class:`~mos_monitor.model.MarginEvaluator`, debounces the step flag per model and tracks the
trial minimum.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from .model import MODELS, Bounds, ConfigurationError, MarginEvaluator, ModelMargins
from .model.perturbation import STATIONARY, PerturbationProfile
from .settings import MonitorSettings

#: Output names of the two directions of each axis: (upper bound side, lower bound side).
AXIS_DIRECTIONS = {"sagittal": ("forward", "backward"), "frontal": ("left", "right")}

Vector3 = Sequence[float]

#: A CoM stamp this far (ns) behind the previous one, ...
RESTART_JUMP_NS = 1_000_000_000
#: ... for this many samples in a row (increasing among themselves), means the source restarted.
RESTART_SAMPLES = 3

#: Every fault the monitor counts, with the text the diagnostics show for it.
FAULTS: dict[str, str] = {
    "com_nonfinite": "CoM message with NaN or inf fields",
    "com_stamp_backwards": "CoM stamp older than the previous one",
    "com_stamp_duplicate": "CoM stamp equal to the previous one",
    "com_frame": "CoM frame_id is not lab_frame",
    "com_velocity_warmup": "CoM velocity not yet estimated (point input needs two samples)",
    "platform_missing": "no platform sample received yet",
    "platform_stale": "nearest platform sample further than platform.timeout",
    "platform_nonfinite": "platform message with NaN or inf fields",
    "platform_stamp_backwards": "platform stamp not newer than the previous one",
    "platform_frame": "platform frame_id is not lab_frame",
    "trigger_unknown_profile": "trial_start names an unknown profile; margins suppressed until "
                               "the next valid trigger",
    "onset_undetectable": "trial_start names a profile whose movement never reaches "
                          "onset.velocity_threshold; trigger ignored",
    "trial_suppressed": "CoM sample during a trial whose profile is unknown",
    "bos_markers_invalid": "bos_markers message unusable (frame, NaN, or not spanning an axis)",
}


@dataclass(slots=True)
class MonitorSample:
    """What one CoM sample gives.

    Attributes:
        stamp_ns: the CoM sample's stamp, ns.
        t_trial: time since the trial start, s, or None before the first trigger (static BoS).
        position: CoM position relative to the platform on each enabled axis, m.
        velocity: CoM velocity relative to the platform on each enabled axis, m/s.
        margins: one :class:`ModelMargins` per model, in :data:`MODELS` order.
        step: the debounced step-predicted flag per model, in :data:`MODELS` order.
        primary: index of the primary model.
    """

    stamp_ns: int
    t_trial: Optional[float]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    margins: tuple[ModelMargins, ...]
    step: tuple[bool, ...]
    primary: int

    @property
    def primary_margins(self) -> ModelMargins:
        return self.margins[self.primary]

    @property
    def step_predicted(self) -> bool:
        """The primary model's debounced flag."""
        return self.step[self.primary]


@dataclass
class Fault:
    """Count and last occurrence of one kind of bad input."""

    count: int = 0
    last_stamp_ns: int = 0
    last_detail: str = ""
    since_report: int = 0


@dataclass
class TrialState:
    """The current trial: its profile, time zero and running minimum per model."""

    profile: Optional[PerturbationProfile] = None
    start_ns: Optional[int] = None
    suppressed: bool = False
    #: per model: (ξmin, stamp_ns) of the lowest margin seen in this trial
    minimum: list = field(default_factory=lambda: [(math.inf, 0)] * len(MODELS))
    first_step_ns: Optional[int] = None
    samples: int = 0


@dataclass
class OnsetWatch:
    """Waiting for the platform to move (``onset.source: platform``).

    Attributes:
        profile: the profile whose first movement is awaited.
        offset_s: trial time at which its planned speed reaches the threshold, s.
        axes: (lab index, sign) of the axes the profile moves.
        ready: the platform has been seen at rest since watching began (a platform still
            moving at the end of the previous trial does not start the next one).
    """

    profile: PerturbationProfile
    offset_s: float
    axes: list
    ready: bool = False


class _Debounce:
    """A flag that follows ``value`` only after ``n`` consecutive samples agree."""

    __slots__ = ("n", "state", "run")

    def __init__(self, n: int) -> None:
        self.n, self.state, self.run = n, False, 0

    def update(self, value: bool) -> bool:
        if value == self.state:
            self.run = 0
        else:
            self.run += 1
            if self.run >= self.n:
                self.state, self.run = value, 0
        return self.state


class _VelocityEstimator:
    """Causal CoM velocity from positions: backward difference, then a first-order low-pass.

    The low-pass has time constant 1/(2π·fc); at low frequencies the estimate lags the true
    velocity by about 1/(2π·fc) + dt/2.
    """

    __slots__ = ("tau", "last_ns", "last_pos", "vel")

    def __init__(self, cutoff_hz: float) -> None:
        self.tau = 1.0 / (2.0 * math.pi * cutoff_hz)
        self.reset()

    def reset(self) -> None:
        self.last_ns: Optional[int] = None
        self.last_pos: Optional[tuple[float, float, float]] = None
        self.vel: Optional[list[float]] = None

    def update(self, stamp_ns: int, pos: Vector3) -> Optional[list[float]]:
        pos = (pos[0], pos[1], pos[2])
        if self.last_ns is None or stamp_ns - self.last_ns > 500_000_000:
            self.last_ns, self.last_pos, self.vel = stamp_ns, pos, None
            return None
        dt = (stamp_ns - self.last_ns) * 1e-9
        raw = [(p - q) / dt for p, q in zip(pos, self.last_pos)]
        if self.vel is None:
            self.vel = raw
        else:
            alpha = dt / (dt + self.tau)
            self.vel = [v + alpha * (r - v) for v, r in zip(self.vel, raw)]
        self.last_ns, self.last_pos = stamp_ns, pos
        return self.vel


def _finite(*vectors: Vector3) -> bool:
    """True if every component is finite.

    One ``isfinite`` of the sum: NaN and ±inf propagate through a sum, so the sum is finite
    exactly when every term is — unless the terms are so large (> 1e307 m) that the sum
    overflows, and such a sample is garbage anyway. This runs twice per CoM sample.
    """
    return math.isfinite(sum(map(sum, vectors)))


class Monitor:
    """The margin-of-stability pipeline for one stream of trials.

    Args:
        settings: validated configuration (:func:`~mos_monitor.settings.build_settings`).
    """

    def __init__(self, settings: MonitorSettings) -> None:
        self.settings = settings
        self.faults: dict[str, Fault] = {name: Fault() for name in FAULTS}
        self.received = {"com": 0, "platform": 0, "trial_start": 0, "bos_markers": 0}
        self.published = 0
        self.resets = 0
        self.last_reset_reason = ""
        self._platform: deque[tuple[int, tuple, tuple]] = deque(maxlen=256)
        self._timeout_ns = int(round(settings["platform.timeout"] * 1e9))
        self._lab_frame = settings["lab_frame"]
        self._point_input = settings["com.msg_type"] == "point"
        self._velocity = _VelocityEstimator(settings["com.velocity_cutoff"])
        self._axes = [settings.lab_axes[a] for a in settings.axes]
        self._bounds = dict(settings.bounds)
        self._armed = settings.profile
        self._onset_from_platform = settings["onset.source"] == "platform"
        self._onset_threshold = settings["onset.velocity_threshold"]
        self._last_com_ns: Optional[int] = None
        self._last_platform_ns: Optional[int] = None
        self._restart_run = 0
        self._restart_last_ns = 0
        self._primary = settings.primary
        self._debounce_n = int(settings["step.debounce_samples"])
        self.trial = TrialState()
        self._evaluator = MarginEvaluator(settings.subject, self._bounds, STATIONARY,
                                          settings.axes)
        self._trial_evaluator = self._evaluator
        self._debounce = [_Debounce(self._debounce_n) for _ in MODELS]
        #: the onset being waited for (onset.source platform), or None
        self.onset: Optional[OnsetWatch] = None
        #: platform mode: stamp after which the next onset is watched for (end of the trial)
        self._rewatch_ns: Optional[int] = None
        if self._onset_from_platform and self._armed is not None:
            self.onset = self._watch(self._armed)

    # -- configuration that may change between trials ---------------------------------------

    @property
    def armed_profile(self) -> Optional[PerturbationProfile]:
        """The profile the next trigger (without a name) will use."""
        return self._armed

    def arm(self, name: str) -> None:
        """Arm profile ``name`` ('' for none) for the next trial.

        Raises:
            ConfigurationError: unknown name (field ``profile``), or a profile that never
                reaches the onset threshold when onset comes from the platform.
        """
        if not name:
            self._armed = None
            self.onset = None
            return
        profile = self.settings.profiles.get(name)
        if profile is None:
            raise ConfigurationError(
                "profile", f"unknown profile {name!r}; known: {', '.join(self.settings.profiles)}")
        watch = self._watch(profile) if self._onset_from_platform else None
        self._armed = profile
        if watch is not None and self._rewatch_ns is None:
            # no detected trial running; otherwise the watch starts when it ends (on_platform)
            self.onset = watch

    @property
    def primary(self) -> int:
        """Index in :data:`MODELS` of the primary model."""
        return self._primary

    def set_primary(self, model: str) -> None:
        """Change the primary model (takes effect with the next sample)."""
        self._primary = MODELS.index(model)

    def set_debounce(self, samples: int) -> None:
        """Change the debounce length; the flags keep their state."""
        self._debounce_n = int(samples)
        for d in self._debounce:
            d.n = self._debounce_n

    def set_static_bounds(self, bounds: dict[str, Bounds]) -> None:
        """Replace the static BoS bounds (the bos.* parameters)."""
        self._bounds = {a: bounds[a] for a in self.settings.axes}
        self._rebuild_evaluators()

    def _rebuild_evaluators(self) -> None:
        self._evaluator = self._evaluator.with_bounds(self._bounds)
        self._trial_evaluator = self._evaluator.with_profile(
            self.trial.profile or STATIONARY)

    # -- inputs ------------------------------------------------------------------------------

    def _fault(self, name: str, stamp_ns: int, detail: str = "") -> None:
        fault = self.faults[name]
        fault.count += 1
        fault.since_report += 1
        fault.last_stamp_ns = stamp_ns
        fault.last_detail = detail

    def reset(self, reason: str) -> None:
        """Forget filters, buffers and the trial (e.g. the clock jumped back: a looped bag)."""
        self._platform.clear()
        self._velocity.reset()
        self._last_com_ns = self._last_platform_ns = None
        self._restart_run = 0
        self.trial = TrialState()
        self._trial_evaluator = self._evaluator
        self._debounce = [_Debounce(self._debounce_n) for _ in MODELS]
        self.resets += 1
        self.last_reset_reason = reason
        self._rewatch_ns = None
        self.onset = (self._watch(self._armed)
                      if self._onset_from_platform and self._armed is not None else None)

    def _restarted(self, stamp_ns: int, last_ns: int) -> bool:
        """A CoM stamp went back. After :data:`RESTART_SAMPLES` consecutive such samples, each
        more than :data:`RESTART_JUMP_NS` behind the old time line and increasing among
        themselves, the source has restarted (a bag looped without /clock, a mocap system
        restarted): reset and go on with the new time line. Returns True after a reset."""
        if last_ns - stamp_ns < RESTART_JUMP_NS or (
                self._restart_run and stamp_ns <= self._restart_last_ns):
            self._restart_run = 0
            return False
        self._restart_run += 1
        self._restart_last_ns = stamp_ns
        if self._restart_run < RESTART_SAMPLES:
            return False
        self.reset(f"CoM stamps jumped back by {(last_ns - stamp_ns) * 1e-9:.3f} s for "
                   f"{RESTART_SAMPLES} samples in a row: the source restarted (a looped bag?)")
        return True

    def on_platform(self, stamp_ns: int, frame_id: str, position: Vector3,
                    velocity: Vector3) -> bool:
        """One platform sample (lab frame, m and m/s). Returns False if it was rejected."""
        self.received["platform"] += 1
        if self._lab_frame and frame_id != self._lab_frame:
            self._fault("platform_frame", stamp_ns, f"frame_id {frame_id!r}, expected "
                        f"{self._lab_frame!r}")
            return False
        if not _finite(position, velocity):
            self._fault("platform_nonfinite", stamp_ns)
            return False
        if self._last_platform_ns is not None and stamp_ns <= self._last_platform_ns:
            self._fault("platform_stamp_backwards", stamp_ns,
                        f"{(self._last_platform_ns - stamp_ns) * 1e-9:.6f} s before the previous")
            return False
        self._last_platform_ns = stamp_ns
        pos = (float(position[0]), float(position[1]), float(position[2]))
        vel = (float(velocity[0]), float(velocity[1]), float(velocity[2]))
        self._platform.append((stamp_ns, pos, vel))
        if self._onset_from_platform:
            self._follow_onset(stamp_ns, vel)
        return True

    def on_trial_start(self, stamp_ns: int, profile_name: str = "") -> bool:
        """The trigger: ``stamp_ns`` is time zero; a non-empty name arms that profile first.

        With ``onset.source: platform`` the trigger only arms (and starts watching for the
        platform's movement); time zero comes from the detected onset.

        Returns False if the trigger is unusable: an unknown profile name (margins are then
        suppressed until the next valid trigger), or, in platform mode, a profile whose
        movement cannot be detected (nothing changes). Both are counted as faults.
        """
        self.received["trial_start"] += 1
        if (self._restart_run and self._last_com_ns is not None
                and stamp_ns < self._last_com_ns - RESTART_JUMP_NS):
            self.reset("trial_start on the new time line of a restarted source")
        profile = self._armed
        if profile_name:
            profile = self.settings.profiles.get(profile_name)
            if profile is None:
                self._fault("trigger_unknown_profile", stamp_ns,
                            f"{profile_name!r}; known: {', '.join(self.settings.profiles)}")
                self.trial = TrialState(suppressed=True)
                self._trial_evaluator = self._evaluator
                self.onset = None
                return False
        if not self._onset_from_platform:
            self._begin_trial(profile, stamp_ns)
            return True
        watch = None
        if profile is not None:
            try:
                watch = self._watch(profile)
            except ConfigurationError as exc:
                self._fault("onset_undetectable", stamp_ns, f"{profile.name!r}: {exc.reason}")
                return False
            self._armed = profile
        if self.trial.suppressed:
            self.trial = TrialState()
        self.onset = watch
        self._rewatch_ns = None
        return True

    def _begin_trial(self, profile: Optional[PerturbationProfile], start_ns: int) -> None:
        self.trial = TrialState(profile=profile, start_ns=start_ns)
        self._trial_evaluator = self._evaluator.with_profile(profile or STATIONARY)
        # a flag raised in the previous trial does not carry over
        self._debounce = [_Debounce(self._debounce_n) for _ in MODELS]

    def _watch(self, profile: PerturbationProfile) -> OnsetWatch:
        """Prepare to detect ``profile``'s onset (raises ConfigurationError if it cannot be)."""
        offset = onset_crossing_time(profile, self._onset_threshold)
        return OnsetWatch(profile, offset, [self.settings.lab_axes[a] for a in profile.axes])

    def _follow_onset(self, stamp_ns: int, vel: tuple) -> None:
        """Platform mode: detect the onset; after a trial's end, watch for the next one."""
        watch = self.onset
        if watch is None:
            if (self._rewatch_ns is not None and stamp_ns >= self._rewatch_ns
                    and self._armed is not None):
                self.onset = watch = self._watch(self._armed)
                self._rewatch_ns = None
            else:
                return
        speed = math.sqrt(sum((vel[i] * s) ** 2 for i, s in watch.axes))
        if speed < self._onset_threshold:
            watch.ready = True
        elif watch.ready:
            start = stamp_ns - int(round(watch.offset_s * 1e9))
            self._begin_trial(watch.profile, start)
            self.onset = None
            self._rewatch_ns = start + int(round((watch.profile.end + 1.0) * 1e9))

    @property
    def awaiting_onset(self) -> bool:
        """Platform mode: waiting for the platform to move."""
        return self.onset is not None

    def on_bos_markers(self, stamp_ns: int, frame_id: str, points: Sequence[Vector3]) -> bool:
        """Foot markers (lab frame): the bounds become their extremes along each axis."""
        self.received["bos_markers"] += 1
        if not self.settings["bos.use_markers"]:
            return True
        if self._lab_frame and frame_id != self._lab_frame:
            self._fault("bos_markers_invalid", stamp_ns, f"frame_id {frame_id!r}")
            return False
        if len(points) < 2 or not all(_finite(p) for p in points):
            self._fault("bos_markers_invalid", stamp_ns, "fewer than 2 points, or NaN/inf")
            return False
        platform = self._platform_at(stamp_ns)
        if platform is None:
            return False
        ppos = platform[0]
        bounds = {}
        for axis, (i, s) in zip(self.settings.axes, self._axes):
            coords = [s * (p[i] - ppos[i]) for p in points]
            hi, lo = max(coords), min(coords)
            if not hi > lo:
                self._fault("bos_markers_invalid", stamp_ns, f"no extent along {axis}")
                return False
            bounds[axis] = Bounds(hi, lo)
        if any(abs(bounds[a].upper - self._bounds[a].upper) > 1e-9
               or abs(bounds[a].lower - self._bounds[a].lower) > 1e-9 for a in bounds):
            self._bounds = bounds
            self._rebuild_evaluators()
        return True

    def _platform_at(self, stamp_ns: int) -> Optional[tuple[tuple, tuple]]:
        """Platform (position, velocity) at ``stamp_ns``: interpolated, or extrapolated with
        its velocity by at most ``platform.timeout``; None (and a fault counted) otherwise."""
        buf = self._platform
        if not buf:
            self._fault("platform_missing", stamp_ns)
            return None
        newest = buf[-1]
        if newest[0] == stamp_ns:          # the usual case: mocap and platform share a clock tick
            return newest[1], newest[2]
        # Newest sample at or before the stamp (the CoM is usually at or just after the newest).
        for k in range(len(buf) - 1, -1, -1):
            if buf[k][0] <= stamp_ns:
                break
        else:
            k = -1
        if k == -1:
            t1, p1, v1 = buf[0]
            gap = t1 - stamp_ns
            if gap > self._timeout_ns:
                self._fault("platform_stale", stamp_ns, f"nearest platform sample "
                            f"{gap * 1e-9:.3f} s later")
                return None
            dt = -gap * 1e-9
            return tuple(p + v * dt for p, v in zip(p1, v1)), v1
        t0, p0, v0 = buf[k]
        if k + 1 < len(buf):
            t1, p1, v1 = buf[k + 1]
            if min(stamp_ns - t0, t1 - stamp_ns) > self._timeout_ns:
                self._fault("platform_stale", stamp_ns, f"platform gap of {(t1 - t0) * 1e-9:.3f} s")
                return None
            if t1 - t0 > 2 * self._timeout_ns:
                # too long a gap to interpolate across: extrapolate from the nearer sample
                if stamp_ns - t0 <= t1 - stamp_ns:
                    dt = (stamp_ns - t0) * 1e-9
                    return tuple([p + v * dt for p, v in zip(p0, v0)]), v0
                dt = (stamp_ns - t1) * 1e-9
                return tuple([p + v * dt for p, v in zip(p1, v1)]), v1
            w = (stamp_ns - t0) / (t1 - t0)
            return (tuple([a + w * (b - a) for a, b in zip(p0, p1)]),
                    tuple([a + w * (b - a) for a, b in zip(v0, v1)]))
        gap = stamp_ns - t0
        if gap > self._timeout_ns:
            self._fault("platform_stale", stamp_ns, f"newest platform sample {gap * 1e-9:.3f} s old")
            return None
        dt = gap * 1e-9
        return tuple([p + v * dt for p, v in zip(p0, v0)]), v0

    def on_com(self, stamp_ns: int, frame_id: str, position: Vector3,
               velocity: Optional[Vector3] = None) -> Optional[MonitorSample]:
        """One CoM sample (lab frame, m and m/s) → the margins, or None if it is unusable.

        ``velocity`` is required for Odometry input and ignored (estimated) for point input.
        """
        self.received["com"] += 1
        if self._lab_frame and frame_id != self._lab_frame:
            self._fault("com_frame", stamp_ns, f"frame_id {frame_id!r}, expected "
                        f"{self._lab_frame!r}")
            return None
        if not (_finite(position) if self._point_input else _finite(position, velocity)):
            self._fault("com_nonfinite", stamp_ns)
            return None
        last = self._last_com_ns
        if last is not None and stamp_ns <= last:
            if stamp_ns == last:
                self._fault("com_stamp_duplicate", stamp_ns)
                return None
            self._fault("com_stamp_backwards", stamp_ns,
                        f"{(last - stamp_ns) * 1e-9:.6f} s before the previous")
            if not self._restarted(stamp_ns, last):
                return None
        self._restart_run = 0
        trial = self.trial
        if trial.suppressed:
            self._fault("trial_suppressed", stamp_ns)
            return None
        platform = self._platform_at(stamp_ns)
        if platform is None:
            # not accepted: a sample with a wild stamp (no platform near it) must not make the
            # following good samples look like stamps going backwards
            return None
        self._last_com_ns = stamp_ns
        if self._point_input:
            velocity = self._velocity.update(stamp_ns, position)
            if velocity is None:
                self._fault("com_velocity_warmup", stamp_ns)
                return None
        ppos, pvel = platform
        axes = self._axes
        rel_pos = tuple([s * (position[i] - ppos[i]) for i, s in axes])
        rel_vel = tuple([s * (velocity[i] - pvel[i]) for i, s in axes])
        t_trial = None if trial.start_ns is None else (stamp_ns - trial.start_ns) * 1e-9
        margins = self._trial_evaluator.evaluate(t_trial, rel_pos, rel_vel)
        step = tuple([d.update(m.min < 0.0) for d, m in zip(self._debounce, margins)])
        if trial.start_ns is not None:
            trial.samples += 1
            minimum = trial.minimum
            for k, m in enumerate(margins):
                if m.min < minimum[k][0]:
                    minimum[k] = (m.min, stamp_ns)
            if trial.first_step_ns is None and step[self._primary]:
                trial.first_step_ns = stamp_ns
        self.published += 1
        return MonitorSample(stamp_ns, t_trial, rel_pos, rel_vel, margins, step, self._primary)

    # -- reporting ---------------------------------------------------------------------------

    def trial_phase(self, now_ns: Optional[int] = None) -> str:
        """'idle', 'suppressed', 'awaiting onset', 'running' (no profile, or no time given),
        'before onset', 'perturbation' or 'after perturbation'."""
        trial = self.trial
        if trial.suppressed:
            return "suppressed"
        if self.onset is not None and (trial.start_ns is None or now_ns is None
                                       or trial.profile is None or trial.profile.end is None
                                       or (now_ns - trial.start_ns) * 1e-9 >= trial.profile.end):
            return "awaiting onset"
        if trial.start_ns is None:
            return "idle"
        if trial.profile is None or trial.profile.start is None or now_ns is None:
            return "running"
        t = (now_ns - trial.start_ns) * 1e-9
        if t < trial.profile.start:
            return "before onset"
        return "perturbation" if t < trial.profile.end else "after perturbation"


def onset_crossing_time(profile: PerturbationProfile, threshold: float,
                        resolution: float = 1e-4) -> float:
    """Trial time at which the planned platform speed first reaches ``threshold`` (m/s), s.

    Used to place time zero when the onset is detected from platform motion: detected at
    stamp T ⇒ trial start = T − this time.

    Raises:
        ConfigurationError: the profile never moves that fast.
    """
    start, end = profile.start, profile.end
    if start is None:
        raise ConfigurationError("profile", f"{profile.name!r} has no platform motion to detect")
    t = np.arange(start, end + resolution, resolution)
    speed2 = np.zeros_like(t)
    for schedule in profile.axes.values():
        a = schedule.accel(t)
        v = np.concatenate(([0.0], np.cumsum((a[1:] + a[:-1]) * 0.5 * resolution)))
        speed2 += v * v
    hit = np.nonzero(speed2 >= threshold * threshold)[0]
    if hit.size == 0:
        raise ConfigurationError(
            "onset.velocity_threshold",
            f"profile {profile.name!r} never reaches {threshold} m/s; lower the threshold or "
            "use onset.source 'trigger'")
    return float(t[hit[0]])
