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
from dataclasses import dataclass

import numba
import numpy as np
import pymunk

from foosball_sim.table import ROD_COUNT, Table, Team, forward_sign_x, slide_sign_y

_BALL = 0b01
_PLAYER = 0b10
_FEET_DOWN = pymunk.ShapeFilter(categories=_PLAYER)
_FEET_UP = pymunk.ShapeFilter(categories=_PLAYER, mask=0)
WALL_RADIUS = 0.03  # thickness of the wall capsules (only their surface matters)
NET_RESTITUTION = 0.1  # the goal net swallows the ball


@dataclass(frozen=True)
class WallSegment:
    """A static capsule: the segment from start to end, thickened by radius."""

    start: tuple[float, float]
    end: tuple[float, float]
    radius: float
    restitution: float


def wall_segments(table: Table) -> list[WallSegment]:
    """The table's walls as capsules running along the outside of the field, so that their
    surface is the field edge: side walls, end walls broken by the goal mouths, and a pocket
    behind each mouth whose net swallows the ball. Shared by the simulator and the agents'
    forward model."""
    field = table.field
    length, width, depth = field.length, field.width, field.goal_depth
    y0, y1 = field.goal_y_range
    r = WALL_RADIUS
    walls = [
        ((-depth - r, -r), (length + depth + r, -r)),  # side wall along y = 0
        ((-depth - r, width + r), (length + depth + r, width + r)),  # along y = width
        ((-r, -r), (-r, y0 - r)),  # home end wall, either side of the mouth
        ((-r, y1 + r), (-r, width + r)),
        ((length + r, -r), (length + r, y0 - r)),  # away end wall
        ((length + r, y1 + r), (length + r, width + r)),
    ]
    nets = [
        ((-depth - r, y0 - r), (-r, y0 - r)),  # home pocket: sides and back
        ((-depth - r, y1 + r), (-r, y1 + r)),
        ((-depth - r, y0 - r), (-depth - r, y1 + r)),
        ((length + r, y0 - r), (length + depth + r, y0 - r)),  # away pocket
        ((length + r, y1 + r), (length + depth + r, y1 + r)),
        ((length + depth + r, y0 - r), (length + depth + r, y1 + r)),
    ]
    return ([WallSegment(a, b, r, field.wall_restitution) for a, b in walls]
            + [WallSegment(a, b, r, NET_RESTITUTION) for a, b in nets])


class JointController:
    """Drives joints to targets time-optimally under speed and acceleration limits.

    Vectorised over any number of joints (the simulator: 2 teams x (4 slide + 4 spin)). Each
    step the commanded speed is the fastest from which the joint can still stop at its target,
    capped by the speed limit and by reaching the target within this step; the change of
    speed is capped by the acceleration limit.
    """

    def __init__(self, max_speed: np.ndarray, max_acceleration: np.ndarray, dt: float) -> None:
        self.max_speed = np.asarray(max_speed, dtype=float)
        self.max_acceleration = np.asarray(max_acceleration, dtype=float)
        self.dt = dt
        self._rate = 1.0 / dt
        self._flat_limits: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def step(self, position: np.ndarray, velocity: np.ndarray, target: np.ndarray) -> None:
        """Advance position and velocity (in place) by one step towards target; the limits
        broadcast against the joints' shape (e.g. per-rod limits for (teams, rods))."""
        limits = self._flat_limits.get(position.shape)
        if limits is None:
            limits = tuple(np.ascontiguousarray(np.broadcast_to(limit, position.shape)).ravel()
                           for limit in (self.max_speed, self.max_acceleration))
            self._flat_limits[position.shape] = limits
        flat_position, flat_velocity = position.reshape(-1), velocity.reshape(-1)
        control_joints(flat_position, flat_velocity,
                       np.ascontiguousarray(target, dtype=float).reshape(-1), *limits,
                       self.dt, self._rate)
        if not np.shares_memory(flat_position, position):  # not contiguous: write back
            position[...] = flat_position.reshape(position.shape)
        if not np.shares_memory(flat_velocity, velocity):
            velocity[...] = flat_velocity.reshape(velocity.shape)


@numba.njit(cache=True)
def control_joints(position, velocity, target, max_speed, max_accel, dt, rate):
    """JointController's law, joint by joint, compiled: shared by the simulator and the
    agents' forward model (foosball_agents.forward_model), so both move rods identically."""
    for j in range(position.shape[0]):
        error = target[j] - position[j]
        distance = abs(error)
        wanted = min(math.sqrt(2.0 * max_accel[j] * distance), max_speed[j])
        wanted = min(wanted, distance * rate)
        wanted = math.copysign(wanted, error) - velocity[j]
        max_dv = max_accel[j] * dt
        velocity[j] += max(min(wanted, max_dv), -max_dv)
        position[j] += velocity[j] * dt


class TablePhysics:
    """The physical table: ball, walls, goal pockets and the eight driven rods."""

    def __init__(self, table: Table) -> None:
        self.table = table
        self.dt = table.physics.dt
        limits = table.limits
        # Joint arrays, shape (2 teams, 8): columns 0-3 slide (m), 4-7 spin (rad).
        self.joint_position = np.zeros((2, 2 * ROD_COUNT))
        self.joint_velocity = np.zeros((2, 2 * ROD_COUNT))
        self.joint_target = np.zeros((2, 2 * ROD_COUNT))
        self._wanted = np.zeros(2 * ROD_COUNT)
        travel = table.slide_travel
        self._target_low = np.concatenate([-travel, np.full(ROD_COUNT, limits.spin_min)])
        self._target_high = np.concatenate([travel, np.full(ROD_COUNT, limits.spin_max)])
        self._controller = JointController(
            max_speed=np.repeat([limits.slide_speed, limits.spin_speed], ROD_COUNT),
            max_acceleration=np.repeat(
                [limits.slide_acceleration, limits.spin_acceleration], ROD_COUNT),
            dt=self.dt,
        )
        # Table-frame placement of each rod body: x = rod_x + fwd * foot_offset(spin),
        # y = width / 2 + side * slide.
        self._rod_x = table.rod_x_table
        self._forward = np.array([[forward_sign_x(t)] for t in Team])
        self._side = np.array([[slide_sign_y(t)] for t in Team])
        self._forward_depth = self._forward * table.contact_depth
        self._contact_angle = table.contact_angle
        self.physics_rate = float(table.physics.rate)
        self._at_rest = False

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
        self._speed_x = np.zeros((2, ROD_COUNT))
        self._speed_y = np.zeros((2, ROD_COUNT))
        self._offset = np.zeros((2, ROD_COUNT))
        self._flat_bodies = [body for team_bodies in self.rod_bodies for body in team_bodies]

    # --- commands and state ---------------------------------------------------------------

    def set_targets(self, team: Team, slide: np.ndarray, spin: np.ndarray) -> None:
        """Request joint targets for one team, clamped to travel and spin limits."""
        wanted = self._wanted
        wanted[:ROD_COUNT] = slide
        wanted[ROD_COUNT:] = spin
        np.minimum(wanted, self._target_high, out=wanted)
        np.maximum(wanted, self._target_low, out=wanted)
        target = self.joint_target[team]
        if not (wanted == target).all():
            target[:] = wanted
            self._at_rest = False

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
        self._speed_x[team] = 0.0
        self._speed_y[team] = 0.0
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
        x, y, vx, vy = self.ball_state()
        vx, vy = self._ball_forces(x, y, vx, vy)
        self.ball_body.velocity = (vx, vy)
        travel = (math.hypot(vx, vy) + rod_speed) * self.dt
        physics = self.table.physics
        substeps = min(physics.max_substeps,
                       max(1, math.ceil(travel / physics.max_travel_per_substep)))
        sub_dt = self.dt / substeps
        for _ in range(substeps):
            self.space.step(sub_dt)
        self._ball = self._contain_ball(*self._read_ball())
        return self._ball

    def _contain_ball(self, x: float, y: float, vx: float, vy: float):
        """Keep the ball inside the walls when a foot pins it against one; return its state.

        Kinematic feet have infinite mass, so a foot sliding into the wall would squeeze the
        ball through it; on a real table the ball jumps over the foot. Here it is put back on
        the wall's surface with its velocity into the wall reflected.
        """
        field, radius = self.table.field, self.table.ball.radius
        low, high = radius, field.width - radius
        y0, y1 = field.goal_y_range
        in_mouth = y0 <= y <= y1
        new_x = x if in_mouth else min(max(x, radius), field.length - radius)
        new_y = min(max(y, low), high) if (0.0 <= x <= field.length) else y
        if new_x == x and new_y == y:
            return x, y, vx, vy
        restitution = field.wall_restitution
        if new_y != y:
            vy = -vy * restitution if (new_y - y) * vy < 0 else vy
        if new_x != x:
            vx = -vx * restitution if (new_x - x) * vx < 0 else vx
        self.set_ball(new_x, new_y, vx, vy)
        return new_x, new_y, vx, vy

    def _move_rods(self) -> float:
        """Run the joint controller and give each rod body the velocity that takes it to its
        new placement within this frame. Returns the fastest rod body speed (m/s)."""
        if self._at_rest:
            return 0.0
        position, velocity = self.joint_position, self.joint_velocity
        self._controller.step(position, velocity, self.joint_target)
        # Forward: the change of the feet's offset this frame (skipped while no rod spins);
        # sideways: the slide speed.
        if velocity[:, ROD_COUNT:].any() or self._speed_x.any():
            offset = self._foot_offsets(position[:, ROD_COUNT:])
            speed_x = offset - self._offset
            speed_x *= self.physics_rate
            self._offset = offset
            self._update_contact()
        else:
            speed_x = self._speed_x
        speed_y = velocity[:, :ROD_COUNT] * self._side
        changed = (speed_x != self._speed_x) | (speed_y != self._speed_y)
        xs, ys = speed_x.ravel().tolist(), speed_y.ravel().tolist()
        if changed.any():
            bodies = self._flat_bodies
            for index in np.flatnonzero(changed).tolist():
                bodies[index].velocity = (xs[index], ys[index])
            self._speed_x, self._speed_y = speed_x, speed_y
        if not velocity.any() and (position == self.joint_target).all():
            self._at_rest = True
        return max(max(xs), -min(xs), max(ys), -min(ys))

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
        table, dt = self.table, self.dt
        speed = math.hypot(vx, vy)
        if speed > 0.0:
            keep = max(0.0, speed - table.ball.rolling_deceleration * dt) / speed
            vx, vy = vx * keep, vy * keep
        slopes, field = table.slopes, table.field
        if 0.0 <= x <= field.length:
            if y < slopes.edge_width:
                vy += slopes.edge_acceleration * dt
            elif y > field.width - slopes.edge_width:
                vy -= slopes.edge_acceleration * dt
            corner = slopes.corner_size
            near_x = x < corner or x > field.length - corner
            near_y = y < corner or y > field.width - corner
            if near_x and near_y:
                push = slopes.corner_acceleration * dt * math.sqrt(0.5)
                vx += push if x < corner else -push
                vy += push if y < corner else -push
        return vx, vy
