"""Typed model of the table, loaded from config/table.yaml: the one source of table numbers.

Also the frame conventions of the design brief: team-relative rod joints and the team frame
in which an agent sees the ball (the away team sees the table rotated by 180 degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from functools import cached_property
from pathlib import Path

import numpy as np

from foosball_core.config import load_yaml_mapping
from foosball_core.share import config_dir


class Team(IntEnum):
    """The two sides; values match foosball_interfaces/RodTargets.HOME and AWAY."""

    HOME = 0
    AWAY = 1

    @property
    def opponent(self) -> Team:
        return Team(1 - self)

    @property
    def label(self) -> str:
        return self.name.lower()


ROD_COUNT = 4
TABLE_FRAME = 'table'  # the frame_id of every table-frame message and of the calibration


@dataclass(frozen=True)
class FieldSpec:
    length: float
    width: float
    goal_width: float
    goal_depth: float
    wall_restitution: float

    @property
    def centre(self) -> tuple[float, float]:
        return (self.length / 2, self.width / 2)

    @property
    def goal_y_range(self) -> tuple[float, float]:
        """The y interval of both goal mouths."""
        half = self.goal_width / 2
        return (self.width / 2 - half, self.width / 2 + half)


@dataclass(frozen=True)
class BallSpec:
    diameter: float
    mass: float
    damping_per_second: float
    rolling_deceleration: float

    @property
    def radius(self) -> float:
        return self.diameter / 2


@dataclass(frozen=True)
class SlopeSpec:
    edge_width: float
    edge_acceleration: float
    corner_size: float
    corner_acceleration: float


@dataclass(frozen=True)
class PlayerSpec:
    width: float
    thickness: float
    axis_height: float
    reach: float
    restitution: float


@dataclass(frozen=True)
class RodSpec:
    """One rod kind (goalkeeper, defense, midfield, attack), the same for both teams."""

    name: str
    players: int
    spacing: float
    home_slot: int
    away_slot: int
    travel: float  # slide range is [-travel, +travel]

    @cached_property
    def player_offsets(self) -> np.ndarray:
        """Player positions along the rod relative to its centre, in rod-slide direction."""
        return (np.arange(self.players) - (self.players - 1) / 2) * self.spacing


@dataclass(frozen=True)
class LimitSpec:
    slide_speed: float
    slide_acceleration: float
    spin_speed: float
    spin_acceleration: float
    spin_min: float
    spin_max: float


@dataclass(frozen=True)
class SpinPresets:
    avoid: float
    block: float
    shoot: float

    def as_array(self) -> np.ndarray:
        return np.array([self.avoid, self.block, self.shoot])


@dataclass(frozen=True)
class PhysicsSpec:
    rate: int
    max_travel_per_substep: float
    max_substeps: int
    solver_iterations: int

    @property
    def dt(self) -> float:
        return 1.0 / self.rate


@dataclass(frozen=True)
class RuleSpec:
    time_limit: float
    goal_limit: int
    kickoff_speed: float
    stall_time: float
    stall_length: float
    stall_width: float


@dataclass(frozen=True)
class Table:
    """Everything the simulator, the agents' forward model and the tools know of the table."""

    field: FieldSpec
    ball: BallSpec
    slopes: SlopeSpec
    player: PlayerSpec
    rods: tuple[RodSpec, ...]
    rod_x_first: float
    rod_x_pitch: float
    limits: LimitSpec
    spin_presets: SpinPresets
    physics: PhysicsSpec
    rules: RuleSpec

    # --- rods -----------------------------------------------------------------------------

    def rod_x(self, team: Team, rod: int) -> float:
        """Table-frame x of a rod."""
        spec = self.rods[rod]
        slot = spec.home_slot if team == Team.HOME else spec.away_slot
        return self.rod_x_first + self.rod_x_pitch * slot

    @cached_property
    def rod_x_table(self) -> np.ndarray:
        """(2, 4) table-frame x of every rod, indexed [team, rod]."""
        return np.array([[self.rod_x(team, r) for r in range(ROD_COUNT)] for team in Team])

    @cached_property
    def rod_x_own(self) -> np.ndarray:
        """(4,) x of a team's own rods in its team frame (the same for both teams)."""
        return self.rod_x_table[Team.HOME].copy()

    @cached_property
    def rod_x_opponent(self) -> np.ndarray:
        """(4,) x of the opponent's rods in a team's own frame (the same for both teams)."""
        return self.rod_x_table[Team.AWAY].copy()

    @cached_property
    def slide_travel(self) -> np.ndarray:
        """(4,) half range of each rod's slide joint."""
        return np.array([rod.travel for rod in self.rods])

    @cached_property
    def player_count(self) -> int:
        return sum(rod.players for rod in self.rods)

    def player_y_own(self, rod: int, slide: float) -> np.ndarray:
        """y of a rod's players in the team's own frame, for a slide joint value."""
        return self.field.width / 2 + slide + self.rods[rod].player_offsets

    # --- spin geometry --------------------------------------------------------------------

    @cached_property
    def contact_depth(self) -> float:
        """Distance from the rod axis down to the ball-centre plane."""
        return self.player.axis_height - self.ball.radius

    @cached_property
    def contact_angle(self) -> float:
        """Largest |spin| at which a foot still reaches the ball-centre plane."""
        return math.acos(min(1.0, self.contact_depth / self.player.reach))

    def foot_offset(self, spin: np.ndarray | float) -> np.ndarray | float:
        """Forward offset (towards the opponent goal) of the foot's footprint at ball height."""
        return self.contact_depth * np.tan(np.clip(spin, -self.contact_angle, self.contact_angle))

    def foot_speed(self, spin: np.ndarray | float, spin_rate: np.ndarray | float):
        """Forward speed of the footprint for a spin rate: d/dt of foot_offset."""
        clipped = np.clip(spin, -self.contact_angle, self.contact_angle)
        return self.contact_depth * spin_rate / np.cos(clipped) ** 2

    def in_contact(self, spin: np.ndarray | float) -> np.ndarray | bool:
        """Whether feet at this spin reach the ball plane (False: the ball passes under)."""
        return np.abs(spin) < self.contact_angle


# --- frames -------------------------------------------------------------------------------


def ball_to_team_frame(
    table: Table, team: Team, x: float, y: float, vx: float, vy: float
) -> tuple[float, float, float, float]:
    """Table-frame ball state as a team sees it: home unchanged, away rotated by 180 degrees.

    The same function maps back (the rotation is its own inverse).
    """
    if team == Team.HOME:
        return x, y, vx, vy
    return table.field.length - x, table.field.width - y, -vx, -vy


def slide_sign_y(team: Team) -> float:
    """Table-frame y direction of a positive slide (the team's left as it faces the goal)."""
    return 1.0 if team == Team.HOME else -1.0


def forward_sign_x(team: Team) -> float:
    """Table-frame x direction in which a team attacks (and a positive spin swings the feet)."""
    return 1.0 if team == Team.HOME else -1.0


# --- loading ------------------------------------------------------------------------------


def load_table(path: str | Path | None = None) -> Table:
    """Load and validate a table description (default: config/table.yaml)."""
    path = Path(path) if path is not None else config_dir() / 'table.yaml'
    raw = load_yaml_mapping(path)
    try:
        return table_from_dict(raw)
    except (KeyError, TypeError) as error:
        raise ValueError(f'{path}: malformed table description: {error!r}') from error


def table_from_dict(raw: dict) -> Table:
    field = FieldSpec(**raw['field'])
    ball = BallSpec(**raw['ball'])
    player = PlayerSpec(**raw['player'])
    rods = []
    for rod in raw['rods']:
        outer = (rod['players'] - 1) / 2 * rod['spacing']
        travel = field.width / 2 - outer - player.width / 2
        if travel <= 0:
            raise ValueError(f"rod {rod['name']}: players do not fit between the walls")
        if rod['players'] > 1 and 2 * travel < rod['spacing']:
            raise ValueError(f"rod {rod['name']}: players cannot cover the field width")
        rods.append(RodSpec(travel=travel, **rod))
    if len(rods) != ROD_COUNT:
        raise ValueError(f'expected {ROD_COUNT} rods per team, got {len(rods)}')
    return Table(
        field=field,
        ball=ball,
        slopes=SlopeSpec(**raw['slopes']),
        player=player,
        rods=tuple(rods),
        rod_x_first=float(raw['rod_x_first']),
        rod_x_pitch=float(raw['rod_x_pitch']),
        limits=LimitSpec(**raw['limits']),
        spin_presets=SpinPresets(**raw['spin_presets']),
        physics=PhysicsSpec(**raw['physics']),
        rules=RuleSpec(**raw['rules']),
    )
