"""A parser for the ROS 2 command-line arguments (``--ros-args ...``) without rcl.

The replay tool accepts the live node's command line, so that the same line that starts the
node also replays a bag with the same configuration::

    replay bag/ --ros-args --params-file lab.yaml -r com:=/mocap/com -p model:=sh

What is understood, as rcl does it (``ros2 run ... --ros-args --help``):

* ``--ros-args`` opens a section and ``--`` closes it; several sections may appear; everything
  outside them is returned untouched for the program's own parser.
* ``-r/--remap [node:]from:=to`` — a topic remapping, or ``__node:=name`` / ``__ns:=/ns``
  (node name and namespace). With a ``node:`` prefix it applies only to that node.
* ``-p/--param [node:]name:=value`` — a parameter; the value is parsed as YAML, like rcl does
  (``true`` → bool, ``3`` → int, ``[a, b]`` → list, ``sh`` → str).
* ``--params-file FILE`` — a parameters YAML (read by :func:`mos_monitor.settings.load_params_file`);
  files apply in order, then ``-p`` values on top.
* ``--log-level [logger:=]level``, ``--log-config-file F``, ``-e/--enclave E``,
  ``--enable-/--disable-rosout-logs``, ``--enable-/--disable-stdout-logs``,
  ``--enable-/--disable-external-lib-logs`` are accepted and recorded (the replay has no use
  for them).

Anything else inside a section raises :class:`RosArgsError` with the offending argument.

Name resolution (:meth:`RosArgs.resolve_topic`) follows the ROS 2 rules: an absolute name
stays, ``~/x`` becomes ``/<ns>/<node>/x``, a relative ``x`` becomes ``/<ns>/x``; then the first
remap rule whose (resolved) ``from`` equals the resolved name gives the (resolved) new name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import yaml

__all__ = ["Remap", "RosArgs", "RosArgsError", "parse_assignment", "parse_ros_args",
           "resolve_name"]

_FLAG_OPTIONS = {
    "--enable-rosout-logs", "--disable-rosout-logs", "--enable-stdout-logs",
    "--disable-stdout-logs", "--enable-external-lib-logs", "--disable-external-lib-logs",
}
_VALUE_OPTIONS = {"--log-level", "--log-config-file", "-e", "--enclave"}

_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class RosArgsError(ValueError):
    """A malformed ROS argument; the message names it."""


@dataclass(frozen=True)
class Remap:
    """One ``-r`` rule: ``source`` → ``target`` (unresolved, as given), for ``node`` or all."""

    source: str
    target: str
    node: Optional[str] = None


@dataclass
class RosArgs:
    """What the ``--ros-args`` sections said.

    Attributes:
        remaps: topic remap rules in command-line order (first match wins).
        params: ``-p`` values by parameter name, for every node (last one wins).
        node_params: ``-p node:name:=value`` values, by node name.
        params_files: ``--params-file`` paths in order.
        node_name: ``__node:=`` override, or None.
        namespace: ``__ns:=`` override, or None.
        other: the recorded options the replay ignores (log level, enclave, ...).
    """

    remaps: list[Remap] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)
    node_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    params_files: list[str] = field(default_factory=list)
    node_name: Optional[str] = None
    namespace: Optional[str] = None
    other: list[tuple[str, Optional[str]]] = field(default_factory=list)

    def add_remap(self, text: str, option: str = "-r") -> None:
        """Add ``[node:]from:=to`` (also ``__node:=`` / ``__ns:=``)."""
        node, name, value = parse_assignment(text, option)
        if name == "__node" or name == "__name":
            if not _TOKEN.match(value):
                raise RosArgsError(f"{option} {text}: invalid node name {value!r}")
            if node is None or node == self.node_name:
                self.node_name = value
            return
        if name == "__ns":
            if not value.startswith("/"):
                raise RosArgsError(f"{option} {text}: a namespace must be absolute (start with /)")
            check_topic(value, f"{option} {text}")
            self.namespace = value.rstrip("/") or "/"
            return
        check_topic(name, f"{option} {text}")
        check_topic(value, f"{option} {text}")
        self.remaps.append(Remap(name, value, node))

    def add_param(self, text: str, option: str = "-p") -> None:
        """Add ``[node:]name:=value`` with ``value`` parsed as YAML."""
        node, name, value = parse_assignment(text, option)
        try:
            parsed = yaml.safe_load(value) if value != "" else ""
        except yaml.YAMLError as exc:
            raise RosArgsError(f"{option} {text}: the value is not valid YAML: {exc}") from None
        if isinstance(parsed, dict):
            raise RosArgsError(f"{option} {text}: a parameter value cannot be a mapping")
        if node is None:
            self.params[name] = parsed
        else:
            self.node_params.setdefault(node, {})[name] = parsed

    def parameters_for(self, node_name: str) -> dict[str, Any]:
        """``-p`` values that apply to ``node_name`` (node-specific ones win)."""
        out = dict(self.params)
        out.update(self.node_params.get(node_name, {}))
        return out

    def resolve_topic(self, name: str, node_name: str, namespace: str = "/") -> str:
        """The topic ``name`` of node ``node_name`` after expansion and remapping."""
        node_name = self.node_name or node_name
        namespace = self.namespace or namespace
        resolved = resolve_name(name, node_name, namespace)
        for rule in self.remaps:
            if rule.node is not None and rule.node != node_name:
                continue
            if resolve_name(rule.source, node_name, namespace) == resolved:
                return resolve_name(rule.target, node_name, namespace)
        return resolved

    def merge(self, other: "RosArgs") -> None:
        """Add ``other``'s rules; ``other`` wins: its remaps are tried first (first match
        wins) and its parameters replace this one's, node-specific ones included."""
        self.remaps[:0] = other.remaps
        self.params.update(other.params)
        for values in self.node_params.values():
            for name in other.params:
                values.pop(name, None)
        for node, values in other.node_params.items():
            self.node_params.setdefault(node, {}).update(values)
        self.params_files.extend(other.params_files)
        self.node_name = other.node_name or self.node_name
        self.namespace = other.namespace or self.namespace
        self.other.extend(other.other)


def parse_assignment(text: str, option: str = "") -> tuple[Optional[str], str, str]:
    """``[node:]name:=value`` → (node or None, name, value)."""
    if ":=" not in text:
        raise RosArgsError(f"{option} {text}: expected name:=value")
    left, value = text.split(":=", 1)
    node = None
    if ":" in left:
        node, left = left.split(":", 1)
        if not _TOKEN.match(node):
            raise RosArgsError(f"{option} {text}: invalid node name {node!r} before ':'")
    if not left:
        raise RosArgsError(f"{option} {text}: empty name before ':='")
    return node, left, value


def check_topic(name: str, where: str = "") -> None:
    """Raise :class:`RosArgsError` if ``name`` is not a valid ROS topic name."""
    body = name[1:] if name.startswith("/") else name
    if body.startswith("~"):
        body = body[1:].lstrip("/")
    if name in ("/", "~"):
        return
    tokens = body.split("/")
    if not body or any(not _TOKEN.match(t) for t in tokens):
        raise RosArgsError(
            f"{where}: {name!r} is not a valid ROS name (tokens of letters, digits and _, "
            "not starting with a digit, separated by single '/')")


def resolve_name(name: str, node_name: str, namespace: str = "/") -> str:
    """Expand a topic name: absolute stays, ``~`` → node's private namespace, else relative
    to ``namespace``."""
    ns = namespace.rstrip("/")
    if name.startswith("/"):
        out = name
    elif name == "~" or name.startswith("~/"):
        out = f"{ns}/{node_name}{name[1:]}"
    else:
        out = f"{ns}/{name}"
    return out.rstrip("/") or "/"


def parse_ros_args(argv: Sequence[str]) -> tuple[RosArgs, list[str]]:
    """Split ``argv`` into the ``--ros-args`` sections (parsed) and the rest (untouched).

    Raises:
        RosArgsError: an unknown option or a malformed value inside a section.
    """
    ros = RosArgs()
    rest: list[str] = []
    i, n = 0, len(argv)
    while i < n:
        arg = argv[i]
        if arg != "--ros-args":
            rest.append(arg)
            i += 1
            continue
        i += 1
        while i < n and argv[i] != "--":
            arg = argv[i]
            if arg == "--ros-args":
                i += 1
                continue
            option, inline = arg, None
            if arg.startswith("--") and "=" in arg and ":=" not in arg.split("=", 1)[0]:
                option, inline = arg.split("=", 1)
            needs_value = option in ("-r", "--remap", "-p", "--param", "--params-file") \
                or option in _VALUE_OPTIONS
            if option in _FLAG_OPTIONS:
                ros.other.append((option, None))
                i += 1
                continue
            if not needs_value:
                raise RosArgsError(
                    f"unknown ROS argument {arg!r} (understood: -r/--remap, -p/--param, "
                    "--params-file, --log-level, -e/--enclave and the log switches)")
            if inline is None:
                if i + 1 >= n or argv[i + 1] == "--":
                    raise RosArgsError(f"{option} needs a value")
                value = argv[i + 1]
                i += 2
            else:
                value = inline
                i += 1
            if option in ("-r", "--remap"):
                ros.add_remap(value, option)
            elif option in ("-p", "--param"):
                ros.add_param(value, option)
            elif option == "--params-file":
                ros.params_files.append(value)
            else:
                ros.other.append((option, value))
        i += 1  # skip the closing "--" (or step past the end)
    return ros, rest
