"""What the live node reports on /diagnostics, as plain records (no ROS import).

:class:`DiagnosticsReporter` looks at a :class:`~mos_monitor.pipeline.monitor.Monitor` once per
period and returns :class:`StatusRecord` items: (level, name, message, key/values). The node turns
each into a ``diagnostic_msgs/DiagnosticStatus``; a test or another driver can read them as they
are.

Two statuses are reported:

``mos_monitor: inputs``
    Input rates over the last period (CoM, platform), message counts, and every kind of bad input
    seen so far (:data:`~mos_monitor.pipeline.monitor.FAULTS`): total count, count in the last
    period, the human-readable text and the last detail. The message names the faults of the last
    period. Level: ERROR when CoM samples arrived but none could be computed in the last period
    (e.g. the platform stream is missing or stale); WARN when some input was rejected in the last
    period, or no CoM sample arrived at all; OK otherwise.

``mos_monitor: trial``
    Primary model, armed profile, trial profile and phase, trial start, the trial minimum
    margin per model with its stamp and trial time, the step-predicted flag, the first predicted
    step, resets of the monitor and why. Level: ERROR while margins are suppressed because the
    trigger named an unknown profile; OK otherwise (a predicted step is a result, not a fault).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

from .monitor import FAULTS, Monitor
from ..model import MODELS

#: Level values, the same bytes as ``diagnostic_msgs/DiagnosticStatus``.
OK, WARN, ERROR, STALE = 0, 1, 2, 3

#: Faults that are part of normal operation and do not raise the level on their own.
BENIGN_FAULTS = frozenset({"com_velocity_warmup"})

INPUTS = "mos_monitor: inputs"
TRIAL = "mos_monitor: trial"


@dataclass(frozen=True)
class StatusRecord:
    """One diagnostic status.

    ``level`` is :data:`OK`, :data:`WARN`, :data:`ERROR` or :data:`STALE`; ``values`` are (key,
    value) string pairs in display order.
    """

    level: int
    name: str
    message: str
    values: tuple[tuple[str, str], ...]

    def value(self, key: str) -> str:
        """Return the value of ``key`` (KeyError if absent)."""
        for k, v in self.values:
            if k == key:
                return v
        raise KeyError(key)


def _seconds(stamp_ns: int) -> str:
    return f"{stamp_ns * 1e-9:.9f}"


def _fmt(value: float) -> str:
    return "none" if not math.isfinite(value) else f"{value:.6f}"


class DiagnosticsReporter:
    """Builds the statuses of one monitor, period after period.

    Each :meth:`report` compares the monitor's counters with those of the previous call (for
    the rates) and clears the per-period fault counts (:attr:`Fault.since_report`).
    """

    def __init__(self) -> None:
        self._received: dict[str, int] = {}
        self._published = 0
        self._monitor_id: Optional[int] = None

    def report(self, monitor: Monitor, elapsed_s: float, *,
               step_predicted: Optional[bool] = None,
               now_ns: Optional[int] = None,
               primary: Optional[str] = None) -> list[StatusRecord]:
        """Return the statuses for the period that just ended.

        Parameters
        ----------
        monitor
            The monitor to report on.
        elapsed_s
            Length of the period, s (wall time: rates are per wall-clock second).
        step_predicted
            The primary model's flag as last published, None if nothing yet.
        now_ns
            Current time on the stamps' clock, for the trial phase (optional).
        primary
            The primary model now (it can change at run time); default: the one
            configured at start-up.

        """
        if self._monitor_id != id(monitor):
            self._monitor_id = id(monitor)
            self._received = dict.fromkeys(monitor.received, 0)
            self._published = 0
        elapsed = max(elapsed_s, 1e-9)
        new = {k: monitor.received[k] - self._received.get(k, 0) for k in monitor.received}
        computed = monitor.published - self._published
        self._received = dict(monitor.received)
        self._published = monitor.published
        return [self._inputs(monitor, elapsed, new, computed),
                self._trial(monitor, step_predicted, now_ns,
                            primary or MODELS[monitor.settings.primary])]

    # -- the two statuses --------------------------------------------------------------------

    def _inputs(self, monitor: Monitor, elapsed: float, new: dict[str, int],
                computed: int) -> StatusRecord:
        values: list[tuple[str, str]] = [
            ("com rate (Hz)", f"{new['com'] / elapsed:.1f}"),
            ("platform rate (Hz)", f"{new['platform'] / elapsed:.1f}"),
            ("computed rate (Hz)", f"{computed / elapsed:.1f}"),
            ("period (s)", f"{elapsed:.3f}"),
            ("com received", str(monitor.received["com"])),
            ("platform received", str(monitor.received["platform"])),
            ("trial_start received", str(monitor.received["trial_start"])),
            ("bos_markers received", str(monitor.received["bos_markers"])),
            ("samples computed", str(monitor.published)),
        ]
        recent: list[str] = []
        serious = False
        for name, fault in monitor.faults.items():
            if fault.count == 0:
                continue
            text = (f"{fault.count} total, {fault.since_report} in the last period: "
                    f"{FAULTS[name]}")
            if fault.last_detail:
                text += f"; last: {fault.last_detail}"
            text += f" (stamp {_seconds(fault.last_stamp_ns)} s)"
            values.append((f"fault {name}", text))
            if fault.since_report:
                recent.append(f"{FAULTS[name]} ({fault.since_report}x)")
                serious = serious or name not in BENIGN_FAULTS
            fault.since_report = 0

        if new["com"] and not computed:
            level = ERROR
            message = "no margin computed from {} CoM samples: {}".format(
                new["com"], "; ".join(recent) if recent else "unknown reason")
        elif serious:
            level = WARN
            message = "; ".join(recent)
        elif not new["com"]:
            level = WARN
            message = "no CoM samples in the last period"
            if recent:
                message += "; " + "; ".join(recent)
        else:
            level = OK
            message = (f"CoM {new['com'] / elapsed:.1f} Hz, platform "
                       f"{new['platform'] / elapsed:.1f} Hz")
            if recent:
                message += "; " + "; ".join(recent)
        return StatusRecord(level, INPUTS, message, tuple(values))

    def _trial(self, monitor: Monitor, step_predicted: Optional[bool],
               now_ns: Optional[int], primary: str) -> StatusRecord:
        trial = monitor.trial
        armed = monitor.armed_profile
        phase = monitor.trial_phase(now_ns)
        values: list[tuple[str, str]] = [
            ("primary model", primary),
            ("armed profile", armed.name if armed is not None else ""),
            ("trial profile", trial.profile.name if trial.profile is not None else ""),
            ("trial phase", phase),
            ("trial start (s)", "" if trial.start_ns is None else _seconds(trial.start_ns)),
            ("trial samples", str(trial.samples)),
        ]
        for k, model in enumerate(MODELS):
            value, stamp = trial.minimum[k]
            values.append((f"{model} trial min margin (m)", _fmt(value)))
            if math.isfinite(value):
                values.append((f"{model} trial min stamp (s)", _seconds(stamp)))
                if trial.start_ns is not None:
                    values.append((f"{model} trial min time (s)",
                                   f"{(stamp - trial.start_ns) * 1e-9:.6f}"))
        flag = "unknown" if step_predicted is None else ("yes" if step_predicted else "no")
        values.append(("step predicted", flag))
        values.append(("first step predicted (s)",
                       "" if trial.first_step_ns is None else _seconds(trial.first_step_ns)))
        values.append(("resets", str(monitor.resets)))
        values.append(("last reset reason", monitor.last_reset_reason))

        if trial.suppressed:
            detail = monitor.faults["trigger_unknown_profile"].last_detail
            return StatusRecord(ERROR, TRIAL,
                                f"margins suppressed: trial_start named an unknown profile "
                                f"{detail}", tuple(values))
        parts = [f"{phase}"]
        if trial.profile is not None:
            parts[0] += f" ({trial.profile.name})"
        pm = trial.minimum[MODELS.index(primary)][0]
        if math.isfinite(pm):
            parts.append(f"trial min {primary} {pm:.4f} m")
        parts.append(f"step predicted: {flag}")
        return StatusRecord(OK, TRIAL, "; ".join(parts), tuple(values))
