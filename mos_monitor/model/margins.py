"""The extrapolated CoM γ, the adjusted boundaries μ'±, and the margins ξ± (Eqs. 11–13, 18, 21).

For one axis, with the CoM position ``x`` (m) and velocity ``v`` (m/s) *relative to the
platform*, a model's Ω and K, the static bounds μmax/μmin and the planned schedule:

    γ    = x + v/Ω                                (Eq. 12; with ω1 for Sh, Eq. 18)
    μ'±  = μmax/min + Δ(t)                        (Eq. 13/18; Δ from :mod:`.perturbation`)
    ξ+   = μ'+ − γ,  ξ− = γ − μ'−,  ξmin = min(ξ+, ξ−)   (Eq. 11, 21)

so that ξ+ + ξ− = μmax − μmin for every model. A step is predicted when ξmin < 0.

Two paths, same numbers (tested to 1e-12 m):

* :func:`axis_margins` — numpy arrays of samples (analysis, tests, plots);
* :class:`MarginEvaluator` — all models and axes at once, per sample; the live node (one sample
  at a time) and the bag replay (blocks of samples) both call
  :meth:`~MarginEvaluator.evaluate_many`: one row per sample, in :class:`MarginVector`
  order, which the outputs' vector starts with (:meth:`~MarginEvaluator.evaluate_flat` for one
  sample; :meth:`~MarginEvaluator.evaluate`: the same as named tuples).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Mapping, NamedTuple, Optional, Sequence

import numpy as np

from .errors import ConfigurationError, require_finite
from .perturbation import AXES, AxisSchedule, PerturbationProfile, STATIONARY
from .subject import all_constants, MODELS, PendulumConstants, Subject


@dataclass(frozen=True)
class Bounds:
    """Static base-of-support bounds on one axis in the platform frame, m.

    ``upper`` is μmax (toe for sagittal, left edge for frontal), ``lower`` is μmin (heel, right
    edge). Positions are in the same platform frame as the CoM.
    """

    upper: float
    lower: float

    @classmethod
    def checked(cls, upper: object, lower: object, field: str = "bos") -> "Bounds":
        """Build bounds, raising :class:`ConfigurationError` naming ``field`` if invalid."""
        hi = require_finite(f"{field}.max", upper)
        lo = require_finite(f"{field}.min", lower)
        if not hi > lo:
            raise ConfigurationError(
                f"{field}.max", f"μmax = {hi} m must be greater than μmin = {lo} m"
            )
        return cls(hi, lo)

    @property
    def length(self) -> float:
        """μmax − μmin, m."""
        return self.upper - self.lower


class AxisMarginArrays(NamedTuple):
    """Margins of one model on one axis over an array of samples (all in m)."""

    xcom: np.ndarray
    bos_upper: np.ndarray
    bos_lower: np.ndarray
    plus: np.ndarray
    minus: np.ndarray

    # ξmin, beside plus and minus; public API, and an attribute does not shadow min()
    @property
    def min(self) -> np.ndarray:  # noqa: A003
        """ξmin, the smaller of ξ+ and ξ−, m."""
        return np.minimum(self.plus, self.minus)


def xcom(position: np.ndarray | float, velocity: np.ndarray | float, omega: float) -> np.ndarray:
    """Extrapolated CoM γ = x + v/Ω (Eq. 12), m.

    Parameters
    ----------
    position
        CoM position relative to the platform, m.
    velocity
        CoM velocity relative to the platform, m/s.
    omega
        Ω of the model, 1/s.

    """
    return np.asarray(position, dtype=float) + np.asarray(velocity, dtype=float) / omega


def axis_margins(
    t: np.ndarray | float,
    position: np.ndarray | float,
    velocity: np.ndarray | float,
    bounds: Bounds,
    schedule: AxisSchedule,
    constants: PendulumConstants,
) -> AxisMarginArrays:
    """ξ+, ξ− and the pieces they are made of, for arrays of samples on one axis.

    Parameters
    ----------
    t
        Trial time of each sample, s (time zero = trigger).
    position
        CoM position relative to the platform, m.
    velocity
        CoM velocity relative to the platform, m/s.
    bounds
        Static BoS bounds μmax/μmin, m.
    schedule
        Planned platform acceleration on this axis.
    constants
        Ω and K of the model.

    """
    gamma = xcom(position, velocity, constants.omega)
    delta = schedule.compile(constants.omega, constants.gain).delta(t)
    upper = bounds.upper + delta
    lower = bounds.lower + delta
    return AxisMarginArrays(gamma, upper, lower, upper - gamma, gamma - lower)


def bos(
    t: np.ndarray | float, bounds: Bounds, schedule: AxisSchedule, constants: PendulumConstants
) -> tuple[np.ndarray, np.ndarray]:
    """Return the adjusted boundaries (μ'+, μ'−) at trial times ``t``, m."""
    delta = schedule.compile(constants.omega, constants.gain).delta(t)
    return bounds.upper + delta, bounds.lower + delta


# --------------------------------------------------------------------------------------------
# The per-sample path.


class AxisMargin(NamedTuple):
    """One model, one axis, one sample (all in m, platform frame)."""

    xcom: float
    bos_upper: float
    bos_lower: float
    plus: float
    minus: float


class ModelMargins(NamedTuple):
    """One model, one sample: the margins on each enabled axis and ξmin over them."""

    model: str
    axes: tuple[AxisMargin, ...]
    min: float  # noqa: A003 -- ξmin, public API; a field does not shadow min()


@dataclass(frozen=True)
class MarginVector:
    """The order of one sample's margins as a flat list (:meth:`MarginEvaluator.evaluate_flat`).

    Per model in :data:`MODELS` order: per enabled axis the five :class:`AxisMargin` fields
    (``xcom, bos_upper, bos_lower, plus, minus``), then the model's ξmin. So with ``n_axes``
    axes a model takes ``5 * n_axes + 1`` numbers, all in m.
    """

    n_axes: int

    @property
    def block(self) -> int:
        """Numbers per model."""
        return len(AxisMargin._fields) * self.n_axes + 1

    @property
    def size(self) -> int:
        """Numbers per sample."""
        return len(MODELS) * self.block

    def field(self, model: int, axis: int, name: str) -> int:
        """Index of ``name`` (an :class:`AxisMargin` field) of ``model`` on ``axis``."""
        return model * self.block + len(AxisMargin._fields) * axis + AxisMargin._fields.index(name)

    def minimum(self, model: int) -> int:
        """Index of ``model``'s ξmin."""
        return model * self.block + self.block - 1

    def unflatten(self, values: Sequence[float]) -> tuple[ModelMargins, ...]:
        """Return the :class:`ModelMargins` of every model from a flat list."""
        width = len(AxisMargin._fields)
        out = []
        for k, name in enumerate(MODELS):
            base = k * self.block
            axes = tuple(AxisMargin(*values[base + width * a:base + width * (a + 1)])
                         for a in range(self.n_axes))
            out.append(ModelMargins(name, axes, values[base + self.block - 1]))
        return tuple(out)


#: blocks of at least this many samples are evaluated with numpy
#: (:meth:`MarginEvaluator.evaluate_many`); below, numpy's cost per call is more than the plain
#: floats' per sample
NUMPY_BLOCK = 16


class MarginEvaluator:
    """Every model's margins for one CoM sample, in plain floats.

    Build one per (subject, bounds, profile); :meth:`with_profile` makes the one for the next
    trial. The live node and the replay call :meth:`evaluate_many` for every CoM sample.

    Parameters
    ----------
    subject
        The person.
    bounds
        Static bounds per enabled axis, e.g. ``{"sagittal": Bounds(0.2, -0.06)}``; the
        order of ``axes`` (below) is the order of the results.
    profile
        The armed perturbation (default: nothing moves).
    axes
        Enabled axes in output order; default: the keys of ``bounds`` in :data:`AXES`
        order.

    """

    def __init__(
        self,
        subject: Subject,
        bounds: Mapping[str, Bounds],
        profile: PerturbationProfile = STATIONARY,
        axes: Optional[Sequence[str]] = None,
    ) -> None:
        if axes is None:
            axes = [a for a in AXES if a in bounds]
        axes = tuple(axes)
        if not axes:
            raise ConfigurationError("axes", "enable at least one axis (sagittal or frontal)")
        for axis in axes:
            if axis not in AXES:
                raise ConfigurationError("axes", f"unknown axis {axis!r}; expected one of {AXES}")
            if axis not in bounds:
                raise ConfigurationError(f"bos.{axis}", "no bounds given for an enabled axis")
        self.subject = subject
        self.axes = axes
        self.bounds = {a: bounds[a] for a in axes}
        self.profile = profile
        self.constants = all_constants(subject)
        # For each model: (Ω, ((Δ function or None, its end, upper, lower) per axis)); None
        # where Δ ≡ 0 (Hof, or an axis the profile does not move), so the hot loop skips the
        # call, as it does from the end of the schedule on (where Δ is exactly 0 too).
        plan = []
        for name in MODELS:
            c = self.constants[name]
            per_axis = []
            for a in axes:
                compiled = profile.axis(a).compile(c.omega, c.gain)
                per_axis.append((None if compiled.is_zero else compiled.delta_at, compiled.end,
                                 self.bounds[a].upper, self.bounds[a].lower))
            plan.append((c.omega, tuple(per_axis)))
        self._plan = tuple(plan)
        #: the order of :meth:`evaluate_flat`'s list
        self.vector = MarginVector(len(axes))

    def with_profile(self, profile: PerturbationProfile) -> "MarginEvaluator":
        """Return the same subject and bounds with another perturbation."""
        return MarginEvaluator(self.subject, self.bounds, profile, self.axes)

    def with_bounds(self, bounds: Mapping[str, Bounds]) -> "MarginEvaluator":
        """Return the same subject and perturbation with other static bounds.

        E.g. bounds from foot markers.
        """
        return MarginEvaluator(self.subject, bounds, self.profile, self.axes)

    def evaluate_many(
        self,
        t_trials: Sequence[Optional[float]],
        positions: Sequence[Sequence[float]],
        velocities: Sequence[Sequence[float]],
    ) -> np.ndarray:
        """Margins of every model for a block of samples: one row per sample, m.

        Each row (float64) is in :class:`MarginVector` order. The live node calls this with one
        sample at a time, the replay with a block of them. A block of fewer than
        :data:`NUMPY_BLOCK` samples is computed sample by sample in plain floats, a larger one
        with numpy, with the same operations in the same order: IEEE arithmetic, so the same
        numbers bit for bit (tested), and Δ is the per-sample
        :meth:`~mos_monitor.model.perturbation.CompiledSchedule.delta_at` in both. So a
        sample's numbers do not depend on the block it is in.

        Parameters
        ----------
        t_trials
            Per sample, the time since the trial start, s; ``None`` when no trial is running
            (then Δ = 0 and the BoS is static for every model).
        positions
            Per sample, the CoM position relative to the platform on each enabled axis, m.
        velocities
            Per sample, the CoM velocity relative to the platform on each enabled axis, m/s.

        """
        n, n_axes = len(t_trials), len(self.axes)
        if n < NUMPY_BLOCK:
            rows = [self._evaluate_one(t, p, v)
                    for t, p, v in zip(t_trials, positions, velocities)]
            return np.array(rows, dtype=float).reshape(n, self.vector.size)
        try:
            x = np.array(positions, dtype=float)
            v = np.array(velocities, dtype=float)
        except ValueError:              # ragged: some sample has another number of axes
            x = v = np.empty(0)
        if x.shape != (n, n_axes) or v.shape != (n, n_axes):
            raise ValueError(
                f"expected one position and one velocity per enabled axis {self.axes} for each "
                f"of the {n} samples, got {[len(p) for p in positions]} positions and "
                f"{[len(w) for w in velocities]} velocities")
        # trial time, NaN outside a trial (NaN < end is False: no Δ there)
        t = np.array([math.nan if s is None else s for s in t_trials], dtype=float)
        out = np.empty((n, self.vector.size))
        width = len(AxisMargin._fields)
        block = self.vector.block
        delta = np.empty(n)
        for k, (omega, plan) in enumerate(self._plan):
            base = k * block
            lowest = np.full(n, math.inf)
            for a, (delta_at, end, upper, lower) in enumerate(plan):
                col = base + width * a
                gamma, hi, lo, plus, minus = (out[:, col + j] for j in range(width))
                np.divide(v[:, a], omega, out=gamma)
                np.add(x[:, a], gamma, out=gamma)                # γ = x + v/Ω
                delta.fill(0.0)
                if delta_at is not None:
                    for i in np.flatnonzero(t < end).tolist():  # inside the schedule
                        delta[i] = delta_at(t_trials[i])
                np.add(upper, delta, out=hi)                     # μ'+ = μmax + Δ
                np.add(lower, delta, out=lo)                     # μ'− = μmin + Δ
                np.subtract(hi, gamma, out=plus)                 # ξ+ = μ'+ − γ
                np.subtract(gamma, lo, out=minus)                # ξ− = γ − μ'−
                # ξmin as a running "smaller than" (never NaN here: the inputs are finite)
                np.copyto(lowest, plus, where=plus < lowest)
                np.copyto(lowest, minus, where=minus < lowest)
            out[:, base + block - 1] = lowest
        return out

    def evaluate_flat(
        self,
        t_trial: Optional[float],
        positions: Sequence[float],
        velocities: Sequence[float],
    ) -> list[float]:
        """Margins of every model for one sample, as a flat list in :class:`MarginVector` order.

        One sample of :meth:`evaluate_many` (the same numbers; see its parameters).
        """
        return self._evaluate_one(t_trial, positions, velocities)

    def _evaluate_one(
        self,
        t_trial: Optional[float],
        positions: Sequence[float],
        velocities: Sequence[float],
    ) -> list[float]:
        """One sample in plain floats: :meth:`evaluate_many`'s operations, in its order."""
        if len(positions) != len(self.axes) or len(velocities) != len(self.axes):
            raise ValueError(
                f"expected one position and one velocity per enabled axis {self.axes}, got "
                f"{len(positions)} and {len(velocities)}")
        out: list[float] = []
        extend, append = out.extend, out.append
        for omega, plan in self._plan:
            lowest = math.inf
            for (delta_at, end, upper, lower), x, v in zip(plan, positions, velocities):
                delta = (0.0 if delta_at is None or t_trial is None or t_trial >= end
                         else delta_at(t_trial))
                gamma = x + v / omega
                hi = upper + delta
                lo = lower + delta
                plus = hi - gamma
                minus = gamma - lo
                extend((gamma, hi, lo, plus, minus))
                if plus < lowest:
                    lowest = plus
                if minus < lowest:
                    lowest = minus
            append(lowest)
        return out

    def evaluate(
        self,
        t_trial: Optional[float],
        positions: Sequence[float],
        velocities: Sequence[float],
    ) -> tuple[ModelMargins, ...]:
        """Margins of every model in :data:`MODELS` order for one sample, as named tuples.

        The same numbers as :meth:`evaluate_many` (they are computed by it); the parameters
        are those of :meth:`evaluate_flat`.
        """
        return self.vector.unflatten(self.evaluate_flat(t_trial, positions, velocities))
