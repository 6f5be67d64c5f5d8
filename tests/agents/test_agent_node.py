"""agent_node over ROS: two agent processes play sim_node in lockstep exactly as the in-process
runner plays, and the node holds its rods safely when it has nothing (or nothing good) to act
on."""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from conftest import every_step, spin_until
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import JointState

from foosball_agents.reference import InterpolatedBlock, SimpleBlock
from foosball_core.messages import (
    ball_state_msg,
    game_state_msg,
    joint_names,
    joint_state_msg,
    stamp_from_seconds,
)
from foosball_core.table import ROD_COUNT, Team, load_table
from foosball_core.types import Phase, RodTargets
from foosball_interfaces.msg import BallState, GameState
from foosball_interfaces.msg import RodTargets as RodTargetsMsg
from foosball_sim.match import run_match

pytestmark = pytest.mark.ros

ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL, reliability=QoSReliabilityPolicy.RELIABLE)
RELIABLE = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)






def test_two_agent_nodes_play_the_in_process_game(test_node, lockstep_game, agent_node):
    seed, time_limit = 3, 5.0
    sim, balls, games = lockstep_game(seed, time_limit)
    home = agent_node('home_agent', agent='ib', team='home')
    away = agent_node('away_agent', agent='sb', team='away', seed=seed)
    spin_until(test_node, lambda: games and games[-1].phase == GameState.PHASE_FINISHED,
               timeout=120, processes=(sim, home, away))
    spin_until(test_node, lambda: every_step(balls, round(time_limit * 120)), timeout=10)

    table = load_table()
    record = run_match(InterpolatedBlock(table), SimpleBlock(table), seed, table=table,
                       time_limit=time_limit)
    final = games[-1]
    assert final.step == 600 == record.steps
    assert (final.home_score, final.away_score) == record.score
    over_ros = np.array([balls[step] for step in range(1, record.steps + 1)], dtype=np.float32)
    assert np.array_equal(over_ros, record.ball_trace)
    outputs = {}
    for team, process in (('home', home), ('away', away)):
        process.terminate()
        outputs[team] = process.communicate(timeout=10)[0]
        assert 'Traceback' not in outputs[team], outputs[team]
    assert "agent 'ib' playing home" in outputs['home']
    assert "agent 'sb' playing away" in outputs['away']


def test_agent_node_without_a_simulator_stays_alive_and_quiet(test_node, agent_node):
    received: list[RodTargetsMsg] = []
    targets = test_node.create_subscription(RodTargetsMsg, '/home/rod_targets', received.append,
                                            ALL)
    agent = agent_node('lonely_agent', agent='ib', team='home', stats_period=0.5)
    # Up (its publisher matched: on a loaded machine the start alone can take seconds), then
    # 2.5 s without a simulator.
    spin_until(test_node, lambda: targets.get_publisher_count() > 0, timeout=60,
               processes=(agent,))
    end = time.monotonic() + 2.5
    while time.monotonic() < end:
        assert agent.poll() is None, agent.stdout.read()
        rclpy.spin_once(test_node, timeout_sec=0.05)
    block = load_table().spin_presets.block
    assert all(np.all(np.asarray(m.spin) == block) for m in received)  # nothing, or holds
    agent.terminate()
    output = agent.communicate(timeout=10)[0]
    assert agent.returncode in (0, -15), output
    assert 'Traceback' not in output, output
    assert "agent 'ib' playing home" in output


def test_agent_node_holds_in_block_while_the_ball_is_invisible(test_node, agent_node):
    table = load_table()
    block = table.spin_presets.block
    home_targets: list[RodTargetsMsg] = []
    away_targets: list[RodTargetsMsg] = []
    test_node.create_subscription(RodTargetsMsg, '/home/rod_targets', home_targets.append, ALL)
    test_node.create_subscription(RodTargetsMsg, '/away/rod_targets', away_targets.append, ALL)
    ball_pub = test_node.create_publisher(BallState, '/ball', RELIABLE)
    rods_pub = test_node.create_publisher(JointState, '/rods/state', RELIABLE)
    game_pub = test_node.create_publisher(GameState, '/game/state', LATCHED)
    # Home in lockstep gets all three inputs; away reads the latest inputs and gets only balls.
    home = agent_node('home_agent', agent='sb', team='home')
    away = agent_node('away_agent', agent='ib', team='away', sync_inputs=False)

    slides = np.array([0.1, -0.05, 0.02, 0.06])
    position = np.zeros((2, 2 * ROD_COUNT))
    position[Team.HOME, :ROD_COUNT] = slides
    position[Team.HOME, ROD_COUNT:] = table.spin_presets.shoot
    names = joint_names(table)
    step = 0

    def publish_state() -> None:
        nonlocal step
        step += 1
        stamp = stamp_from_seconds(step / 120)
        # Visible=false with a position that SB would follow if it acted on it.
        ball_pub.publish(ball_state_msg(0.3, 0.6, 1.0, 0.0, stamp, visible=False))
        rods_pub.publish(joint_state_msg(names, position, np.zeros_like(position), stamp))
        game_pub.publish(game_state_msg(step, step / 120, (0, 0), Phase.PLAYING, 120.0, 10,
                                        stamp))

    deadline = time.monotonic() + 60
    while not (len(home_targets) >= 2 and len(away_targets) >= 5):
        assert time.monotonic() < deadline, 'no targets'
        for process in (home, away):
            assert process.poll() is None, process.stdout.read()
        publish_state()
        end = time.monotonic() + 0.1
        while time.monotonic() < end:
            rclpy.spin_once(test_node, timeout_sec=0.02)

    for msg in home_targets:
        assert msg.team == RodTargetsMsg.HOME
        np.testing.assert_allclose(msg.slide, slides)  # held where the rods are
        np.testing.assert_array_equal(msg.spin, np.full(ROD_COUNT, block))
        assert 1 <= msg.step <= step  # answers a published state
    for msg in away_targets:
        assert msg.team == RodTargetsMsg.AWAY
        # Away's rods are reported at 0 slide; it holds them there.
        np.testing.assert_allclose(msg.slide, np.zeros(ROD_COUNT))
        np.testing.assert_array_equal(msg.spin, np.full(ROD_COUNT, block))
    for process in (home, away):
        process.terminate()
        output = process.communicate(timeout=10)[0]
        assert 'Traceback' not in output, output
        assert 'ball not visible' in output, output


class _Raising:
    def act(self, observation):
        raise RuntimeError('broken agent')


class _Junk:
    def act(self, observation):
        return None


class _WrongShape:
    def act(self, observation):
        return RodTargets(np.zeros(3), np.zeros(ROD_COUNT))


class _NotFinite:
    def act(self, observation):
        return RodTargets(np.full(ROD_COUNT, np.nan), np.zeros(ROD_COUNT))


def test_a_failing_policy_or_bad_input_gives_hold_targets_not_an_exception(ros_domain):
    from foosball_agents.agent_node import AgentNode

    table = load_table()
    rclpy.init(domain_id=ros_domain)
    node = None
    try:
        node = AgentNode()  # sb, home, synchronised inputs
        published: list[RodTargetsMsg] = []
        node.targets_pub.publish = published.append
        position = np.zeros((2, 2 * ROD_COUNT))
        slides = np.array([0.05, -0.1, 0.03, 0.02])
        position[Team.HOME, :ROD_COUNT] = slides
        names = joint_names(table)
        for step, policy in enumerate((_Raising(), _Junk(), _WrongShape(), _NotFinite()),
                                      start=1):
            node.policy = policy
            stamp = stamp_from_seconds(step / 120)
            node._on_ball(ball_state_msg(0.5, 0.2, 1.0, 0.0, stamp))
            node._on_rods(joint_state_msg(names, position, np.zeros_like(position), stamp))
            node._on_game(game_state_msg(step, step / 120, (0, 0), Phase.PLAYING, 120.0, 10,
                                         stamp))
            assert len(published) == step
            msg = published[-1]
            assert msg.step == step
            np.testing.assert_allclose(msg.slide, slides)
            np.testing.assert_array_equal(msg.spin, np.full(ROD_COUNT, table.spin_presets.block))
        # The same state again (sim_node republishes while it waits): the same answer again.
        node._on_game(game_state_msg(4, 4 / 120, (0, 0), Phase.PLAYING, 120.0, 10,
                                     stamp_from_seconds(4 / 120)))
        assert published[-1] is published[-2]
        # /rods/state lacking our joints: hold where the rods were last sent.
        stamp = stamp_from_seconds(5 / 120)
        node._on_ball(ball_state_msg(0.5, 0.2, 1.0, 0.0, stamp))
        node._on_rods(joint_state_msg(names[:8], position[:1], np.zeros((1, 8)), stamp))
        node._on_game(game_state_msg(5, 5 / 120, (0, 0), Phase.PLAYING, 120.0, 10, stamp))
        np.testing.assert_allclose(published[-1].slide, slides)
        # And a working policy acts again.
        node.policy = SimpleBlock(table)
        stamp = stamp_from_seconds(6 / 120)
        node._on_ball(ball_state_msg(0.5, 0.2, 1.0, 0.0, stamp))
        node._on_rods(joint_state_msg(names, position, np.zeros_like(position), stamp))
        node._on_game(game_state_msg(6, 6 / 120, (0, 0), Phase.PLAYING, 120.0, 10, stamp))
        assert not np.allclose(published[-1].slide, slides)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
