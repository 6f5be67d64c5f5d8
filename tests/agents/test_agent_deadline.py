"""agent_node bounds its agent's decisions by `decision_deadline` only when it reads the latest
inputs (the real table); in lockstep the agent plays unbounded, so seeded games stay
bit-identical (docs/agents.md)."""

from __future__ import annotations

import pytest
import rclpy

from foosball_agents.agent_node import AgentNode

pytestmark = pytest.mark.ros


@pytest.mark.parametrize(('sync_inputs', 'deadline', 'expected'), [
    ('true', 0.005, None),  # lockstep: never bounded
    ('false', 0.005, 0.005),  # the real table: bounded
    ('false', 0.0, None),  # switched off
])
def test_the_deadline_is_set_only_when_reading_the_latest_inputs(ros_domain, sync_inputs,
                                                                  deadline, expected):
    rclpy.init(args=['--ros-args', '-p', 'agent:=ea', '-p', f'sync_inputs:={sync_inputs}',
                     '-p', f'decision_deadline:={deadline}'])
    try:
        node = AgentNode()
        try:
            assert node.policy.deadline == expected
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
