"""Constant-velocity Kalman filter of the ball in the table frame, robust to bounces and
occlusions. Plain Python floats (no numpy, no rclpy): a few microseconds per frame.

Model, per axis (x and y are independent with the same noise, so they share one 2 x 2
covariance): state (position, velocity), white-noise acceleration of standard deviation
`acceleration_stddev` (discrete: Q = a^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]), position
measurements with standard deviation `measurement_stddev`.

Bounces and kicks change the velocity within a frame, far beyond what the model expects. Each
measurement's innovation is gated: when its Mahalanobis distance exceeds `gate_sigma`, the
filter re-initialises on the measurement, with the velocity taken from the last two
measurements (if recent and plausible) and a large velocity uncertainty, so the next frame
fixes the velocity. A ball hidden for a few frames (occluded by a player) is predicted ahead
(for at most `coast_time`, then held still), with a position uncertainty that grows every
frame; after `lost_time` without a measurement the track is dropped and the next
measurement starts a new one.

The covariance stays positive definite whatever the gaps between frames: a gap longer than
`coast_time` forgets the velocity (zero, with the re-initialisation uncertainty) rather than
extrapolating it, the capped position variance drops its correlation with the velocity, and
every step ends by keeping |p01| below sqrt(p00 p11).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from foosball_core.config import config_from_mapping

MIN_VARIANCE = 1e-12  # m^2 and (m/s)^2: the floor that keeps the covariance positive definite


@dataclass(frozen=True)
class FilterConfig:
    """Filter parameters (`filter:` in config/vision.yaml, docs/vision.md). SI units."""

    measurement_stddev: float = 0.0006  # m, per axis: the detector's centroid noise
    acceleration_stddev: float = 6.0  # m/s^2: rolling, slopes and gentle touches
    gate_sigma: float = 4.5  # innovations beyond this many sigmas re-initialise the velocity
    reinit_velocity_stddev: float = 3.0  # m/s, velocity uncertainty after a re-initialisation
    max_speed: float = 15.0  # m/s; faster velocity guesses are discarded
    coast_time: float = 0.25  # s a hidden ball is predicted ahead, then held where it is
    lost_time: float = 1.0  # s without a measurement before the track is dropped
    max_position_stddev: float = 1.0  # m: cap of the growing uncertainty of a hidden ball

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                math.isfinite(value) and value > 0
            ):
                raise ValueError(f'filter {f.name} must be a number > 0, got {value!r}')
            object.__setattr__(self, f.name, float(value))

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any] | None, where: str = 'filter') -> FilterConfig:
        """From a mapping (missing keys keep the defaults); bad ones: ConfigError."""
        return config_from_mapping(cls, raw or {}, where)


class BallFilter:
    """The ball's table-frame position and velocity from a stream of (time, measurement).

    Per frame: `predict(t)` to the frame's time, then `update(x, y)` with the detection or
    `miss()` without one. `bounds` (x_min, x_max, y_min, y_max), if given, keeps a predicted
    position of a hidden ball on the table.
    """

    def __init__(self, config: FilterConfig | None = None,
                 bounds: tuple[float, float, float, float] | None = None) -> None:
        self.config = config if config is not None else FilterConfig()
        self.bounds = bounds
        self._r = self.config.measurement_stddev ** 2
        self._a2 = self.config.acceleration_stddev ** 2
        self._gate2 = self.config.gate_sigma ** 2
        self._max_p = self.config.max_position_stddev ** 2
        self.reset()

    def reset(self) -> None:
        """Forget the ball: no track until the next measurement."""
        self.initialised = False
        self.x = self.y = self.vx = self.vy = 0.0
        self.p00 = self._max_p  # position variance per axis
        self.p01 = 0.0  # position-velocity covariance
        self.p11 = self.config.reinit_velocity_stddev ** 2  # velocity variance: not known
        self.t: float | None = None  # time of the state
        self.last_fix: float | None = None  # time of the last accepted measurement
        self._last_z: tuple[float, float, float] | None = None  # (t, x, y)
        self.reinitialised = False  # the last update re-initialised the track

    # --- queries --------------------------------------------------------------------------

    @property
    def position_stddev(self) -> float:
        """Standard deviation of the position per axis, metres."""
        return math.sqrt(self.p00)

    @property
    def innovation_stddev(self) -> float:
        """Expected spread of the next measurement around the prediction, per axis."""
        return math.sqrt(self.p00 + self._r)

    @property
    def last_measurement(self) -> tuple[float, float, float] | None:
        """(t, x, y) of the last accepted measurement; None before the first."""
        return self._last_z

    def hidden_for(self, t: float) -> float:
        """Seconds since the last measurement (infinity without a track)."""
        return math.inf if self.last_fix is None else t - self.last_fix

    # --- steps ----------------------------------------------------------------------------

    def predict(self, t: float) -> None:
        """Advance the state to time t (no-op before the first measurement or for t not
        after the state's time)."""
        if not self.initialised or self.t is None or t <= self.t:
            return
        if t - self.last_fix > self.config.lost_time:
            self.initialised = False
            self.vx = self.vy = 0.0
            self.p00, self.p01 = self._max_p, 0.0
            self.p11 = self.config.reinit_velocity_stddev ** 2
            self.t = t
            return
        dt = t - self.t
        coasting = self.last_fix is not None and t - self.last_fix > self.config.coast_time
        if coasting:  # a long-hidden ball: stop extrapolating, keep the uncertainty growing
            self.vx = self.vy = 0.0
            if dt > self.config.coast_time:  # one long gap: the velocity is not known
                self.p01, self.p11 = 0.0, self.config.reinit_velocity_stddev ** 2
        self.x += self.vx * dt
        self.y += self.vy * dt
        p00, p01, p11 = self.p00, self.p01, self.p11
        a2 = self._a2
        dt2 = dt * dt
        self.p00 = p00 + 2 * dt * p01 + dt2 * p11 + a2 * dt2 * dt2 / 4
        self.p01 = p01 + dt * p11 + a2 * dt2 * dt / 2
        self.p11 = p11 + a2 * dt2
        if self.p00 > self._max_p:  # capped: its correlation with the velocity goes too
            self.p00, self.p01 = self._max_p, 0.0
        self._keep_positive_definite()
        self.t = t
        if self.bounds is not None:
            self._keep_in_bounds()

    def update(self, x: float, y: float, t: float | None = None) -> None:
        """Fold in a measurement at the state's time (or at t, predicting to it first)."""
        if t is not None:
            self.predict(t)
            if self.t is None or not self.initialised:
                self.t = t
        t = self.t if self.t is not None else 0.0
        self.reinitialised = False
        if not self.initialised:
            self._start(x, y, t)
            return
        s = self.p00 + self._r
        ix, iy = x - self.x, y - self.y
        if (ix * ix + iy * iy) / s > self._gate2:
            self._restart(x, y, t)
            return
        k0 = self.p00 / s
        k1 = self.p01 / s
        self.x += k0 * ix
        self.y += k0 * iy
        self.vx += k1 * ix
        self.vy += k1 * iy
        p00, p01 = self.p00, self.p01
        self.p00 = (1 - k0) * p00
        self.p01 = (1 - k0) * p01
        self.p11 -= k1 * p01
        self._keep_positive_definite()
        self.last_fix = t
        self._last_z = (t, x, y)

    def miss(self) -> None:
        """No measurement in this frame (the state was predicted already)."""
        self.reinitialised = False

    # --- internals ------------------------------------------------------------------------

    def _start(self, x: float, y: float, t: float) -> None:
        """A new track: position from the measurement, velocity unknown (zero)."""
        self.initialised = True
        self.x, self.y = x, y
        self.vx = self.vy = 0.0
        self.p00, self.p01 = self._r, 0.0
        self.p11 = self.config.reinit_velocity_stddev ** 2
        self.t = self.last_fix = t
        self._last_z = (t, x, y)

    def _restart(self, x: float, y: float, t: float) -> None:
        """Re-initialise on a measurement far from the prediction (bounce, kick, a ball put
        back at kickoff): velocity from the last two measurements when that is plausible."""
        last = self._last_z
        self._start(x, y, t)
        self.reinitialised = True
        if last is not None and 0 < t - last[0] <= 2.5 * self.config.coast_time:
            dt = t - last[0]
            vx, vy = (x - last[1]) / dt, (y - last[2]) / dt
            if math.hypot(vx, vy) <= self.config.max_speed:
                self.vx, self.vy = vx, vy

    def _keep_positive_definite(self) -> None:
        """Variances above MIN_VARIANCE and |p01| below sqrt(p00 p11): rounding after many
        steps must not make a variance negative."""
        if not self.p00 > MIN_VARIANCE:  # also NaN
            self.p00 = MIN_VARIANCE
        if not self.p11 > MIN_VARIANCE:
            self.p11 = MIN_VARIANCE
        limit = 0.999999 * math.sqrt(self.p00 * self.p11)
        if not -limit <= self.p01 <= limit:
            self.p01 = math.copysign(limit, self.p01) if self.p01 == self.p01 else 0.0

    def _keep_in_bounds(self) -> None:
        x_min, x_max, y_min, y_max = self.bounds
        if not x_min <= self.x <= x_max:
            self.x = min(x_max, max(x_min, self.x))
            self.vx = 0.0
        if not y_min <= self.y <= y_max:
            self.y = min(y_max, max(y_min, self.y))
            self.vy = 0.0
