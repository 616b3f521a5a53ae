"""The parameter table and the configuration checks shared by node and replay (no ROS:
reading params files and the command line is test_rosconfig.py's)."""

from __future__ import annotations

import pytest

from mos_monitor.model import ConfigurationError
from mos_monitor.pipeline.settings import PARAMETERS, build_settings, check_value, default_values


def test_every_parameter_has_a_description_and_a_consistent_default():
    for spec in PARAMETERS:
        assert len(spec.description) > 15, spec.name
        assert check_value(spec.name, spec.default) == spec.default


@pytest.mark.parametrize("name, value, words", [
    ("subject.mass", -70.0, "below the minimum"),
    ("subject.height", "tall", "expected a number"),
    ("model", "hoff", "not one of"),
    ("step.debounce_samples", 2.5, "whole number"),
    ("compare_models", 1, "true or false"),
    ("axes.enabled", ["sagittal", "sagittal"], "twice"),
    ("axes.enabled", ["transverse"], "not one of"),
    ("axes.enabled", ["frontal"], "sagittal axis is always computed"),
    ("onset.velocity_threshold", float("nan"), "finite"),
    ("subject.ankle_height", -0.05, "negative"),
    ("no.such", 1, "unknown parameter"),
])
def test_bad_values_name_the_parameter(name, value, words):
    with pytest.raises(ConfigurationError) as err:
        build_settings({name: value})
    assert err.value.field == name
    assert words in err.value.reason


def test_cross_checks_name_the_parameter():
    with pytest.raises(ConfigurationError) as err:
        build_settings({"axes.forward": "y", "axes.left": "-y"})
    assert err.value.field == "axes.left"
    with pytest.raises(ConfigurationError) as err:
        build_settings({"bos.forward": -0.1})
    assert err.value.field == "bos.forward"
    with pytest.raises(ConfigurationError) as err:
        build_settings({"profile": "huge_backward"})
    assert err.value.field == "profile" and "large_backward" in err.value.reason
    with pytest.raises(ConfigurationError) as err:
        build_settings({"subject.feet_mass": 19.0, "subject.mass": 15.0})
    assert err.value.field == "subject.feet_mass"


def test_profiles_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "p.yaml"
    bad.write_text("profiles:\n  x:\n    sagittal:\n      pulses:\n        - {start: 1, end: 0, accel: 1}\n")
    with pytest.raises(ConfigurationError) as err:
        build_settings({"profiles_file": str(bad)})
    assert err.value.field == "profiles_file"
    assert "p.yaml: profiles.x.sagittal.pulses[0].end" in err.value.reason
    with pytest.raises(ConfigurationError) as err:
        build_settings({"profiles_file": str(tmp_path / "missing.yaml")})
    assert "cannot read" in err.value.reason


def test_optional_anthropometrics_default_to_winter_and_accept_measurements():
    s = build_settings({}).subject
    assert s.leg_length == pytest.approx(0.530 * 1.75)
    assert s.ell == pytest.approx(1.24 * 0.530 * 1.75)
    s = build_settings({"subject.leg_length": 0.9, "subject.ankle_height": 0.0,
                        "subject.feet_mass": 0.0}).subject
    assert s.ell == pytest.approx(1.24 * 0.9) and s.ankle_height == 0.0 and s.feet_mass == 0.0
    assert default_values()["subject.pendulum_length"] == -1.0
