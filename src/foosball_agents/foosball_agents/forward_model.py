"""The planners' forward model: many candidate futures of the table, simulated together.

An agent cannot reach into the simulator (on the real table there is none). Each decision it
rebuilds the table from its observation and the table config, and rolls every candidate's rod
targets forward on a model of the same physics as foosball_sim.physics: the same joint
controller, foot geometry, wall capsules, damping, rolling resistance, slopes, restitution and
substepping, with the opponent held static at its current position (thesis 3.1.1), or, given
the opponent's targets, moving its rods towards them by the same joint law.

The model runs in the team's own frame (it attacks +x) and is compiled with numba: one
rollout of 40 candidates over 0.25 s costs well under a millisecond. A candidate shares the
last candidate's future until the ball comes near a rod where the two differ: it is simulated
from that frame on only, and not at all where the ball never comes near such a rod (a
planner's per-rod variations of one plan, where the ball is far from the rod changed).
tests/agents/test_forward_model.py bounds its disagreement with the pymunk simulator and
checks the shared futures against candidates rolled alone.

A ForwardModel runs its kernel once when it is made (`warm_up`): numba loads a kernel from
its cache (tens of ms, more on a busy machine) or compiles it (seconds) on its first call,
which would otherwise be an agent's first decision on the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from foosball_core.joints import joint_step
from foosball_core.table import ROD_COUNT, Table, Team
from foosball_core.types import JointState, Observation, RodTargets
from foosball_core.walls import wall_segments

# Indices into the packed scalar parameter vector handed to the kernel.
(P_DT, P_RATE, P_DEPTH, P_CONTACT, P_HX, P_HY, P_RADIUS, P_FOOT_E, P_DAMPING, P_ROLLING,
 P_EDGE_W, P_EDGE_A, P_CORNER, P_CORNER_A, P_LENGTH, P_WIDTH, P_GOAL0, P_GOAL1, P_WALL_R,
 P_MAX_TRAVEL, P_MAX_SUBSTEPS, P_WALL_E, P_FREE_X0, P_FREE_X1, P_FREE_Y0, P_FREE_Y1,
 P_COUNT) = range(27)
NEAR_MARGIN = 1e-9  # m: rounding room in the test of which rods the ball came near

_joint_step = numba.njit(cache=True)(joint_step)


@dataclass(frozen=True)
class RolloutResult:
    """Where each candidate left the ball, and the goals it scored or conceded on the way."""

    ball: np.ndarray  # (N, 4) x, y, vx, vy in the team frame at the end of the horizon
    goals_for: np.ndarray  # (N,) 1 where the candidate scored
    goals_against: np.ndarray  # (N,) 1 where it conceded


class ForwardModel:
    """Rolls candidate rod-target sequences forward from an observation, all at once."""

    def __init__(self, table: Table) -> None:
        self.table = table
        limits, field, slopes = table.limits, table.field, table.slopes
        params = np.zeros(P_COUNT)
        params[P_DT] = table.physics.dt
        params[P_RATE] = table.physics.rate
        params[P_DEPTH] = table.contact_depth
        params[P_CONTACT] = table.contact_angle
        params[P_HX] = table.player.thickness / 2
        params[P_HY] = table.player.width / 2
        params[P_RADIUS] = table.ball.radius
        params[P_FOOT_E] = table.player.restitution
        params[P_DAMPING] = table.ball.damping_per_second
        params[P_ROLLING] = table.ball.rolling_deceleration
        params[P_EDGE_W] = slopes.edge_width
        params[P_EDGE_A] = slopes.edge_acceleration
        params[P_CORNER] = slopes.corner_size
        params[P_CORNER_A] = slopes.corner_acceleration
        params[P_LENGTH] = field.length
        params[P_WIDTH] = field.width
        params[P_GOAL0], params[P_GOAL1] = field.goal_y_range
        walls = wall_segments(table)
        params[P_WALL_R] = walls[0].radius
        params[P_MAX_TRAVEL] = table.physics.max_travel_per_substep
        params[P_MAX_SUBSTEPS] = table.physics.max_substeps
        params[P_WALL_E] = field.wall_restitution
        reach = walls[0].radius + table.ball.radius
        boxes = np.array([[min(w.start[0], w.end[0]) - reach, max(w.start[0], w.end[0]) + reach,
                           min(w.start[1], w.end[1]) - reach, max(w.start[1], w.end[1]) + reach]
                          for w in walls])
        params[P_FREE_X0:P_FREE_Y1 + 1] = free_box(boxes, field.length, field.width)
        self._params = params
        # Per wall: its ends, restitution, and its bounding box grown by the contact reach,
        # outside which the ball cannot touch it (a cheap test before the exact one).
        self._walls = np.array([[*w.start, *w.end, w.restitution, *box]
                                for w, box in zip(walls, boxes, strict=True)])
        travel = table.slide_travel
        self._low = np.concatenate([-travel, np.full(ROD_COUNT, limits.spin_min)])
        self._high = np.concatenate([travel, np.full(ROD_COUNT, limits.spin_max)])
        self._max_speed = np.repeat([limits.slide_speed, limits.spin_speed], ROD_COUNT)
        self._max_accel = np.repeat([limits.slide_acceleration, limits.spin_acceleration],
                                    ROD_COUNT)
        self._player_rod = np.concatenate(
            [np.full(rod.players, index) for index, rod in enumerate(table.rods)])
        self._player_offset = np.concatenate([rod.player_offsets for rod in table.rods])
        self._rod_x_own = table.rod_x_own.copy()
        self._rod_x_opponent = table.rod_x_opponent.copy()
        self.warm_up()

    def warm_up(self) -> None:
        """Rollouts of a still table, dropped: the compiled kernels (the opponent's motion's
        too) are loaded (or compiled) now rather than in the first decision. Deterministic and
        stateless: it draws no random numbers and changes nothing later rollouts read;
        microseconds once loaded."""
        field = self.table.field
        still = JointState.zeros()
        observation = Observation(
            team=Team.HOME, step=0, elapsed=0.0,
            ball_position=np.array((field.length / 2, field.width / 2)),
            ball_velocity=np.zeros(2), ball_visible=True, own=still, opponent=still,
            targets=RodTargets.hold(), own_score=0, opponent_score=0)
        still_targets = np.zeros((1, 1, 2 * ROD_COUNT))
        self.rollout(observation, still_targets, 1)
        self.rollout(observation, still_targets, 1, np.zeros(2 * ROD_COUNT))  # moving opponent

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(8,) lower and upper limits of a target vector [slide x4, spin x4]."""
        return self._low, self._high

    def opponent_feet(self, observation: Observation) -> tuple[np.ndarray, np.ndarray]:
        """(P, 2) team-frame centres of the opponent's footprints and (P,) whether each
        reaches the ball plane, from the opponent's current joints."""
        slide, spin = observation.opponent.slide, observation.opponent.spin
        rods = self._player_rod
        x = self._rod_x_opponent[rods] - self.table.foot_offset(spin)[rods]
        y = self.table.field.width / 2 - slide[rods] - self._player_offset
        return np.column_stack([x, y]), np.abs(spin[rods]) < self.table.contact_angle

    def opponent_motion(self, observation: Observation, opponent_targets: np.ndarray | None,
                        steps: int) -> OpponentMotion:
        """The opponent's feet per frame: held where they are (no targets: one frame, still),
        or driven towards `opponent_targets` (8,) [slide x4, spin x4], the opponent's own
        convention, by the joint law its rods obey."""
        if opponent_targets is None:
            feet, down = self.opponent_feet(observation)
            still = np.zeros((1, len(down)))
            return OpponentMotion(feet[None, :, 0].copy(), feet[None, :, 1].copy(), still,
                                  still.copy(), down[None].copy())
        opponent = observation.opponent
        joints = np.concatenate([opponent.slide, opponent.spin])
        velocity = np.concatenate([opponent.slide_velocity, opponent.spin_velocity])
        target = np.clip(np.asarray(opponent_targets, dtype=np.float64), self._low, self._high)
        players = len(self._player_rod)
        motion = OpponentMotion(*(np.empty((steps, players)) for _ in range(4)),
                                np.empty((steps, players), dtype=np.bool_))
        _opponent_motion(joints, velocity, target, steps, self._params, self._max_speed,
                         self._max_accel, self._player_rod, self._player_offset,
                         self._rod_x_opponent, motion.x, motion.y, motion.vx, motion.vy,
                         motion.down)
        return motion

    def rollout(self, observation: Observation, targets: np.ndarray, steps: int,
                opponent_targets: np.ndarray | None = None) -> RolloutResult:
        """Simulate `steps` frames for each candidate.

        targets: (N, T, 8) team-relative targets [slide x4, spin x4] per candidate and step;
        step k uses targets[:, min(k, T - 1)], so T = 1 holds one target throughout.
        opponent_targets: (8,) where the opponent's rods head (its own convention), the same
        for every candidate; None holds them still (thesis 3.1.1).
        """
        targets = np.clip(np.asarray(targets, dtype=np.float64), self._low, self._high)
        if targets.ndim == 2:
            targets = targets[:, None, :]
        own = observation.own
        joints = np.concatenate([own.slide, own.spin])
        joint_velocity = np.concatenate([own.slide_velocity, own.spin_velocity])
        ball = np.array([*observation.ball_position, *observation.ball_velocity])
        opponent = self.opponent_motion(observation, opponent_targets, steps)
        count = len(targets)
        final_ball = np.empty((count, 4))
        goals = np.zeros((count, 2), dtype=np.int64)
        _rollout(ball, joints, joint_velocity, targets, steps, self._params, self._walls,
                 self._max_speed, self._max_accel, self._player_rod, self._player_offset,
                 self._rod_x_own, opponent.x, opponent.y, opponent.vx, opponent.vy,
                 opponent.down, final_ball, goals)
        return RolloutResult(final_ball, goals[:, 0], goals[:, 1])


def free_box(boxes: np.ndarray, length: float, width: float) -> np.ndarray:
    """(x0, x1, y0, y1) of an open box in the field that meets none of the walls' reach boxes
    (W, 4: x0, x1, y0, y1): a ball strictly inside touches no wall. The field, each side
    moved in past every box that reaches into it, the side that loses least first (the walls'
    capsules lie outside the field, so this is the field less a band of a ball radius, not of
    the whole reach); (1, -1, 1, -1), which holds nothing, where no box is left."""
    free = [0.0, length, 0.0, width]
    for _ in range(4 * len(boxes)):  # each pass moves a side in; a box is cleared at once
        x0, x1, y0, y1 = free
        meets = [box for box in boxes
                 if box[1] > x0 and box[0] < x1 and box[3] > y0 and box[2] < y1]
        if not meets:
            return np.array(free)
        bx0, bx1, by0, by1 = meets[0]
        losses = (bx1 - x0, x1 - bx0, by1 - y0, y1 - by0)
        side = int(np.argmin(losses))
        free[side] = (bx1, bx0, by1, by0)[side]
        if free[0] >= free[1] or free[2] >= free[3]:
            break
    return np.array([1.0, -1.0, 1.0, -1.0])


def opponent_view(table: Table, observation: Observation) -> Observation:
    """The observation the opponent has, in its own frame, as far as this team knows it: its
    requested targets are not seen, so they are taken to be where its rods are."""
    length, width = table.field.length, table.field.width
    x, y = observation.ball_position
    vx, vy = observation.ball_velocity
    opponent = observation.opponent
    return Observation(
        team=observation.team.opponent, step=observation.step, elapsed=observation.elapsed,
        ball_position=np.array((length - x, width - y)), ball_velocity=np.array((-vx, -vy)),
        ball_visible=observation.ball_visible, own=opponent, opponent=observation.own,
        targets=RodTargets(opponent.slide.copy(), opponent.spin.copy()),
        own_score=observation.opponent_score, opponent_score=observation.own_score,
        phase=observation.phase)


@dataclass(frozen=True)
class OpponentMotion:
    """The opponent's feet per frame k (row min(k, F - 1)), team frame: (F, P) centres at the
    frame's start, velocities during it, and whether each reaches the ball plane."""

    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    down: np.ndarray


@numba.njit(cache=True)
def _opponent_motion(joints, joint_velocity, target, steps, params, max_speed, max_accel,
                     player_rod, player_offset, rod_x_opponent, out_x, out_y, out_vx, out_vy,
                     out_down):  # pragma: no cover - compiled
    """The opponent's rods driven to `target` frame by frame, as _rollout drives its own
    (the opponent's slide points the other way in y, its feet's forward offset in -x)."""
    dt, rate = params[P_DT], params[P_RATE]
    depth, contact = params[P_DEPTH], params[P_CONTACT]
    width = params[P_WIDTH]
    joints = joints.copy()
    joint_velocity = joint_velocity.copy()
    rods = joints.shape[0] // 2
    offset = np.empty(rods)
    new_offset = np.empty(rods)
    for r in range(rods):
        offset[r] = _foot_offset(joints[rods + r], depth, contact)
    for k in range(steps):
        for p in range(player_rod.shape[0]):
            r = player_rod[p]
            out_x[k, p] = rod_x_opponent[r] - offset[r]
            out_y[k, p] = width / 2 - joints[r] - player_offset[p]
        for j in range(joints.shape[0]):
            joints[j], joint_velocity[j] = _joint_step(
                joints[j], joint_velocity[j], target[j], max_speed[j], max_accel[j], dt, rate)
        for r in range(rods):  # once per rod: its feet share it
            new_offset[r] = _foot_offset(joints[rods + r], depth, contact)
        for p in range(player_rod.shape[0]):
            r = player_rod[p]
            out_vx[k, p] = -(new_offset[r] - offset[r]) * rate
            out_vy[k, p] = -joint_velocity[r]
            out_down[k, p] = abs(joints[rods + r]) < contact
        offset[:] = new_offset


@numba.njit(cache=True)
def _foot_offset(spin, depth, contact):  # pragma: no cover - compiled
    """Table.foot_offset for one rod: the footprint's forward offset at ball height."""
    return depth * math.tan(min(max(spin, -contact), contact))


@numba.njit(cache=True)
def _rollout(ball0, joints0, joint_velocity0, targets, steps, params, walls, max_speed,
             max_accel, player_rod, player_offset, rod_x_own, opp_x0, opp_y0, opp_vx0, opp_vy0,
             opp_down0, final_ball, goals):  # pragma: no cover - compiled
    # A foot's y is needed only where the ball is within its rod's reach in x (in about one
    # substep in ten): it is summed there from the frame's start, as substep after substep
    # would have moved it, so every result is the same to the bit as moving all feet.
    # The last candidate, the reference, is rolled first, noting its ball at each frame and
    # when the ball first came near each own rod (near enough for any spin of the rod to
    # count). Another candidate's future is the reference's to the bit until the ball comes
    # near a rod whose targets differ: it is rolled from that frame (its joints brought there
    # by their law alone), and not at all where that never happens.
    dt, rate = params[P_DT], params[P_RATE]
    depth, contact = params[P_DEPTH], params[P_CONTACT]
    radius = params[P_RADIUS]
    length, width = params[P_LENGTH], params[P_WIDTH]
    joint_count = joints0.shape[0]
    rods = joint_count // 2
    players = player_rod.shape[0]
    own_slide = np.empty(rods)  # the slides at the frame's start (the feet's y from them)
    own_down = np.empty(rods, dtype=np.bool_)
    opp_rod_x = np.empty(rods)  # the opponent's feet's x, per rod (they share it)
    opp_frames = opp_x0.shape[0]
    opp_moving = opp_frames > 1  # else held still: its feet never move, need no substeps
    offset = np.empty(rods)
    new_offset = np.empty(rods)
    speed_x = np.empty(rods)
    clamped_spin = np.empty(rods)  # the spin new_offset was computed from (tan reused)
    own_rod_x = np.empty(rods)  # a rod's feet share x, x velocity and y velocity
    own_rod_vy = np.empty(rods)
    reach_x = params[P_HX] + radius
    rod_first = np.zeros(rods + 1, dtype=np.int64)  # players are stored rod by rod
    for p in range(players):
        rod_first[player_rod[p] + 1] = p + 1
    max_substeps = int(params[P_MAX_SUBSTEPS])
    damping_of = np.empty(max_substeps + 1)  # the damping of one substep, by their count
    for count in range(1, max_substeps + 1):
        damping_of[count] = params[P_DAMPING] ** (dt / count)
    # The opponent per rod and frame (its feet share x, velocity and reach): contiguous.
    opp_rod_x0 = np.empty((opp_frames, rods))
    opp_rod_vx = np.empty((opp_frames, rods))
    opp_rod_vy = np.empty((opp_frames, rods))
    opp_rod_down = np.empty((opp_frames, rods), dtype=np.bool_)
    for g in range(opp_frames):
        for r in range(rods):
            opp_rod_x0[g, r] = opp_x0[g, rod_first[r]]
            opp_rod_vx[g, r] = opp_vx0[g, rod_first[r]]
            opp_rod_vy[g, r] = opp_vy0[g, rod_first[r]]
            opp_rod_down[g, r] = opp_down0[g, rod_first[r]]
    last_target = targets.shape[1] - 1
    # Any spin's foot lies within max_offset of its rod in x and moves by at most twice that
    # in a frame: farther from the rod, it can neither touch the ball nor add substeps.
    max_offset = abs(depth * math.tan(contact))
    frame_reach = reach_x + max_offset + 2.0 * max_offset * rate * dt + NEAR_MARGIN
    substep_reach = reach_x + max_offset + NEAR_MARGIN
    first_near = np.full(rods, steps, dtype=np.int64)  # the frame each rod first came near
    reference_ball = np.empty((steps, 4))  # the reference's ball at each frame's start
    reference_end = steps - 1  # the reference's last frame (earlier where it scored)
    count = targets.shape[0]
    reference = count - 1
    for i in range(count):
        n = reference if i == 0 else i - 1
        recording = i == 0
        start = 0 if recording else _divergence(targets, n, reference, first_near)
        if start > reference_end:  # the reference's future to the bit
            final_ball[n, :] = final_ball[reference, :]
            goals[n, :] = goals[reference, :]
            continue
        joints = joints0.copy()
        joint_velocity = joint_velocity0.copy()
        # Up to where it differs, its joints alone: the ball there is the reference's.
        for k in range(start):
            _step_joints(joints, joint_velocity, targets[n, min(k, last_target)], max_speed,
                         max_accel, dt, rate)
        if start == 0:
            x, y, vx, vy = ball0[0], ball0[1], ball0[2], ball0[3]
        else:
            x, y = reference_ball[start, 0], reference_ball[start, 1]
            vx, vy = reference_ball[start, 2], reference_ball[start, 3]
        for r in range(rods):
            clamped_spin[r] = min(max(joints[rods + r], -contact), contact)
            offset[r] = depth * math.tan(clamped_spin[r])
            new_offset[r] = offset[r]
        for k in range(start, steps):
            kt = min(k, last_target)
            f = min(k, opp_frames - 1)
            if recording:
                reference_ball[k, 0], reference_ball[k, 1] = x, y
                reference_ball[k, 2], reference_ball[k, 3] = vx, vy
                reference_end = k
            for r in range(rods):  # where each rod's feet start this frame (y: lazily, below)
                own_rod_x[r] = rod_x_own[r] + offset[r]
                own_slide[r] = joints[r]
            if opp_moving or k == start:
                for r in range(rods):
                    opp_rod_x[r] = opp_rod_x0[f, r]
            _step_joints(joints, joint_velocity, targets[n, kt], max_speed, max_accel, dt, rate)
            for r in range(rods):
                spin = min(max(joints[rods + r], -contact), contact)
                if spin != clamped_spin[r]:  # else the same foot offset as before
                    clamped_spin[r] = spin
                    new_offset[r] = depth * math.tan(spin)
                speed_x[r] = (new_offset[r] - offset[r]) * rate
                offset[r] = new_offset[r]
                own_rod_vy[r] = joint_velocity[r]
                own_down[r] = abs(joints[rods + r]) < contact
            vx, vy = _ball_forces(x, y, vx, vy, params)
            ball_speed = math.hypot(vx, vy)
            # Substeps for the fastest rod the ball can meet this frame: a rod whose feet
            # stay out of the ball's reach in x cannot touch it, however fast it slides.
            rod_speed = 0.0
            for r in range(rods):
                if (recording and first_near[r] == steps
                        and abs(x - rod_x_own[r]) <= frame_reach + ball_speed * dt):
                    first_near[r] = k
                gap = abs(x - rod_x_own[r] - offset[r])
                if gap <= reach_x + (ball_speed + abs(speed_x[r])) * dt:
                    rod_speed = max(rod_speed, abs(speed_x[r]), abs(joint_velocity[r]))
                if opp_moving:  # the opponent's rod r (its feet share vx and vy)
                    opp_speed_x = abs(opp_rod_vx[f, r])
                    if abs(x - opp_rod_x[r]) <= reach_x + (ball_speed + opp_speed_x) * dt:
                        rod_speed = max(rod_speed, opp_speed_x, abs(opp_rod_vy[f, r]))
            travel = (ball_speed + rod_speed) * dt
            substeps = min(max_substeps, max(1, math.ceil(travel / params[P_MAX_TRAVEL])))
            h = dt / substeps
            damping = damping_of[substeps]
            for sub in range(substeps):
                x += vx * h
                y += vy * h
                for r in range(rods):
                    own_rod_x[r] += speed_x[r] * h
                if opp_moving:
                    for r in range(rods):
                        opp_rod_x[r] += opp_rod_vx[f, r] * h
                pre_vx, pre_vy = vx, vy
                vx *= damping
                vy *= damping
                x, y, vx, vy = _collide_walls(x, y, vx, vy, pre_vx, pre_vy, walls, params)
                # A rod's feet share its x: a ball out of the rod's reach skips them all.
                # Their y is where sub + 1 substeps of the rod's slide took them.
                for r in range(rods):
                    if (recording and first_near[r] == steps
                            and abs(x - rod_x_own[r]) <= substep_reach):
                        first_near[r] = k
                    first, last = rod_first[r], rod_first[r + 1]
                    if not own_down[r] or abs(x - own_rod_x[r]) > reach_x:
                        continue
                    step_y = own_rod_vy[r] * h
                    for p in range(first, last):
                        foot_y = width / 2 + own_slide[r] + player_offset[p]
                        if own_rod_vy[r] != 0.0:
                            for _ in range(sub + 1):
                                foot_y += step_y
                        x, y, vx, vy = _collide_foot(
                            x, y, vx, vy, pre_vx, pre_vy, own_rod_x[r], foot_y, speed_x[r],
                            own_rod_vy[r], params)
                for r in range(rods):
                    first, last = rod_first[r], rod_first[r + 1]
                    if not opp_rod_down[f, r] or abs(x - opp_rod_x[r]) > reach_x:
                        continue
                    step_y = opp_rod_vy[f, r] * h
                    for p in range(first, last):
                        foot_y = opp_y0[f, p]
                        if opp_moving and opp_rod_vy[f, r] != 0.0:
                            for _ in range(sub + 1):
                                foot_y += step_y
                        x, y, vx, vy = _collide_foot(
                            x, y, vx, vy, pre_vx, pre_vy, opp_rod_x[r], foot_y,
                            opp_rod_vx[f, r], opp_rod_vy[f, r], params)
            x, y, vx, vy = _contain(x, y, vx, vy, params)
            if x > length + radius:
                goals[n, 0] = 1
                break
            if x < -radius:
                goals[n, 1] = 1
                break
        final_ball[n, 0], final_ball[n, 1] = x, y
        final_ball[n, 2], final_ball[n, 3] = vx, vy


@numba.njit(cache=True, inline='always')  # into the kernel's frame loop
def _step_joints(joints, joint_velocity, target, max_speed, max_accel, dt,
                 rate):  # pragma: no cover - compiled
    """One frame of the simulator's joint law for every joint, towards target (J,); a joint
    at rest on its target stays there (the law leaves it so), unstepped."""
    for j in range(joints.shape[0]):
        if joint_velocity[j] == 0.0 and joints[j] == target[j]:
            continue
        joints[j], joint_velocity[j] = _joint_step(
            joints[j], joint_velocity[j], target[j], max_speed[j], max_accel[j], dt, rate)


@numba.njit(cache=True)
def _divergence(targets, n, reference, first_near):  # pragma: no cover - compiled
    """The first frame candidate n's future can differ from the reference's: the earliest
    that the ball came near a rod whose targets differ (len(first_near) rods; the horizon
    where none does)."""
    rods = first_near.shape[0]
    start = np.iinfo(np.int64).max
    for r in range(rods):
        if first_near[r] >= start:
            continue
        for k in range(targets.shape[1]):
            if (targets[n, k, r] != targets[reference, k, r]
                    or targets[n, k, rods + r] != targets[reference, k, rods + r]):
                start = first_near[r]
                break
    return start


@numba.njit(cache=True, inline='always')  # into the kernel's substep loop
def _ball_forces(x, y, vx, vy, params):  # pragma: no cover
    """foosball_sim.physics.TablePhysics._ball_forces."""
    dt = params[P_DT]
    speed = math.hypot(vx, vy)
    if speed > 0.0:
        keep = max(0.0, speed - params[P_ROLLING] * dt) / speed
        vx *= keep
        vy *= keep
    length, width = params[P_LENGTH], params[P_WIDTH]
    if 0.0 <= x <= length:
        edge = params[P_EDGE_W]
        if y < edge:
            vy += params[P_EDGE_A] * dt
        elif y > width - edge:
            vy -= params[P_EDGE_A] * dt
        corner = params[P_CORNER]
        if (x < corner or x > length - corner) and (y < corner or y > width - corner):
            push = params[P_CORNER_A] * dt * math.sqrt(0.5)
            vx += push if x < corner else -push
            vy += push if y < corner else -push
    return vx, vy


@numba.njit(cache=True, inline='always')  # into the kernel's substep loop
def _bounce(vx, vy, pre_vx, pre_vy, nx, ny, surface_vx, surface_vy, restitution):
    """Velocity after an impact on a surface with normal n (pointing at the ball): the
    relative normal speed before the step comes back scaled by the restitution."""
    approach = (pre_vx - surface_vx) * nx + (pre_vy - surface_vy) * ny
    if approach >= 0.0:
        return vx, vy
    normal = vx * nx + vy * ny
    wanted = surface_vx * nx + surface_vy * ny - restitution * approach
    return vx + (wanted - normal) * nx, vy + (wanted - normal) * ny


@numba.njit(cache=True, inline='always')  # into the kernel's substep loop
def _collide_walls(x, y, vx, vy, pre_vx, pre_vy, walls, params):  # pragma: no cover
    if (params[P_FREE_X0] < x < params[P_FREE_X1]
            and params[P_FREE_Y0] < y < params[P_FREE_Y1]):
        return x, y, vx, vy  # in the free box: no wall within reach
    reach = params[P_WALL_R] + params[P_RADIUS]
    for w in range(walls.shape[0]):
        if x < walls[w, 5] or x > walls[w, 6] or y < walls[w, 7] or y > walls[w, 8]:
            continue  # out of reach: the exact test below would find no contact
        ax, ay, bx, by = walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]
        dx, dy = bx - ax, by - ay
        t = ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)
        t = min(max(t, 0.0), 1.0)
        gx, gy = x - (ax + t * dx), y - (ay + t * dy)
        gap = math.hypot(gx, gy)
        if 0.0 < gap < reach:
            nx, ny = gx / gap, gy / gap
            vx, vy = _bounce(vx, vy, pre_vx, pre_vy, nx, ny, 0.0, 0.0, walls[w, 4])
            x += nx * (reach - gap)
            y += ny * (reach - gap)
    return x, y, vx, vy


@numba.njit(cache=True, inline='always')  # into the kernel's substep loop
def _collide_foot(x, y, vx, vy, pre_vx, pre_vy, fx, fy, fvx, fvy, params):  # pragma: no cover
    """Circle against the axis-aligned box of one footprint."""
    hx, hy, radius = params[P_HX], params[P_HY], params[P_RADIUS]
    dx, dy = x - fx, y - fy
    if abs(dx) > hx + radius or abs(dy) > hy + radius:
        return x, y, vx, vy
    cx, cy = min(max(dx, -hx), hx), min(max(dy, -hy), hy)
    gx, gy = dx - cx, dy - cy
    gap = math.hypot(gx, gy)
    if gap > 0.0:
        if gap >= radius:
            return x, y, vx, vy
        nx, ny = gx / gap, gy / gap
        push = radius - gap
    else:  # the centre is inside the box: leave along the shallower axis
        if hx - abs(dx) < hy - abs(dy):
            nx, ny = math.copysign(1.0, dx), 0.0
            push = hx - abs(dx) + radius
        else:
            nx, ny = 0.0, math.copysign(1.0, dy)
            push = hy - abs(dy) + radius
    vx, vy = _bounce(vx, vy, pre_vx, pre_vy, nx, ny, fvx, fvy, params[P_FOOT_E])
    return x + nx * push, y + ny * push, vx, vy


@numba.njit(cache=True, inline='always')  # into the kernel's substep loop
def _contain(x, y, vx, vy, params):  # pragma: no cover
    """foosball_sim.physics.TablePhysics._contain_ball."""
    radius, length, width = params[P_RADIUS], params[P_LENGTH], params[P_WIDTH]
    in_mouth = params[P_GOAL0] <= y <= params[P_GOAL1]
    new_x = x if in_mouth else min(max(x, radius), length - radius)
    new_y = min(max(y, radius), width - radius) if 0.0 <= x <= length else y
    restitution = params[P_WALL_E]
    if new_y != y and (new_y - y) * vy < 0:
        vy = -vy * restitution
    if new_x != x and (new_x - x) * vx < 0:
        vx = -vx * restitution
    return new_x, new_y, vx, vy
