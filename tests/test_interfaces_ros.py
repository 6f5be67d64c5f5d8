"""Every foosball_interfaces type crosses a process boundary over DDS with its fields intact."""

from __future__ import annotations

import time

import pytest
import rclpy
from conftest import call_until_answered
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from foosball_interfaces.msg import BallState, GameState, RodTargets
from foosball_interfaces.srv import ResetGame

RELIABLE_LATCHED = QoSProfile(
    depth=10,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
)

pytestmark = pytest.mark.ros


def sample_messages() -> dict[str, object]:
    ball = BallState(x=0.61, y=0.12, vx=-1.5, vy=0.25, visible=False, position_stddev=0.004)
    ball.header.frame_id = 'table'
    ball.header.stamp.sec = 12
    targets = RodTargets(team=RodTargets.AWAY, step=987654321)
    targets.slide = [0.01, -0.02, 0.03, -0.04]
    targets.spin = [0.0, 1.2, -0.7, 0.35]
    game = GameState(step=1440, elapsed=12.0, home_score=3, away_score=7,
                     phase=GameState.PHASE_STALL_RESET, time_limit=120.0, goal_limit=10)
    return {'ball': ball, 'rod_targets': targets, 'game_state': game}


def test_messages_and_service_cross_processes(ros_domain, python_node):
    echo = python_node('interfaces_echo.py')
    rclpy.init(domain_id=ros_domain)
    node = rclpy.create_node('interfaces_test')
    try:
        sent = sample_messages()
        received: dict[str, object] = {}
        for name, message in sent.items():
            node.create_subscription(
                type(message), f'/echo/out/{name}',
                lambda msg, name=name: received.setdefault(name, msg), RELIABLE_LATCHED)
            node.create_publisher(type(message), f'/echo/in/{name}', RELIABLE_LATCHED).publish(
                message)
        client = node.create_client(ResetGame, '/echo/reset')
        assert client.wait_for_service(timeout_sec=20), 'echo node never offered /echo/reset'
        future = call_until_answered(lambda: rclpy.spin_once(node, timeout_sec=0.1), client,
                                     ResetGame.Request(seed=42))

        deadline = time.monotonic() + 20
        while len(received) < len(sent) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        assert echo.poll() is None, echo.stdout.read()
        assert set(received) == set(sent)

        ball = received['ball']
        assert (ball.x, ball.y, ball.vx, ball.vy) == (0.61, 0.12, -1.5, 0.25)
        assert ball.visible is False
        assert ball.position_stddev == 0.004
        assert ball.header.frame_id == 'table' and ball.header.stamp.sec == 12

        targets = received['rod_targets']
        assert targets.team == RodTargets.AWAY and targets.step == 987654321
        assert list(targets.slide) == [0.01, -0.02, 0.03, -0.04]
        assert list(targets.spin) == [0.0, 1.2, -0.7, 0.35]

        game = received['game_state']
        assert (game.step, game.elapsed, game.home_score, game.away_score) == (1440, 12.0, 3, 7)
        assert game.phase == GameState.PHASE_STALL_RESET
        assert (game.time_limit, game.goal_limit) == (120.0, 10)

        response = future.result()
        assert response.success is True and response.message == 'seed 42'
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
