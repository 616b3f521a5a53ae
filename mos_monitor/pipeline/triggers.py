"""How trials begin and end: triggers, onsets detected from the platform, the trial phase.

:class:`TrialControl` is a part of :class:`~mos_monitor.pipeline.monitor.Monitor`, kept apart
because it is the one place that decides which trial (profile and time zero) a CoM sample is
computed for. It holds no state of its own: the Monitor's ``__init__`` sets what it uses
(``trial``, ``onset``, ``_armed``, ``_held_trigger``, ``_rewatch_ns``, ``_trials_begun``, the
evaluators and the stamp guards).
"""

from __future__ import annotations

import math
from typing import Optional

from .trial import Debounce, OnsetWatch, TrialState
from ..model import ConfigurationError, MODELS
from ..model.kinematics import onset_crossing_time
from ..model.perturbation import PerturbationProfile, STATIONARY


class TrialControl:
    """Triggers and detected onsets begin trials; :meth:`end_trial` ends one without another.

    With ``onset.source: trigger`` a trigger's stamp is time zero; with ``platform`` a trigger
    only arms a profile and time zero comes from the platform's movement. A trigger whose
    stamp is implausibly far from the input stamps is refused (``trigger.max_offset``); one on
    the time line the CoM stamps may be moving to is held until that line is confirmed.
    """

    @property
    def armed_profile(self) -> Optional[PerturbationProfile]:
        """Return the profile the next trigger (without a name) will use."""
        return self._armed

    def arm(self, name: str) -> None:
        """Arm profile ``name`` ('' for none) for the next trial.

        Raises
        ------
        ConfigurationError
            Unknown name (field ``profile``), or a profile that never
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

    def _new_trial(self, profile: Optional[PerturbationProfile] = None,
                   start_ns: Optional[int] = None, suppressed: bool = False) -> TrialState:
        self._trials_begun += 1
        return TrialState(profile=profile, start_ns=start_ns, suppressed=suppressed,
                          debounce=[Debounce(self._debounce_n) for _ in MODELS],
                          number=self._trials_begun)

    def end_trial(self) -> None:
        """End the trial in force without beginning another (a trigger may have been lost).

        Samples that arrive afterwards belong to no trial (static BoS, no trial time) until
        the next trigger: after a damaged part of a recording that may have held a trigger,
        they must not be computed under the previous trial's schedule. Samples already
        waiting for their platform partner keep the trial they arrived in. With
        ``onset.source: platform`` the armed profile's onset is watched for again.
        """
        self.trial = self._new_trial()
        self._trial_evaluator = self._evaluator
        self._rewatch_ns = None
        self.onset = (self._watch(self._armed)
                      if self._onset_from_platform and self._armed is not None else None)

    def on_trial_start(self, stamp_ns: int, profile_name: str = "",
                       recv_ns: Optional[int] = None) -> bool:
        """Take the trigger: ``stamp_ns`` is time zero; a non-empty name arms that profile first.

        With ``onset.source: platform`` the trigger only arms (and starts watching for the
        platform's movement); time zero comes from the detected onset.

        Returns False if the trigger is unusable: an unknown profile name (margins are then
        suppressed until the next valid trigger), or, in platform mode, a profile whose
        movement cannot be detected (nothing changes). Both are counted as faults.
        """
        self.received["trial_start"] += 1
        if self._waiting and recv_ns is not None:
            self._release(recv_ns)
        reference = self._com_guard.stamp_ns
        if reference is None:
            reference = self._platform_guard.stamp_ns
        candidate = self._com_guard.candidate_ns
        if candidate is not None and reference is not None and \
                abs(stamp_ns - candidate) < min(abs(stamp_ns - reference), self._trigger_max_ns):
            # on the time line the CoM stamps may be moving to: apply it if they do
            self._held_trigger = (stamp_ns, profile_name)
            return True
        if reference is not None and abs(stamp_ns - reference) > self._trigger_max_ns:
            self._fault("trigger_implausible", stamp_ns,
                        f"stamp {stamp_ns * 1e-9:.3f} s is {(stamp_ns - reference) * 1e-9:+.3f} s "
                        f"from the input stamps (trigger.max_offset "
                        f"{self._trigger_max_ns * 1e-9:g} s)")
            return False
        return self._apply_trigger(stamp_ns, profile_name)

    @property
    def trigger_held(self) -> bool:
        """Tell whether a trigger waits for the CoM stamps' new time line to be confirmed."""
        return self._held_trigger is not None

    def _apply_trigger(self, stamp_ns: int, profile_name: str) -> bool:
        self._held_trigger = None
        profile = self._armed
        if profile_name:
            profile = self.settings.profiles.get(profile_name)
            if profile is None:
                self._fault("trigger_unknown_profile", stamp_ns,
                            f"{profile_name!r}; known: {', '.join(self.settings.profiles)}")
                self.trial = self._new_trial(suppressed=True)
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
            self.trial = self._new_trial()
        self.onset = watch
        self._rewatch_ns = None
        return True

    def _begin_trial(self, profile: Optional[PerturbationProfile], start_ns: int) -> None:
        self.trial = self._new_trial(profile, start_ns)
        self._trial_evaluator = self._evaluator.with_profile(profile or STATIONARY)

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

    def trial_phase(self, now_ns: Optional[int] = None) -> str:
        """Return the trial phase.

        'idle', 'suppressed', 'awaiting onset', 'running' (no profile, or no time given), 'before
        onset', 'perturbation' or 'after perturbation'.
        """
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
