"""What every foosball node shares on rclpy: QoS of the topic table, message classes, the
helpers of a node, and its main() (the one core module that imports rclpy).

    def main(args=None) -> None:
        run_node(SimNode, args=args, spin=spin_until(lambda node: node.finished_event))
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Hashable
from typing import TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from foosball_core.shutdown import ShutdownSignals
from foosball_core.throttle import WarningThrottle
from foosball_core.topics import QosSpec, Topic

N = TypeVar('N', bound=Node)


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


class FoosballNode(Node):
    """A Node with the two helpers every foosball node uses: parameter values, and warnings
    throttled per problem (each kind at most every WARN_PERIOD s, with a count of repeats)."""

    WARN_PERIOD = 2.0  # seconds between repeats of the same warning

    def __init__(self, node_name: str, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._throttle = WarningThrottle(self.WARN_PERIOD)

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
             before_destroy: Callable[[N], None] | None = None) -> None:
    """A node's main(): make the node, spin it (rclpy.spin unless `spin`), tear it down.

    Ctrl-C and SIGTERM end it quietly. An exception is re-raised only when no shutdown signal
    came: a SIGINT landing while rclpy converts a message surfaces as a RuntimeError instead of
    KeyboardInterrupt. `before_destroy(node)` runs first on the way out (motors stop).
    """
    signals = ShutdownSignals()  # before rclpy.init: rclpy chains to it
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        (spin or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok() and signals.received is None:
            raise  # a real error; otherwise a callback raced the shutdown signal
    finally:
        if node is not None:
            if before_destroy is not None:
                before_destroy(node)
            node.destroy_node()
        rclpy.try_shutdown()
