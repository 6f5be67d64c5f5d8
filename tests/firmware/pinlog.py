"""The simavr harness' pin log (firmware/build/foosball_sim --pins-log) and its analysis.

The log is a sequence of 16-byte records (uint64 t_ns, uint8 kind, uint8 value, pad) in time
order: kind is a port letter with the port's whole byte after a change, 'R' a byte the AVR
received and 'T' one it sent. From it: the step events of the 16 axes (rising STEP edges, the
direction from the DIR port at that moment, ignored while the channel's driver is disabled, as
the harness' motor model does), positions over time, and checks of speed and acceleration
against limits that allow for the quantisation of a step count (see check_motion_limits).
Plain numpy (and the host's frame decoder): the tests and benchmarks/firmware_timing.py
share it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from foosball_bridge.protocol import Frame, FrameDecoder

RECORD = np.dtype([('t_ns', '<u8'), ('kind', 'u1'), ('value', 'u1'), ('pad', 'V6')])
AXES = 16  # 0-7 slide channels 0-7, 8-15 spin channels 0-7
CHANNELS = 8
# Pin map (the contract, firmware/README.md): STEP, DIR per axis group; ENABLE per channel.
STEP_PORTS = (b'A', b'C')  # slide, spin: bit n = channel n
DIR_PORTS = (b'L', b'F')
# ENABLE (LOW = enabled) of channels 0-7 as (port, bit).
ENABLE_PINS = ((b'H', 3), (b'H', 4), (b'H', 5), (b'H', 6),
               (b'G', 0), (b'G', 1), (b'G', 2), (b'G', 5))
PROBE_PORT, PROBE_BIT = b'E', 3  # HIGH while the step ISR runs
RX, TX = b'R', b'T'


def kind(letter: bytes) -> int:
    return letter[0]


def read_pin_log(path: str | Path) -> np.ndarray:
    """All records of a pin log (an incomplete last record, from a harness still writing,
    is left out)."""
    data = Path(path).read_bytes()
    usable = len(data) - len(data) % RECORD.itemsize
    return np.frombuffer(data[:usable], dtype=RECORD)


def port_series(records: np.ndarray, letter: bytes) -> tuple[np.ndarray, np.ndarray]:
    """(t_ns, value) of every record of one port, in time order."""
    selected = records[records['kind'] == kind(letter)]
    return selected['t_ns'].astype(np.int64), selected['value'].astype(np.uint8)


def _value_at(times: np.ndarray, values: np.ndarray, at: np.ndarray, initial: int) -> np.ndarray:
    """The port value in force at each time of `at` (the latest record at or before it).
    A record at the same time as a STEP edge counts as before it: the firmware writes DIR
    before STEP, and the harness logs in that order."""
    index = np.searchsorted(times, at, side='right') - 1
    result = np.full(len(at), initial, dtype=np.uint8)
    has = index >= 0
    result[has] = values[index[has]]
    return result


@dataclass(frozen=True)
class StepEvents:
    """The steps of one axis: when (ns) and which way (+1, -1)."""

    t_ns: np.ndarray
    direction: np.ndarray

    @property
    def net(self) -> int:
        return int(self.direction.sum())

    def position_at(self, t_ns: np.ndarray | int, start: int = 0) -> np.ndarray:
        """Step count (from `start`) at each time, steps at exactly that time included."""
        counts = np.concatenate(([0], np.cumsum(self.direction)))
        return start + counts[np.searchsorted(self.t_ns, t_ns, side='right')]


def step_events(records: np.ndarray, *, respect_enable: bool = True) -> list[StepEvents]:
    """The 16 axes' steps: a rising edge of a STEP bit, counted up while DIR is HIGH and down
    while it is LOW, and (respect_enable) only while the channel's ENABLE pin is LOW."""
    enable_series = {letter: port_series(records, letter) for letter in (b'H', b'G')}
    axes: list[StepEvents] = []
    for step_port, dir_port in zip(STEP_PORTS, DIR_PORTS, strict=True):
        times, values = port_series(records, step_port)
        previous = np.concatenate(([0], values[:-1])).astype(np.uint8)
        rising = values & ~previous
        dir_times, dir_values = port_series(records, dir_port)
        for channel in range(CHANNELS):
            bit = 1 << channel
            edges = times[(rising & bit) != 0]
            dirs = _value_at(dir_times, dir_values, edges, 0) & bit
            direction = np.where(dirs != 0, 1, -1).astype(np.int64)
            if respect_enable:
                letter, enable_bit = ENABLE_PINS[channel]
                en_times, en_values = enable_series[letter]
                # Before the first record the pin is an input (pull-ups off): the driver sees
                # no LOW, so it is disabled.
                enabled = (_value_at(en_times, en_values, edges, 0xFF) >> enable_bit & 1) == 0
                edges, direction = edges[enabled], direction[enabled]
            axes.append(StepEvents(edges, direction))
    return axes


def high_intervals(records: np.ndarray, letter: bytes, bit: int) -> np.ndarray:
    """(n, 2) start and end (ns) of every interval a port bit was HIGH (a final interval still
    open at the end of the log is left out)."""
    times, values = port_series(records, letter)
    level = (values >> bit & 1).astype(np.int8)
    change = np.diff(np.concatenate(([0], level)))
    rises, falls = times[change == 1], times[change == -1]
    if len(falls) and len(rises) and falls[0] < rises[0]:
        falls = falls[1:]
    count = min(len(rises), len(falls))
    return np.stack([rises[:count], falls[:count]], axis=1)


def rx_times(records: np.ndarray) -> np.ndarray:
    """Simulated time (ns) of every byte the AVR received."""
    return records['t_ns'][records['kind'] == kind(RX)].astype(np.int64)


def rx_bytes(records: np.ndarray) -> bytes:
    return records['value'][records['kind'] == kind(RX)].tobytes()


# --- motion limits ----------------------------------------------------------------------------


@dataclass(frozen=True)
class LimitReport:
    """The worst breach of the speed and of the acceleration limit seen, net of the
    quantisation allowance (<= 0: within the limits), and where."""

    speed_excess_steps: float  # max |x_j - x_i| - v (t_j - t_i) - allowance over all pairs
    acceleration_ratio: float  # max (|x''| - allowance) / a over the second differences
    worst_speed: str
    worst_acceleration: str

    def __str__(self) -> str:
        return (f'speed {self.speed_excess_steps:+.2f} steps beyond ({self.worst_speed}); '
                f'acceleration {self.acceleration_ratio:.2f} x the limit '
                f'({self.worst_acceleration})')

    @property
    def ok(self) -> bool:  # (a rounding error's leeway)
        return self.speed_excess_steps <= 1e-6 and self.acceleration_ratio <= 1.0 + 1e-9


def _max_rise(values: np.ndarray) -> tuple[float, int, int]:
    """max over i < j of values[j] - values[i], with (i, j)."""
    if len(values) < 2:
        return 0.0, 0, 0
    rise = values[1:] - np.minimum.accumulate(values)[:-1]
    j = int(np.argmax(rise)) + 1
    i = int(np.argmin(values[:j]))
    return float(rise[j - 1]), i, j


def check_motion_limits(t_s: np.ndarray, position: np.ndarray, max_speed: float,
                        max_acceleration: float, *, count_error: float = 1.0,
                        tick_s: float = 0.0,
                        spacings: tuple[float, ...] = (0.002, 0.005, 0.01, 0.02)
                        ) -> LimitReport:
    """Check a sampled step count x(t) against a speed and an acceleration limit, allowing the
    count to be off from some profile that keeps both limits exactly by one step's
    quantisation: the count is a whole number of steps (`count_error`, 1 step), and a step
    comes on the firmware's timer tick, up to `tick_s` after the ideal instant (at most
    max_speed * tick_s steps more: 0.78 step at 20 000 steps/s on a 25.6 kHz tick). With
    w = count_error + max_speed * tick_s:

    - speed: for every pair of samples, |x_j - x_i| <= v (t_j - t_i) + w
      (all pairs in O(n): x - v t may never rise by more than w, nor fall for -x);
    - acceleration: the second divided difference over samples about h apart (each spacing
      of `spacings`), |2 x[t0, t1, t2]| <= a + 2 w / (h1 h2): the bound of a curve with
      |x''| <= a whose samples each err by up to w / 2 around a common offset.
    """
    count_error = count_error + max_speed * tick_s
    t_s = np.asarray(t_s, dtype=float)
    x = np.asarray(position, dtype=float)
    worst_speed, where_speed = -count_error, 'no motion'
    for sign in (1.0, -1.0):
        rise, i, j = _max_rise(sign * x - max_speed * t_s)
        if j > i and rise - count_error > worst_speed:
            worst_speed = rise - count_error
            span = t_s[j] - t_s[i]
            where_speed = (f'{abs(x[j] - x[i]):.0f} steps in {span * 1e3:.3f} ms from '
                           f't={t_s[i]:.6f} s (limit {max_speed:g}/s, +{count_error:.2f} '
                           'steps)')
    worst_acc, where_acc = 0.0, 'no motion'
    for spacing in spacings:
        picked = _thin(t_s, spacing)
        if len(picked) < 3:
            continue
        t, p = t_s[picked], x[picked]
        h1, h2 = np.diff(t)[:-1], np.diff(t)[1:]
        second = 2 * ((p[2:] - p[1:-1]) / h2 - (p[1:-1] - p[:-2]) / h1) / (h1 + h2)
        allowance = 2 * count_error / (h1 * h2)
        ratio = (np.abs(second) - allowance) / max_acceleration
        k = int(np.argmax(ratio))
        if ratio[k] > worst_acc:
            worst_acc = float(ratio[k])
            where_acc = (f'{second[k]:.0f} steps/s^2 at t={t[k + 1]:.6f} s over '
                         f'{h1[k] * 1e3:.2f}+{h2[k] * 1e3:.2f} ms (limit {max_acceleration:g},'
                         f' +{allowance[k]:.0f} for quantisation)')
    return LimitReport(worst_speed, worst_acc, where_speed, where_acc)


def _thin(t_s: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of samples at least `spacing` apart, greedily from the first."""
    picked = []
    index = 0
    while index < len(t_s):
        picked.append(index)
        index = max(index + 1, int(np.searchsorted(t_s, t_s[index] + spacing)))
    return np.array(picked, dtype=np.int64)


def sampled_positions(events: StepEvents, start: int, t0_ns: int, t1_ns: int,
                      period_ns: int = 100_000) -> tuple[np.ndarray, np.ndarray]:
    """The step count of one axis on a regular grid of simulated time (s, steps): the input of
    check_motion_limits for a pin log (the step instants themselves included, so no peak
    between grid points is missed)."""
    grid = np.arange(t0_ns, t1_ns + 1, period_ns, dtype=np.int64)
    inside = events.t_ns[(events.t_ns >= t0_ns) & (events.t_ns <= t1_ns)]
    times = np.union1d(grid, inside)
    return times * 1e-9, events.position_at(times, start)


def uart_frames(records: np.ndarray, direction: bytes) -> list[tuple[int, Frame]]:
    """The valid frames of one direction of the UART (RX: host to AVR, TX: AVR to host), each
    with the simulated time (ns) of its last byte, decoded as docs/protocol.md says."""
    selected = records[records['kind'] == kind(direction)]
    decoder = FrameDecoder()
    frames: list[tuple[int, Frame]] = []
    for t_ns, value in zip(selected['t_ns'].tolist(), selected['value'].tolist(), strict=True):
        for frame in decoder.feed(bytes((value,))):
            frames.append((t_ns, frame))
    return frames
