"""Replay a recorded bag: republish its messages with their original timing, as
`ros2 bag play` would.

  foosball replay DIR                        once, at recorded speed
  foosball replay DIR --rate 4 --loop        four times as fast, over and over
  foosball replay DIR --topics /ball /game/state
  foosball replay DIR --clock                also publish /clock with the bag's time (40 Hz)
  foosball replay DIR --wait-for-subscribers start once every topic has a subscriber
  foosball replay DIR --check                decode every message before publishing any

Each topic is published with the QoS its recorded publishers offered (a latched
/game/state stays latched). The messages are sent as recorded, serialized, never decoded. A
damaged bag (no metadata.yaml, a truncated .mcap, a broken index) is refused with a message
naming the problem and exit code 1; damage found while replaying stops it the same way.
"""

from __future__ import annotations

import argparse
import sys
import time

from foosball_core.topics import CLOCK

DEFAULT_CLOCK_HZ = 40.0
WAIT_FOR_SUBSCRIBERS_S = 30.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', metavar='DIR', help='bag directory')
    parser.add_argument('-r', '--rate', type=float, default=1.0,
                        help='speed factor (default: 1, as recorded)')
    parser.add_argument('-l', '--loop', action='store_true', help='replay until Ctrl-C')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='replay only these topics (default: all)')
    parser.add_argument('--clock', type=float, nargs='?', const=DEFAULT_CLOCK_HZ, default=None,
                        metavar='HZ', help=f'publish {CLOCK.name} with the bag time at HZ '
                                           f'(default: {DEFAULT_CLOCK_HZ:g} Hz)')
    parser.add_argument('-d', '--delay', type=float, default=0.0, metavar='SECONDS',
                        help='wait this long before the first message (default: 0)')
    parser.add_argument('--check', action='store_true',
                        help='first read and decode every message (refuses a corrupted bag '
                             'before anything is published)')
    parser.add_argument('--wait-for-subscribers', action='store_true',
                        help='start once every replayed topic has a subscriber (at most '
                             f'{WAIT_FOR_SUBSCRIBERS_S:g} s)')


def run(args: argparse.Namespace) -> int:
    from foosball_bag.bag import Bag, BagError

    if args.rate <= 0:
        print('foosball replay: --rate must be positive', file=sys.stderr)
        return 2
    if args.clock is not None and args.clock <= 0:
        print('foosball replay: --clock takes a positive rate in Hz', file=sys.stderr)
        return 2
    try:
        with Bag(args.bag) as bag:
            if args.check:
                bag.check()
            return _replay(bag, args)
    except BagError as error:
        print(f'foosball replay: {error}', file=sys.stderr)
        return 1


def _select_connections(bag, args: argparse.Namespace) -> list:
    from foosball_bag.bag import BagError

    connections = list(bag.connections)
    topics = {c.topic for c in connections}
    if args.topics:
        missing = sorted(set(args.topics) - topics)
        if missing:
            raise BagError(f'{bag.path}: no topic {", ".join(missing)} in the bag (it has: '
                           f'{", ".join(sorted(topics))})')
        connections = [c for c in connections if c.topic in args.topics]
    if args.clock is not None and CLOCK.name in {c.topic for c in connections}:
        print(f'foosball replay: --clock: the recorded {CLOCK.name} is not replayed', flush=True)
        connections = [c for c in connections if c.topic != CLOCK.name]
    return connections


def publisher_qos(connection):
    """The QoS to republish a recorded topic with: what its publishers offered (keep last, at
    least the table's depth for a table topic)."""
    from rosbags.interfaces import QosDurability, QosReliability

    from foosball_bag.bag import BRIEF_TOPICS
    from foosball_core.node_runner import qos_profile
    from foosball_core.topics import QosSpec

    offered = list(getattr(connection.ext, 'offered_qos_profiles', []) or [])
    reliable = not offered or all(q.reliability != QosReliability.BEST_EFFORT
                                  for q in offered)
    latched = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL
                                    for q in offered)
    depth = max([q.depth for q in offered] + [10])
    if connection.topic in BRIEF_TOPICS:
        depth = max(depth, BRIEF_TOPICS[connection.topic].qos.depth)
    return qos_profile(QosSpec(reliable=reliable, transient_local=latched, depth=depth))


def _replay(bag, args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import ExternalShutdownException
    from rosgraph_msgs.msg import Clock

    from foosball_bag.bag import BagError
    from foosball_core.node_runner import MessageTypeError, message_class, qos_profile

    connections = _select_connections(bag, args)
    try:
        classes = {c.topic: message_class(c.msgtype) for c in connections}
    except MessageTypeError as error:
        raise BagError(str(error)) from None
    count = sum(c.msgcount for c in connections)
    if count == 0:
        print(f'replaying {bag.path}: no messages to replay', flush=True)
        return 0
    rclpy.init()
    node = rclpy.create_node('replay')
    published = 0
    started = time.monotonic()
    try:
        publishers = {}
        for connection in connections:
            if connection.topic not in publishers:
                publishers[connection.topic] = node.create_publisher(
                    classes[connection.topic], connection.topic, publisher_qos(connection))
        clock = None
        if args.clock:
            clock = node.create_publisher(Clock, CLOCK.name, qos_profile(CLOCK))
        clock_note = f', {CLOCK.name} at {args.clock:g} Hz' if clock else ''
        print(f'replaying {bag.path}: {count} messages on {", ".join(sorted(publishers))} '
              f'at rate {args.rate:g}{clock_note}', flush=True)
        if args.wait_for_subscribers:
            _wait_for_subscribers(node, publishers)
        if args.delay > 0:
            _sleep_until(node, time.monotonic() + args.delay)
        while rclpy.ok():
            published += _play_once(node, bag, connections, publishers, clock, args, Clock)
            if not args.loop:
                break
        if rclpy.ok():  # reliable subscribers get the last messages before we go
            for publisher in publishers.values():
                publisher.wait_for_all_acked(Duration(seconds=5))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'replayed {published} messages in {time.monotonic() - started:.2f} s', flush=True)
    return 0


def _wait_for_subscribers(node, publishers: dict) -> None:
    import rclpy

    deadline = time.monotonic() + WAIT_FOR_SUBSCRIBERS_S
    while rclpy.ok() and time.monotonic() < deadline:
        waiting = [t for t, p in publishers.items() if p.get_subscription_count() == 0]
        if not waiting:
            return
        time.sleep(0.02)
    print(f'foosball replay: no subscriber after {WAIT_FOR_SUBSCRIBERS_S:g} s on '
          f'{", ".join(waiting)}; starting anyway', flush=True)


def _sleep_until(node, wall: float) -> None:
    import rclpy

    while rclpy.ok():
        left = wall - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(left, 0.05))


def _play_once(node, bag, connections, publishers, clock, args, clock_type) -> int:
    """Publish every message once at its recorded time (scaled); return how many."""
    import rclpy

    from foosball_core.messages import stamp_from_ns

    def clock_msg(ns: int):
        return clock_type(clock=stamp_from_ns(ns))

    published = 0
    first_ns = None
    start = time.monotonic()
    clock_period = 1.0 / args.clock if clock else None
    next_clock = start
    for connection, stamp, data in bag.messages([c.topic for c in connections]):
        if first_ns is None:
            first_ns = stamp
        due = start + (stamp - first_ns) * 1e-9 / args.rate
        while True:
            now = time.monotonic()
            if clock is not None and now >= next_clock:
                clock.publish(clock_msg(first_ns + int((now - start) * args.rate * 1e9)))
                next_clock += clock_period
            if now >= due or not rclpy.ok():
                break
            wake = due if clock is None else min(due, next_clock)
            time.sleep(max(0.0, min(wake - now, 0.05)))
        if not rclpy.ok():
            break
        publishers[connection.topic].publish(bytes(data))
        published += 1
    return published
