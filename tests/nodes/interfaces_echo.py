"""Test node: echoes every foosball_interfaces message from /echo/in/* to /echo/out/* and
serves ResetGame, so a test can check that each type crosses a process boundary intact."""

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from foosball_interfaces.msg import BallState, GameState, RodTargets
from foosball_interfaces.srv import ResetGame

RELIABLE_LATCHED = QoSProfile(
    depth=10,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
)


class InterfacesEcho(Node):
    def __init__(self) -> None:
        super().__init__('interfaces_echo')
        self._echoes = []
        for name, msg_type in (('ball', BallState), ('rod_targets', RodTargets),
                               ('game_state', GameState)):
            publisher = self.create_publisher(msg_type, f'/echo/out/{name}', RELIABLE_LATCHED)
            self._echoes.append(self.create_subscription(
                msg_type, f'/echo/in/{name}', publisher.publish, RELIABLE_LATCHED))
        self.create_service(ResetGame, '/echo/reset', self._on_reset)
        self.get_logger().info('ready')

    def _on_reset(self, request: ResetGame.Request, response: ResetGame.Response):
        response.success = request.seed % 2 == 0
        response.message = f'seed {request.seed}'
        return response


def main() -> None:
    rclpy.init()
    node = InterfacesEcho()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
