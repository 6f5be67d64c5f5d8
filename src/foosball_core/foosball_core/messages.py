"""Conversions between the core types and the ROS messages of the design brief.

Plain message construction and parsing, no rclpy: sim_node, agent_node and the bridge share
these so that a state published by one is read back bit for bit by the others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState as JointStateMsg

from foosball_core.table import ROD_COUNT, TABLE_FRAME, Table, Team, ball_to_team_frame
from foosball_core.types import JointState, Observation, Phase, RodTargets
from foosball_interfaces.msg import BallState, GameState
from foosball_interfaces.msg import RodTargets as RodTargetsMsg


def joint_names(table: Table) -> list[str]:
    """The 16 joint names of /rods/state: `{team}_{rod}_slide` then `{team}_{rod}_spin`."""
    names = []
    for team in Team:
        names += [f'{team.label}_{rod.name}_slide' for rod in table.rods]
        names += [f'{team.label}_{rod.name}_spin' for rod in table.rods]
    return names


NS_PER_SECOND = 1_000_000_000


def stamp_from_seconds(seconds: float) -> Time:
    whole = math.floor(seconds)
    return Time(sec=int(whole), nanosec=round((seconds - whole) * 1e9) % NS_PER_SECOND)


def stamp_from_ns(ns: int) -> Time:
    """A builtin_interfaces/Time of integer nanoseconds (exact, unlike going through float)."""
    return Time(sec=ns // NS_PER_SECOND, nanosec=ns % NS_PER_SECOND)


def stamp_ns(stamp) -> int:
    """Integer nanoseconds of a Time (rclpy's or a decoded bag message's: anything with sec and
    nanosec), exact: the key that matches messages of the same step."""
    return int(stamp.sec) * NS_PER_SECOND + int(stamp.nanosec)


def stamp_seconds(stamp) -> float:
    """Seconds of a Time, as a float."""
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def ball_state_msg(x: float, y: float, vx: float, vy: float, stamp: Time,
                   visible: bool = True, position_stddev: float = 0.0) -> BallState:
    msg = BallState(x=x, y=y, vx=vx, vy=vy, visible=visible, position_stddev=position_stddev)
    msg.header.stamp = stamp
    msg.header.frame_id = TABLE_FRAME
    return msg


def joint_state_msg(names: list[str], position: np.ndarray, velocity: np.ndarray,
                    stamp: Time) -> JointStateMsg:
    """(2, 8) joint arrays (per team: 4 slides then 4 spins) as a sensor_msgs/JointState."""
    msg = JointStateMsg(name=names, position=position.ravel().tolist(),
                        velocity=velocity.ravel().tolist())
    msg.header.stamp = stamp
    return msg


def game_state_msg(step: int, elapsed: float, score: tuple[int, int] | list[int], phase: Phase,
                   time_limit: float, goal_limit: int, stamp: Time) -> GameState:
    msg = GameState(step=step, elapsed=elapsed, home_score=int(score[0]),
                    away_score=int(score[1]), phase=int(phase), time_limit=time_limit,
                    goal_limit=goal_limit)
    msg.header.stamp = stamp
    msg.header.frame_id = TABLE_FRAME
    return msg


def rod_targets_msg(team: Team, step: int, targets: RodTargets, stamp: Time,
                    decision_time: float = 0.0) -> RodTargetsMsg:
    msg = RodTargetsMsg(team=int(team), step=step, decision_time=float(decision_time))
    msg.slide = np.asarray(targets.slide, dtype=float)
    msg.spin = np.asarray(targets.spin, dtype=float)
    msg.header.stamp = stamp
    return msg


@dataclass
class ObservationBuilder:
    """Assembles a team's Observation from the latest /ball, /rods/state and /game/state.

    Used by agent_node (and by tests standing in for it); the observation equals what
    Game.observe gives the in-process runner for the same state.
    """

    table: Table
    team: Team
    ball: BallState | None = None
    joints: JointStateMsg | None = None
    game: GameState | None = None

    def __post_init__(self) -> None:
        self._names = joint_names(self.table)
        self._order: np.ndarray | None = None
        self._order_names: list[str] = []

    @property
    def ready(self) -> bool:
        return self.ball is not None and self.joints is not None and self.game is not None

    @property
    def synchronized(self) -> bool:
        """True when ball, rods and game state all describe the same simulation step (their
        stamps agree), as sim_node publishes them in lockstep."""
        if not self.ready:
            return False
        stamp = self.game.header.stamp
        return self.ball.header.stamp == stamp and self.joints.header.stamp == stamp

    def joint_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(2, 8) position and velocity arrays from the latest JointState, in our order."""
        msg = self.joints
        if self._order is None or msg.name != self._order_names:
            self._order_names = list(msg.name)
            index = {name: i for i, name in enumerate(msg.name)}
            missing = [name for name in self._names if name not in index]
            if missing:
                raise ValueError(f'/rods/state lacks joints {missing}')
            self._order = np.array([index[name] for name in self._names])
        position = np.asarray(msg.position, dtype=float)[self._order].reshape(2, -1)
        velocity = (np.asarray(msg.velocity, dtype=float)[self._order].reshape(2, -1)
                    if len(msg.velocity) else np.zeros_like(position))
        return position, velocity

    def observation(self, targets: RodTargets) -> Observation:
        """The team's observation; the caller passes the targets it currently requests."""
        position, velocity = self.joint_arrays()
        ball = self.ball
        x, y, vx, vy = ball_to_team_frame(self.table, self.team, ball.x, ball.y, ball.vx, ball.vy)
        states = [JointState(position[t, :ROD_COUNT], position[t, ROD_COUNT:],
                             velocity[t, :ROD_COUNT], velocity[t, ROD_COUNT:]) for t in Team]
        game = self.game
        scores = (game.home_score, game.away_score)
        return Observation(
            team=self.team,
            step=int(game.step),
            elapsed=float(game.elapsed),
            ball_position=np.array((x, y)),
            ball_velocity=np.array((vx, vy)),
            ball_visible=bool(ball.visible),
            own=states[self.team],
            opponent=states[self.team.opponent],
            targets=targets,
            own_score=scores[self.team],
            opponent_score=scores[self.team.opponent],
            phase=Phase(game.phase),
        )
