"""Per-trial summary of a replay, in the layout of the paper's Table 4.

For every trial (one per trigger; with ``onset.source: platform`` one per detected onset) and
every model (``hof`` = the paper's "Original", ``nsh``, ``sh``):

* **ξmin over the perturbation window** and the trial time at which it occurs. The window is
  ``[A0, min(Dend + POST_WINDOW_S, observed step onset)]`` in trial time: from the first planned
  acceleration of the armed profile (A0) to 1 s after its last one, cut at the first step the
  bag records on ``/sim/step`` (foot-off, the simulator's truth; after it the base of support is
  no longer the one the margins are computed for). Without a profile (static BoS) the window is
  the whole trial.
* **step predicted** yes/no: the model's (debounced) ``step_predicted`` flag was set at some
  sample inside the window (i.e. ξmin < 0 there), and the first trial time it was. A trial
  with no computed sample inside its window (a recording cut off or salvaged, every sample
  rejected) has **no data**: neither yes nor no (:attr:`TrialResult.has_data`).
* **ξ at peak planned platform velocity**: ξmin of the CoM sample nearest to the instant of the
  largest planned platform speed (the paper evaluates small, no-step trials there, §3.3);
  empty when no sample lies within :data:`NEAREST_TOLERANCE_S` of it.
* **ξ at the observed step onset**: ξmin of the sample nearest to the ``/sim/step`` stamp (the
  paper evaluates large, stepping trials at step initiation, §3.3); empty without a step.

:func:`format_table` prints it like Table 4 (cm), plus mean ± SD per profile when a profile
has several trials (over the trials with data only; ``n`` counts them); :func:`write_csv`
writes it in SI units (m, s), units in the column names.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import io
import math
from typing import Iterable, Optional, Sequence

import numpy as np

from ..model import MODELS, PerturbationProfile
from ..model.kinematics import peak_planned_velocity

#: Seconds after the profile's last acceleration that the window still covers.
POST_WINDOW_S = 1.0
#: A sample further than this from an event instant is not "at" it, s.
NEAREST_TOLERANCE_S = 0.05
#: Column titles of the models, as in Table 4.
MODEL_TITLES = {"hof": "Hof", "nsh": "NSh", "sh": "Sh"}


@dataclass
class ModelResult:
    """One model in one trial (m, s; None = not available)."""

    xi_min: Optional[float] = None
    t_min: Optional[float] = None
    step_predicted: Optional[bool] = None     # None: no sample in the window (no data)
    t_step_predicted: Optional[float] = None
    xi_at_peak_velocity: Optional[float] = None
    xi_at_observed_step: Optional[float] = None


@dataclass
class TrialResult:
    """The summary of one trial."""

    bag: str
    trial: int
    profile: str
    trigger_stamp_ns: int
    window_start: Optional[float]
    window_end: Optional[float]
    window_end_reason: str
    samples: int
    rejected: int
    models: dict[str, ModelResult]
    t_peak_velocity: Optional[float]
    peak_velocity: Optional[float]
    observed_step: bool
    t_observed_step: Optional[float]
    primary: str
    note: str = ""
    window_samples: int = 0          # computed CoM samples inside [window_start, window_end]

    @property
    def has_data(self) -> bool:
        """Tell whether a computed sample lies inside the window.

        False when none does: the trial's ξmin and step verdicts are unknown ("no data"), not "no
        step".
        """
        return self.window_samples > 0


class _Nearest:
    """The sample nearest in time to ``target``, from samples offered in increasing time.

    The last one before the target or the first one at or after it.
    """

    __slots__ = ("target", "t", "values", "done")

    def __init__(self, target: float) -> None:
        self.target = target
        self.t: Optional[float] = None
        self.values: Optional[Sequence[float]] = None
        self.done = False

    def offer(self, t: float, values: Sequence[float]) -> None:
        if t < self.target:
            self.t, self.values = t, values
            return
        if self.t is None or t - self.target < self.target - self.t:
            self.t, self.values = t, values
        self.done = True

    def value(self, index: int) -> Optional[float]:
        if self.t is None or abs(self.t - self.target) > NEAREST_TOLERANCE_S:
            return None
        return self.values[index]


class TrialTracker:
    """Accumulates one trial's summary from its CoM samples, one cheap call per sample.

    Parameters
    ----------
    bag
        Bag name (for the table).
    index
        Trial number within the bag, from 1.
    start_ns
        The trial's time zero, ns.
    profile
        The armed profile (None = static BoS).
    primary
        Primary model name.
    note
        Shown with the trial (e.g. why its margins were suppressed).
    min_index, step_index
        Where each model's ξmin and step flag are in the per-sample
        vector passed to :meth:`add` (default: ``vec = (min, step) * models``).

    """

    def __init__(self, bag: str, index: int, start_ns: int,
                 profile: Optional[PerturbationProfile], primary: str, note: str = "",
                 min_index: Optional[Sequence[int]] = None,
                 step_index: Optional[Sequence[int]] = None) -> None:
        self.bag, self.index, self.start_ns, self.profile = bag, index, start_ns, profile
        n = len(MODELS)
        self.min_index = list(min_index) if min_index is not None else [2 * k for k in range(n)]
        self.step_index = list(step_index) if step_index is not None else \
            [2 * k + 1 for k in range(n)]
        self.primary = primary
        self.note = note
        moving = profile is not None and profile.start is not None
        self.w0 = profile.start if moving else -math.inf
        self.w_end_planned = profile.end + POST_WINDOW_S if moving else math.inf
        self.w1 = self.w_end_planned
        self.t_step: Optional[float] = None
        self.t_peak, self.v_peak = peak_planned_velocity(profile) if moving else (None, None)
        self._peak = _Nearest(self.t_peak) if self.t_peak is not None else None
        self._step: Optional[_Nearest] = None
        n = len(MODELS)
        self.min = [math.inf] * n
        self.t_min: list[Optional[float]] = [None] * n
        self.first_step: list[Optional[float]] = [None] * n
        self.samples = 0
        self.first_t: Optional[float] = None
        self.in_window = 0
        self.rejected = 0
        self.last: Optional[tuple[float, Sequence[float]]] = None

    @property
    def window_end(self) -> float:
        return self.w1

    def observe_step(self, stamp_ns: int) -> None:
        """Observe a /sim/step message; the first one at or after the trial start counts."""
        t = (stamp_ns - self.start_ns) * 1e-9
        if self.t_step is not None or t < 0.0:
            return
        self.t_step = t
        self.w1 = min(self.w_end_planned, t)
        self._step = _Nearest(t)
        if self.last is not None:
            self._step.offer(*self.last)

    def add(self, t: float, vec: Sequence) -> None:
        """Add one computed CoM sample: trial time and its vector.

        The vector holds ξmin and the step flag per model at ``min_index``/``step_index``. The
        vector is kept by reference, not copied.
        """
        self.samples += 1
        if self.first_t is None:
            self.first_t = t
        self.last = (t, vec)
        peak = self._peak
        if peak is not None and not peak.done:
            peak.offer(t, vec)
        step = self._step
        if step is not None and not step.done:
            step.offer(t, vec)
        if t < self.w0 or t > self.w1:
            return
        self.in_window += 1
        lowest, t_min, first = self.min, self.t_min, self.first_step
        for k, (i, j) in enumerate(zip(self.min_index, self.step_index)):
            m = vec[i]
            if m < lowest[k]:
                lowest[k] = m
                t_min[k] = t
            if vec[j] and first[k] is None:
                first[k] = t

    def finish(self) -> TrialResult:
        """Return the result, once the trial has ended (next trigger or end of bag)."""
        models = {}
        for k, name in enumerate(MODELS):
            r = ModelResult()
            if self.t_min[k] is not None:
                r.xi_min, r.t_min = self.min[k], self.t_min[k]
            if self.in_window:
                r.step_predicted = self.first_step[k] is not None
            r.t_step_predicted = self.first_step[k]
            i = self.min_index[k]
            r.xi_at_peak_velocity = self._peak.value(i) if self._peak is not None else None
            r.xi_at_observed_step = self._step.value(i) if self._step is not None else None
            models[name] = r
        if self.t_step is not None and self.t_step < self.w_end_planned:
            reason = "observed step"
        elif math.isfinite(self.w_end_planned):
            reason = f"profile end + {POST_WINDOW_S:g} s"
        else:
            reason = "end of trial"
        end = self.w1
        last_t = self.last[0] if self.last is not None else None
        note = self.note
        if not self.in_window:
            # nothing to judge the trial by: say so instead of "no step"
            reason = "no data"
            if last_t is not None:
                where = f"its computed samples lie at {self.first_t:.3f} .. {last_t:.3f} s"
            elif self.rejected:
                where = f"none of its {self.rejected} CoM samples was computed"
            else:
                where = "no CoM sample"
            span = (f"in the window [{self.w0:g}, {self.w1:g}] s" if math.isfinite(self.w0)
                    else "in the trial")
            text = f"no data: no computed CoM sample {span} ({where})"
            note = f"{text}; {note}" if note else text
        elif last_t is not None and last_t < end:
            reason, end = "end of data", last_t
        return TrialResult(
            bag=self.bag, trial=self.index,
            profile=self.profile.name if self.profile is not None else "",
            trigger_stamp_ns=self.start_ns,
            window_start=self.w0 if math.isfinite(self.w0) else None,
            window_end=end if end is not None and math.isfinite(end) else None,
            window_end_reason=reason, samples=self.samples, rejected=self.rejected,
            models=models, t_peak_velocity=self.t_peak, peak_velocity=self.v_peak,
            observed_step=self.t_step is not None, t_observed_step=self.t_step,
            primary=self.primary, note=note, window_samples=self.in_window)


# -- output ---------------------------------------------------------------------------------------

def csv_columns() -> list[str]:
    """Columns of the summary CSV (SI units in the names)."""
    cols = ["bag", "trial", "profile", "primary_model", "trigger_stamp_ns", "window_start_s",
            "window_end_s", "window_end", "samples", "window_samples", "rejected_com_samples"]
    for m in MODELS:
        cols += [f"{m}_xi_min_m", f"{m}_t_min_s", f"{m}_step_predicted",
                 f"{m}_t_step_predicted_s"]
    cols += ["t_peak_velocity_s", "peak_velocity_mps"]
    cols += [f"{m}_xi_at_peak_velocity_m" for m in MODELS]
    cols += ["observed_step", "t_observed_step_s"]
    cols += [f"{m}_xi_at_observed_step_m" for m in MODELS]
    cols += ["note"]
    return cols


def _num(x: Optional[float]) -> str:
    return "" if x is None else repr(float(x))


def _flag(x: Optional[bool]) -> str:
    """1 / 0, empty when unknown (no data: a CSV reader sees a missing value, not "no")."""
    return "" if x is None else ("1" if x else "0")


def csv_row(r: TrialResult) -> list[str]:
    row = [r.bag, str(r.trial), r.profile, r.primary, str(r.trigger_stamp_ns),
           _num(r.window_start), _num(r.window_end), r.window_end_reason, str(r.samples),
           str(r.window_samples), str(r.rejected)]
    for m in MODELS:
        mr = r.models[m]
        row += [_num(mr.xi_min), _num(mr.t_min), _flag(mr.step_predicted),
                _num(mr.t_step_predicted)]
    row += [_num(r.t_peak_velocity), _num(r.peak_velocity)]
    row += [_num(r.models[m].xi_at_peak_velocity) for m in MODELS]
    # no data and no step seen: the recording may have ended before the step
    row += [_flag(r.observed_step if r.observed_step or r.has_data else None),
            _num(r.t_observed_step)]
    row += [_num(r.models[m].xi_at_observed_step) for m in MODELS]
    row += [r.note]
    return row


def write_csv(stream: io.TextIOBase, results: Iterable[TrialResult]) -> None:
    """Write the summary as CSV (one row per trial)."""
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(csv_columns())
    for r in results:
        writer.writerow(csv_row(r))


def _cm(x: Optional[float], width: int = 7) -> str:
    return f"{'—':>{width}}" if x is None else f"{x * 100:>{width}.1f}"


def _yn(flag: bool) -> str:
    return "yes" if flag else "no"


def _mean_sd(values: Sequence[float]) -> str:
    """``mean ± SD`` in cm (13 characters); no SD for a single value."""
    if not values:
        return f"{'—':>13}"
    mean = float(np.mean(values)) * 100
    if len(values) == 1:
        return f"{mean:>6.1f} ± {'—':<4}"
    return f"{mean:>6.1f} ± {float(np.std(values, ddof=1)) * 100:<4.1f}"


def format_table(results: Sequence[TrialResult]) -> str:
    """Return the trials as a Table-4-like text table (margins in cm)."""
    name_w = max([len(f"{r.bag} #{r.trial}") for r in results] + [12])
    prof_w = max([len(r.profile or "(static)") for r in results] + [7])
    head1 = (f"{'trial':<{name_w}}  {'profile':<{prof_w}}  {'ξmin (cm)':^23}  "
             f"{'ξ at peak v (cm)':^23}  {'step predicted':^14}  {'observed':>8}")
    titles = "".join(f"{MODEL_TITLES[m]:>7} " for m in MODELS)
    head2 = (f"{'':<{name_w}}  {'':<{prof_w}}  {titles[:-1]}  {titles[:-1]}  "
             + " ".join(f"{MODEL_TITLES[m]:>4}" for m in MODELS) + f"  {'step':>8}")
    lines = [head1, head2, "-" * len(head2)]
    for r in results:
        mins = " ".join(_cm(r.models[m].xi_min) for m in MODELS)
        peak = " ".join(_cm(r.models[m].xi_at_peak_velocity) for m in MODELS)
        steps = " ".join(f"{_yn(r.models[m].step_predicted):>4}" for m in MODELS) \
            if r.has_data else f"{'no data':>14}"
        observed = f"{r.t_observed_step:.2f} s" if r.observed_step else \
            "no" if r.has_data else "—"
        lines.append(f"{r.bag + ' #' + str(r.trial):<{name_w}}  "
                     f"{(r.profile or '(static)'):<{prof_w}}"
                     f"  {mins}  {peak}  {steps}  {observed:>8}")
        if r.note:
            lines.append(f"{'':<{name_w}}  note: {r.note}")
    groups: dict[str, list[TrialResult]] = {}
    for r in results:
        groups.setdefault(r.profile or "(static)", []).append(r)
    multi = {k: v for k, v in groups.items() if len(v) > 1}
    if multi:
        lines.append("")
        lines.append(f"{'mean ± SD':<{name_w}}  {'profile':<{prof_w}}  "
                     + "  ".join(f"{MODEL_TITLES[m]:>13}" for m in MODELS) + "   n")
        for prof, rs in multi.items():
            # trials without data say nothing about the profile: not in the mean, nor in n
            with_data = [r for r in rs if r.has_data]
            cells = [_mean_sd([r.models[m].xi_min for r in with_data
                               if r.models[m].xi_min is not None]) for m in MODELS]
            left_out = len(rs) - len(with_data)
            lines.append(f"{'':<{name_w}}  {prof:<{prof_w}}  " + "  ".join(cells)
                         + f"  {len(with_data):>2}"
                         + (f"  ({left_out} trial{'s' if left_out != 1 else ''} without data "
                            "left out)" if left_out else ""))
    lines.append("")
    lines.append("ξmin: minimum margin over [first planned acceleration, "
                 f"last + {POST_WINDOW_S:g} s], cut at an observed step (/sim/step);")
    lines.append("ξ at peak v: at the sample nearest to the peak planned platform velocity; "
                 "step predicted: ξmin < 0 (debounced) in the window;")
    lines.append("no data: no computed sample in the window (neither yes nor no; not in "
                 "mean ± SD or n).")
    return "\n".join(lines)
