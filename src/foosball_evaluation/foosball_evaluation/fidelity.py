"""How closely the planners' forward model follows the pymunk simulator.

Samples game states from seeded games, rolls the simulator and the forward model forward
with the same rod targets (the opponent static, as the planners assume) and compares where
the ball ends up. Used by the fidelity test and by `foosball bench forward-model`.
"""

from __future__ import annotations

import numpy as np

from foosball_agents.forward_model import ForwardModel
from foosball_core.table import ROD_COUNT, Table, Team
from foosball_core.types import Observation
from foosball_sim.game import Game
from foosball_sim.physics import TablePhysics
from foosball_sim.policies import ScriptedPolicy, TrackingBlocker


def sample_states(table: Table, count: int, seed: int = 0) -> list[Observation]:
    """Home observations taken at random moments of games between two test policies."""
    rng = np.random.default_rng(seed)
    game = Game(table, seed)
    policies = (ScriptedPolicy(table), TrackingBlocker(table))
    states = []
    while len(states) < count:
        for team in Team:
            game.set_targets(team, policies[team].act(game.observe(team)))
        game.step()
        if game.finished:
            game.reset(seed + len(states) + 1)
        if rng.random() < 0.05:
            states.append(game.observe(Team.HOME))
    return states


def random_targets(table: Table, rng: np.random.Generator, count: int) -> np.ndarray:
    """(count, 8) targets as the EA draws them: uniform slides, spins from the presets."""
    slide = rng.uniform(-1.0, 1.0, (count, ROD_COUNT)) * table.slide_travel
    spin = rng.choice(table.spin_presets.as_array(), (count, ROD_COUNT))
    return np.concatenate([slide, spin], axis=1)


def simulate(table: Table, observation: Observation, target: np.ndarray,
             steps: int) -> np.ndarray:
    """The pymunk simulator's ball (x, y, vx, vy) after `steps` frames from a home state."""
    physics = TablePhysics(table)
    own, opponent = observation.own, observation.opponent
    physics.set_joints(Team.HOME, own.slide, own.spin, own.slide_velocity, own.spin_velocity)
    physics.set_joints(Team.AWAY, opponent.slide, opponent.spin)
    physics.set_targets(Team.AWAY, opponent.slide, opponent.spin)
    physics.set_targets(Team.HOME, target[:ROD_COUNT], target[ROD_COUNT:])
    physics.set_ball(*observation.ball_position, *observation.ball_velocity)
    radius, length = table.ball.radius, table.field.length
    for _ in range(steps):
        ball = physics.step()
        if not -radius <= ball[0] <= length + radius:
            break  # a goal: the forward model stops there too
    return np.array(ball)


def position_errors(table: Table, count: int = 200, horizon: float = 0.25,
                    seed: int = 0) -> np.ndarray:
    """(count,) distance in metres between simulator and forward model after `horizon`."""
    model = ForwardModel(table)
    rng = np.random.default_rng(seed)
    steps = round(horizon * table.physics.rate)
    errors = []
    for observation in sample_states(table, count, seed):
        target = random_targets(table, rng, 1)[0]
        truth = simulate(table, observation, target, steps)
        predicted = model.rollout(observation, target[None, None, :], steps).ball[0]
        errors.append(np.hypot(*(predicted[:2] - truth[:2])))
    return np.array(errors)
