"""sim_node: the simulated table on ROS 2.

Publishes /ball (or /ball/truth when the synthetic camera is on), /rods/state, /game/state,
/clock and, with the camera, /camera/image_raw and /camera/camera_info; consumes
/home/rod_targets and /away/rod_targets; serves /game/reset.

Clock modes (parameter `mode`):
- lockstep: state of step k is published, and the game advances once every active team has
  answered step k, or after `lockstep_timeout` seconds (with a warning). Deterministic.
- realtime: a 120 Hz wall-clock timer applies the latest targets, as on the hardware.
"""

from __future__ import annotations

import time

from rcl_interfaces.msg import ParameterDescriptor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState

from foosball_core.messages import (
    InvalidTargetsError,
    ball_state_msg,
    game_state_msg,
    joint_names,
    joint_state_msg,
    out_of_range,
    rod_targets_from_msg,
    stamp_from_seconds,
)
from foosball_core.node_runner import FoosballNode, qos_profile, run_node, spin_until
from foosball_core.table import Team, load_table
from foosball_core.topics import (
    BALL,
    BALL_TRUTH,
    CAMERA_IMAGE,
    CAMERA_INFO,
    CLOCK,
    GAME_RESET,
    GAME_STATE,
    RODS_STATE,
    rod_targets_topic,
)
from foosball_core.types import Phase
from foosball_interfaces.msg import BallState, GameState
from foosball_interfaces.msg import RodTargets as RodTargetsMsg
from foosball_interfaces.srv import ResetGame
from foosball_sim.game import Game

REPUBLISH_PERIOD = 0.5  # lockstep: seconds before an unanswered state is published again


class SimNode(FoosballNode):
    """Runs a Game and exchanges its state and the teams' targets over topics."""

    def __init__(self) -> None:
        super().__init__('sim_node')
        self.declare_parameter('table_config', '')
        self.declare_parameter('seed', 0)
        self.declare_parameter('mode', 'lockstep')
        # Numbers accept ints and floats alike (`-p time_limit:=30` as well as 30.0).
        number = ParameterDescriptor(dynamic_typing=True)
        self.declare_parameter('time_limit', 0.0, number)  # 0: the table's default
        self.declare_parameter('goal_limit', 0, number)  # 0: the table's default
        self.declare_parameter('active_teams', ['home', 'away'])
        self.declare_parameter('lockstep_timeout', 1.0, number)
        self.declare_parameter('startup_timeout', 60.0, number)
        self.declare_parameter('camera_enabled', False)
        self.declare_parameter('camera_config', '')
        self.declare_parameter('shutdown_when_finished', False)

        self.table = load_table(self._param('table_config') or None)
        self.mode = self._param('mode')
        if self.mode not in ('lockstep', 'realtime'):
            raise ValueError(f"parameter mode must be 'lockstep' or 'realtime', not {self.mode!r}")
        self.game = Game.with_limits(self.table, self._param('seed'),
                                     float(self._param('time_limit')) or None,
                                     int(self._param('goal_limit')) or None)
        self.active_teams = [Team[name.upper()] for name in self._param('active_teams')]
        self.lockstep_timeout = float(self._param('lockstep_timeout'))
        self.startup_timeout = float(self._param('startup_timeout'))
        self.shutdown_when_finished = self._param('shutdown_when_finished')
        self.finished_event = False  # set once the game ended and shutdown is requested
        self._names = joint_names(self.table)
        self._answered: set[Team] = set()
        self._steps_before = 0  # steps of previous games, so /clock never runs backwards
        self._state_published_at = time.monotonic()
        self._step_started_at = time.monotonic()

        self.camera = None
        self._camera_step = None
        ball_topic = BALL
        if self._param('camera_enabled'):
            from foosball_sim.camera import SyntheticCamera, load_camera_config

            config = load_camera_config(self._param('camera_config') or None)
            self.camera = SyntheticCamera(self.table, config, seed=self._param('seed'))
            ball_topic = BALL_TRUTH
            self.image_pub = self.create_publisher(Image, CAMERA_IMAGE.name,
                                                   qos_profile(CAMERA_IMAGE))
            self.info_pub = self.create_publisher(CameraInfo, CAMERA_INFO.name,
                                                  qos_profile(CAMERA_INFO))
        self.ball_pub = self.create_publisher(BallState, ball_topic.name, qos_profile(ball_topic))
        self.rods_pub = self.create_publisher(JointState, RODS_STATE.name, qos_profile(RODS_STATE))
        self.game_pub = self.create_publisher(GameState, GAME_STATE.name, qos_profile(GAME_STATE))
        self.clock_pub = self.create_publisher(Clock, CLOCK.name, qos_profile(CLOCK))
        for team in Team:
            targets = rod_targets_topic(team)
            self.create_subscription(
                RodTargetsMsg, targets.name,
                lambda msg, team=team: self._on_targets(team, msg), qos_profile(targets))
        self.create_service(ResetGame, GAME_RESET.name, self._on_reset)
        if self.mode == 'realtime':
            self.create_timer(self.game.dt, self._advance)
        else:
            self.create_timer(0.01, self._check_lockstep_timeout)
        self._publish_state()
        self.get_logger().info(
            f'{self.mode} game, seed {self.game.seed}, {self.game.rules.time_limit:g} s or '
            f'{self.game.rules.goal_limit} goals, waiting for '
            f'{[t.label for t in self.active_teams]}; ball on {ball_topic.name}'
            + (', camera on' if self.camera else ''))

    # --- inputs ---------------------------------------------------------------------------

    def _on_targets(self, team: Team, msg: RodTargetsMsg) -> None:
        """Validate and hold a team's targets; in lockstep, count its answer."""
        try:
            targets = rod_targets_from_msg(msg, team)
        except InvalidTargetsError as problem:
            self._warn((team, problem.kind),
                       f'rejected {team.label} targets, holding the last valid ones: {problem}')
            return
        problems = out_of_range(self.table, targets)
        if problems:
            self._warn((team, 'clamped'), f'{team.label} targets clamped: {"; ".join(problems)}')
        self.game.set_targets(team, targets)
        if self.mode == 'lockstep' and msg.step == self.game.step_count:
            self._answered.add(team)
            if all(t in self._answered for t in self.active_teams):
                self._advance()

    def _check_lockstep_timeout(self) -> None:
        """Step without the silent teams once they have had lockstep_timeout to answer;
        meanwhile republish the state now and then for agents that joined late."""
        if self.game.finished:
            return
        now = time.monotonic()
        limit = self.startup_timeout if self.game.step_count == 0 else self.lockstep_timeout
        if now - self._step_started_at >= limit:
            silent = [t.label for t in self.active_teams if t not in self._answered]
            self._warn(('silent', *silent),
                       f'step {self.game.step_count}: no targets from {silent} within '
                       f'{limit:g} s, stepping with their last targets')
            self._advance()
        elif now - self._state_published_at >= REPUBLISH_PERIOD:
            self._publish_state()

    def _on_reset(self, request: ResetGame.Request, response: ResetGame.Response):
        self._steps_before += self.game.step_count
        self.game.reset(int(request.seed))
        if self.camera is not None:
            self.camera.reset(int(request.seed))
        self._answered.clear()
        self._step_started_at = time.monotonic()
        self._publish_state()
        response.success = True
        response.message = f'game reset with seed {request.seed}'
        self.get_logger().info(response.message)
        return response

    # --- stepping -------------------------------------------------------------------------

    def _advance(self) -> None:
        """Step the game once and publish the new state."""
        if self.game.finished:
            return
        result = self.game.step()
        self._answered.clear()
        self._step_started_at = time.monotonic()
        if result.scorer is not None:
            home, away = self.game.score
            self.get_logger().info(f'goal for {result.scorer.label} at '
                                   f'{self.game.elapsed:.2f} s: {home}:{away}')
        self._publish_state()
        if result.phase == Phase.FINISHED:
            home, away = self.game.score
            self.get_logger().info(f'game finished after {self.game.elapsed:.2f} s: '
                                   f'{home}:{away}')
            if self.shutdown_when_finished:
                self.finished_event = True

    def _publish_state(self) -> None:
        """Publish the state of the current step: clock first, then ball, rods and game."""
        game = self.game
        stamp = stamp_from_seconds((self._steps_before + game.step_count) * game.dt)
        self.clock_pub.publish(Clock(clock=stamp))
        x, y, vx, vy = game.physics.ball_state()
        self.ball_pub.publish(ball_state_msg(x, y, vx, vy, stamp))
        self.rods_pub.publish(joint_state_msg(self._names, game.physics.joint_position,
                                              game.physics.joint_velocity, stamp))
        if self.camera is not None:
            self._publish_camera(game.step_count, stamp)
        self.game_pub.publish(game_state_msg(
            game.step_count, game.elapsed, game.score, game.phase, game.rules.time_limit,
            game.rules.goal_limit, stamp))
        self._state_published_at = time.monotonic()

    def _publish_camera(self, step: int, stamp) -> None:
        """One camera frame per simulation step (a republished state reuses its frame, so the
        camera's latency queue and noise advance once per step)."""
        if self._camera_step == (self._steps_before, step):
            self.image_pub.publish(self._image)
            self.info_pub.publish(self._camera_info)
            return
        frame = self.camera.capture(self.game.physics)
        height, width = frame.shape[:2]
        image = Image(height=height, width=width, encoding='bgr8', is_bigendian=0,
                      step=width * 3, data=frame.tobytes())
        image.header.stamp = stamp
        image.header.frame_id = 'camera'
        info = CameraInfo(height=height, width=width)
        info.header = image.header
        self.image_pub.publish(image)
        self.info_pub.publish(info)
        self._camera_step, self._image, self._camera_info = (self._steps_before, step), image, info


def main(args=None) -> None:
    # Once the game is over (shutdown_when_finished), spin 0.5 s more so that subscribers
    # receive the final state before the process goes away.
    run_node(SimNode, args=args, spin=spin_until(lambda node: node.finished_event))


if __name__ == '__main__':
    main()
