"""The thesis' reference agents (section 2.2.3): Simple Block (Algorithm 1) and Interpolated
Block (Algorithm 2).

Both work entirely in the team frame the observation gives (the team defends x = 0 and
attacks towards +x, see foosball_core.table.ball_to_team_frame), so one instance plays either
side. Per rod they pick the player nearest to a y (SB: the ball's y; IB: where the ball will
cross the rod's x) among ALL the rod's players and ask the rod to put that player there; the
spin follows the ball's x relative to the rod:

    ball_x <  rod_x - rottmin   ->  AVOID  (the ball is behind the rod: let it pass under)
    ball_x <  rod_x + rottmax   ->  SHOOT  (the ball is at the feet: swing forward)
    otherwise                   ->  BLOCK  (the ball is ahead: feet down in its way)

The documented flaws are kept on purpose (thesis 2.2.3): the nearest player is chosen even
when the rod cannot slide far enough to bring it there (the simulator clamps the target and
an opening is left), and a rod that has shot and has the ball behind its feet swings back
through it to AVOID, kicking it towards its own goal.

Reading of the pseudo-code: Algorithm 2 line 5 lacks the abs() of Algorithm 1 line 4 (argmin
would then always pick the rod's last player) and its loop reads (0, 3); both are taken as in
Algorithm 1 (absolute distance, all four rods). The translation of line 7 is applied as the
slide target current slide + (wanted y - nearest player's y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from foosball_core.table import ROD_COUNT, Table
from foosball_core.types import Observation, RodTargets

# |vx| below this (m/s) counts as not moving along the table: IB then uses the ball's y.
MIN_APPROACH_SPEED = 1e-3


@dataclass(frozen=True)
class SimpleBlockConfig:
    """Spin thresholds of SB (thesis Algorithm 1), metres along the table from the rod axis.

    The thesis gives no values; these fit this table's feet (config/table.yaml): the ball
    centre sits 62.5 mm below the rod axis, so SHOOT = 0.5 rad puts the footprint 34 mm
    ahead of the axis, reaching to 44 mm with its 20 mm thickness, and the swing touches a
    ball whose centre is up to 44 + 17.5 = 61.5 mm ahead: rottmax = 0.06 shoots every ball
    the swing can reach and blocks the rest. A BLOCKing foot covers the axis +-10 mm, so a
    ball centre more than 10 + 17.5 = 27.5 mm behind the axis is clear of it: rottmin = 0.03
    lifts the rod (AVOID) only for a ball that is behind its feet.

    Checked by play (IB vs SB, 120 s games, both sides): a sweep of rottmin 0-0.08 and
    rottmax 0.03-0.1 found no pair clearly better for IB than these; rottmax <= 0.03 leaves
    hardly a goal (the swing starts only once the ball touches the foot), rottmax >= 0.1
    makes SB win (the feet reach SHOOT before the ball arrives and meet it at rest).
    """

    rottmin: float = 0.03
    rottmax: float = 0.06


@dataclass(frozen=True)
class InterpolatedBlockConfig:
    """Spin thresholds of IB (thesis Algorithm 2): the same rule and values as SB's."""

    rottmin: float = 0.03
    rottmax: float = 0.06


class _BlockBase:
    """What SB and IB share: per-rod constants and the nearest-player / spin-zone rule."""

    def __init__(self, table: Table, rottmin: float, rottmax: float) -> None:
        self.table = table
        centre = table.field.width / 2
        rod_x = [float(x) for x in table.rod_x_own]
        # Per rod: (rod x, player y offsets from the field centre at slide 0, AVOID below,
        # SHOOT below). A player's own-frame y is centre + slide + offset (table.player_y_own).
        self._rods = tuple(
            (x, tuple(centre + float(o) for o in rod.player_offsets), x - rottmin, x + rottmax)
            for x, rod in zip(rod_x, table.rods, strict=True))
        presets = table.spin_presets
        self._avoid, self._shoot, self._block = presets.avoid, presets.shoot, presets.block

    def _targets(self, ball_x: float, rod_y: list[float], slides: list[float]) -> RodTargets:
        """Targets putting each rod's nearest player (to rod_y[rod]) on rod_y[rod]."""
        slide_out, spin_out = self._target_lists(ball_x, rod_y, slides)
        return RodTargets(np.array(slide_out), np.array(spin_out))

    def _target_lists(self, ball_x: float, rod_y: list[float],
                      slides: list[float]) -> tuple[list[float], list[float]]:
        """_targets' slides and spins as lists (the rule itself)."""
        slide_out = [0.0] * ROD_COUNT
        spin_out = [0.0] * ROD_COUNT
        for rod, (_, player_y0, avoid_below, shoot_below) in enumerate(self._rods):
            slide = slides[rod]
            want = rod_y[rod] - slide  # the y wanted, relative to the players at slide 0
            # Nearest of ALL players (argmin: the first on a tie), reachable or not.
            best = player_y0[0]
            best_distance = abs(want - best)
            for y in player_y0[1:]:
                distance = abs(want - y)
                if distance < best_distance:
                    best, best_distance = y, distance
            slide_out[rod] = slide + (want - best)
            if ball_x < avoid_below:
                spin_out[rod] = self._avoid
            elif ball_x < shoot_below:
                spin_out[rod] = self._shoot
            else:
                spin_out[rod] = self._block
        return slide_out, spin_out


class SimpleBlock(_BlockBase):
    """SB (thesis Algorithm 1): each rod's nearest player follows the ball's current y."""

    def __init__(self, table: Table, config: SimpleBlockConfig | None = None,
                 seed: int = 0) -> None:
        self.config = config or SimpleBlockConfig()
        super().__init__(table, self.config.rottmin, self.config.rottmax)

    def act(self, observation: Observation) -> RodTargets:
        x, y = observation.ball_position.tolist()
        return self._targets(x, [y] * ROD_COUNT, observation.own.slide.tolist())


class InterpolatedBlock(_BlockBase):
    """IB (thesis Algorithm 2): each rod's nearest player goes to where the ball will cross
    the rod's x on a straight path, reflected off the side walls."""

    def __init__(self, table: Table, config: InterpolatedBlockConfig | None = None,
                 seed: int = 0) -> None:
        self.config = config or InterpolatedBlockConfig()
        super().__init__(table, self.config.rottmin, self.config.rottmax)
        radius = table.ball.radius
        self._y_low = radius  # the ball centre stays within [r, width - r]
        self._span = table.field.width - 2 * radius
        self._rod_xs = tuple(rod[0] for rod in self._rods)
        self._length, self._width = table.field.length, table.field.width

    def predict_path(self, x: float, y: float, vx: float, vy: float, rod_x: float) -> float:
        """The ball centre's y where it crosses rod_x on a straight line, folded into
        [r, width - r] by as many side-wall reflections as it needs; the current y when the
        ball does not move towards rod_x (or hardly moves along the table)."""
        if abs(vx) < MIN_APPROACH_SPEED or (rod_x - x) * vx <= 0.0:
            return y
        free = y + vy * (rod_x - x) / vx - self._y_low
        span = self._span
        folded = math.fmod(free, 2 * span)
        if folded < 0.0:
            folded += 2 * span
        if folded > span:
            folded = 2 * span - folded
        return self._y_low + folded

    def act(self, observation: Observation) -> RodTargets:
        x, y = observation.ball_position.tolist()
        vx, vy = observation.ball_velocity.tolist()
        return self._targets(x, self._crossings(x, y, vx, vy), observation.own.slide.tolist())

    def opponent_targets(self, observation: Observation) -> np.ndarray:
        """(8,) slides then spins: what IB would ask in the opponent's place, in its own
        frame; act(forward_model.opponent_view(table, observation)) to the bit, without
        building that Observation (the planners' rollouts ask it every decision)."""
        x, y = observation.ball_position.tolist()
        vx, vy = observation.ball_velocity.tolist()
        x, y, vx, vy = self._length - x, self._width - y, -vx, -vy
        slides, spins = self._target_lists(x, self._crossings(x, y, vx, vy),
                                           observation.opponent.slide.tolist())
        return np.array(slides + spins)

    def _crossings(self, x: float, y: float, vx: float, vy: float) -> list[float]:
        """Per rod, the y where a ball at (x, y) moving (vx, vy) will cross it (the team's
        own frame): where IB puts each rod's nearest player."""
        predict = self.predict_path
        return [predict(x, y, vx, vy, rod_x) for rod_x in self._rod_xs]
