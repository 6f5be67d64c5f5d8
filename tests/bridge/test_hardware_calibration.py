"""config/hardware.yaml and the joint <-> step conversions: signs, offsets, clamping, limits."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from foosball_bridge.calibration import (
    AxisCalibration,
    hardware_from_dict,
    load_hardware,
    parse_driven,
)
from foosball_core.table import ROD_COUNT, Team, config_dir, load_table
from foosball_core.types import RodTargets

TABLE = load_table()
RAW = yaml.safe_load((config_dir() / 'hardware.yaml').read_text())


def hardware(**changes):
    raw = copy.deepcopy(RAW)
    raw.update(changes)
    return hardware_from_dict(raw, TABLE)


def test_the_shipped_hardware_yaml_loads_and_matches_the_table():
    hw = load_hardware()
    assert [r.name for r in hw.rods][:2] == ['home_goalkeeper', 'home_defense']
    assert sorted(r.channel for r in hw.rods) == list(range(8))
    assert hw.driven_mask == 0xFF
    for r in hw.rods:
        travel = TABLE.rods[r.rod].travel
        assert (r.slide.minimum, r.slide.maximum) == pytest.approx((-travel, travel))
        assert (r.spin.minimum, r.spin.maximum) == (TABLE.limits.spin_min, TABLE.limits.spin_max)
        assert r.slide.max_speed == TABLE.limits.slide_speed
        # The documented zero offsets: the home switch 5 mm beyond the travel limit.
        assert r.slide.zero_offset == round((travel + 0.005) * r.slide.steps_per_unit)
        # Steps grow towards table +y for every motor: away joints point the other way.
        assert r.slide.sign == (1 if r.team == Team.HOME else -1)
        limits = r.slide.limits_in_steps()
        assert limits.minimum == 100 and limits.maximum > limits.minimum


def test_conversion_with_sign_and_offset_by_hand():
    axis = AxisCalibration(steps_per_unit=20000.0, sign=-1, zero_offset=6650, minimum=-0.3275,
                           maximum=0.3275, max_speed=2.0, max_acceleration=40.0)
    assert axis.to_steps(0.0) == 6650
    assert axis.to_steps(0.1) == 4650
    assert axis.to_steps(-0.3275) == 13200
    assert axis.from_steps(4650) == pytest.approx(0.1)
    assert axis.to_steps(axis.clamp(5.0)) == 100
    assert axis.limits_in_steps().minimum == 100 and axis.limits_in_steps().maximum == 13200
    assert axis.limits_in_steps().max_speed == 40000
    spin = AxisCalibration(509.2958178940651, -1, 0, -1.6, 1.6, 25.0, 1500.0)
    assert spin.to_steps(0.5) == -255 and spin.to_steps(-0.5) == 255


@pytest.mark.slow
@given(st.integers(0, 7), st.floats(-0.5, 0.5), st.floats(-2.0, 2.0))
def test_steps_round_trip_within_half_a_step(index, slide, spin):
    rod = load_hardware().rods[index]
    slide, spin = rod.slide.clamp(slide), rod.spin.clamp(spin)
    assert abs(rod.slide.from_steps(rod.slide.to_steps(slide)) - slide) <= (
        0.5 / rod.slide.steps_per_unit + 1e-12)
    assert abs(rod.spin.from_steps(rod.spin.to_steps(spin)) - spin) <= (
        0.5 / rod.spin.steps_per_unit + 1e-12)
    limits = rod.slide.limits_in_steps()
    assert limits.minimum <= rod.slide.to_steps(slide) <= limits.maximum


def test_targets_to_steps_clamps_and_covers_only_the_driven_rods():
    hw = hardware(driven=['away'])
    targets = RodTargets(np.array([0.1, -5.0, 0.02, 0.0]), np.array([0.5, 9.0, -9.0, 0.0]))
    steps = hw.targets_to_steps(Team.AWAY, targets)
    assert sorted(steps) == [4, 5, 6, 7]
    assert steps[4] == (4650, -255)
    defense = hw.rod(Team.AWAY, 1)
    assert steps[5] == (defense.slide.to_steps(-defense.slide.maximum),
                        defense.spin.to_steps(1.6))
    assert steps[6][1] == hw.rod(Team.AWAY, 2).spin.to_steps(-1.6)
    assert hw.targets_to_steps(Team.HOME, targets) == {}


def test_joint_arrays_and_steps_to_joints_invert_each_other():
    hw = load_hardware()
    rng = np.random.default_rng(3)
    joints = rng.uniform(hw.joint_array('minimum'), hw.joint_array('maximum'))
    back = hw.steps_to_joints(hw.joints_to_steps(joints))
    assert np.all(np.abs(back - joints) <= 0.5 / hw.joint_array('steps_per_unit') + 1e-12)
    assert hw.joint_array('max_speed')[Team.AWAY, ROD_COUNT] == TABLE.limits.spin_speed


def test_driven_names():
    rods = load_hardware().rods
    assert parse_driven(['away'], rods) == {(Team.AWAY, r) for r in range(4)}
    assert parse_driven(['home_attack', 'away_goalkeeper'], rods) == {(Team.HOME, 3),
                                                                     (Team.AWAY, 0)}
    assert len(parse_driven(['all'], rods)) == 8
    with pytest.raises(ValueError, match='unknown rod or team'):
        parse_driven(['away_striker'], rods)
    assert load_hardware().with_driven(['home']).driven_mask == 0x0F


@pytest.mark.parametrize('change, message', [
    ({'rods': {'home_attack': {'slide': {'sign': 2}}}}, 'sign must be 1 or -1'),
    ({'rods': {'home_attack': {'slide': {'max': 0.5}}}}, 'within'),
    ({'rods': {'home_attack': {'slide': {'min': 0.1, 'max': 0.05}}}}, 'interval'),
    ({'rods': {'home_attack': {'channel': 0}}}, 'channel of its own'),
    ({'rods': {'home_attack': {'channel': 8}}}, 'outside 0..7'),
    ({'rods': {'home_striker': {}}}, 'unknown rods'),
    ({'rods': {'home_attack': {'spin': {'steps_per_metre': 3}}}}, 'unknown keys'),
    ({'defaults': {'slide': {'steps_per_metre': -1.0}}}, 'must be positive'),
    ({'driven': ['nobody']}, 'unknown rod or team'),
])
def test_invalid_hardware_descriptions_are_refused(change, message):
    raw = copy.deepcopy(RAW)
    for key, value in change.items():
        if key == 'rods':
            for rod, entry in value.items():
                merged = raw['rods'].setdefault(rod, {})
                for field, sub in entry.items():
                    if isinstance(sub, dict):
                        merged.setdefault(field, {}).update(sub)
                    else:
                        merged[field] = sub
        elif key == 'defaults':
            raw['defaults']['slide'].update(value['slide'])
        else:
            raw[key] = value
    with pytest.raises(ValueError, match=message):
        hardware_from_dict(raw, TABLE)


def test_missing_units_name_the_file(tmp_path):
    path = tmp_path / 'hardware.yaml'
    path.write_text('defaults: {slide: {}, spin: {}}\n')
    with pytest.raises(ValueError, match='malformed hardware description'):
        load_hardware(path, TABLE)
