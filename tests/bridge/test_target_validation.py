"""The rod-target checks bridge_node and sim_node share (foosball_core.rod_target_validation),
without ROS: what is rejected, what is clamped with a warning, the warnings' throttle keys."""

from __future__ import annotations

import math

import numpy as np
import pytest

from foosball_core.rod_target_validation import check_rod_targets
from foosball_core.table import Team, load_table

GOOD = [0.0, 0.01, -0.02, 0.03]


@pytest.fixture(scope='module')
def table():
    return load_table()


def test_valid_targets_are_accepted_without_a_warning(table):
    verdict = check_rod_targets(table, Team.AWAY, 1, GOOD, [0.0] * 4)
    assert not verdict.rejected and verdict.warning == '' and verdict.warning_key is None
    np.testing.assert_array_equal(verdict.targets.slide, GOOD)


@pytest.mark.parametrize(('team', 'slide', 'spin', 'problem', 'text'), [
    (0, GOOD, [0.0] * 4, 'team', 'targets for team 0 arrived on the away topic'),
    (1, GOOD[:3], [0.0] * 4, 'shape', 'expected 4 slides and spins, got (3,) and (4,)'),
    (1, GOOD, [0.0, math.nan, 0.0, 0.0], 'non-finite', 'non-finite targets: slide='),
    (1, [math.inf, 0.0, 0.0, 0.0], [0.0] * 4, 'non-finite', 'non-finite targets: slide='),
])
def test_malformed_targets_are_rejected_with_the_reason(table, team, slide, spin, problem,
                                                        text):
    verdict = check_rod_targets(table, Team.AWAY, team, slide, spin)
    assert verdict.rejected and verdict.targets is None
    assert verdict.warning_key == (Team.AWAY, problem)
    assert verdict.warning.startswith('rejected away targets, holding the last valid ones: ')
    assert text in verdict.warning


def test_targets_beyond_the_limits_are_accepted_and_named_in_the_warning(table):
    verdict = check_rod_targets(table, Team.HOME, 0, [0.0, 0.0, 0.0, 9.0], [0.0, 0.0, 99.0, 0.0])
    assert not verdict.rejected and verdict.warning_key == (Team.HOME, 'clamped')
    attack, midfield = table.rods[3].name, table.rods[2].name
    assert verdict.warning.startswith('home targets clamped: ')
    assert f'{attack} slide 9.000 beyond' in verdict.warning
    assert f'{midfield} spin 99.00 outside' in verdict.warning
    np.testing.assert_array_equal(verdict.targets.slide, [0.0, 0.0, 0.0, 9.0])  # not clamped here
