"""One joint law, two executions: the bridge's and the emulator's interpreted JointController
and the simulator's compiled control_joints move joints identically (foosball_core.joints)."""

from __future__ import annotations

import numpy as np

from foosball_core.joints import JointController
from foosball_core.table import ROD_COUNT, load_table
from foosball_sim.physics import control_joints


def test_interpreted_and_compiled_joint_law_agree_bit_for_bit():
    table = load_table()
    limits = table.limits
    max_speed = np.repeat([limits.slide_speed, limits.spin_speed], ROD_COUNT)
    max_accel = np.repeat([limits.slide_acceleration, limits.spin_acceleration], ROD_COUNT)
    dt = table.physics.dt
    controller = JointController(max_speed, max_accel, dt)
    rng = np.random.default_rng(7)
    interpreted = np.zeros((2, 2 * ROD_COUNT))
    compiled = np.zeros((2, 2 * ROD_COUNT))
    bound = np.concatenate([table.slide_travel, np.full(ROD_COUNT, limits.spin_max)])
    moved = 0.0
    for step in range(600):
        if step % 40 == 0:  # a new target every third of a second, as an agent might jump
            target = rng.uniform(-bound, bound)
        controller.step(interpreted[0], interpreted[1], target)
        control_joints(compiled[0], compiled[1], target, max_speed, max_accel, dt, 1.0 / dt)
        moved = max(moved, float(np.abs(compiled[0]).max()))
    assert moved > 0.05  # the joints really travelled
    np.testing.assert_array_equal(interpreted, compiled)
