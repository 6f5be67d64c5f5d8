"""pymunk physics of the table: a ball on a walled field with two goal pockets, eight rods.

The scene, top-down at ball-centre height (docs/physics.md explains the model):
- the ball is a dynamic circle, slowed by cloth damping and rolling resistance, pushed out
  of the slanted corners and edges by a constant acceleration;
- the walls are thick static segments, open at the goal mouths onto pockets;
- each rod is one kinematic body carrying its players' feet as boxes. The body sits where the
  feet cut the ball plane: shifted along the rod by the slide joint, forward by the spin
  (axis depth * tan(spin)). Kinematic bodies are never moved by the ball (one-way contact),
  and their velocity, a swing's forward speed included, is what a collision transfers;
- rods follow their targets through a controller with speed and acceleration limits.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pymunk

from foosball_core.joints import JointController, joint_step
from foosball_core.table import ROD_COUNT, Table, Team, forward_sign_x, slide_sign_y
from foosball_core.walls import wall_segments

_BALL = 0b01
_PLAYER = 0b10
_FEET_DOWN = pymunk.ShapeFilter(categories=_PLAYER)
_FEET_UP = pymunk.ShapeFilter(categories=_PLAYER, mask=0)
# The bits set in each mask of the 8 rod bodies (or rods), lowest first: _SET_BITS[mask].
_SET_BITS = tuple(tuple(bit for bit in range(2 * ROD_COUNT) if mask >> bit & 1)
                  for mask in range(1 << 2 * ROD_COUNT))
# pymunk.Body's velocity setter, for the per-step writes: `body.velocity = v` first passes
# through the __setattr__ of pymunk's typing mixin, which doubles the cost of the write.
_set_velocity = pymunk.Body.velocity.fset
# The joint law (foosball_core.joints), compiled for the rod step.
_joint_step = numba.njit(cache=True)(joint_step)


@numba.njit(cache=True)
def control_joints(position, velocity, target, max_speed, max_accel, dt, rate):
    """joint_step over every joint of the arrays, in place."""
    for j in range(position.shape[0]):
        position[j], velocity[j] = _joint_step(position[j], velocity[j], target[j],
                                               max_speed[j], max_accel[j], dt, rate)


@numba.njit(cache=True)
def _drive_rods(joints, limits, dt, rate, offset, side, physics_rate, contact_angle, feet_down,
                speed):  # pragma: no cover - compiled
    """One frame of the rods: control_joints moves both teams' joints, then _rod_motion gives
    the bodies their velocities.

    joints is (position, velocity, target) x teams x joints, limits (max speed, max
    acceleration) x joints. Returns (spinning, fastest, moved, lifted, at_rest). spinning is
    True when a rod spins or moved forward last frame: the feet's offsets then change, and
    they are numpy's tan (TablePhysics._foot_offsets, so that results do not depend on
    numba's tan), so this stops after the controller (the other values are then 0 / False)
    and the caller finishes with _rod_motion. Otherwise the rest is _rod_motion's result.
    """
    position, velocity, target = joints[0], joints[1], joints[2]
    rods = position.shape[1] // 2
    spinning = False
    for team in range(position.shape[0]):
        control_joints(position[team], velocity[team], target[team], limits[0], limits[1],
                       dt, rate)
        for rod in range(rods):
            if velocity[team, rods + rod] != 0.0 or speed[team, rod, 0] != 0.0:
                spinning = True
    if spinning:
        return True, 0.0, 0, 0, False
    fastest, moved, lifted, at_rest = _rod_motion(joints, offset, offset, False, side,
                                                  physics_rate, contact_angle, feet_down,
                                                  speed)
    return False, fastest, moved, lifted, at_rest


@numba.njit(cache=True)
def _rod_motion(joints, offset, new_offset, spinning, side, rate, contact_angle, feet_down,
                speed):  # pragma: no cover - compiled
    """Each rod body's velocity for this frame, from the joints the controller just moved.

    Forward (x): the change of the feet's offset (new_offset, used only when spinning; the
    offsets are then updated in place), zero otherwise; sideways (y): the slide speed times
    the team's side sign. speed (teams, rods, 2) holds the velocities the bodies have now and
    is updated in place. feet_down (teams, rods) is updated when spinning moves a rod's feet
    across the contact angle. Returns (fastest body speed, bit mask of the bodies whose
    velocity changed, bit mask of the rods whose feet were lifted or lowered, whether every
    joint rests on its target); bits are numbered team * rods + rod.
    """
    position, velocity, target = joints[0], joints[1], joints[2]
    teams, rods = position.shape[0], position.shape[1] // 2
    fastest = 0.0
    moved = 0
    lifted = 0
    at_rest = True
    for team in range(teams):
        for rod in range(rods):
            bit = 1 << (team * rods + rod)
            speed_x = speed[team, rod, 0]
            if spinning:
                speed_x = (new_offset[team, rod] - offset[team, rod]) * rate
                offset[team, rod] = new_offset[team, rod]
                down = abs(position[team, rods + rod]) < contact_angle
                if down != feet_down[team, rod]:
                    feet_down[team, rod] = down
                    lifted |= bit
            speed_y = velocity[team, rod] * side[team]
            if speed_x != speed[team, rod, 0] or speed_y != speed[team, rod, 1]:
                speed[team, rod, 0] = speed_x
                speed[team, rod, 1] = speed_y
                moved |= bit
            fastest = max(fastest, abs(speed_x), abs(speed_y))
        for joint in range(2 * rods):
            if velocity[team, joint] != 0.0 or position[team, joint] != target[team, joint]:
                at_rest = False
    return fastest, moved, lifted, at_rest


@numba.njit(cache=True)
def _clamped_target(slide, spin, low, high, joint):  # pragma: no cover - compiled
    """Joint's requested value clamped to [low, high] as np.minimum then np.maximum do (a NaN
    passes through)."""
    rods = slide.shape[0]
    value = slide[joint] if joint < rods else spin[joint - rods]
    if value > high[joint]:
        value = high[joint]
    if value < low[joint]:
        value = low[joint]
    return value


@numba.njit('int64(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1])',
            cache=True)
def _clamp_targets(slide, spin, low, high, target):  # pragma: no cover - compiled
    """Set one team's target [slide x4, spin x4] to the request clamped to [low, high].

    Returns 1 when target changed, 0 when it already held these values (compared with ==)
    and -1, leaving target untouched, when slide or spin does not have one value per rod.
    The explicit signature makes any other argument type a TypeError instead of a new
    compilation: TablePhysics.set_targets then converts it.
    """
    rods = slide.shape[0]
    joints = target.shape[0]
    if spin.shape[0] != rods or low.shape[0] != joints or high.shape[0] != joints \
            or joints != 2 * rods:
        return -1
    for joint in range(joints):
        if _clamped_target(slide, spin, low, high, joint) != target[joint]:
            for other in range(joints):
                target[other] = _clamped_target(slide, spin, low, high, other)
            return 1
    return 0


class TablePhysics:
    """The physical table: ball, walls, goal pockets and the eight driven rods."""

    def __init__(self, table: Table) -> None:
        self.table = table
        self.dt = table.physics.dt
        limits = table.limits
        # Joint arrays, shape (2 teams, 8): columns 0-3 slide (m), 4-7 spin (rad). They are
        # views of one block, which the compiled rod step takes as one argument.
        self._joints = np.zeros((3, 2, 2 * ROD_COUNT))
        self.joint_position, self.joint_velocity, self.joint_target = self._joints
        self._target_rows = tuple(self.joint_target[team] for team in Team)  # in-place views
        travel = table.slide_travel
        self._target_low = np.concatenate([-travel, np.full(ROD_COUNT, limits.spin_min)])
        self._target_high = np.concatenate([travel, np.full(ROD_COUNT, limits.spin_max)])
        self._controller = JointController(
            max_speed=np.repeat([limits.slide_speed, limits.spin_speed], ROD_COUNT),
            max_acceleration=np.repeat(
                [limits.slide_acceleration, limits.spin_acceleration], ROD_COUNT),
            dt=self.dt,
        )
        # The controller's limits as _drive_rods takes them: (max speed, max acceleration).
        self._limits = np.stack([self._controller.max_speed, self._controller.max_acceleration])
        # Table-frame placement of each rod body: x = rod_x + fwd * foot_offset(spin),
        # y = width / 2 + side * slide.
        self._rod_x = table.rod_x_table
        self._forward = np.array([[forward_sign_x(t)] for t in Team])
        self._side = np.array([[slide_sign_y(t)] for t in Team])
        self._side_sign = self._side[:, 0].copy()  # (2,), as _drive_rods takes it
        self._forward_depth = self._forward * table.contact_depth
        self._contact_angle = table.contact_angle
        self.physics_rate = float(table.physics.rate)
        self._at_rest = False
        self._init_step_constants()

        self.space = pymunk.Space()
        self.space.iterations = table.physics.solver_iterations
        self.space.damping = table.ball.damping_per_second
        # pymunk's defaults assume pixels; in metres the allowed overlap must be sub-mm.
        self.space.collision_slop = 0.0002
        self.space.collision_bias = 0.0
        self._build_walls()
        self._build_ball()
        self._build_rods()

    # --- scene ----------------------------------------------------------------------------

    def _build_walls(self) -> None:
        """Side walls, end walls broken by the goal mouths, and a pocket behind each mouth."""
        body = self.space.static_body
        for wall in wall_segments(self.table):
            segment = pymunk.Segment(body, wall.start, wall.end, wall.radius)
            segment.elasticity = wall.restitution
            self.space.add(segment)

    def _build_ball(self) -> None:
        spec = self.table.ball
        moment = pymunk.moment_for_circle(spec.mass, 0, spec.radius)
        self.ball_body = pymunk.Body(spec.mass, moment)
        ball = pymunk.Circle(self.ball_body, spec.radius)
        ball.elasticity = 1.0  # restitution comes from the surfaces (pymunk multiplies)
        ball.friction = 0.0
        ball.filter = pymunk.ShapeFilter(categories=_BALL)
        self.space.add(self.ball_body, ball)
        self.set_ball(*self.table.field.centre)

    def _build_rods(self) -> None:
        """One kinematic body per rod, its feet as boxes around the rod's player offsets."""
        player = self.table.player
        half_x, half_y = player.thickness / 2, player.width / 2
        self.rod_bodies: list[list[pymunk.Body]] = [[], []]
        self._rod_shapes: list[list[list[pymunk.Poly]]] = [[], []]
        for team in Team:
            for rod, spec in enumerate(self.table.rods):
                body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
                body.position = (self._rod_x[team, rod], self.table.field.width / 2)
                feet = []
                for offset in spec.player_offsets * slide_sign_y(team):
                    foot = pymunk.Poly(body, [
                        (-half_x, offset - half_y), (half_x, offset - half_y),
                        (half_x, offset + half_y), (-half_x, offset + half_y)])
                    foot.elasticity = player.restitution
                    foot.friction = 0.0
                    foot.filter = _FEET_DOWN
                    feet.append(foot)
                self.space.add(body, *feet)
                self.rod_bodies[team].append(body)
                self._rod_shapes[team].append(feet)
        self._feet_down = np.ones((2, ROD_COUNT), dtype=bool)
        # Each rod body's velocity as last set, [team, rod, (x, y)]; flat: body by body.
        self._speed = np.zeros((2, ROD_COUNT, 2))
        self._flat_speed = self._speed.reshape(-1)
        self._offset = np.zeros((2, ROD_COUNT))
        self._flat_bodies = [body for team_bodies in self.rod_bodies for body in team_bodies]
        self._flat_shapes = [feet for team_shapes in self._rod_shapes for feet in team_shapes]

    def _init_step_constants(self) -> None:
        """The per-frame numbers of the ball and substep rules, read once from the table (the
        products are formed exactly as the rules state them, so the results are the same)."""
        table, dt = self.table, self.dt
        field, slopes, ball = table.field, table.slopes, table.ball
        self._length, self._width = field.length, field.width
        self._radius = ball.radius
        self._goal_y0, self._goal_y1 = field.goal_y_range
        self._wall_restitution = field.wall_restitution
        self._rolling_step = ball.rolling_deceleration * dt
        self._edge_width = slopes.edge_width
        self._edge_step = slopes.edge_acceleration * dt
        self._corner = slopes.corner_size
        self._corner_step = slopes.corner_acceleration * dt * math.sqrt(0.5)
        self._max_substeps = table.physics.max_substeps
        self._max_travel = table.physics.max_travel_per_substep
        # The space's time step for each substep count (dt / n, as the rule divides it).
        self._sub_dt = [0.0] + [dt / n for n in range(1, self._max_substeps + 1)]

    # --- commands and state ---------------------------------------------------------------

    def set_targets(self, team: Team, slide: np.ndarray, spin: np.ndarray) -> None:
        """Request joint targets for one team, clamped to travel and spin limits.

        Called twice per step, so float64 vectors go straight to a compiled clamp; anything
        else (lists, scalars, other dtypes, strided or read-only views) is first broadcast
        into a fresh vector per rod, which also raises for a shape that does not fit.
        """
        low, high, target = self._target_low, self._target_high, self._target_rows[team]
        try:
            changed = _clamp_targets(slide, spin, low, high, target)
        except TypeError:
            changed = -1
        if changed < 0:
            changed = _clamp_targets(self._rod_vector(slide), self._rod_vector(spin), low,
                                     high, target)
        if changed:
            self._at_rest = False

    @staticmethod
    def _rod_vector(values) -> np.ndarray:
        """values as a new float64 vector of one value per rod (broadcast, or ValueError)."""
        vector = np.empty(ROD_COUNT)
        vector[:] = values
        return vector

    def set_joints(self, team: Team, slide: np.ndarray, spin: np.ndarray,
                   slide_velocity=None, spin_velocity=None) -> None:
        """Place one team's rods directly (scene set-up, forward models, tests)."""
        self.joint_position[team, :ROD_COUNT] = slide
        self.joint_position[team, ROD_COUNT:] = spin
        self.joint_velocity[team, :ROD_COUNT] = 0.0 if slide_velocity is None else slide_velocity
        self.joint_velocity[team, ROD_COUNT:] = 0.0 if spin_velocity is None else spin_velocity
        np.clip(self.joint_position, self._target_low, self._target_high,
                out=self.joint_position)
        for rod in range(ROD_COUNT):
            x, y = self._rod_placement(team, rod, self.joint_position[team])
            self.rod_bodies[team][rod].position = (x, y)
            self.rod_bodies[team][rod].velocity = (0.0, 0.0)
        self._speed[team] = 0.0
        self._offset = self._foot_offsets(self.joint_position[:, ROD_COUNT:])
        self._update_contact()
        self._at_rest = False

    def set_ball(self, x: float, y: float, vx: float = 0.0, vy: float = 0.0) -> None:
        self.ball_body.position = (x, y)
        self.ball_body.velocity = (vx, vy)
        self._ball = (float(x), float(y), float(vx), float(vy))

    def ball_state(self) -> tuple[float, float, float, float]:
        """Ball (x, y, vx, vy) in the table frame. Only set_ball and step move the ball, so
        this is their cached result: the observers of a step do not read pymunk again."""
        return self._ball

    def _read_ball(self) -> tuple[float, float, float, float]:
        position = self.ball_body.position
        velocity = self.ball_body.velocity
        return position.x, position.y, velocity.x, velocity.y

    def feet_down(self) -> np.ndarray:
        """(2, 4) whether each rod's feet currently reach the ball plane."""
        return self._feet_down.copy()

    def foot_positions(self, team: Team, rod: int) -> np.ndarray:
        """(players, 2) table-frame centres of a rod's footprints at ball height."""
        body = self.rod_bodies[team][rod]
        offsets = self.table.rods[rod].player_offsets * slide_sign_y(team)
        return np.column_stack([np.full(len(offsets), body.position.x),
                                body.position.y + offsets])

    def _rod_placement(self, team: int, rod: int, joints: np.ndarray) -> tuple[float, float]:
        forward = self._forward[team, 0] * float(self.table.foot_offset(joints[ROD_COUNT + rod]))
        x = self._rod_x[team, rod] + forward
        y = self.table.field.width / 2 + self._side[team, 0] * joints[rod]
        return x, y

    # --- stepping -------------------------------------------------------------------------

    def step(self) -> tuple[float, float, float, float]:
        """Advance the table by one frame (1 / rate seconds); return the new ball state."""
        rod_speed = self._move_rods()
        x, y, vx, vy = self._ball
        vx, vy = self._ball_forces(x, y, vx, vy)
        ball = self.ball_body
        _set_velocity(ball, (vx, vy))
        travel = (math.hypot(vx, vy) + rod_speed) * self.dt
        substeps = min(self._max_substeps, max(1, math.ceil(travel / self._max_travel)))
        space_step, sub_dt = self.space.step, self._sub_dt[substeps]
        for _ in range(substeps):
            space_step(sub_dt)
        self._ball = self._contain_ball(*self._read_ball())
        return self._ball

    def _contain_ball(self, x: float, y: float, vx: float, vy: float):
        """Keep the ball inside the walls when a foot pins it against one; return its state.

        Kinematic feet have infinite mass, so a foot sliding into the wall would squeeze the
        ball through it; on a real table the ball jumps over the foot. Here it is put back on
        the wall's surface with its velocity into the wall reflected.
        """
        radius, length = self._radius, self._length
        in_mouth = self._goal_y0 <= y <= self._goal_y1
        new_x = x if in_mouth else min(max(x, radius), length - radius)
        new_y = min(max(y, radius), self._width - radius) if (0.0 <= x <= length) else y
        if new_x == x and new_y == y:
            return x, y, vx, vy
        restitution = self._wall_restitution
        if new_y != y:
            vy = -vy * restitution if (new_y - y) * vy < 0 else vy
        if new_x != x:
            vx = -vx * restitution if (new_x - x) * vx < 0 else vx
        self.set_ball(new_x, new_y, vx, vy)
        return new_x, new_y, vx, vy

    def _move_rods(self) -> float:
        """Run the joint controller and give each rod body the velocity that takes it to its
        new placement within this frame. Returns the fastest rod body speed (m/s).

        The controller and the bookkeeping are compiled (_drive_rods, _rod_motion); only the
        feet's offsets (numpy's tan, while a rod spins) and the pymunk writes for the bodies
        whose velocity changed and the rods whose feet crossed the contact angle are left to
        Python.
        """
        if self._at_rest:
            return 0.0
        joints, offset, side, rate = self._joints, self._offset, self._side_sign, self.physics_rate
        contact_angle, feet_down, speed = self._contact_angle, self._feet_down, self._speed
        spinning, fastest, moved, lifted, at_rest = _drive_rods(
            joints, self._limits, self.dt, self._controller.rate, offset, side, rate,
            contact_angle, feet_down, speed)
        if spinning:  # forward: the change of the feet's offset this frame
            fastest, moved, lifted, at_rest = _rod_motion(
                joints, offset, self._foot_offsets(self.joint_position[:, ROD_COUNT:]), True,
                side, rate, contact_angle, feet_down, speed)
        if moved:
            bodies, flat = self._flat_bodies, self._flat_speed.tolist()
            for index in _SET_BITS[moved]:
                _set_velocity(bodies[index], (flat[2 * index], flat[2 * index + 1]))
        if lifted:
            feet_down, shapes = self._feet_down.ravel().tolist(), self._flat_shapes
            for index in _SET_BITS[lifted]:
                shape_filter = _FEET_DOWN if feet_down[index] else _FEET_UP
                for foot in shapes[index]:
                    foot.filter = shape_filter
        self._at_rest = at_rest
        return fastest

    def _foot_offsets(self, spin: np.ndarray) -> np.ndarray:
        """(2, 4) table-frame x offset of each rod's feet at ball height for its spin."""
        offset = np.minimum(spin, self._contact_angle)
        np.maximum(offset, -self._contact_angle, out=offset)
        np.tan(offset, out=offset)
        offset *= self._forward_depth
        return offset

    def _update_contact(self) -> None:
        """Lift the feet out of the ball plane (or lower them) as the spin crosses the
        contact angle."""
        down = np.abs(self.joint_position[:, ROD_COUNT:]) < self._contact_angle
        if not (down != self._feet_down).any():
            return
        for team, rod in zip(*np.nonzero(down != self._feet_down), strict=True):
            shape_filter = _FEET_DOWN if down[team, rod] else _FEET_UP
            for foot in self._rod_shapes[team][rod]:
                foot.filter = shape_filter
        self._feet_down = down

    def _ball_forces(self, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """Ball velocity after this frame's rolling resistance and slope accelerations."""
        speed = math.hypot(vx, vy)
        if speed > 0.0:
            keep = max(0.0, speed - self._rolling_step) / speed
            vx, vy = vx * keep, vy * keep
        length = self._length
        if 0.0 <= x <= length:
            width, edge = self._width, self._edge_width
            if y < edge:
                vy += self._edge_step
            elif y > width - edge:
                vy -= self._edge_step
            corner = self._corner
            near_x = x < corner or x > length - corner
            near_y = y < corner or y > width - corner
            if near_x and near_y:
                push = self._corner_step
                vx += push if x < corner else -push
                vy += push if y < corner else -push
        return vx, vy
