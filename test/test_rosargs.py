"""The --ros-args parser: sections, remaps, parameters, name resolution, errors."""

from __future__ import annotations

import pytest

from mos_monitor.rosargs import RosArgsError, parse_ros_args, resolve_name


def test_sections_and_rest():
    ros, rest = parse_ros_args(
        ["bag", "--ros-args", "--params-file", "a.yaml", "-r", "com:=/mocap/com", "-p",
         "model:=sh", "--", "-o", "out", "--ros-args", "--params-file=b.yaml"])
    assert rest == ["bag", "-o", "out"]
    assert ros.params_files == ["a.yaml", "b.yaml"]
    assert ros.params == {"model": "sh"}
    assert ros.resolve_topic("com", "mos_monitor") == "/mocap/com"
    assert ros.resolve_topic("platform", "mos_monitor") == "/platform"


def test_yaml_values():
    ros, _ = parse_ros_args(["--ros-args", "-p", "compare_models:=false", "-p", "subject.mass:=80",
                             "-p", "subject.height:=1.8", "-p", "axes.enabled:=[sagittal, frontal]",
                             "-p", "profile:=", "--param", "lab_frame:=world"])
    assert ros.params == {"compare_models": False, "subject.mass": 80, "subject.height": 1.8,
                          "axes.enabled": ["sagittal", "frontal"], "profile": "",
                          "lab_frame": "world"}


def test_node_specific():
    ros, _ = parse_ros_args(["--ros-args", "-p", "other:model:=hof", "-p", "mos_monitor:model:=sh",
                             "-r", "other:com:=/x", "-r", "mos_monitor:platform:=/plat"])
    assert ros.parameters_for("mos_monitor") == {"model": "sh"}
    assert ros.resolve_topic("com", "mos_monitor") == "/com"
    assert ros.resolve_topic("platform", "mos_monitor") == "/plat"


def test_first_matching_remap_wins_and_absolute_source():
    ros, _ = parse_ros_args(["--ros-args", "-r", "/com:=/a", "-r", "com:=/b"])
    assert ros.resolve_topic("com", "mos_monitor") == "/a"


def test_node_and_namespace():
    ros, _ = parse_ros_args(["--ros-args", "-r", "__ns:=/lab1", "-r", "__node:=mos2",
                             "-r", "~/margin/min:=/m"])
    assert ros.node_name == "mos2" and ros.namespace == "/lab1"
    assert ros.resolve_topic("com", "mos_monitor") == "/lab1/com"
    assert ros.resolve_topic("~/xcom", "mos_monitor") == "/lab1/mos2/xcom"
    assert ros.resolve_topic("~/margin/min", "mos_monitor") == "/m"


def test_resolve_name():
    assert resolve_name("com", "n") == "/com"
    assert resolve_name("/a/b", "n", "/ns") == "/a/b"
    assert resolve_name("~/x", "n", "/ns") == "/ns/n/x"
    assert resolve_name("x/y", "n", "/ns/") == "/ns/x/y"


def test_ignored_options_are_recorded():
    ros, rest = parse_ros_args(["--ros-args", "--log-level", "debug", "--disable-rosout-logs",
                                "-e", "/enc"])
    assert rest == []
    assert ("--log-level", "debug") in ros.other and ("--disable-rosout-logs", None) in ros.other


@pytest.mark.parametrize("argv, match", [
    (["--ros-args", "-x"], "unknown ROS argument"),
    (["--ros-args", "-r"], "needs a value"),
    (["--ros-args", "-r", "com=/x"], "expected name:=value"),
    (["--ros-args", "-r", "com:=/bad topic"], "not a valid ROS name"),
    (["--ros-args", "-r", "com:=/1abc"], "not a valid ROS name"),
    (["--ros-args", "-r", "__ns:=relative"], "absolute"),
    (["--ros-args", "-p", ":=3"], "empty name"),
    (["--ros-args", "-p", "a:=[1,"], "not valid YAML"),
    (["--ros-args", "-p", "a:={b: 1}"], "mapping"),
    (["--ros-args", "--params-file", "--"], "needs a value"),
])
def test_errors(argv, match):
    with pytest.raises(RosArgsError, match=match):
        parse_ros_args(argv)


def test_options_outside_the_ros_args_section_override_it():
    """replay's own -r/-p (outside --ros-args) win over the node command line inside it."""
    from mos_monitor.rosargs import RosArgs, parse_ros_args
    inside, _ = parse_ros_args(["--ros-args", "-r", "com:=/a", "-p", "mos_monitor:model:=sh",
                                "-p", "compare_models:=false"])
    outside = RosArgs()
    outside.add_remap("com:=/b")
    outside.add_param("model:=hof")
    inside.merge(outside)
    assert inside.resolve_topic("com", "mos_monitor") == "/b"
    values = inside.parameters_for("mos_monitor")
    assert values["model"] == "hof" and values["compare_models"] is False


def test_replay_outside_remap_beats_the_section(tmp_path):
    from mos_monitor import replay
    args, ros = replay.parse_args(["bag", "--ros-args", "-r", "com:=/a", "--", "-r", "com:=/b",
                                   "-p", "model:=hof", "--ros-args", "-p", "model:=sh"])
    assert ros.resolve_topic("com", "mos_monitor") == "/b"
    values, settings = replay.configuration(args, ros)
    assert values["model"] == "hof"
