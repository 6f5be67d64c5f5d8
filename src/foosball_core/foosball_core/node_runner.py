"""What every foosball node shares on rclpy: QoS of the topic table, message classes, the
helpers of a node, and its main() (the one core module that imports rclpy).

    def main(args=None) -> None:
        run_node(SimNode, args=args, spin=spin_until(lambda node: node.finished_event))
"""

from __future__ import annotations

import importlib
import math
import sys
import time
from collections.abc import Callable, Hashable, Mapping
from typing import TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from foosball_core.loop_monitor import LoopReport
from foosball_core.shutdown import ShutdownSignals, ShutdownWatchdog, program_name
from foosball_core.throttle import WarningThrottle
from foosball_core.topics import DIAGNOSTICS, QosSpec, Topic

N = TypeVar('N', bound=Node)

# Seconds a node may take to shut down once a signal came (or its teardown began) before the
# watchdog ends the process; under the launcher's --sigint-timeout (5 s).
SHUTDOWN_GRACE = 3.0


def qos_profile(topic: Topic | QosSpec, *, depth: int | None = None,
                keep_all: bool = False) -> QoSProfile:
    """The rclpy QoSProfile of a topic of the table; `depth` overrides its queue (a subscriber
    that wants only the newest message), `keep_all` keeps every message (the recorder)."""
    spec = topic.qos if isinstance(topic, Topic) else topic
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        depth=spec.depth if depth is None else depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
        else DurabilityPolicy.VOLATILE)


class MessageTypeError(LookupError):
    """A ROS type string whose Python class is not installed."""


def message_class(msgtype: str | Topic) -> type:
    """The Python class of 'pkg/msg/Name' (or of a topic's type), by importlib: no
    rosidl_runtime_py needed."""
    if isinstance(msgtype, Topic):
        msgtype = msgtype.type
    package, kind, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        raise MessageTypeError(f'message type {msgtype} is not installed (no Python module '
                               f'{package}.{kind} with {name})') from None


class NodeExitError(Exception):
    """Raised in a callback (after logging why) to end the node: run_node tears it down and
    exits with `code`."""

    def __init__(self, code: int = 1) -> None:
        super().__init__(f'node exits with code {code}')
        self.code = code


# Diagnostic levels (DiagnosticStatus.OK, WARN, ERROR as ints, for nodes that do not import
# diagnostic_msgs).
OK, WARN, ERROR = 0, 1, 2


def diagnostic_status(name: str, level: int, message: str, values: Mapping[str, object],
                      hardware_id: str = '') -> DiagnosticStatus:
    """One diagnostic_msgs/DiagnosticStatus; `level` is OK, WARN or ERROR (0, 1, 2), the
    values are written with str()."""
    return DiagnosticStatus(
        level=bytes([level]), name=name, message=message, hardware_id=hardware_id,
        values=[KeyValue(key=key, value=str(value)) for key, value in values.items()])


def loop_status(name: str, report: LoopReport, hardware_id: str = '') -> DiagnosticStatus:
    """The DiagnosticStatus of a loop (foosball_core.loop_monitor): WARN when it overran in
    the report's window. Keys: rate Hz, expected rate Hz, overruns, overruns in window,
    missed periods, longest ms, runs."""

    def number(value: float, digits: int = 1) -> str:
        return 'n/a' if value is None or math.isnan(value) else f'{value:.{digits}f}'

    expected = report.expected_rate
    message = f'{number(report.rate)} Hz'
    if expected is not None:
        message += (f' of {expected:g} Hz, {report.new_overruns} overruns in the last '
                    f'{report.window:.1f} s ({report.overruns} in all)')
    return diagnostic_status(
        name, WARN if report.new_overruns else OK, message,
        {'rate Hz': number(report.rate), 'expected rate Hz': number(expected),
         'overruns': report.overruns, 'overruns in window': report.new_overruns,
         'missed periods': report.missed, 'longest ms': number(report.worst * 1e3, 3),
         'runs': report.total_runs}, hardware_id)


class FoosballNode(Node):
    """A Node with the helpers every foosball node uses: parameter values, warnings
    throttled per problem (each kind at most every WARN_PERIOD s, with a count of repeats),
    and publishing on /diagnostics."""

    WARN_PERIOD = 2.0  # seconds between repeats of the same warning

    def __init__(self, node_name: str, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._throttle = WarningThrottle(self.WARN_PERIOD)
        self._diagnostics_pub = None

    def _publish_diagnostics(self, statuses: list[DiagnosticStatus]) -> None:
        """Publish a DiagnosticArray of `statuses` on /diagnostics (the publisher is made on
        the first call)."""
        if self._diagnostics_pub is None:
            self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name,
                                                          qos_profile(DIAGNOSTICS))
        array = DiagnosticArray(status=statuses)
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _warn(self, key: Hashable, text: str, error: bool = False) -> None:
        """Log `text` (as an error with `error`) unless a warning of `key` went out lately."""
        held_back = self._throttle.admit(key)
        if held_back is None:
            return
        text += f' ({held_back} more like it since the last report)' if held_back else ''
        # rclpy wants one severity per call site.
        if error:
            self.get_logger().error(text)
        else:
            self.get_logger().warning(text)


def spin_until(done: Callable[[N], bool], linger: float = 0.5) -> Callable[[N], None]:
    """A spin for run_node that ends once `done(node)`, after `linger` s more spinning so that
    subscribers receive the node's last messages before the process goes away."""

    def spin(node: N) -> None:
        while rclpy.ok() and not done(node):
            rclpy.spin_once(node, timeout_sec=0.1)
        if done(node):
            end = time.monotonic() + linger
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)

    return spin


def run_node(node_factory: Callable[[], N], *, args: list[str] | None = None,
             spin: Callable[[N], None] | None = None,
             before_destroy: Callable[[N], None] | None = None,
             shutdown_grace: float = SHUTDOWN_GRACE) -> None:
    """A node's main(): make the node, spin it (rclpy.spin unless `spin`), tear it down.

    Ctrl-C and SIGTERM end it quietly. An exception is re-raised only when no shutdown signal
    came: a SIGINT landing while rclpy converts a message surfaces as a RuntimeError instead of
    KeyboardInterrupt. A NodeExitError from a callback ends the process with its exit code.
    `before_destroy(node)` runs first on the way out (motors stop).

    Bounded: from a shutdown signal, or from the start of the teardown, the process has
    `shutdown_grace` seconds to finish; then a watchdog (foosball_core.shutdown) ends it with
    the exit code it would have had, printing why and every thread's stack to stderr.
    """
    watchdog = ShutdownWatchdog(shutdown_grace, program_name())
    signals = ShutdownSignals(watchdog)  # before rclpy.init: rclpy chains to it
    rclpy.init(args=args)
    node = None
    exit_code = 0
    try:
        node = node_factory()
        (spin or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except NodeExitError as stop:
        exit_code = watchdog.exit_code = stop.code
    except Exception:
        if rclpy.ok() and signals.received is None:
            watchdog.exit_code = 1
            raise  # a real error; otherwise a callback raced the shutdown signal
    finally:
        watchdog.arm('the teardown began')
        try:
            if node is not None:
                if before_destroy is not None:
                    before_destroy(node)
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            watchdog.disarm()
    if exit_code:
        sys.exit(exit_code)
