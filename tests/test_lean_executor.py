"""foosball_core.node_runner.LeanExecutor: what rclpy's executor does (subscriptions with and
without message info, timers, services and clients, entities made and destroyed while it
spins, several nodes), and its one rule more: /clock messages come first."""

from __future__ import annotations

import time

import pytest
import rclpy
from conftest import call_until_answered
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int64
from std_srvs.srv import Trigger

from foosball_core.messages import stamp_from_seconds
from foosball_core.node_runner import LeanExecutor

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def context(ros_domain):
    rclpy.init(domain_id=ros_domain)
    yield
    rclpy.try_shutdown()


@pytest.fixture
def nodes(context):
    made = []

    def make(name: str, **kwargs):
        node = rclpy.create_node(name, **kwargs)
        made.append(node)
        return node

    yield make
    for node in made:
        node.destroy_node()


def spin_until(executor: LeanExecutor, condition, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, 'timed out'
        executor.spin_once(timeout_sec=0.05)


def test_messages_timers_and_services_are_served(nodes):
    server, client = nodes('lean_server'), nodes('lean_client')
    executor = LeanExecutor()
    executor.add_node(server)
    executor.add_node(client)
    plain, with_info, ticks = [], [], []
    server.create_subscription(Int64, '/lean/x', lambda m: plain.append(m.data), RELIABLE)
    server.create_subscription(Int64, '/lean/x', lambda m, info: with_info.append(info),
                               RELIABLE)
    server.create_timer(0.01, lambda: ticks.append(1))
    server.create_service(Trigger, '/lean/trigger',
                          lambda request, response: setattr(response, 'success', True)
                          or response)
    publisher = client.create_publisher(Int64, '/lean/x', RELIABLE)
    spin_until(executor, lambda: publisher.get_subscription_count() == 2)
    for value in range(5):
        publisher.publish(Int64(data=value))
    spin_until(executor, lambda: len(plain) == 5 and len(with_info) == 5 and len(ticks) >= 3)
    assert plain == [0, 1, 2, 3, 4]
    assert all(info['source_timestamp'] > 0 for info in with_info)

    trigger = client.create_client(Trigger, '/lean/trigger')
    spin_until(executor, trigger.service_is_ready)
    future = call_until_answered(lambda: executor.spin_once(timeout_sec=0.1), trigger,
                                 Trigger.Request(), timeout=12.0)
    assert future.result().success


def test_entities_made_and_destroyed_while_spinning(nodes):
    node = nodes('lean_changes')
    executor = LeanExecutor()
    executor.add_node(node)
    fired: list[str] = []

    def once() -> None:
        fired.append('once')
        node.destroy_timer(single)  # destroyed in its own callback
        node.create_timer(0.01, lambda: fired.append('later'))  # made while spinning

    single = node.create_timer(0.01, once)
    spin_until(executor, lambda: fired.count('later') >= 2)
    assert fired.count('once') == 1


def test_a_subscription_destroyed_by_a_timer_while_its_message_waits(nodes):
    """The viewer drops its subscriptions from a timer when nobody watches: a message that
    was ready for one of them is then not taken (rclpy would raise on the dead handle)."""
    node, talker = nodes('lean_dropper'), nodes('lean_talker')
    executor = LeanExecutor()
    executor.add_node(node)
    received: list[int] = []
    subscription = node.create_subscription(Int64, '/lean/drop', lambda m: received.append(
        m.data), RELIABLE, raw=False)
    publisher = talker.create_publisher(Int64, '/lean/drop', RELIABLE)
    spin_until(executor, lambda: publisher.get_subscription_count() == 1)
    publisher.publish(Int64(data=1))
    spin_until(executor, lambda: received == [1])
    dropped: list[bool] = []

    def drop() -> None:
        if not dropped:
            dropped.append(node.destroy_subscription(subscription))

    node.create_timer(0.001, drop)
    time.sleep(0.05)  # let the timer come due together with the next message
    publisher.publish(Int64(data=2))
    time.sleep(0.05)
    spin_until(executor, lambda: dropped == [True])
    for _ in range(10):
        executor.spin_once(timeout_sec=0.01)
    assert received == [1]


def test_clock_messages_come_first(nodes):
    # use_sim_time switched on after the subscription was made: the /clock subscription comes
    # after it, so rclpy's order alone would hand /lean/state over before the clock.
    listener = nodes('lean_listener')
    seen: list[int] = []
    listener.create_subscription(
        Int64, '/lean/state',
        lambda m: seen.append(listener.get_clock().now().nanoseconds), RELIABLE)
    listener.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
    talker = nodes('lean_talker')
    clock_pub = talker.create_publisher(Clock, '/clock', RELIABLE)
    state_pub = talker.create_publisher(Int64, '/lean/state', RELIABLE)
    executor = LeanExecutor()
    executor.add_node(listener)
    spin_until(executor, lambda: clock_pub.get_subscription_count() == 1
               and state_pub.get_subscription_count() == 1)
    for step in range(1, 4):
        clock_pub.publish(Clock(clock=stamp_from_seconds(step)))
        state_pub.publish(Int64(data=step))
        time.sleep(0.05)  # both delivered before the executor looks
        spin_until(executor, lambda step=step: len(seen) == step)
    assert seen == [1_000_000_000, 2_000_000_000, 3_000_000_000]
