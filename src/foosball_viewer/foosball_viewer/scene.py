"""The running table as a 3D scene: field, goals, rods at their slide and spin, players, the
ball and its trail, the score, the agents' decision times and the tracker's state.

No rclpy and no viewer library: a Scene is plain primitives in the `table` frame (metres, z up
from the playfield), which viewer_node turns into a Foxglove SceneUpdate and a ROS
MarkerArray (scene_messages), `foosball view` into the same from a bag, and scene_image into
a picture. All table numbers come from the Table (config/table.yaml); only how things look
(colours, the walls' drawn height) is set here.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from foosball_core.messages import joint_names, stamp_ns
from foosball_core.table import ROD_COUNT, Table, Team, forward_sign_x, slide_sign_y
from foosball_core.topics import (
    AWAY_ROD_TARGETS,
    BALL,
    BALL_TRUTH,
    GAME_STATE,
    HOME_ROD_TARGETS,
    RODS_STATE,
    TABLE_STATE,
    TABLE_VIEW,
)
from foosball_core.types import Phase

Vec3 = tuple[float, float, float]
Rgba = tuple[float, float, float, float]
IDENTITY: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

# How the scene looks (not table geometry).
FELT: Rgba = (0.12, 0.45, 0.2, 1.0)
WALL: Rgba = (0.45, 0.3, 0.18, 1.0)
GOAL: Rgba = (0.08, 0.08, 0.08, 1.0)
ROD: Rgba = (0.75, 0.75, 0.78, 1.0)
TEAM_COLOURS: dict[Team, Rgba] = {Team.HOME: (0.15, 0.35, 0.9, 1.0),
                                  Team.AWAY: (0.9, 0.2, 0.15, 1.0)}
BALL_SEEN: Rgba = (1.0, 0.55, 0.0, 1.0)
BALL_PREDICTED: Rgba = (0.6, 0.6, 0.6, 0.6)  # the tracker's prediction while the ball is hidden
TRUTH_GHOST: Rgba = (1.0, 1.0, 1.0, 0.35)  # the simulator's truth beside a measured ball
UNCERTAINTY: Rgba = (1.0, 0.55, 0.0, 0.25)
TRAIL: Rgba = (1.0, 0.85, 0.3, 0.9)
TEXT: Rgba = (1.0, 1.0, 1.0, 1.0)
WALL_HEIGHT = 0.1  # drawn height of the walls above the playfield, metres
WALL_THICKNESS = 0.02
FELT_THICKNESS = 0.01
TRAIL_SECONDS = 1.5  # how much of the ball's past path the trail shows
PHASE_NAMES = {phase.value: phase.name.lower().replace('_', ' ') for phase in Phase}


@dataclass(frozen=True, slots=True)
class Shape:
    """A box, cylinder (axis along its local z) or sphere: centre, orientation, full size."""

    kind: str  # 'cube', 'cylinder' or 'sphere'
    name: str  # stable within the scene: the marker id and the entity's part
    position: Vec3
    size: Vec3
    colour: Rgba
    orientation: tuple[float, float, float, float] = IDENTITY  # quaternion x, y, z, w


@dataclass(frozen=True, slots=True)
class Line:
    """A polyline (line strip) of `width` metres."""

    name: str
    points: tuple[Vec3, ...]
    colour: Rgba
    width: float


@dataclass(frozen=True, slots=True)
class Label:
    """Text shown facing the viewer at a point, `size` metres high."""

    name: str
    position: Vec3
    text: str
    colour: Rgba = TEXT
    size: float = 0.04


@dataclass(frozen=True, slots=True)
class Part:
    """One group of the scene (a Foxglove entity, a marker namespace): 'table', 'rods',
    'ball', 'trail' or 'hud'."""

    name: str
    shapes: tuple[Shape, ...] = ()
    lines: tuple[Line, ...] = ()
    labels: tuple[Label, ...] = ()


@dataclass(frozen=True, slots=True)
class Scene:
    """What the table looks like at `stamp_ns` (the state's time), frame `table`."""

    stamp_ns: int
    parts: tuple[Part, ...]

    def part(self, name: str) -> Part:
        return next(part for part in self.parts if part.name == name)


@dataclass(slots=True)
class BallView:
    """The ball as /ball has it: table frame; visible false while the tracker predicts."""

    x: float
    y: float
    visible: bool = True
    position_stddev: float = 0.0


@dataclass(slots=True)
class TableSnapshot:
    """The latest state of the running game that the scene shows; None: not known yet."""

    stamp_ns: int
    ball: BallView | None = None
    truth: tuple[float, float] | None = None  # /ball/truth beside a measured /ball
    joints: np.ndarray | None = None  # (16,) positions in foosball_core.messages order
    score: tuple[int, int] = (0, 0)
    elapsed: float = 0.0
    phase: int | None = None
    step: int | None = None
    decision_times: dict[Team, float] = field(default_factory=dict)  # seconds, latest
    tracker: str | None = None  # the tracker's status line, when a camera runs


# The topics a snapshot is made of. TABLE_STATE stands for /ball, /rods/state and /game/state
# in lockstep; TABLE_VIEW (sim_node's feed for viewers) for those and the targets' decision
# times, with /ball beside it when the camera runs.
SNAPSHOT_TOPICS = (TABLE_VIEW, TABLE_STATE, BALL, RODS_STATE, GAME_STATE, BALL_TRUTH,
                   HOME_ROD_TARGETS, AWAY_ROD_TARGETS)


class SnapshotReader:
    """TableSnapshots from the newest message of each SNAPSHOT_TOPICS topic, decoded by rclpy
    (viewer_node) or by rosbags (foosball view): both have the same fields."""

    def __init__(self, table: Table) -> None:
        self.joint_index = {name: i for i, name in enumerate(joint_names(table))}

    def snapshot(self, latest: dict[str, object], tracker: str | None = None
                 ) -> TableSnapshot | None:
        """The snapshot of `latest` (topic name -> message); None before a ball or game.
        Beside a /table/view, a /ball is the tracker's and the view's ball the truth."""
        view = latest.get(TABLE_VIEW.name)
        table_state = view.state if view is not None else latest.get(TABLE_STATE.name)
        truth = latest.get(BALL_TRUTH.name)
        if table_state is not None:
            ball, game = table_state.ball, table_state.game
            if view is not None and BALL.name in latest:
                ball, truth = latest[BALL.name], ball
            joints = np.asarray(table_state.position, dtype=float)
        else:
            ball, game = latest.get(BALL.name), latest.get(GAME_STATE.name)
            rods = latest.get(RODS_STATE.name)
            joints = self._joints(rods) if rods is not None else None
        if ball is None and game is None:
            return None
        snapshot = TableSnapshot(stamp_ns=stamp_ns((ball or game).header.stamp),
                                 tracker=tracker)
        if ball is not None:
            snapshot.ball = BallView(float(ball.x), float(ball.y), bool(ball.visible),
                                     float(ball.position_stddev))
        if joints is not None and len(joints) == len(self.joint_index):
            snapshot.joints = joints
        if game is not None:
            snapshot.score = (int(game.home_score), int(game.away_score))
            snapshot.elapsed, snapshot.phase = float(game.elapsed), int(game.phase)
            snapshot.step = int(game.step)
        if truth is not None:
            snapshot.truth = (float(truth.x), float(truth.y))
        if view is not None:
            snapshot.decision_times = {Team.HOME: float(view.home_decision_time),
                                       Team.AWAY: float(view.away_decision_time)}
        for team, topic in ((Team.HOME, HOME_ROD_TARGETS), (Team.AWAY, AWAY_ROD_TARGETS)):
            targets = latest.get(topic.name)
            if targets is not None:
                snapshot.decision_times[team] = float(getattr(targets, 'decision_time', 0.0))
        return snapshot

    def _joints(self, rods) -> np.ndarray:
        """/rods/state positions in joint_names order (the message may order them its way)."""
        position = np.zeros(len(self.joint_index))
        for name, value in zip(rods.name, rods.position, strict=False):
            index = self.joint_index.get(name)
            if index is not None:
                position[index] = value
        return position


def rotation_about_y(angle: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by `angle` radians about the table's y axis."""
    return (0.0, math.sin(angle / 2), 0.0, math.cos(angle / 2))


# A cylinder's axis is its local z; a rod lies along the table's y.
ROD_ALONG_Y = (-math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))


class TableScene:
    """Builds Scenes of one table; keeps the ball trail between calls."""

    def __init__(self, table: Table, trail_seconds: float = TRAIL_SECONDS) -> None:
        self.table = table
        self.trail_seconds = trail_seconds
        self._trail: deque[tuple[int, float, float]] = deque()
        self._static = self._table_part()
        self._rod_x = table.rod_x_table

    def scene(self, snapshot: TableSnapshot) -> Scene:
        """The scene of a snapshot; the trail grows by its ball (cleared if time went back)."""
        self._update_trail(snapshot)
        return Scene(snapshot.stamp_ns, (
            self._static, self._rods_part(snapshot.joints), self._ball_part(snapshot),
            self._trail_part(), self._hud_part(snapshot)))

    # --- the parts ------------------------------------------------------------------------

    def _table_part(self) -> Part:
        """Felt, walls with the goal mouths open, and the goals behind them."""
        length, width = self.table.field.length, self.table.field.width
        low, high = self.table.field.goal_y_range
        depth = self.table.field.goal_depth
        wall_z = WALL_HEIGHT / 2
        shapes = [
            Shape('cube', 'felt', (length / 2, width / 2, -FELT_THICKNESS / 2),
                  (length, width, FELT_THICKNESS), FELT),
            Shape('cube', 'wall_right', (length / 2, -WALL_THICKNESS / 2, wall_z),
                  (length + 2 * WALL_THICKNESS, WALL_THICKNESS, WALL_HEIGHT), WALL),
            Shape('cube', 'wall_left', (length / 2, width + WALL_THICKNESS / 2, wall_z),
                  (length + 2 * WALL_THICKNESS, WALL_THICKNESS, WALL_HEIGHT), WALL),
        ]
        for end, x in (('home', -WALL_THICKNESS / 2), ('away', length + WALL_THICKNESS / 2)):
            for side, (y0, y1) in (('right', (0.0, low)), ('left', (high, width))):
                shapes.append(Shape('cube', f'wall_{end}_{side}', (x, (y0 + y1) / 2, wall_z),
                                    (WALL_THICKNESS, y1 - y0, WALL_HEIGHT), WALL))
            goal_x = -depth / 2 if end == 'home' else length + depth / 2
            shapes.append(Shape('cube', f'goal_{end}', (goal_x, width / 2, -FELT_THICKNESS / 2),
                                (depth, high - low, FELT_THICKNESS), GOAL))
        return Part('table', shapes=tuple(shapes))

    def _rods_part(self, joints: np.ndarray | None) -> Part:
        """Each rod along y at its axis height; its players swung by the spin and slid."""
        table = self.table
        width = table.field.width
        axis_z = table.player.axis_height
        reach = table.player.reach
        shapes: list[Shape] = []
        for team in Team:
            colour = TEAM_COLOURS[team]
            base = int(team) * 2 * ROD_COUNT
            for rod in range(ROD_COUNT):
                spec = table.rods[rod]
                x = float(self._rod_x[team, rod])
                shapes.append(Shape('cylinder', f'{team.label}_{spec.name}_rod',
                                    (x, width / 2, axis_z), (0.012, 0.012, width), ROD,
                                    ROD_ALONG_Y))
                slide = spin = 0.0
                if joints is not None:
                    slide = float(joints[base + rod])
                    spin = float(joints[base + ROD_COUNT + rod])
                # The feet swing towards the team's attacking direction for a positive spin.
                angle = -spin * forward_sign_x(team)
                foot_x = x - math.sin(angle) * reach / 2
                foot_z = axis_z - math.cos(angle) * reach / 2
                for index, y_own in enumerate(table.player_y_own(rod, slide)):
                    y = float(y_own) if slide_sign_y(team) > 0 else width - float(y_own)
                    shapes.append(Shape('cube', f'{team.label}_{spec.name}_player_{index}',
                                        (foot_x, y, foot_z),
                                        (table.player.thickness, table.player.width, reach),
                                        colour, rotation_about_y(angle)))
        return Part('rods', shapes=tuple(shapes))

    def _ball_part(self, snapshot: TableSnapshot) -> Part:
        """The ball (orange when seen, grey while predicted), its 2-sigma disc, the truth."""
        ball = snapshot.ball
        if ball is None:
            return Part('ball')
        diameter = self.table.ball.diameter
        radius = diameter / 2
        shapes = [Shape('sphere', 'ball', (ball.x, ball.y, radius), (diameter,) * 3,
                        BALL_SEEN if ball.visible else BALL_PREDICTED)]
        if ball.position_stddev > 0:
            spread = 4 * ball.position_stddev + diameter
            shapes.append(Shape('cylinder', 'uncertainty', (ball.x, ball.y, 0.001),
                                (spread, spread, 0.002), UNCERTAINTY))
        if snapshot.truth is not None:
            shapes.append(Shape('sphere', 'truth', (*snapshot.truth, radius), (diameter,) * 3,
                                TRUTH_GHOST))
        return Part('ball', shapes=tuple(shapes))

    def _update_trail(self, snapshot: TableSnapshot) -> None:
        trail = self._trail
        if trail and snapshot.stamp_ns < trail[-1][0]:
            trail.clear()  # a new game, a replay sought back
        if snapshot.ball is not None and snapshot.ball.visible:
            trail.append((snapshot.stamp_ns, snapshot.ball.x, snapshot.ball.y))
        oldest = snapshot.stamp_ns - int(self.trail_seconds * 1e9)
        while trail and trail[0][0] < oldest:
            trail.popleft()

    def _trail_part(self) -> Part:
        if len(self._trail) < 2:
            return Part('trail')
        z = self.table.ball.radius
        points = tuple((x, y, z) for _, x, y in self._trail)
        return Part('trail', lines=(Line('trail', points, TRAIL, 0.004),))

    def _hud_part(self, snapshot: TableSnapshot) -> Part:
        """Score, clock and phase above the table; decision times and the tracker beside."""
        length, width = self.table.field.length, self.table.field.width
        home, away = snapshot.score
        phase = PHASE_NAMES.get(snapshot.phase, '') if snapshot.phase is not None else ''
        lines = [f'home {home} : {away} away   {snapshot.elapsed:5.1f} s   {phase}'.rstrip()]
        for team in Team:
            if team in snapshot.decision_times:
                lines.append(f'{team.label} decides in '
                             f'{snapshot.decision_times[team] * 1e3:.2f} ms')
        if snapshot.tracker:
            lines.append(f'tracker: {snapshot.tracker}')
        labels = tuple(
            Label(f'hud_{row}', (length / 2, width + 0.08 + 0.06 * (len(lines) - 1 - row),
                                 WALL_HEIGHT), text, size=0.05 if row == 0 else 0.035)
            for row, text in enumerate(lines))
        return Part('hud', labels=labels)
