"""Smoke demo: a BallState published by one node arrives at another over DDS (loopback only).

Stands in for the full match until the simulator lands.
"""

from __future__ import annotations

import argparse
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='seconds to wait for the message (default: %(default)s)')


def run(args: argparse.Namespace) -> int:
    import rclpy

    from foosball_interfaces.msg import BallState

    rclpy.init()
    talker = rclpy.create_node('demo_talker')
    listener = rclpy.create_node('demo_listener')
    received: list[BallState] = []
    listener.create_subscription(BallState, '/ball', received.append, 10)
    publisher = talker.create_publisher(BallState, '/ball', 10)
    try:
        deadline = time.monotonic() + args.timeout
        while not received and time.monotonic() < deadline:
            publisher.publish(BallState(x=0.6, y=0.34, visible=True))
            rclpy.spin_once(listener, timeout_sec=0.1)
    finally:
        talker.destroy_node()
        listener.destroy_node()
        rclpy.try_shutdown()
    if not received:
        print('demo: no BallState arrived within the timeout')
        return 1
    ball = received[0]
    print(f'demo: /ball arrived over DDS: x={ball.x} y={ball.y} visible={ball.visible}')
    return 0
