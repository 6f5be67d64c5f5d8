"""config/hardware.yaml: the serial port and the per-rod calibration, and the unit conversions
between team-relative joints (slide m, spin rad; docs/architecture.md) and motor steps.

For each axis: steps = zero_offset + sign * steps_per_unit * joint, rounded to the nearest step;
targets are clamped to the axis' limits first. Plain Python and numpy (no rclpy).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from foosball_bridge.protocol import CHANNELS, INT32_MAX, INT32_MIN, AxisLimits, mask_of
from foosball_core.config import load_yaml_mapping
from foosball_core.table import ROD_COUNT, Table, Team, config_dir, load_table
from foosball_core.types import RodTargets

AXES = ('slide', 'spin')
UNIT_KEYS = {'slide': 'steps_per_metre', 'spin': 'steps_per_radian'}
AXIS_KEYS = {'sign', 'zero_offset', 'min', 'max', 'max_speed', 'max_acceleration'}


@dataclass(frozen=True)
class AxisCalibration:
    """One axis (slide or spin) of one rod."""

    steps_per_unit: float  # steps per metre (slide) or per radian (spin)
    sign: int  # +1 or -1: direction of the motor's positive steps in joint terms
    zero_offset: int  # step count at joint value 0 (counted from the home switch)
    minimum: float  # joint limits, m or rad
    maximum: float
    max_speed: float  # m/s or rad/s
    max_acceleration: float  # m/s^2 or rad/s^2

    def clamp(self, value: float) -> float:
        return min(max(float(value), self.minimum), self.maximum)

    def to_steps(self, value: float) -> int:
        """Steps of a joint value (not clamped; see clamp)."""
        steps = round(self.zero_offset + self.sign * self.steps_per_unit * float(value))
        return min(max(steps, INT32_MIN), INT32_MAX)

    def from_steps(self, steps: float) -> float:
        return (float(steps) - self.zero_offset) / (self.sign * self.steps_per_unit)

    def limits_in_steps(self) -> AxisLimits:
        """The limits as the firmware enforces them (CONFIGURE); speeds rounded up, so the
        firmware's profile never lags a trajectory that keeps the joint limits."""
        ends = sorted((self.to_steps(self.minimum), self.to_steps(self.maximum)))
        return AxisLimits(ends[0], ends[1], math.ceil(self.max_speed * self.steps_per_unit),
                          math.ceil(self.max_acceleration * self.steps_per_unit))


@dataclass(frozen=True)
class RodCalibration:
    team: Team
    rod: int  # rod index in team order (goalkeeper, defense, midfield, attack)
    name: str  # `{team}_{rod}`, e.g. away_goalkeeper
    channel: int  # microcontroller motor channel 0..7
    slide: AxisCalibration
    spin: AxisCalibration


@dataclass(frozen=True)
class HardwareConfig:
    """The serial link and the eight rods' calibrations (home rods first, in rod order)."""

    port: str
    baud: int
    rods: tuple[RodCalibration, ...]
    driven: frozenset[tuple[Team, int]]  # (team, rod) the robot drives

    def rod(self, team: Team, rod: int) -> RodCalibration:
        return self.rods[int(team) * ROD_COUNT + rod]

    @property
    def driven_rods(self) -> list[RodCalibration]:
        return [r for r in self.rods if (r.team, r.rod) in self.driven]

    @property
    def driven_teams(self) -> list[Team]:
        return [team for team in Team if any(t == team for t, _ in self.driven)]

    @property
    def driven_mask(self) -> int:
        return mask_of(r.channel for r in self.driven_rods)

    def team_mask(self, team: Team) -> int:
        return mask_of(r.channel for r in self.driven_rods if r.team == team)

    def with_driven(self, names: Iterable[str]) -> HardwareConfig:
        return replace(self, driven=parse_driven(names, self.rods))

    # --- joint arrays: shape (2 teams, 8) = 4 slides then 4 spins, as TablePhysics ---------

    def joint_array(self, attribute: str) -> np.ndarray:
        """(2, 8) array of an axis attribute (minimum, maximum, max_speed, ...)."""
        values = np.zeros((2, 2 * ROD_COUNT))
        for r in self.rods:
            values[r.team, r.rod] = getattr(r.slide, attribute)
            values[r.team, ROD_COUNT + r.rod] = getattr(r.spin, attribute)
        return values

    def clamp_targets(self, team: Team, targets: RodTargets) -> np.ndarray:
        """(8,) joint targets of a team clamped to the hardware limits."""
        clamped = np.empty(2 * ROD_COUNT)
        for rod in range(ROD_COUNT):
            calibration = self.rod(team, rod)
            clamped[rod] = calibration.slide.clamp(targets.slide[rod])
            clamped[ROD_COUNT + rod] = calibration.spin.clamp(targets.spin[rod])
        return clamped

    def targets_to_steps(self, team: Team, targets: RodTargets) -> dict[int, tuple[int, int]]:
        """Clamped step targets {channel: (slide, spin)} of a team's driven rods."""
        joints = np.zeros((2, 2 * ROD_COUNT))
        joints[team] = self.clamp_targets(team, targets)
        return self.joints_to_steps(joints, [r for r in self.driven_rods if r.team == team])

    def joints_to_steps(self, position: np.ndarray,
                        rods: Iterable[RodCalibration] | None = None
                        ) -> dict[int, tuple[int, int]]:
        """Steps {channel: (slide, spin)} of (2, 8) joint positions (driven rods by default)."""
        rods = self.driven_rods if rods is None else rods
        return {r.channel: (r.slide.to_steps(position[r.team, r.rod]),
                            r.spin.to_steps(position[r.team, ROD_COUNT + r.rod])) for r in rods}

    def steps_to_joints(self, steps: dict[int, tuple[int, int]] | list | tuple,
                        out: np.ndarray | None = None) -> np.ndarray:
        """(2, 8) joint positions of step counts per channel (a dict or a sequence of 8 pairs);
        rods whose channel is missing keep the value in `out` (0 by default)."""
        joints = np.zeros((2, 2 * ROD_COUNT)) if out is None else out
        pairs = steps if isinstance(steps, dict) else dict(enumerate(steps))
        for r in self.rods:
            if r.channel in pairs:
                slide, spin = pairs[r.channel]
                joints[r.team, r.rod] = r.slide.from_steps(slide)
                joints[r.team, ROD_COUNT + r.rod] = r.spin.from_steps(spin)
        return joints


# --- loading --------------------------------------------------------------------------------


def rod_names(table: Table) -> list[str]:
    return [f'{team.label}_{rod.name}' for team in Team for rod in table.rods]


def parse_driven(names: Iterable[str], rods: Iterable[RodCalibration]
                 ) -> frozenset[tuple[Team, int]]:
    """Driven rods from names: a team ('home', 'away'), a rod ('away_goalkeeper') or 'all'."""
    rods = list(rods)
    driven = set()
    for name in names:
        name = str(name).strip().lower()
        if not name:
            continue
        matched = [(r.team, r.rod) for r in rods
                   if name in ('all', r.team.label, r.name)]
        if not matched:
            raise ValueError(f'driven: unknown rod or team {name!r} (expected all, home, away '
                             f'or one of {[r.name for r in rods]})')
        driven.update(matched)
    return frozenset(driven)


def _axis(axis: str, raw: dict, defaults: dict, table: Table, rod: int, where: str
          ) -> AxisCalibration:
    values = {**defaults, **raw}
    unknown = set(values) - AXIS_KEYS - {UNIT_KEYS[axis]}
    if unknown:
        raise ValueError(f'{where}: unknown keys {sorted(unknown)}')
    limits = table.limits
    if axis == 'slide':
        low, high = -table.rods[rod].travel, table.rods[rod].travel
        speed, acceleration = limits.slide_speed, limits.slide_acceleration
    else:
        low, high = limits.spin_min, limits.spin_max
        speed, acceleration = limits.spin_speed, limits.spin_acceleration
    minimum = float(low if values.get('min') is None else values['min'])
    maximum = float(high if values.get('max') is None else values['max'])
    calibration = AxisCalibration(
        steps_per_unit=float(values[UNIT_KEYS[axis]]),
        sign=int(values.get('sign', 1)),
        zero_offset=int(values.get('zero_offset', 0)),
        minimum=minimum,
        maximum=maximum,
        max_speed=float(values.get('max_speed') or speed),
        max_acceleration=float(values.get('max_acceleration') or acceleration),
    )
    if calibration.sign not in (-1, 1):
        raise ValueError(f'{where}: sign must be 1 or -1, not {calibration.sign}')
    if not calibration.steps_per_unit > 0:
        raise ValueError(f'{where}: {UNIT_KEYS[axis]} must be positive')
    if not low - 1e-9 <= minimum < maximum <= high + 1e-9:
        raise ValueError(f'{where}: limits [{minimum}, {maximum}] must be an interval within '
                         f"the table's [{low:.4f}, {high:.4f}]")
    if not (calibration.max_speed > 0 and calibration.max_acceleration > 0):
        raise ValueError(f'{where}: max_speed and max_acceleration must be positive')
    for end in (minimum, maximum):
        steps = calibration.zero_offset + calibration.sign * calibration.steps_per_unit * end
        if not INT32_MIN <= steps <= INT32_MAX:
            raise ValueError(f'{where}: limit {end} is beyond the 32-bit step range')
    return calibration


def hardware_from_dict(raw: dict, table: Table) -> HardwareConfig:
    serial = raw.get('serial', {})
    defaults = raw.get('defaults', {})
    rods_raw = raw.get('rods', {})
    names = rod_names(table)
    unknown = set(rods_raw) - set(names)
    if unknown:
        raise ValueError(f'rods: unknown rods {sorted(unknown)}; expected {names}')
    rods = []
    for index, name in enumerate(names):
        team, rod = Team(index // ROD_COUNT), index % ROD_COUNT
        entry = rods_raw.get(name) or {}
        axes = {axis: _axis(axis, entry.get(axis) or {}, defaults.get(axis) or {}, table, rod,
                            f'rods.{name}.{axis}') for axis in AXES}
        channel = int(entry.get('channel', index))
        if not 0 <= channel < CHANNELS:
            raise ValueError(f'rods.{name}.channel {channel} outside 0..{CHANNELS - 1}')
        rods.append(RodCalibration(team, rod, name, channel, **axes))
    channels = [r.channel for r in rods]
    if len(set(channels)) != len(channels):
        raise ValueError(f'rods: every rod needs a channel of its own, got {channels}')
    driven = raw.get('driven', ['all'])
    if isinstance(driven, str):
        driven = [driven]
    return HardwareConfig(
        port=str(serial.get('port', '/dev/ttyACM0')),
        baud=int(serial.get('baud', 921600)),
        rods=tuple(rods),
        driven=parse_driven(driven, rods),
    )


def load_hardware(path: str | Path | None = None, table: Table | None = None) -> HardwareConfig:
    """Load and validate a hardware description (default: config/hardware.yaml)."""
    path = Path(path) if path is not None else config_dir() / 'hardware.yaml'
    table = table if table is not None else load_table()
    raw = load_yaml_mapping(path)
    try:
        return hardware_from_dict(raw, table)
    except (KeyError, TypeError, AttributeError) as error:
        raise ValueError(f'{path}: malformed hardware description: {error!r}') from error
