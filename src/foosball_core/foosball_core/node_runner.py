"""What every foosball node shares on rclpy: QoS of the topic table, message classes, the
helpers of a node, and its main() (the one core module that imports rclpy).

    def main(args=None) -> None:
        run_node(SimNode, args=args, spin=spin_until(lambda node: node.finished_event))
"""

from __future__ import annotations

import importlib
import inspect
import math
import sys
import time
from collections.abc import Callable, Hashable, Mapping
from typing import TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.waitable import NumberOfEntities
from rosgraph_msgs.msg import Clock

from foosball_core.heap import settle_heap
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


# --- the executor -----------------------------------------------------------------------------

_WITH_INFO = Subscription.CallbackType.WithMessageInfo
HOUSEKEEPING_PERIOD = 0.1  # s: QoS events (waitables) are looked at least this often


class LeanExecutor(SingleThreadedExecutor):
    """A SingleThreadedExecutor for nodes that exchange thousands of messages a second (the
    lockstep game): the wait set is built once and again only when entities come or go, and a
    message is taken and handed to its callback directly. rclpy's stock executor rebuilds the
    wait set from every entity of the node and wraps each callback in a task and a coroutine,
    on every spin_once, which set the lockstep's pace: about 160 steps/s with it, 570-870 with
    this executor on a 2-core machine (docs/results.md, "The ROS lockstep").

    Same behaviour otherwise: after each wait every ready timer, subscription (one message
    each, as rclpy takes them), guard condition, client and service of its nodes is served,
    in rclpy's order. QoS event handlers (waitables: incompatible-QoS warnings) are waited on
    and served at least every HOUSEKEEPING_PERIOD s rather than at every wait. Tasks and
    coroutine callbacks are left to the stock implementation.

    One rule more, "the clock first": before a message is handed to its callback, the /clock
    messages already received are (rosgraph_msgs/Clock subscriptions, i.e. use_sim_time's).
    sim_node publishes a step's /clock before its state, so an agent's answer to that state,
    stamped with the node clock, carries the state's simulated time exactly.
    """

    def __init__(self, *, context=None) -> None:
        super().__init__(context=context)
        self._dirty = True  # entities came or went: rebuild before the next wait
        self._next_housekeeping = 0.0

    def wake(self) -> None:
        self._dirty = True
        super().wake()

    def add_node(self, node: Node) -> bool:
        self._dirty = True
        return super().add_node(node)

    def remove_node(self, node: Node) -> None:
        self._dirty = True
        super().remove_node(node)

    def _build(self) -> None:
        self._dirty = False
        nodes = self.get_nodes()
        subscriptions = [s for node in nodes for s in node.subscriptions]
        timers = [t for node in nodes for t in node.timers]
        clients = [c for node in nodes for c in node.clients]
        services = [s for node in nodes for s in node.services]
        guards = [g for node in nodes for g in node.guards] + [self._guard, self._sigint_gc]
        self._waitables = [w for node in nodes for w in node.waitables]
        count = NumberOfEntities(len(subscriptions), len(guards), len(timers), len(clients),
                                 len(services))
        for waitable in self._waitables:
            count += waitable.get_num_entities()
        self._wait_set = _rclpy.WaitSet(
            count.num_subscriptions, count.num_guard_conditions, count.num_timers,
            count.num_clients, count.num_services, count.num_events, self._context.handle)
        # (handle, pointer, message type, raw, callback, with message info) per subscription
        self._subscriptions = [
            (s.handle, s.handle.pointer, s.msg_type, s.raw, s.callback,
             s._callback_type is _WITH_INFO) for s in subscriptions]
        self._clocks = [entry for entry, s in zip(self._subscriptions, subscriptions,
                                                  strict=True) if s.msg_type is Clock]
        self._timers = [(t, t.handle, t.handle.pointer) for t in timers]
        self._clients = [(c, c.handle, c.handle.pointer) for c in clients]
        self._services = [(s, s.handle, s.handle.pointer) for s in services]
        self._guards = [(g, g.handle, g.handle.pointer) for g in guards]

    def spin_once(self, timeout_sec: float | None = None) -> None:
        if self._tasks:  # a coroutine in progress: the stock executor resumes it
            super().spin_once(timeout_sec)
            return
        if self._dirty:
            self._build()
        wait_set = self._wait_set
        wait_set.clear_entities()
        for entry in self._subscriptions:
            wait_set.add_subscription(entry[0])
        for _, handle, _ in self._timers:
            wait_set.add_timer(handle)
        for _, handle, _ in self._clients:
            wait_set.add_client(handle)
        for _, handle, _ in self._services:
            wait_set.add_service(handle)
        for _, handle, _ in self._guards:
            wait_set.add_guard_condition(handle)
        now = time.monotonic()
        housekeeping = now >= self._next_housekeeping
        if housekeeping:
            self._next_housekeeping = now + HOUSEKEEPING_PERIOD
            for waitable in self._waitables:
                waitable.add_to_wait_set(wait_set)
        elif timeout_sec is None or timeout_sec < 0 or timeout_sec > HOUSEKEEPING_PERIOD:
            timeout_sec = HOUSEKEEPING_PERIOD
        wait_set.wait(-1 if timeout_sec is None or timeout_sec < 0
                      else int(timeout_sec * 1e9))
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        try:
            self._serve(wait_set, housekeeping)
        except InvalidHandle:
            self._dirty = True  # an entity was destroyed by a callback before its turn

    def _serve(self, wait_set, housekeeping: bool) -> None:
        if housekeeping:
            for waitable in self._waitables:
                if waitable.is_ready(wait_set):
                    self._run(self._take_waitable(waitable))
        ready = wait_set.get_ready_entities('timer')
        if ready:
            for timer, handle, pointer in self._timers:
                if pointer in ready and handle.is_timer_ready():
                    handle.call_timer()
                    self._result(timer.callback())
        ready = wait_set.get_ready_entities('subscription')
        if ready:
            # A timer's callback may have destroyed a subscription that was ready.
            live = self._live_subscriptions() if self._dirty else None
            for entry in self._subscriptions:
                if entry[1] in ready and (live is None or entry[0] in live):
                    self._take(entry, clocks_first=True)
                    if self._dirty and live is None:  # ... or this callback did
                        live = self._live_subscriptions()
        ready = wait_set.get_ready_entities('guard_condition')
        if ready:
            for guard, _, pointer in self._guards:
                if pointer in ready and guard.callback is not None:
                    self._result(guard.callback())
        ready = wait_set.get_ready_entities('client')
        if ready:
            for client, _, pointer in self._clients:
                if pointer in ready:
                    self._run(self._take_client(client))
        ready = wait_set.get_ready_entities('service')
        if ready:
            for service, _, pointer in self._services:
                if pointer in ready:
                    self._run(self._take_service(service))

    def _live_subscriptions(self) -> set:
        """The handles of the subscriptions the nodes still have (after one was destroyed)."""
        return {s.handle for node in self.get_nodes() for s in node.subscriptions}

    def _take(self, entry, clocks_first: bool = False) -> bool:
        """Take one message of a subscription and call its callback; False if none was
        there."""
        handle, _, msg_type, raw, callback, with_info = entry
        taken = handle.take_message(msg_type, raw)
        if taken is None:
            return False
        if clocks_first:
            for clock in self._clocks:
                while clock is not entry and self._take(clock):
                    pass
        self._result(callback(*taken) if with_info else callback(taken[0]))
        return True

    def _result(self, result) -> None:
        """A coroutine callback's coroutine becomes a task (run by the stock executor)."""
        if inspect.iscoroutine(result):
            self.create_task(result)

    def _run(self, take) -> None:
        """Run what the stock executor's _take_* made (an async function without awaits
        for these entities); a coroutine that suspends becomes a task."""
        if take is None:
            return
        coroutine = take()
        try:
            coroutine.send(None)
        except StopIteration:
            return
        self.create_task(coroutine)


def spin_until(done: Callable[[N], bool], linger: float = 0.5) -> Callable[[N], None]:
    """A spin for run_node that ends once `done(node)`, after `linger` s more spinning so that
    subscribers receive the node's last messages before the process goes away."""

    def spin(node: N) -> None:
        executor = LeanExecutor(context=node.context)
        executor.add_node(node)
        try:
            while executor.context.ok() and not done(node):
                executor.spin_once(timeout_sec=0.1)
            if done(node):
                end = time.monotonic() + linger
                while time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.05)
        finally:
            executor.remove_node(node)

    return spin


def spin_lean(node: Node) -> None:
    """rclpy.spin(node) with a LeanExecutor: run_node's default."""
    executor = LeanExecutor(context=node.context)
    executor.add_node(node)
    try:
        executor.spin()
    finally:
        executor.remove_node(node)


def run_node(node_factory: Callable[[], N], *, args: list[str] | None = None,
             spin: Callable[[N], None] | None = None,
             before_destroy: Callable[[N], None] | None = None,
             shutdown_grace: float = SHUTDOWN_GRACE) -> None:
    """A node's main(): make the node, spin it (with a LeanExecutor unless `spin`), tear it
    down.

    Ctrl-C and SIGTERM end it quietly. An exception is re-raised only when no shutdown signal
    came: a SIGINT landing while rclpy converts a message surfaces as a RuntimeError instead of
    KeyboardInterrupt. A NodeExitError from a callback ends the process with its exit code.
    `before_destroy(node)` runs first on the way out (motors stop).

    Once the node is made, the heap its imports and start-up left (numba's kernels, the
    table, an agent's networks: about 70,000 objects) is collected once and frozen
    (`settle_heap`), so that no callback pays for a full collection walking it again.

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
        settle_heap()
        (spin or spin_lean)(node)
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
