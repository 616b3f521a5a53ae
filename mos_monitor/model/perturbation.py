"""Perturbation schedules and the boundary shift Δ(t) they cause.

A schedule is the *planned* platform acceleration ẍb(s) on one axis, in m/s², with time s in
seconds relative to the trial start (the trigger). It is a sum of

* any number of constant-acceleration pulses, ``Pulse(start, end, accel)``: ẍb = accel on
  [start, end) — Eq. 4 generalised to n pulses;
* optionally one sampled waveform, ``SampledWaveform(times, accels)``: ẍb interpolated linearly
  between the samples and zero outside [times[0], times[-1]]. Two samples may share a time to
  make a jump, so a square pulse is also a sampled waveform.

The boundary shift (docs/model.md) is

    Δ(t) = (K/Ω) ∫_t^∞ e^{−Ω(s−t)} ẍb(s) ds,

for pulses in closed form (Eq. 13/14): Δ(t) = (K/Ω²) Σ pᵢ [ψ(t, startᵢ) − ψ(t, endᵢ)] with
ψ(t, T) = exp(−Ω·max(T − t, 0)); for a sampled waveform the integral of each linear segment is
exact. Both boundaries move by the same Δ(t): μ'± = μmax/min + Δ(t).

Two evaluation paths give the same numbers (tested to 1e-12 m): :meth:`AxisSchedule.delta` over a
numpy array of times, and :meth:`CompiledSchedule.delta_at` for one time, in plain floats, for the
live node's per-sample callback.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
import math
from typing import Iterable, Mapping, Optional, Sequence

import numpy as np

from .errors import ConfigurationError, require_finite

#: Axis names. ``sagittal``: positive = forward (anterior). ``frontal``: positive = left.
AXES: tuple[str, ...] = ("sagittal", "frontal")


@dataclass(frozen=True)
class Pulse:
    """A constant platform acceleration ``accel`` (m/s²) on [start, end) (s, trial time)."""

    start: float
    end: float
    accel: float

    @classmethod
    def checked(cls, start: object, end: object, accel: object, field: str = "pulse") -> "Pulse":
        """Build a pulse, raising :class:`ConfigurationError` naming ``field`` if it is invalid."""
        s = require_finite(f"{field}.start", start)
        e = require_finite(f"{field}.end", end)
        a = require_finite(f"{field}.accel", accel)
        if e < s:
            raise ConfigurationError(f"{field}.end", f"end {e} s is before start {s} s")
        return cls(s, e, a)


@dataclass(frozen=True)
class SampledWaveform:
    """Platform acceleration samples (m/s²) at trial times (s), linear in between, 0 outside.

    ``times`` must be non-decreasing; two equal consecutive times make a jump.
    """

    times: tuple[float, ...]
    accels: tuple[float, ...]

    @classmethod
    def checked(
        cls, times: Iterable[object], accels: Iterable[object], field: str = "waveform"
    ) -> "SampledWaveform":
        """Build a waveform, raising :class:`ConfigurationError` naming ``field`` if invalid."""
        t = tuple(require_finite(f"{field}.times[{i}]", v) for i, v in enumerate(times))
        a = tuple(require_finite(f"{field}.accels[{i}]", v) for i, v in enumerate(accels))
        if len(t) != len(a):
            raise ConfigurationError(
                f"{field}.accels", f"has {len(a)} values but times has {len(t)}; give one each"
            )
        if len(t) < 2:
            raise ConfigurationError(f"{field}.times", "needs at least two samples")
        for i in range(1, len(t)):
            if t[i] < t[i - 1]:
                raise ConfigurationError(
                    f"{field}.times[{i}]",
                    f"{t[i]} s comes after {t[i - 1]} s; times must be sorted (non-decreasing)",
                )
            if i >= 2 and t[i] == t[i - 1] == t[i - 2]:
                raise ConfigurationError(
                    f"{field}.times[{i}]", "three samples at one time; a jump needs only two"
                )
        return cls(t, a)


@dataclass(frozen=True)
class AxisSchedule:
    """The planned platform acceleration on one axis: pulses plus an optional waveform."""

    pulses: tuple[Pulse, ...] = ()
    waveform: Optional[SampledWaveform] = None

    @property
    def is_empty(self) -> bool:
        """Return True when the platform does not move on this axis."""
        return not self.pulses and self.waveform is None

    @property
    def start(self) -> Optional[float]:
        """Trial time of the first planned acceleration, s (None if empty)."""
        starts = [p.start for p in self.pulses]
        if self.waveform is not None:
            starts.append(self.waveform.times[0])
        return min(starts) if starts else None

    @property
    def end(self) -> Optional[float]:
        """Trial time after which the platform no longer accelerates, s (None if empty)."""
        ends = [p.end for p in self.pulses]
        if self.waveform is not None:
            ends.append(self.waveform.times[-1])
        return max(ends) if ends else None

    def shifted(self, offset: float) -> "AxisSchedule":
        """Return the same schedule, ``offset`` seconds later."""
        pulses = tuple(Pulse(p.start + offset, p.end + offset, p.accel) for p in self.pulses)
        waveform = None
        if self.waveform is not None:
            waveform = SampledWaveform(
                tuple(t + offset for t in self.waveform.times), self.waveform.accels
            )
        return AxisSchedule(pulses, waveform)

    def scaled(self, factor: float) -> "AxisSchedule":
        """Return the same schedule with every acceleration multiplied by ``factor``.

        The timing is unchanged.
        """
        pulses = tuple(Pulse(p.start, p.end, p.accel * factor) for p in self.pulses)
        waveform = None
        if self.waveform is not None:
            waveform = SampledWaveform(
                self.waveform.times, tuple(a * factor for a in self.waveform.accels)
            )
        return AxisSchedule(pulses, waveform)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Sorted trial times (s) at which ẍb(t) is not smooth: pulse edges, waveform samples.

        Between two consecutive breakpoints the planned acceleration is linear in time.
        """
        times = {t for p in self.pulses for t in (p.start, p.end)}
        if self.waveform is not None:
            times.update(self.waveform.times)
        return tuple(sorted(times))

    def accel(self, t: np.ndarray | float) -> np.ndarray:
        """Return the planned platform acceleration ẍb(t), m/s², at trial times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        for p in self.pulses:
            out = out + np.where((t >= p.start) & (t < p.end), p.accel, 0.0)
        if self.waveform is not None:
            w = self.waveform
            inside = (t >= w.times[0]) & (t <= w.times[-1])
            out = out + np.where(inside, np.interp(t, w.times, w.accels), 0.0)
        return out

    def delta(self, t: np.ndarray | float, omega: float, gain: float) -> np.ndarray:
        """Δ(t), m, at trial times ``t`` (s), vectorized.

        Parameters
        ----------
        t
            Trial times, s (any shape).
        omega
            Ω of the model, 1/s.
        gain
            K of the model (0 for Hof gives Δ ≡ 0).

        """
        return self.compile(omega, gain).delta(t)

    # public API (AxisSchedule.compile, CompiledSchedule); a method does not shadow compile()
    def compile(self, omega: float, gain: float) -> "CompiledSchedule":  # noqa: A003
        """Precompute what Δ(t) needs for one model's Ω and K."""
        return CompiledSchedule(self, omega, gain)


@dataclass(frozen=True)
class PerturbationProfile:
    """A named perturbation: one :class:`AxisSchedule` per axis (missing axes do not move)."""

    name: str
    axes: Mapping[str, AxisSchedule] = field(default_factory=dict)
    description: str = ""

    def axis(self, name: str) -> AxisSchedule:
        """Return the schedule of axis ``name`` (an empty one if the profile does not move it)."""
        if name not in AXES:
            raise ConfigurationError("axis", f"unknown axis {name!r}; expected one of {AXES}")
        return self.axes.get(name, AxisSchedule())

    @property
    def start(self) -> Optional[float]:
        """Trial time of the first planned acceleration on any axis, s."""
        starts = [a.start for a in self.axes.values() if a.start is not None]
        return min(starts) if starts else None

    @property
    def end(self) -> Optional[float]:
        """Trial time of the last planned acceleration on any axis, s."""
        ends = [a.end for a in self.axes.values() if a.end is not None]
        return max(ends) if ends else None


#: A profile in which nothing moves: the static BoS of Hof et al. (2005).
STATIONARY = PerturbationProfile("none", {})


def _segment_integral(alpha: float, beta: float, length: float, omega: float) -> float:
    """∫_0^L e^{−Ωu} (α + βu) du for one linear segment of a waveform (scalar)."""
    x = omega * length
    one_minus_e = -math.expm1(-x)
    e1 = one_minus_e / omega
    e2 = (one_minus_e - x * math.exp(-x)) / (omega * omega)
    return alpha * e1 + beta * e2


class CompiledSchedule:
    """One axis schedule prepared for one model: Δ(t) by array or by single sample.

    The scalar :meth:`delta_at` is the hot path of the live node and the replay (plain ``math``,
    no allocation); :meth:`delta` gives the same Δ(t) (to round-off) over numpy arrays.
    """

    __slots__ = (
        "omega", "gain", "scale", "is_zero", "end", "_pulses", "_edges", "_w_times", "_w_accels",
        "_w_slopes", "_w_tail", "_w_first",
    )

    def __init__(self, schedule: AxisSchedule, omega: float, gain: float) -> None:
        if not (omega > 0.0 and math.isfinite(omega)):
            raise ConfigurationError("omega", f"must be finite and > 0, got {omega!r}")
        self.omega = float(omega)
        self.gain = float(gain)
        #: K/Ω² for pulses; the waveform uses K/Ω times its integral.
        self.scale = self.gain / (self.omega * self.omega)
        self.is_zero = self.gain == 0.0 or schedule.is_empty
        end = schedule.end
        self.end = math.inf if end is None else end
        # Pulses: (start, end, accel, 1 − e^{−Ω·duration}).
        self._pulses = tuple(
            (p.start, p.end, p.accel, -math.expm1(-self.omega * (p.end - p.start)))
            for p in schedule.pulses
            if p.accel != 0.0 and p.end > p.start
        )
        # For the array path: Δ = Σ_j c_j·ψ(t, T_j) over the distinct pulse edges T_j, with
        # c_j = (K/Ω²)·(Σ p starting at T_j − Σ p ending at T_j). Back-to-back pulses share an
        # edge, so Table 3's two pulses cost three exponentials, not four.
        coefs: dict[float, float] = {}
        for start, end, accel, _ in self._pulses:
            coefs[start] = coefs.get(start, 0.0) + accel
            coefs[end] = coefs.get(end, 0.0) - accel
        self._edges = tuple(
            (edge, self.scale * c) for edge, c in sorted(coefs.items()) if c != 0.0
        )
        self._w_times: tuple[float, ...] = ()
        self._w_accels: tuple[float, ...] = ()
        self._w_slopes: tuple[float, ...] = ()
        self._w_tail: tuple[float, ...] = ()
        self._w_first = 0.0
        if schedule.waveform is not None:
            self._prepare_waveform(schedule.waveform)

    def _prepare_waveform(self, w: SampledWaveform) -> None:
        times, accels, n = w.times, w.accels, len(w.times)
        slopes = [0.0] * (n - 1)
        # tail[k] = ∫_{t_k}^∞ e^{−Ω(s−t_k)} ẍb(s) ds for s approaching t_k from the right.
        tail = [0.0] * n
        for k in range(n - 2, -1, -1):
            h = times[k + 1] - times[k]
            if h == 0.0:
                tail[k] = tail[k + 1]
                continue
            slopes[k] = (accels[k + 1] - accels[k]) / h
            tail[k] = _segment_integral(accels[k], slopes[k], h, self.omega) + math.exp(
                -self.omega * h
            ) * tail[k + 1]
        self._w_times, self._w_accels = times, accels
        self._w_slopes, self._w_tail = tuple(slopes), tuple(tail)
        self._w_first = times[0]

    # -- one sample ---------------------------------------------------------------------------

    def delta_at(self, t: float) -> float:
        """Δ(t), m, at one trial time ``t`` (s)."""
        if self.is_zero or t >= self.end:
            return 0.0
        omega = self.omega
        total = 0.0
        for start, end, accel, shape in self._pulses:
            if t >= end:
                continue
            if t >= start:
                total += accel * -math.expm1(-omega * (end - t))
            else:
                total += accel * math.exp(-omega * (start - t)) * shape
        total *= self.scale
        if self._w_times:
            total += self._waveform_at(t)
        return total

    def _waveform_at(self, t: float) -> float:
        times = self._w_times
        if t >= times[-1]:
            return 0.0
        omega = self.omega
        if t < self._w_first:
            integral = math.exp(-omega * (self._w_first - t)) * self._w_tail[0]
        else:
            k = bisect.bisect_right(times, t) - 1
            length = times[k + 1] - t
            alpha = self._w_accels[k] + self._w_slopes[k] * (t - times[k])
            integral = _segment_integral(alpha, self._w_slopes[k], length, omega) + math.exp(
                -omega * length
            ) * self._w_tail[k + 1]
        return self.gain / omega * integral

    # -- arrays -------------------------------------------------------------------------------

    def delta(self, t: np.ndarray | float) -> np.ndarray:
        """Δ(t), m, over an array of trial times (s); equal to :meth:`delta_at` to round-off.

        Pulses are summed edge by edge, Δ = Σ_j c_j·exp(Ω·min(t − T_j, 0)) (Eq. 13/14 with
        ψ(t, T) = exp(−Ω·max(T − t, 0))), in place in one scratch buffer: one exponential per
        distinct edge and no temporaries, which is what makes this path fast. After the last
        planned acceleration Δ is set to exactly 0.
        """
        t = np.asarray(t, dtype=float)
        if self.is_zero:
            return np.zeros_like(t)
        omega = self.omega
        total = np.zeros(t.shape)
        if self._edges:
            buf = np.empty(t.shape)
            for edge, coef in self._edges:
                np.subtract(t, edge, out=buf)
                np.minimum(buf, 0.0, out=buf)
                np.multiply(buf, omega, out=buf)
                np.exp(buf, out=buf)
                np.multiply(buf, coef, out=buf)
                np.add(total, buf, out=total)
        if self._w_times:
            np.add(total, self._waveform(t), out=total)
        np.copyto(total, 0.0, where=t >= self.end)
        return total

    def _waveform(self, t: np.ndarray) -> np.ndarray:
        times = np.asarray(self._w_times)
        accels = np.asarray(self._w_accels)
        slopes = np.asarray(self._w_slopes + (0.0,))
        tail = np.asarray(self._w_tail)
        omega = self.omega
        n = len(times)
        k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, n - 2)
        before = t < times[0]
        after = t >= times[-1]
        # Inside a segment (k valid): the rest of segment k plus the discounted tail after it.
        length = np.where(before | after, 0.0, times[k + 1] - t)
        alpha = accels[k] + slopes[k] * (t - times[k])
        x = omega * length
        one_minus_e = -np.expm1(-x)
        seg = alpha * (one_minus_e / omega) + slopes[k] * (
            (one_minus_e - x * np.exp(-x)) / (omega * omega)
        )
        inside = seg + np.exp(-x) * tail[k + 1]
        ahead = np.exp(-omega * np.maximum(times[0] - t, 0.0)) * tail[0]
        integral = np.where(after, 0.0, np.where(before, ahead, inside))
        return self.gain / omega * integral


def pulses_from_pairs(pairs: Sequence[tuple[float, float, float]]) -> AxisSchedule:
    """Shorthand for tests and scripts: ``[(start, end, accel), ...]`` → :class:`AxisSchedule`."""
    return AxisSchedule(
        tuple(Pulse.checked(s, e, a, f"pulses[{i}]") for i, (s, e, a) in enumerate(pairs))
    )
