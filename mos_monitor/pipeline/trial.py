"""A trial as the Monitor keeps it, and what one computed CoM sample gives."""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Iterator, Optional

import numpy as np

from ..model import MarginVector, ModelMargins, MODELS
from ..model.perturbation import PerturbationProfile


class Debounce:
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


@dataclass(eq=False)
class TrialState:
    """One trial: its profile, time zero, step flags and running minimum per model.

    A new one starts at every trigger (or detected onset) and at a reset; the state before the
    first trigger is a trial too, with no start (static BoS). Compared by identity.
    """

    profile: Optional[PerturbationProfile] = None
    start_ns: Optional[int] = None
    suppressed: bool = False
    #: per model: (ξmin, stamp_ns) of the lowest margin seen in this trial
    minimum: list = field(default_factory=lambda: [(math.inf, 0)] * len(MODELS))
    first_step_ns: Optional[int] = None
    #: computed CoM samples of this trial (with a start)
    samples: int = 0
    #: CoM samples of this trial that could not be computed
    rejected: int = 0
    #: the debounced step flag of each model (a flag never carries over into the next trial)
    debounce: list = field(default_factory=list)
    #: 0 for the monitor's first trial state, then 1, 2, ... in the order they began
    number: int = 0

    def take(self, stamp_ns: int, in_trial: bool, lowest: list[float],
             primary: int) -> tuple[bool, ...]:
        """Take one computed sample's ξmin per model; return its debounced step flags.

        In a trial (``in_trial``: it has a start) the sample also counts, and may be the
        trial's lowest margin per model and its first predicted step (``primary`` model).
        """
        minimum, debounce = self.minimum, self.debounce
        step = []
        for k, low in enumerate(lowest):
            step.append(debounce[k].update(low < 0.0))
            if in_trial and low < minimum[k][0]:
                minimum[k] = (low, stamp_ns)
        step = tuple(step)
        if in_trial:
            self.samples += 1
            if self.first_step_ns is None and step[primary]:
                self.first_step_ns = stamp_ns
        return step


@dataclass(slots=True)
class MonitorSample:
    """What one CoM sample gives.

    Attributes
    ----------
    stamp_ns
        The CoM sample's stamp, ns.
    t_trial
        Time since the trial start, s, or None before the first trigger (static BoS).
    position
        CoM position relative to the platform on each enabled axis, m.
    velocity
        CoM velocity relative to the platform on each enabled axis, m/s.
    values
        Every model's margins as one flat list, in
        :class:`~mos_monitor.model.margins.MarginVector` order (:attr:`margins` has them as
        named tuples).
    step
        The debounced step-predicted flag per model, in :data:`MODELS` order.
    primary
        Index of the primary model.
    trial
        The trial the sample belongs to (the one in force when it arrived).

    """

    stamp_ns: int
    t_trial: Optional[float]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    values: list[float]
    step: tuple[bool, ...]
    primary: int
    trial: TrialState

    @property
    def margins(self) -> tuple[ModelMargins, ...]:
        """One :class:`ModelMargins` per model, in :data:`MODELS` order."""
        return MarginVector(len(self.position)).unflatten(self.values)

    @property
    def primary_margins(self) -> ModelMargins:
        return self.margins[self.primary]

    @property
    def step_predicted(self) -> bool:
        """Return the primary model's debounced flag."""
        return self.step[self.primary]


@dataclass(slots=True)
class SampleBlock:
    """Computed CoM samples evaluated together, in stamp order: what the replay is given.

    The fields of :class:`MonitorSample`, one list entry per sample (``values`` one row per
    sample); :meth:`samples` gives them as :class:`MonitorSample`.
    """

    stamps: list[int]
    t_trials: list[Optional[float]]
    positions: list[tuple[float, ...]]
    velocities: list[tuple[float, ...]]
    #: every model's margins, one row per sample, in MarginVector order (float64, m)
    values: np.ndarray
    steps: list[tuple[bool, ...]]
    primary: int
    trials: list[TrialState]

    def __len__(self) -> int:
        return len(self.stamps)

    def samples(self) -> Iterator[MonitorSample]:
        """Return the samples one by one."""
        return map(MonitorSample, self.stamps, self.t_trials, self.positions, self.velocities,
                   self.values.tolist(), self.steps, [self.primary] * len(self.stamps),
                   self.trials)


@dataclass
class OnsetWatch:
    """Waiting for the platform to move (``onset.source: platform``).

    Attributes
    ----------
    profile
        The profile whose first movement is awaited.
    offset_s
        Trial time at which its planned speed reaches the threshold, s.
    axes
        (lab index, sign) of the axes the profile moves.
    ready
        The platform has been seen at rest since watching began (a platform still
        moving at the end of the previous trial does not start the next one).

    """

    profile: PerturbationProfile
    offset_s: float
    axes: list
    ready: bool = False


class LostTriggerCheck:
    """Trigger mode: platform movement while no trial is running means a lost trigger.

    Reported once per movement: until the speed falls below half the threshold.

    Parameters
    ----------
    threshold
        Platform speed that counts as movement, m/s (``trigger.motion_check``).
    axes
        (lab index, sign) of the enabled axes.

    """

    def __init__(self, threshold: float, axes: list) -> None:
        self.threshold, self.axes = threshold, axes
        self.moving = False
        self._first = axes[0][0]
        self._second = axes[1][0] if len(axes) > 1 else None

    def check(self, stamp_ns: int, vel: tuple, trial: TrialState) -> str:
        """Return the fault detail if this platform sample starts an unexplained movement.

        Else ''.
        """
        # this runs for every platform sample: no generator
        speed = (abs(vel[self._first]) if self._second is None
                 else math.hypot(vel[self._first], vel[self._second]))
        if self.moving:
            if speed < 0.5 * self.threshold:
                self.moving = False
            return ""
        if speed <= self.threshold:
            return ""
        if trial.start_ns is not None and trial.profile is not None:
            end = trial.profile.end
            if end is None or stamp_ns <= trial.start_ns + int(round((end + 2.0) * 1e9)):
                return ""               # the trial's own perturbation (or its settling)
        self.moving = True
        what = ("no trigger received yet" if trial.start_ns is None else
                "no profile armed for the trial" if trial.profile is None else
                f"{(stamp_ns - trial.start_ns) * 1e-9:.1f} s after the trial's trigger")
        return (f"platform at {speed:.3f} m/s, {what}: a lost trial_start? the margins use the "
                "static BoS until the next trigger")
