"""Physics of the simulated table: rod limits, containment, and the three spin presets."""

from __future__ import annotations

import numpy as np
import pytest

from foosball_core.joints import JointController
from foosball_core.table import ROD_COUNT, Team, load_table
from foosball_core.types import RodTargets
from foosball_sim.game import Game
from foosball_sim.physics import TablePhysics


@pytest.fixture(scope='module')
def table():
    return load_table()


def lift_all(physics: TablePhysics, table) -> None:
    for team in Team:
        physics.set_joints(team, np.zeros(ROD_COUNT), np.full(ROD_COUNT, table.spin_presets.avoid))
        physics.set_targets(team, np.zeros(ROD_COUNT),
                            np.full(ROD_COUNT, table.spin_presets.avoid))


def lower_rod(physics: TablePhysics, table, team: Team, rod: int, spin: float) -> None:
    slide = np.zeros(ROD_COUNT)
    spins = np.full(ROD_COUNT, table.spin_presets.avoid)
    spins[rod] = spin
    physics.set_joints(team, slide, spins)
    physics.set_targets(team, slide, spins)


def run(physics: TablePhysics, seconds: float) -> np.ndarray:
    return np.array([physics.step() for _ in range(round(seconds / physics.dt))])


def test_controller_respects_speed_and_acceleration_limits():
    dt = 1 / 120
    controller = JointController(np.array([2.0, 25.0]), np.array([40.0, 1500.0]), dt)
    rng = np.random.default_rng(3)
    position, velocity = np.zeros(2), np.zeros(2)
    for step in range(2000):
        if step % 25 == 0:
            target = rng.uniform([-0.2, -1.5], [0.2, 1.5])
        before = velocity.copy()
        controller.step(position, velocity, target)
        assert np.all(np.abs(velocity) <= controller.max_speed + 1e-9)
        assert np.all(np.abs(velocity - before) <= controller.max_acceleration * dt + 1e-9)


def test_controller_reaches_target_over_several_steps_and_stops():
    controller = JointController(np.array([2.0]), np.array([40.0]), 1 / 120)
    position, velocity = np.zeros(1), np.zeros(1)
    steps = 0
    while not (position[0] == 0.2 and velocity[0] == 0.0):
        controller.step(position, velocity, np.array([0.2]))
        steps += 1
        assert steps < 120, 'never settled'
    # 0.2 m at 40 m/s^2 needs at least 2 * sqrt(0.2 / 40) s = 0.141 s = 17 steps.
    assert steps >= 17


def test_targets_are_clamped_to_travel_and_spin_limits(table):
    physics = TablePhysics(table)
    physics.set_targets(Team.HOME, np.full(ROD_COUNT, 5.0), np.full(ROD_COUNT, 9.0))
    for _ in range(240):
        physics.step()
    slide = physics.joint_position[Team.HOME, :ROD_COUNT]
    spin = physics.joint_position[Team.HOME, ROD_COUNT:]
    np.testing.assert_allclose(slide, table.slide_travel)
    np.testing.assert_allclose(spin, table.limits.spin_max)
    # The outermost foot stays inside the walls at full travel.
    for rod in range(ROD_COUNT):
        feet_y = physics.foot_positions(Team.HOME, rod)[:, 1]
        assert feet_y.max() + table.player.width / 2 <= table.field.width + 1e-9
        assert feet_y.min() - table.player.width / 2 >= -1e-9


@pytest.mark.parametrize(('slide', 'spin'), [
    ([0.1, 9.0, -9.0, 0.0], (0.3, 9.0, -9.0, 0.0)),  # plain sequences
    (np.array([0.1, 9.0, -9.0, 0.0], dtype=np.float32), np.full(ROD_COUNT, 0.3)),
    (np.linspace(-0.4, 0.4, 2 * ROD_COUNT)[::2], np.zeros(ROD_COUNT)),  # a strided view
    (0.05, -0.2),  # one value for every rod
])
def test_targets_of_any_vector_form_are_clamped_alike(table, slide, spin):
    physics = TablePhysics(table)
    physics.set_targets(Team.AWAY, slide, spin)
    low = np.concatenate([-table.slide_travel, np.full(ROD_COUNT, table.limits.spin_min)])
    high = np.concatenate([table.slide_travel, np.full(ROD_COUNT, table.limits.spin_max)])
    wanted = np.concatenate([np.broadcast_to(np.asarray(value, dtype=float), ROD_COUNT)
                             for value in (slide, spin)])
    np.testing.assert_array_equal(physics.joint_target[Team.AWAY], np.clip(wanted, low, high))
    np.testing.assert_array_equal(physics.joint_target[Team.HOME], 0.0)


def test_targets_without_one_value_per_rod_are_refused(table):
    physics = TablePhysics(table)
    for slide in (np.zeros(ROD_COUNT - 1), np.zeros(ROD_COUNT + 1), [0.0, 0.0]):
        with pytest.raises(ValueError):
            physics.set_targets(Team.HOME, slide, np.zeros(ROD_COUNT))
    np.testing.assert_array_equal(physics.joint_target, 0.0)


def test_positive_slide_moves_each_team_to_its_own_left(table):
    physics = TablePhysics(table)
    for team in Team:
        physics.set_joints(team, np.full(ROD_COUNT, 0.05), np.zeros(ROD_COUNT))
    centre = table.field.width / 2
    assert physics.foot_positions(Team.HOME, 0)[0, 1] > centre
    assert physics.foot_positions(Team.AWAY, 0)[0, 1] < centre


@pytest.mark.parametrize('team', list(Team))
def test_block_stops_a_ball_rolled_at_a_player(table, team):
    physics = TablePhysics(table)
    lift_all(physics, table)
    rod = 1  # defense
    lower_rod(physics, table, team, rod, table.spin_presets.block)
    rod_x = table.rod_x(team, rod)
    foot_y = physics.foot_positions(team, rod)[0, 1]
    forward = 1.0 if team == Team.HOME else -1.0
    # Rolled at the rod from in front (from the opponent's side).
    physics.set_ball(rod_x + forward * 0.25, foot_y, -forward * 2.0, 0.0)
    trace = run(physics, 0.5)
    past = (trace[:, 0] - rod_x) * forward
    assert past.min() > 0, 'the ball went through a blocking foot'
    assert trace[-1, 2] * forward > 0, 'the ball did not bounce back'


@pytest.mark.parametrize('team', list(Team))
def test_avoid_lets_the_ball_pass_under(table, team):
    physics = TablePhysics(table)
    lift_all(physics, table)
    rod = 1
    lower_rod(physics, table, team, rod, table.spin_presets.avoid)
    rod_x = table.rod_x(team, rod)
    foot_y = physics.foot_positions(team, rod)[0, 1]
    forward = 1.0 if team == Team.HOME else -1.0
    physics.set_ball(rod_x + forward * 0.25, foot_y, -forward * 2.0, 0.0)
    trace = run(physics, 0.25)
    assert ((trace[:, 0] - rod_x) * forward).min() < -0.1


@pytest.mark.parametrize('team', list(Team))
def test_shoot_swing_sends_the_ball_towards_the_opponent_goal(table, team):
    physics = TablePhysics(table)
    lift_all(physics, table)
    rod = 3  # attack
    lower_rod(physics, table, team, rod, table.spin_presets.block)
    rod_x = table.rod_x(team, rod)
    foot_y = physics.foot_positions(team, rod)[1, 1]
    forward = 1.0 if team == Team.HOME else -1.0
    # A still ball just in front of the middle attacker's foot.
    gap = table.player.thickness / 2 + table.ball.radius + 0.005
    physics.set_ball(rod_x + forward * gap, foot_y, 0.0, 0.0)
    spins = np.full(ROD_COUNT, table.spin_presets.avoid)
    spins[rod] = table.spin_presets.shoot
    physics.set_targets(team, np.zeros(ROD_COUNT), spins)
    trace = run(physics, 0.1)
    speed_forward = trace[:, 2] * forward
    assert speed_forward.max() > 1.0, f'kick too weak: {speed_forward.max():.2f} m/s'
    assert abs(trace[-1, 3]) < 0.2 * speed_forward.max(), 'a straight kick went sideways'


@pytest.mark.slow
def test_ball_stays_in_the_field_under_random_rod_targets(table):
    field, radius = table.field, table.ball.radius
    y0, y1 = field.goal_y_range
    rng = np.random.default_rng(11)
    presets = table.spin_presets.as_array()
    for seed in range(3):
        game = Game.with_limits(table, seed=seed, time_limit=60.0, goal_limit=100)
        goals = 0
        while not game.finished:
            if game.step_count % 8 == 0:
                for team in Team:
                    spin = rng.choice(presets, ROD_COUNT) + rng.normal(0, 0.2, ROD_COUNT)
                    slide = rng.uniform(-1, 1, ROD_COUNT) * table.slide_travel * 1.3
                    game.set_targets(team, RodTargets(slide, spin))
            result = game.step()
            x, y, _, _ = game.physics.ball_state()
            goals += result.scorer is not None
            if result.scorer is None:
                in_field = (0 <= x <= field.length) and (
                    radius - 1e-3 <= y <= field.width - radius + 1e-3)
                in_mouth = y0 <= y <= y1 and -field.goal_depth <= x <= field.length + (
                    field.goal_depth)
                assert in_field or in_mouth, f'ball left the field at ({x:.3f}, {y:.3f})'
        assert goals == sum(game.score)
