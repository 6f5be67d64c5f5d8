"""Test agent: answers every lockstep state of sim_node with a simulator test policy.

usage: scripted_agent.py TEAM POLICY   (TEAM: home|away, POLICY: scripted|blocker|hold)
"""

import sys

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import JointState

from foosball_core.messages import ObservationBuilder, rod_targets_msg
from foosball_core.table import Team, load_table
from foosball_core.types import RodTargets
from foosball_interfaces.msg import BallState, GameState
from foosball_interfaces.msg import RodTargets as RodTargetsMsg
from foosball_sim.policies import HoldPolicy, ScriptedPolicy, TrackingBlocker

RELIABLE = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)


class ScriptedAgent(Node):
    def __init__(self, team: Team, policy_name: str) -> None:
        super().__init__(f'scripted_agent_{team.label}')
        table = load_table()
        self.team = team
        self.policy = {'scripted': lambda: ScriptedPolicy(table),
                       'blocker': lambda: TrackingBlocker(table),
                       'hold': HoldPolicy}[policy_name]()
        self.builder = ObservationBuilder(table, team)
        self.targets = RodTargets.hold()
        self.answered_stamp = None
        self.publisher = self.create_publisher(RodTargetsMsg, f'/{team.label}/rod_targets',
                                               RELIABLE)
        self.create_subscription(BallState, '/ball', self._on_ball, RELIABLE)
        self.create_subscription(JointState, '/rods/state', self._on_rods, RELIABLE)
        self.create_subscription(GameState, '/game/state', self._on_game, LATCHED)

    def _on_ball(self, msg):
        self.builder.ball = msg
        self._maybe_answer()

    def _on_rods(self, msg):
        self.builder.joints = msg
        self._maybe_answer()

    def _on_game(self, msg):
        self.builder.game = msg
        self._maybe_answer()

    def _maybe_answer(self) -> None:
        if not self.builder.synchronized or self.builder.game.header.stamp == self.answered_stamp:
            return
        observation = self.builder.observation(self.targets)
        self.targets = self.policy.act(observation)
        self.answered_stamp = self.builder.game.header.stamp
        self.publisher.publish(rod_targets_msg(self.team, observation.step, RodTargets(
            np.asarray(self.targets.slide), np.asarray(self.targets.spin)),
            self.get_clock().now().to_msg()))


def main() -> None:
    rclpy.init()
    node = ScriptedAgent(Team[sys.argv[1].upper()], sys.argv[2])
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
