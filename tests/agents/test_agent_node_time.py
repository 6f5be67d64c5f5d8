"""agent_node's time base: under use_sim_time (as the launch files start it beside sim_node)
its RodTargets carry sim_node's time, in lockstep exactly the answered state's; reading the
latest inputs, an answer names the step of the ball it answers."""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from conftest import spin_until
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

from foosball_core.messages import (
    ball_state_msg,
    game_state_msg,
    joint_names,
    joint_state_msg,
    stamp_from_seconds,
)
from foosball_core.table import ROD_COUNT, load_table
from foosball_core.types import Phase
from foosball_interfaces.msg import GameState
from foosball_interfaces.msg import RodTargets as RodTargetsMsg

ALL = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL, reliability=QoSReliabilityPolicy.RELIABLE)


@pytest.mark.ros
def test_rod_targets_carry_sim_nodes_time_in_lockstep(test_node, lockstep_game, agent_node):
    targets: dict[str, list[RodTargetsMsg]] = {'home': [], 'away': []}
    subscriptions = [
        test_node.create_subscription(RodTargetsMsg, f'/{team}/rod_targets', received.append,
                                      ALL)
        for team, received in targets.items()]
    # The agents first, matched with our subscriptions: a lockstep game of 2 s may be over
    # before a late discovery would match them (a loaded CI machine once missed every answer).
    home = agent_node('home_agent', agent='ib', team='home', use_sim_time=True)
    away = agent_node('away_agent', agent='sb', team='away', use_sim_time=True)
    spin_until(test_node, lambda: all(s.get_publisher_count() for s in subscriptions),
               timeout=60, processes=(home, away))
    sim, _, games = lockstep_game(seed=5, time_limit=2.0,
                                  wait_for=['test_observer subscribes /ball /game/state'])
    spin_until(test_node, lambda: games and games[-1].phase == GameState.PHASE_FINISHED,
               timeout=120, processes=(sim, home, away))
    # Answers still in flight come in a moment later. Which step each team answered last is
    # not known: on a loaded machine sim_node may have stepped past a slow team
    # (lockstep_timeout), and an agent answers only the newest state. So wait until no
    # answer has come for a second (10 s at most).
    quiet_since, count, deadline = time.monotonic(), 0, time.monotonic() + 10.0
    while time.monotonic() - quiet_since < 1.0 and time.monotonic() < deadline:
        rclpy.spin_once(test_node, timeout_sec=0.05)
        if sum(map(len, targets.values())) != count:
            quiet_since, count = time.monotonic(), sum(map(len, targets.values()))
    assert all(targets.values()), 'a team never answered'
    dt = load_table().physics.dt
    for team, received in targets.items():
        wrong = [(m.step, m.header.stamp.sec, m.header.stamp.nanosec) for m in received
                 if m.header.stamp != stamp_from_seconds(m.step * dt)]
        assert not wrong, f'{team}: RodTargets not stamped with their step\'s sim time: ' \
                          f'{wrong[:5]}'


def test_latest_inputs_answer_the_balls_step(ros_domain):
    from foosball_agents.agent_node import AgentNode

    table = load_table()
    rclpy.init(args=['--ros-args', '-p', 'sync_inputs:=false', '-p', 'agent:=ib'],
               domain_id=ros_domain)
    node = None
    try:
        node = AgentNode()
        published: list[RodTargetsMsg] = []
        node.targets_pub.publish = published.append
        position = np.zeros((2, 2 * ROD_COUNT))
        names = joint_names(table)

        def ball(step: int):
            node._on_ball(ball_state_msg(0.5, 0.3, 1.0, 0.0, stamp_from_seconds(step / 120)))
            return published[-1].step

        node._on_rods(joint_state_msg(names, position, np.zeros_like(position),
                                      stamp_from_seconds(0.0)))
        assert (ball(3), ball(4)) == (1, 2)  # no /game/state: a counter
        node._on_game(game_state_msg(10, 10 / 120, (0, 0), Phase.PLAYING, 120.0, 10,
                                     stamp_from_seconds(10 / 120)))
        # The tracker's ball lags sim_node's state, or is a frame ahead of a late state.
        assert [ball(8), ball(10), ball(11)] == [8, 10, 11]
        # Stamps of another clock (more than a second apart): the game state's step.
        assert ball(10 + 600) == 10
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
