"""The live margin-of-stability node (DESIGN §2): a thin ROS driver over :class:`Monitor`.

Messages in → plain numbers → :class:`~mos_monitor.monitor.Monitor` → messages out. All model
math lives in the Monitor and the model core, so that the bag replay, which calls the same
Monitor, gives the same numbers for the same bag.

Run:  ros2 run mos_monitor mos_monitor --ros-args --params-file config/mos_monitor.yaml

Topics (remappable; ``~`` = ``/mos_monitor``):

* in: ``com`` (nav_msgs/Odometry, or geometry_msgs/PointStamped with ``com.msg_type: point``),
  ``platform`` (nav_msgs/Odometry), ``trial_start`` (std_msgs/Header), ``bos_markers``
  (geometry_msgs/PolygonStamped);
* out, one of each per computed CoM sample: ``~/margin/{forward,backward[,left,right],min}``
  (std_msgs/Float64, the primary model), ``~/step_predicted`` (std_msgs/Bool, transient
  local), ``~/xcom`` (geometry_msgs/PointStamped, frame ``bos``), ``~/bos``
  (geometry_msgs/PolygonStamped, frame ``bos``) and, with ``compare_models``, every model
  (the primary too) under ``~/hof``, ``~/nsh``, ``~/sh``: ``margin/*`` and ``step_predicted``;
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray), every ``diagnostics.period`` s.

Executor: a SingleThreadedExecutor (or the EventsExecutor with ``--executor events``) driven by
``spin_once(timeout_sec=0.1)`` until SIGINT or SIGTERM sets a flag, so Ctrl-C and SIGTERM stop
the node within ~0.1 s with exit code 0. Never the MultiThreadedExecutor: in rclpy 7.1.6 it
drops most messages (shared ROS_ON_PYPI.md). The command line, the params files and the
parameters are read by rcl (:mod:`mos_monitor.rosconfig`, shared with the replay); an invalid
configuration, a params file with no section for this node or an unknown parameter name ends the
process with exit code 2 and one line naming it.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import signal
import sys
import time
from typing import Any, Callable, Optional, Sequence

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PolygonStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType, JumpThreshold, TimeJump
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message
from std_msgs.msg import Bool, Float64, Header

from . import cdr, rosconfig
from .diagnostics import DiagnosticsReporter, StatusRecord
from .model import MODELS, ConfigurationError
from .monitor import Monitor, MonitorSample
from .outputs import BOOL, FLOAT64, POINT, POLYGON, Layout, encoder, output_messages
from .settings import (
    NODE_NAME, SPECS, MonitorSettings, build_settings, check_value, static_bounds,
)

#: A backward jump of ROS time larger than this (a looped bag, /clock restarted) resets the
#: monitor: its buffers, filters and trial belong to the time line that was left.
CLOCK_JUMP_BACK_S = 0.1
def input_qos(reliable: bool) -> QoSProfile:
    """QoS of the com and platform subscriptions.

    Sensor data (best effort, volatile) unless ``reliable``; keep-last 100 rather than the
    sensor-data profile's 5, so that a short stall of the process (a loaded 2-core lab PC) at a
    1 kHz input rate queues samples instead of dropping them. The depth costs no latency.
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=100,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE)


#: Executors this node can run on (both single-threaded; see the module docstring).
EXECUTORS = ("single", "events")
DEFAULT_EXECUTOR = "events"
#: Exit code for an invalid configuration.
EXIT_CONFIG = 2

_BOS_PARAMS = ("bos.forward", "bos.backward", "bos.left", "bos.right")
#: The message class of each output type.
_MESSAGE_CLASSES = {FLOAT64: Float64, BOOL: Bool, POINT: PointStamped, POLYGON: PolygonStamped}


def _stamp_ns(stamp: TimeMsg) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# -- the Odometry inputs, read without building the message -----------------------------------
#
# Deserializing a nav_msgs/Odometry into a Python message costs ~45-57 µs (its two 36-double
# covariance arrays); the node needs 8 numbers and a string from it, twice per sample (CoM and
# platform). The subscriptions are raw and read those fields straight from the CDR bytes with
# the same reader as the replay (mos_monitor.cdr); any encoding other than plain little-endian
# CDR goes through rclpy's deserialize_message.

def _odometry_by_rclpy(data: bytes) -> tuple[int, str, tuple, tuple]:
    msg = deserialize_message(data, Odometry)
    p, v = msg.pose.pose.position, msg.twist.twist.linear
    return (_stamp_ns(msg.header.stamp), msg.header.frame_id, (p.x, p.y, p.z), (v.x, v.y, v.z))


def parse_odometry(data: bytes) -> tuple[int, str, tuple, tuple]:
    """(stamp ns, header.frame_id, pose.pose.position, twist.twist.linear) of a serialized
    nav_msgs/Odometry."""
    return cdr.decode_odometry(data, _odometry_by_rclpy)


# -- the node ---------------------------------------------------------------------------------

class Publications:
    """The node's publishers, one per topic of :func:`~mos_monitor.outputs.output_messages`,
    and for each possible primary model the plan of one sample: (publisher, encoder) pairs.

    Messages go out as CDR bytes built by the encoders the replay's output bag uses too
    (``Publisher.publish`` takes serialized bytes as they are: about half the cost of building
    a message object, which matters at 26 topics per sample and 1 kHz).
    """

    def __init__(self, node: Node, settings: MonitorSettings, qos: QoSProfile,
                 latched_qos: QoSProfile) -> None:
        self.node, self.qos, self.latched_qos = node, qos, latched_qos
        self.publishers: dict[str, Any] = {}
        self.plans: dict[int, tuple[Layout, list, list]] = {}
        self.rebuild(settings)

    def rebuild(self, settings: MonitorSettings) -> None:
        """(Re)make the plans, e.g. after the static bounds changed (a disabled axis's bounds
        are constants in ~/bos); publishers are made once per topic."""
        for primary in range(len(MODELS)):
            layout = Layout(settings.axes, primary)
            plan, flags = [], []
            for msg in output_messages(settings, layout):
                pub = self.publishers.get(msg.topic)
                if pub is None:
                    pub = self.node.create_publisher(
                        _MESSAGE_CLASSES[msg.msgtype], msg.topic,
                        self.latched_qos if msg.latched else self.qos)
                    self.publishers[msg.topic] = pub
                plan.append((pub, encoder(msg)))
                if msg.latched:
                    flags.append(pub)
            self.plans[primary] = (layout, plan, flags)

    def publish(self, sample: MonitorSample) -> None:
        """Every output topic for one sample."""
        layout, plan, _ = self.plans[sample.primary]
        vec = layout.build(sample)
        stamp = sample.stamp_ns
        for pub, encode in plan:
            pub.publish(encode(stamp, vec))

    def publish_flags(self, step: bool) -> None:
        """Every step_predicted topic (latched) set to ``step``."""
        data = cdr.encode_bool(step)
        for pub in self.plans[0][2]:
            pub.publish(data)


def _guarded(method: Callable) -> Callable:
    """A callback that logs (throttled) and counts an unexpected exception instead of letting
    it end the node: bad input must never stop the monitor."""

    @functools.wraps(method)
    def wrapper(self: "MonitorNode", *args: Any) -> Any:
        try:
            return method(self, *args)
        except Exception as exc:  # noqa: BLE001 - the node must keep running
            self.internal_errors += 1
            self.last_internal_error = f"{method.__name__}: {type(exc).__name__}: {exc}"
            self.get_logger().error(self.last_internal_error, throttle_duration_sec=5.0)
            return None

    return wrapper


class MonitorNode(Node):
    """The ``mos_monitor`` node.

    Its parameters are declared from the table (:func:`mos_monitor.rosconfig.declare_parameters`)
    and take rcl's values: params files and ``-p`` of the context's arguments and of
    ``cli_args``, and ``parameter_overrides``.

    Args:
        params_files: the ``--params-file`` paths of the process's command line
            (:func:`mos_monitor.rosconfig.params_files`); each must have a section for this node.
            Those of ``cli_args`` are checked too.
        **kwargs: passed to :class:`rclpy.node.Node` (e.g. ``context``, or
            ``parameter_overrides`` in tests).

    Raises:
        ConfigurationError: an invalid parameter value or an unknown parameter name, naming it;
            :class:`~mos_monitor.rosconfig.CommandLineError`: a params file that has no section
            for this node.
    """

    def __init__(self, *, params_files: Sequence[str] = (), **kwargs: Any) -> None:
        name = kwargs.pop("node_name", NODE_NAME)
        super().__init__(name, **kwargs)
        self.internal_errors = 0
        self.last_internal_error = ""
        files = [*params_files, *rosconfig.params_files(kwargs.get("cli_args") or ())]
        try:
            values, profiles = rosconfig.declare_parameters(self, name, kwargs, files)
        except BaseException:
            self.destroy_node()
            raise
        self.settings: MonitorSettings = build_settings(values, profiles=profiles)
        self.monitor = Monitor(self.settings, self._publish)
        #: the receive clock, ns: the steady clock (it never jumps, and it runs when
        #: use_sim_time has no /clock); the Monitor's waits and stamp checks are on it
        self.receive_clock: Callable[[], int] = time.monotonic_ns
        self._values = dict(self.settings.values)
        self._last_step: Optional[bool] = None
        self._diag = DiagnosticsReporter()

        # Publishers: reliable (reaches best-effort and reliable subscribers alike); the step
        # flags transient-local, so that a late subscriber sees the current state.
        out_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
        step_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        axes = self.settings.axes
        self._outputs = Publications(self, self.settings, out_qos, step_qos)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)

        # Subscriptions: sensor data (best effort) unless qos.reliable.
        in_qos = input_qos(self.settings["qos.reliable"])
        event_qos = QoSProfile(depth=10, reliability=in_qos.reliability)
        if self.settings["com.msg_type"] == "point":
            self.create_subscription(PointStamped, "com", self._on_com_point, in_qos)
        else:
            self.create_subscription(Odometry, "com", self._on_com_odometry, in_qos, raw=True)
        self.create_subscription(Odometry, "platform", self._on_platform, in_qos, raw=True)
        self.create_subscription(Header, "trial_start", self._on_trial_start, event_qos)
        self.create_subscription(PolygonStamped, "bos_markers", self._on_bos_markers, event_qos)

        # Run-time parameter changes, clock jumps, diagnostics on the steady clock (they keep
        # coming with use_sim_time and no /clock).
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(
                nanoseconds=-int(CLOCK_JUMP_BACK_S * 1e9)), on_clock_change=True),
            post_callback=self._on_clock_jump)
        self._diag_last = time.monotonic()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.settings["diagnostics.period"], self._on_diagnostics_timer,
                          clock=steady)
        # CoM samples wait (platform.max_wait) for their platform partner; when the platform
        # stream stops, this timer ends the wait
        self.create_timer(min(0.05, max(0.005, self.settings["platform.max_wait"] / 2)),
                          self._on_pairing_timer, clock=steady)
        self._publish_steps(False)
        self.get_logger().info(
            f"ready: primary model {MODELS[self.monitor.primary]}, axes {', '.join(axes)}, armed "
            f"profile {self.settings['profile'] or '(none)'}, onset {self.settings['onset.source']},"
            f" com {self.settings['com.msg_type']}, "
            f"{'reliable' if self.settings['qos.reliable'] else 'best-effort'} inputs")

    # -- run-time parameters -----------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        try:
            for p in params:
                if p.name not in SPECS:
                    continue  # use_sim_time and rclpy's own parameters
                value = p.value
                if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
                    value = list(value)
                changes[p.name] = check_value(p.name, value)
            new = {**self._values, **changes}
            bounds = static_bounds(new) if any(n in changes for n in _BOS_PARAMS) else None
            if "profile" in changes:
                self.monitor.arm(changes["profile"])  # validates; the last step that may fail
        except ConfigurationError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # noqa: BLE001 - a parameter request must not end the node
            return SetParametersResult(successful=False,
                                       reason=f"{type(exc).__name__}: {exc}")
        if "model" in changes:
            self.monitor.set_primary(changes["model"])
        if "step.debounce_samples" in changes:
            self.monitor.set_debounce(changes["step.debounce_samples"])
        if bounds is not None:
            self.monitor.set_static_bounds(bounds)
            # a disabled axis's bounds are constants of ~/bos
            self._outputs.rebuild(dataclasses.replace(self.settings, values=new))
        self._values = new
        if changes:
            self.get_logger().info("parameters changed: " + ", ".join(
                f"{k}={v!r}" for k, v in changes.items()))
        return SetParametersResult(successful=True)

    # -- inputs ------------------------------------------------------------------------------

    @_guarded
    def _on_com_odometry(self, data: bytes) -> None:
        """A serialized nav_msgs/Odometry on ``com``."""
        stamp_ns, frame, position, velocity = parse_odometry(data)
        self.monitor.on_com(stamp_ns, frame, position, velocity, self.receive_clock())

    @_guarded
    def _on_com_point(self, msg: PointStamped) -> None:
        header = msg.header
        p = msg.point
        self.monitor.on_com(_stamp_ns(header.stamp), header.frame_id, (p.x, p.y, p.z), None,
                            self.receive_clock())

    @_guarded
    def _on_platform(self, data: bytes) -> None:
        """A serialized nav_msgs/Odometry on ``platform``."""
        stamp_ns, frame, position, velocity = parse_odometry(data)
        self.monitor.on_platform(stamp_ns, frame, position, velocity, self.receive_clock())

    @_guarded
    def _on_pairing_timer(self) -> None:
        self.monitor.poll(self.receive_clock())

    def flush(self) -> None:
        """Publish what still waits for its platform partner (the node is stopping)."""
        self.monitor.flush()

    @_guarded
    def _on_trial_start(self, msg: Header) -> None:
        name = msg.frame_id
        stamp_ns = _stamp_ns(msg.stamp)
        monitor = self.monitor
        refused = monitor.faults["trigger_implausible"].count
        if monitor.on_trial_start(stamp_ns, name, self.receive_clock()):
            if monitor.trigger_held:
                self.get_logger().warn(
                    f"trigger at {stamp_ns * 1e-9:.3f} s is on the time line the CoM stamps "
                    "are moving to; applied once that time line is confirmed")
            elif monitor.awaiting_onset:
                self.get_logger().info(f"trigger: profile {monitor.onset.profile.name}, waiting "
                                       "for the platform to move")
            else:
                profile = monitor.trial.profile
                self.get_logger().info(f"trial start at {stamp_ns * 1e-9:.3f} s, profile "
                                       f"{profile.name if profile else '(none)'}")
        elif monitor.faults["trigger_implausible"].count > refused:
            self.get_logger().error(
                "trial_start refused: " + monitor.faults["trigger_implausible"].last_detail
                + "; its header.stamp must be the trial's time zero on the CoM clock")
        elif monitor.trial.suppressed:
            self.get_logger().warn(f"trial_start names an unknown profile {name!r}; margins "
                                   "suppressed until the next valid trigger")
        else:
            self.get_logger().warn(f"trial_start names profile {name!r}, whose movement never "
                                   "reaches onset.velocity_threshold; trigger ignored")

    @_guarded
    def _on_bos_markers(self, msg: PolygonStamped) -> None:
        self.monitor.on_bos_markers(_stamp_ns(msg.header.stamp), msg.header.frame_id,
                                    [(q.x, q.y, q.z) for q in msg.polygon.points])

    @_guarded
    def _on_clock_jump(self, jump: TimeJump) -> None:
        change = getattr(jump.clock_change, "name", str(jump.clock_change))
        if jump.delta.nanoseconds < 0:
            reason = f"clock jumped back by {-jump.delta.nanoseconds * 1e-9:.3f} s"
        else:
            reason = f"clock changed ({change})"
        self.monitor.reset(reason)
        self._publish_steps(False)
        self.get_logger().warn(f"monitor reset: {reason}")

    # -- outputs -----------------------------------------------------------------------------

    def _publish(self, sample: MonitorSample) -> None:
        """Every output topic for one computed CoM sample (the Monitor's ``emit``)."""
        self._outputs.publish(sample)
        self._last_step = sample.step[sample.primary]

    def _publish_steps(self, step: bool) -> None:
        self._last_step = step
        self._outputs.publish_flags(step)

    @_guarded
    def _on_diagnostics_timer(self) -> None:
        now = time.monotonic()
        elapsed, self._diag_last = now - self._diag_last, now
        records = self.diagnostics_records(elapsed)
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [_status_msg(r, self.get_fully_qualified_name()) for r in records]
        self._diag_pub.publish(array)

    def diagnostics_records(self, elapsed_s: float) -> list[StatusRecord]:
        """The statuses for the period that just ended (also used by tests)."""
        now_ns = self.get_clock().now().nanoseconds
        records = self._diag.report(self.monitor, elapsed_s, step_predicted=self._last_step,
                                    now_ns=now_ns, primary=MODELS[self.monitor.primary])
        if self.internal_errors:
            records.append(StatusRecord(
                2, "mos_monitor: node", f"{self.internal_errors} unexpected errors in callbacks",
                (("internal errors", str(self.internal_errors)),
                 ("last", self.last_internal_error))))
        return records


def _status_msg(record: StatusRecord, hardware_id: str) -> DiagnosticStatus:
    status = DiagnosticStatus()
    status.level = bytes((record.level,))
    status.name = record.name
    status.message = record.message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=k, value=v) for k, v in record.values]
    return status


# -- process ----------------------------------------------------------------------------------

def make_executor(kind: str = DEFAULT_EXECUTOR, context: Optional[Context] = None):
    """A single-threaded executor: ``single`` (rclpy's SingleThreadedExecutor) or ``events``
    (rclpy.experimental.EventsExecutor)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}; expected one of {EXECUTORS}")


class StopFlag:
    """SIGINT/SIGTERM handlers that only set a flag; the spin loop checks it every 0.1 s."""

    def __init__(self) -> None:
        self.signal: Optional[int] = None
        self._previous = {}

    def install(self) -> "StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        """Put the handlers back that :meth:`install` replaced."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum: int, _frame: Any) -> None:
        self.signal = signum

    def __bool__(self) -> bool:
        return self.signal is not None


class _OptionParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # exit 2 with one line, from main
        raise rosconfig.CommandLineError(
            "command line", f"{message} (ROS arguments go after --ros-args)")


def program_options(own: Sequence[str]) -> argparse.Namespace:
    """The node's own options, from the arguments that are not ROS arguments
    (:func:`mos_monitor.rosconfig.program_args` without the program name): ``--executor``.

    Raises:
        CommandLineError: an unknown option or executor.
    """
    parser = _OptionParser(prog=NODE_NAME, description="The mos_monitor node. ROS arguments "
                           "(--ros-args --params-file F -r a:=b -p name:=value) are rcl's.")
    parser.add_argument("--executor", choices=EXECUTORS, default=DEFAULT_EXECUTOR,
                        help=f"the executor that spins the node (default {DEFAULT_EXECUTOR})")
    return parser.parse_args(list(own))


def spin_until_stopped(node: Node, stop: StopFlag, executor_kind: str = DEFAULT_EXECUTOR
                       ) -> None:
    """Spin ``node`` with ``spin_once(timeout_sec=0.1)`` until ``stop`` is set (or the
    node's context is shut down)."""
    executor = make_executor(executor_kind, node.context)
    executor.add_node(node)
    try:
        while not stop and node.context.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def start(args: Sequence[str]) -> tuple[MonitorNode, argparse.Namespace]:
    """The node that the command line ``args`` (``args[0]`` the program) configures, in a new
    context initialised with them, and the node's own options.

    Raises:
        ConfigurationError: anything wrong with the command line, a params file or a parameter
            (:func:`mos_monitor.rosconfig.describe` words it); the context is then shut down.
    """
    options = program_options(rosconfig.program_args(args)[1:])
    context = rosconfig.init_context(args)
    try:
        return MonitorNode(context=context, params_files=rosconfig.params_files(args)), options
    except BaseException:
        rosconfig.shutdown_context(context)
        raise


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Console entry point ``mos_monitor``. Returns the exit code (0, or 2 for a bad
    configuration)."""
    args = list(sys.argv if argv is None else argv)
    stop = StopFlag().install()
    try:
        try:
            node, options = start(args)
        except ConfigurationError as exc:
            print(f"{NODE_NAME}: invalid configuration: {rosconfig.describe(exc)}",
                  file=sys.stderr)
            return EXIT_CONFIG
        context = node.context
        try:
            spin_until_stopped(node, stop, options.executor)
            node.flush()
            return 0
        finally:
            node.destroy_node()
            rosconfig.shutdown_context(context)
    finally:
        stop.restore()


if __name__ == "__main__":
    sys.exit(main())
