"""The diagnostics content (mos_monitor.pipeline.diagnostics): plain records from a Monitor.

No ROS.
"""

from __future__ import annotations

import math

import pytest

from mos_monitor.model import MODELS
from mos_monitor.pipeline import diagnostics as diag
from mos_monitor.pipeline.monitor import FAULTS, Monitor
from mos_monitor.pipeline.settings import build_settings

S = 1_000_000_000
T0 = 1000 * S


@pytest.fixture
def monitor(profiles_file):
    return Monitor(build_settings({"profiles_file": str(profiles_file)}), lambda sample: None)


def feed(monitor: Monitor, n: int, *, start_ns: int = T0, dt_ns: int = 10_000_000,
         x: float = 0.02, platform: bool = True) -> int:
    """Feed n good samples (platform then CoM, same stamp); return the next stamp."""
    t = start_ns
    for _ in range(n):
        if platform:
            monitor.on_platform(t, "world", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        monitor.on_com(t, "world", (x, 0.0, 0.9), (0.0, 0.0, 0.0))
        t += dt_ns
    return t


def by_name(records):
    return {r.name: r for r in records}


def test_records_are_plain_and_ok_for_good_input(monitor):
    reporter = diag.DiagnosticsReporter()
    feed(monitor, 100)
    records = reporter.report(monitor, 1.0, step_predicted=False)
    assert [r.name for r in records] == [diag.INPUTS, diag.TRIAL]
    for r in records:
        assert isinstance(r.level, int) and isinstance(r.message, str)
        assert all(isinstance(k, str) and isinstance(v, str) for k, v in r.values)
    inputs = by_name(records)[diag.INPUTS]
    assert inputs.level == diag.OK
    assert float(inputs.value("com rate (Hz)")) == pytest.approx(100.0)
    assert float(inputs.value("platform rate (Hz)")) == pytest.approx(100.0)
    assert inputs.value("samples computed") == "100"
    assert "CoM 100.0 Hz" in inputs.message


def test_rates_are_per_period(monitor):
    reporter = diag.DiagnosticsReporter()
    t = feed(monitor, 100)
    reporter.report(monitor, 1.0)
    feed(monitor, 25, start_ns=t)
    inputs = by_name(reporter.report(monitor, 0.5))[diag.INPUTS]
    assert float(inputs.value("com rate (Hz)")) == pytest.approx(50.0)
    assert inputs.value("com received") == "125"


def test_no_input_is_a_warning(monitor):
    inputs = by_name(diag.DiagnosticsReporter().report(monitor, 1.0))[diag.INPUTS]
    assert inputs.level == diag.WARN
    assert "no CoM samples" in inputs.message


@pytest.mark.parametrize("kind, bad", [
    ("com_nonfinite", lambda m, t: m.on_com(t, "world", (math.nan, 0, 0.9), (0, 0, 0))),
    ("com_frame", lambda m, t: m.on_com(t, "map", (0.02, 0, 0.9), (0, 0, 0))),
    ("com_stamp_backwards", lambda m, t: m.on_com(t - 50_000_000, "world", (0.02, 0, 0.9),
                                                  (0, 0, 0))),
    ("com_stamp_duplicate", lambda m, t: m.on_com(t - 10_000_000, "world", (0.02, 0, 0.9),
                                                  (0, 0, 0))),
    ("platform_nonfinite", lambda m, t: m.on_platform(t, "world", (0, math.inf, 0), (0, 0, 0))),
    ("platform_frame", lambda m, t: m.on_platform(t, "odom", (0, 0, 0), (0, 0, 0))),
    ("com_stamp_ahead", lambda m, t: m.on_com(t + 3600 * S, "world", (0.02, 0, 0.9), (0, 0, 0),
                                              t)),
    ("platform_stamp_ahead", lambda m, t: m.on_platform(t + 9 * S, "world", (0, 0, 0), (0, 0, 0),
                                                        t)),
    ("platform_stale", lambda m, t: (m.on_com(t + 2 * S, "world", (0.02, 0, 0.9), (0, 0, 0)),
                                     m.flush())),
    ("platform_extrapolated", lambda m, t: (m.on_com(t, "world", (0.02, 0, 0.9), (0, 0, 0)),
                                            m.flush())),
    ("trigger_implausible", lambda m, t: m.on_trial_start(t + 3600 * S, "small_forward")),
    ("trigger_unknown_profile", lambda m, t: m.on_trial_start(t, "no_such_profile")),
])
def test_each_fault_is_reported_with_its_text(monitor, kind, bad):
    reporter = diag.DiagnosticsReporter()
    t = feed(monitor, 10)
    reporter.report(monitor, 1.0)
    bad(monitor, t)
    records = by_name(reporter.report(monitor, 1.0))
    inputs = records[diag.INPUTS]
    assert monitor.faults[kind].count == 1
    assert inputs.level in (diag.WARN, diag.ERROR)
    assert FAULTS[kind] in inputs.message
    value = inputs.value(f"fault {kind}")
    assert value.startswith("1 total, 1 in the last period") and FAULTS[kind] in value
    # next period: still listed with its total, no longer in the message
    again = by_name(reporter.report(monitor, 1.0))[diag.INPUTS]
    assert again.value(f"fault {kind}").startswith("1 total, 0 in the last period")
    assert FAULTS[kind] not in again.message


def test_missing_platform_is_an_error(monitor):
    reporter = diag.DiagnosticsReporter()
    feed(monitor, 20, platform=False)
    monitor.flush()
    inputs = by_name(reporter.report(monitor, 1.0))[diag.INPUTS]
    assert inputs.level == diag.ERROR
    assert "no margin computed from 20 CoM samples" in inputs.message
    assert FAULTS["platform_missing"] in inputs.message
    assert monitor.faults["platform_missing"].count == 20


def test_last_detail_is_shown(monitor):
    reporter = diag.DiagnosticsReporter()
    t = feed(monitor, 3)
    monitor.on_com(t, "mocap", (0.02, 0.0, 0.9), (0.0, 0.0, 0.0))
    inputs = by_name(reporter.report(monitor, 1.0))[diag.INPUTS]
    assert "frame_id 'mocap', expected 'world'" in inputs.value("fault com_frame")


def test_velocity_warmup_alone_keeps_ok(profiles_file):
    m = Monitor(build_settings({"profiles_file": str(profiles_file), "com.msg_type": "point"}),
                lambda sample: None)
    reporter = diag.DiagnosticsReporter()
    feed(m, 50)
    inputs = by_name(reporter.report(m, 1.0))[diag.INPUTS]
    assert m.faults["com_velocity_warmup"].count == 1
    assert inputs.level == diag.OK
    assert FAULTS["com_velocity_warmup"] in inputs.message


def test_trial_record_reports_minimum_per_model_and_its_time(monitor):
    reporter = diag.DiagnosticsReporter()
    monitor.on_trial_start(T0, "large_backward")
    t = T0
    for k in range(300):  # 3 s at 100 Hz, CoM at rest 14 cm forward of the ankle
        monitor.on_platform(t, "world", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        monitor.on_com(t, "world", (0.14, 0.0, 0.9), (0.0, 0.0, 0.0))
        t += 10_000_000
    trial = by_name(reporter.report(monitor, 1.0, step_predicted=True,
                                    now_ns=t))[diag.TRIAL]
    assert trial.level == diag.OK
    assert trial.value("trial profile") == "large_backward"
    assert trial.value("trial phase") == "after perturbation"
    assert trial.value("trial samples") == "300"
    for k, model in enumerate(MODELS):
        value, stamp = monitor.trial.minimum[k]
        assert float(trial.value(f"{model} trial min margin (m)")) == pytest.approx(
            value, abs=1e-6)
        assert float(trial.value(f"{model} trial min time (s)")) == pytest.approx(
            (stamp - T0) * 1e-9, abs=1e-6)
    assert trial.value("step predicted") == "yes"
    assert "trial min nsh" in trial.message and "step predicted: yes" in trial.message
    assert trial.value("first step predicted (s)") != ""


def test_suppressed_trial_is_an_error_and_names_the_profile(monitor):
    monitor.on_trial_start(T0, "bogus")
    trial = by_name(diag.DiagnosticsReporter().report(monitor, 1.0))[diag.TRIAL]
    assert trial.level == diag.ERROR
    assert "bogus" in trial.message and "unknown profile" in trial.message
    assert trial.value("trial phase") == "suppressed"


def test_resets_and_primary_are_reported(monitor):
    monitor.reset("clock jumped back by 12.000 s")
    trial = by_name(diag.DiagnosticsReporter().report(monitor, 1.0, primary="sh"))[diag.TRIAL]
    assert trial.value("resets") == "1"
    assert trial.value("last reset reason") == "clock jumped back by 12.000 s"
    assert trial.value("primary model") == "sh"
    assert trial.value("armed profile") == ""
