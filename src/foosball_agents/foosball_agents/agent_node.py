"""agent_node: one executable hosting any registered agent (foosball_agents.registry).

Subscribes /ball, /rods/state and /game/state, publishes /<team>/rod_targets stamped with the
step the targets answer. The same node drives sim_node or, on the real table, bridge_node.

    ros2 run foosball_agents agent_node --ros-args -r __node:=home_agent \
        -p agent:=ib -p team:=home

Parameters:
- agent (str, 'sb'): a name of registry.AGENT_NAMES.
- team (str, 'home'): 'home' or 'away'.
- agent_config (str, ''): the agent's YAML; '' is config/agents/<agent>.yaml.
- checkpoint (str, ''): for agents 'dqn' and 'learned', the trained networks to play
  (overrides the agent_config's checkpoint; a relative path is looked up in the working
  directory, then in the project root).
- seed (int, 0): the agent's random seed.
- table_config (str, ''): the table description; '' is config/table.yaml.
- sync_inputs (bool, true): act only when /ball, /rods/state and /game/state carry the same
  stamp, as sim_node publishes them in lockstep (deterministic); when the state is published
  again unchanged, the answer is repeated. false: act on every new /ball with the latest of
  the others (the real table, where /game/state may be missing: the step is then a counter
  and the scores 0). The answer's step is then the ball's: the step whose /game/state has
  the ball's stamp (the tracker's /ball is a frame or so behind sim_node's state), so that
  targets name the frame they answer (`foosball bench latency` follows a frame by it).
  /ball is then taken with a queue of one: behind, the agent answers the newest frame.
- wait_subscribers (int, 0): with sync_inputs, answer no state before this many subscribers
  (sim_node, and the recorder when recording) are matched on /<team>/rod_targets, so that a
  recording has the team's answer to every step from step 0; sim_node publishes an unanswered
  state again, so waiting loses no step. The launch files set it.
- table_state (bool, false): with sync_inputs, read a step from sim_node's /table/state (ball,
  game state and joints in one message) instead of /ball, /rods/state and /game/state: one
  message per step instead of three. sim_match sets it; with a camera (sim_pipeline) the ball
  is the tracker's, so the three topics.
- decision_deadline (float, 0.005): reading the latest inputs (sync_inputs false), the
  seconds of wall clock a planner's decision may start new work in (EA and RHEA
  generations, Coordinate Search's rods: foosball_agents.planners); the rest of the 8.3 ms
  frame is for the work under way and the answer's way out. 0 turns it off; in lockstep it
  is never applied, so seeded games stay bit-identical.
- stats_period (float, 5.0): seconds (wall clock, also under use_sim_time) between logs of
  the decision times (p50/p99/max, count); 0 turns them off.
- use_sim_time (bool, false; ROS's own): the node clock follows /clock. In lockstep
  (sync_inputs) an answer is stamped with the simulated time of the state it answers,
  exactly, whatever the clock; reading the latest inputs it is stamped with the node clock
  when the agent decided. The launch files set use_sim_time where sim_node is the clock and
  the agents read the latest inputs or the tracker's ball (sim_pipeline, table_dry_run), so
  that every stamp in a bag of the game has sim_node's time base.

Safe defaults: while the ball is invisible, before /rods/state arrived, or when the policy
raises or returns unusable targets, the node publishes hold targets (the current slides,
BLOCK spin) and warns (throttled). No exception leaves a callback.
Give each instance its own node name (-r __node:=home_agent) when two run at once.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState

from foosball_agents.registry import agent_config_path, load_agent_params, make_agent
from foosball_core.messages import (
    ObservationBuilder,
    joint_names,
    rod_targets_msg,
    stamp_seconds,
)
from foosball_core.node_runner import FoosballNode, qos_profile, run_node
from foosball_core.table import ROD_COUNT, Team, load_table
from foosball_core.topics import BALL, GAME_STATE, RODS_STATE, TABLE_STATE, rod_targets_topic
from foosball_core.types import Observation, RodTargets
from foosball_interfaces.msg import BallState, GameState, TableState
from foosball_interfaces.msg import RodTargets as RodTargetsMsg

DECISION_BUDGET = 1.0 / 120.0  # one camera frame (design brief)
DECISION_DEADLINE = 0.005  # s a planner may start new work in, reading the latest inputs


class AgentNode(FoosballNode):
    """Feeds one team's observations to a registered policy and publishes its targets."""

    def __init__(self) -> None:
        super().__init__('agent_node')
        self.declare_parameter('agent', 'sb')
        self.declare_parameter('team', 'home')
        self.declare_parameter('agent_config', '')
        self.declare_parameter('checkpoint', '')
        self.declare_parameter('seed', 0, ParameterDescriptor(dynamic_typing=True))  # or '0'
        self.declare_parameter('table_config', '')
        self.declare_parameter('sync_inputs', True)
        self.declare_parameter('wait_subscribers', 0, ParameterDescriptor(dynamic_typing=True))
        self.declare_parameter('table_state', False)
        self.declare_parameter('decision_deadline', DECISION_DEADLINE,
                               ParameterDescriptor(dynamic_typing=True))
        self.declare_parameter('stats_period', 5.0,
                               ParameterDescriptor(dynamic_typing=True))  # 5 or 5.0

        team_name = str(self._param('team')).lower()
        if team_name not in ('home', 'away'):
            raise ValueError(f"parameter team must be 'home' or 'away', not {team_name!r}")
        self.team = Team[team_name.upper()]
        self.agent = self._param('agent')
        config_path = self._param('agent_config') or None
        self.seed = int(self._param('seed'))
        self.sync_inputs = bool(self._param('sync_inputs'))
        self.wait_subscribers = int(self._param('wait_subscribers'))
        self.table_state = self.sync_inputs and bool(self._param('table_state'))
        stats_period = float(self._param('stats_period'))

        self.table = load_table(self._param('table_config') or None)
        self.params = load_agent_params(self.agent, config_path)
        checkpoint = str(self._param('checkpoint'))
        if checkpoint:
            self.params['checkpoint'] = checkpoint  # make_agent rejects it for other agents
        self.policy = make_agent(self.agent, self.table, self.params, seed=self.seed)
        deadline = float(self._param('decision_deadline'))
        if not self.sync_inputs and deadline > 0.0 and hasattr(self.policy, 'deadline'):
            self.policy.deadline = deadline  # real time: bounded decisions (docstring)
        self.builder = ObservationBuilder(self.table, self.team)
        self._block = self.table.spin_presets.block
        self.targets = RodTargets.hold(spin=self._block)
        self._game: GameState | None = None  # the latest real /game/state
        self._answered_stamp = None  # sync_inputs: the state stamp last answered
        self._last_answer: RodTargetsMsg | None = None
        self._decisions = 0  # sync_inputs false without /game/state: the step counter
        self._decision_times: list[float] = []
        self._last_decision_time = 0.0  # seconds the policy took for the latest answer

        targets = rod_targets_topic(self.team)
        self.targets_pub = self.create_publisher(RodTargetsMsg, targets.name,
                                                 qos_profile(targets))
        # Reading the latest inputs, a ball that waited behind others is worthless: a queue of
        # one, so a late agent answers the newest frame instead of working through old ones.
        if self.table_state:  # a lockstep step in one message
            self._joint_names = joint_names(self.table)
            self.create_subscription(TableState, TABLE_STATE.name, self._on_table_state,
                                     qos_profile(TABLE_STATE))
        else:
            self.create_subscription(BallState, BALL.name, self._on_ball,
                                     qos_profile(BALL, depth=None if self.sync_inputs else 1))
            self.create_subscription(JointState, RODS_STATE.name, self._on_rods,
                                     qos_profile(RODS_STATE))
            self.create_subscription(GameState, GAME_STATE.name, self._on_game,
                                     qos_profile(GAME_STATE))
        if stats_period > 0.0:
            self._stats_period = stats_period
            # Decision times are wall-clock figures: a steady timer, whatever the node clock.
            self.create_timer(stats_period, self._log_stats,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))

        config = self.policy.config if hasattr(self.policy, 'config') else self.params
        source = config_path or agent_config_path(self.agent)
        source = source if Path(source).is_file() else 'the defaults (no config file)'
        self.get_logger().info(
            f'agent {self.agent!r} playing {self.team.label}, seed {self.seed}, '
            f'{"lockstep (synchronised inputs)" if self.sync_inputs else "latest inputs"}; '
            f'params {config} from {source}')

    # --- inputs ---------------------------------------------------------------------------

    def _on_ball(self, msg: BallState) -> None:
        self.builder.ball = msg
        if self.sync_inputs:
            self._answer_synchronized(repeat=False)
        else:
            self._answer_latest()

    def _on_rods(self, msg: JointState) -> None:
        self.builder.joints = msg
        if self.sync_inputs:
            self._answer_synchronized(repeat=False)

    def _on_game(self, msg: GameState) -> None:
        self._game = msg
        self.builder.game = msg
        if self.sync_inputs:
            self._answer_synchronized(repeat=True)

    def _on_table_state(self, msg: TableState) -> None:
        self.builder.ball = msg.ball
        self.builder.joints = _Joints(msg.game.header, self._joint_names, msg.position,
                                      msg.velocity)
        self._game = msg.game
        self.builder.game = msg.game
        self._answer_synchronized(repeat=True)

    def _answer_synchronized(self, repeat: bool) -> None:
        """Answer each state once all three inputs carry its stamp; a state published again
        (sim_node does so while it waits) gets the same answer again."""
        if not self.builder.synchronized:
            return
        stamp = self.builder.game.header.stamp
        if stamp == self._answered_stamp:
            if repeat and self._last_answer is not None:
                self.targets_pub.publish(self._last_answer)
            return
        if self.wait_subscribers and not self._subscribers_matched():
            return
        self._answered_stamp = stamp
        self._decide(int(self.builder.game.step), stamp)

    def _subscribers_matched(self) -> bool:
        """Whether wait_subscribers readers of our targets are matched (checked until they
        are, then never again: a reader that leaves later must not stop the game)."""
        matched = self.targets_pub.get_subscription_count()
        if matched < self.wait_subscribers:
            self._warn('subscribers', f'{matched} of {self.wait_subscribers} subscribers of '
                                      f'{self.targets_pub.topic_name} matched: not answering yet')
            return False
        self.wait_subscribers = 0
        return True

    def _answer_latest(self) -> None:
        """Answer every /ball with the latest rods and game state (or a step counter); the
        answer's step is the ball's."""
        self._decisions += 1
        if self._game is None:
            self.builder.game = GameState(step=self._decisions, phase=GameState.PHASE_PLAYING)
            self.builder.game.header.stamp = self.builder.ball.header.stamp
            self._decide(self._decisions)
        else:
            self._decide(self._ball_step())

    def _ball_step(self) -> int:
        """The step of the latest /ball: the latest /game/state's step less the frames the
        ball is behind it (a ball a frame ahead of a late /game/state counts too). Stamps more
        than a second apart are not one clock: the game state's step then."""
        game = self._game
        lag = (stamp_seconds(game.header.stamp) - stamp_seconds(self.builder.ball.header.stamp))
        if abs(lag) > 1.0:
            return int(game.step)
        return max(0, int(game.step) - round(lag * self.table.physics.rate))

    # --- deciding -------------------------------------------------------------------------

    def _decide(self, step: int, stamp=None) -> None:
        """Targets for the current inputs, hold targets whenever they cannot be had; stamped
        `stamp` (lockstep: the answered state's simulated time), else the node clock."""
        targets = None
        observation = None
        self._last_decision_time = 0.0  # stays 0 when the rods are held without deciding
        try:
            if self.builder.joints is None:
                self._warn('no rods', f'no {RODS_STATE.name} yet: holding the rods')
            else:
                observation = self.builder.observation(self.targets)
                if not observation.ball_visible:
                    self._warn('invisible', 'ball not visible: holding the rods in BLOCK')
                else:
                    targets = self._act(observation)
        except Exception as error:  # a malformed input must not stop the node
            self._warn(('input', type(error).__name__),
                       f'cannot build an observation, holding the rods: {error!r}')
        if targets is None:
            targets = self._hold(observation)
        self.targets = targets
        if stamp is None:
            stamp = self.get_clock().now().to_msg()
        self._last_answer = rod_targets_msg(self.team, step, targets, stamp,
                                            self._last_decision_time)
        self.targets_pub.publish(self._last_answer)

    def _act(self, observation: Observation) -> RodTargets | None:
        """The policy's targets, or None (with a warning) if it raises or returns junk."""
        started = time.perf_counter()
        try:
            result = self.policy.act(observation)
        except Exception as error:
            self._warn(('policy', type(error).__name__),
                       f'agent {self.agent!r} raised {error!r}: holding the rods')
            return None
        finally:
            self._last_decision_time = time.perf_counter() - started
            self._decision_times.append(self._last_decision_time)
        try:
            slide = np.asarray(result.slide, dtype=float)
            spin = np.asarray(result.spin, dtype=float)
        except (AttributeError, TypeError, ValueError) as error:
            self._warn('policy output', f'agent {self.agent!r} returned {result!r} '
                       f'({error!r}): holding the rods')
            return None
        if slide.shape != (ROD_COUNT,) or spin.shape != (ROD_COUNT,) or not (
                np.isfinite(slide).all() and np.isfinite(spin).all()):
            self._warn('policy output', f'agent {self.agent!r} returned unusable targets '
                       f'slide={slide.tolist()} spin={spin.tolist()}: holding the rods')
            return None
        return RodTargets(slide, spin)

    def _hold(self, observation: Observation | None) -> RodTargets:
        """The rods where they are (or where they were sent, without feedback), in BLOCK."""
        slide = observation.own.slide if observation is not None else self.targets.slide
        slide = np.asarray(slide, dtype=float).copy()
        if slide.shape != (ROD_COUNT,) or not np.isfinite(slide).all():
            slide = np.zeros(ROD_COUNT)
        return RodTargets.hold(slide, spin=self._block)

    def _log_stats(self) -> None:
        times, self._decision_times = self._decision_times, []
        if not times:
            return
        ms = np.asarray(times) * 1e3
        p50, p99 = np.percentile(ms, [50, 99])
        over = int((ms > DECISION_BUDGET * 1e3).sum())
        self.get_logger().info(
            f'{len(ms)} decisions in {self._stats_period:g} s: p50 {p50:.3f} ms, '
            f'p99 {p99:.3f} ms, max {ms.max():.3f} ms, {over} over the '
            f'{DECISION_BUDGET * 1e3:.1f} ms frame budget')


@dataclass
class _Joints:
    """What ObservationBuilder reads of a sensor_msgs/JointState, from a /table/state."""

    header: object
    name: list[str]
    position: object
    velocity: object


def main(args=None) -> None:
    run_node(AgentNode, args=args)


if __name__ == '__main__':
    main()
