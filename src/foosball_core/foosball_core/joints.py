"""The rod joints' motion law: time-optimal travel to a target under speed and acceleration
limits. One definition, for every part that moves or predicts rods: the simulator and the
agents' forward model compile `joint_step` with numba, the bridge and the microcontroller
emulator run it as it is (JointController)."""

from __future__ import annotations

import math

import numpy as np


def joint_step(position: float, velocity: float, target: float, max_speed: float,
               max_accel: float, dt: float, rate: float) -> tuple[float, float]:
    """(position, velocity) of one joint one step of dt later (rate = 1 / dt).

    The commanded speed is the fastest from which the joint can still stop at its target,
    capped by the speed limit and by reaching the target within this step; the change of
    speed is capped by the acceleration limit.
    """
    error = target - position
    distance = abs(error)
    wanted = min(math.sqrt(2.0 * max_accel * distance), max_speed)
    wanted = min(wanted, distance * rate)
    wanted = math.copysign(wanted, error) - velocity
    max_dv = max_accel * dt
    velocity += max(min(wanted, max_dv), -max_dv)
    position += velocity * dt
    return position, velocity


class JointController:
    """Drives any number of joints to their targets by `joint_step`, in place.

    Interpreted, about a microsecond per joint: for the bridge's commanded estimate and the
    emulator's motors; the simulator's hot loop runs the compiled law instead.
    """

    def __init__(self, max_speed: np.ndarray, max_acceleration: np.ndarray, dt: float) -> None:
        self.max_speed = np.asarray(max_speed, dtype=float)
        self.max_acceleration = np.asarray(max_acceleration, dtype=float)
        self.dt = dt
        self.rate = 1.0 / dt  # steps per second, as joint_step takes it
        self._flat_limits: dict[tuple, tuple[list[float], list[float]]] = {}

    def step(self, position: np.ndarray, velocity: np.ndarray, target: np.ndarray,
             dt: float | None = None) -> None:
        """Advance position and velocity (in place) by one step towards target; the limits
        broadcast against the joints' shape (e.g. per-rod limits for (teams, rods)). `dt`
        (seconds, default the controller's) makes this one step shorter."""
        dt, rate = (self.dt, self.rate) if dt is None or dt <= 0.0 else (dt, 1.0 / dt)
        limits = self._flat_limits.get(position.shape)
        if limits is None:
            limits = tuple(np.broadcast_to(limit, position.shape).ravel().tolist()
                           for limit in (self.max_speed, self.max_acceleration))
            self._flat_limits[position.shape] = limits
        targets = np.broadcast_to(np.asarray(target, dtype=float), position.shape).ravel()
        moved = [joint_step(p, v, t, s, a, dt, rate) for p, v, t, s, a in zip(
            position.ravel().tolist(), velocity.ravel().tolist(), targets.tolist(), *limits,
            strict=True)]
        position[...] = np.reshape([p for p, _ in moved], position.shape)
        velocity[...] = np.reshape([v for _, v in moved], velocity.shape)
