"""Watching a periodic loop: how often it ran, how often it missed its period (no rclpy).

A node's timer callback calls `tick(now)` at the top of each run; a node driven by its input
(one run per camera image) calls `ran(now, seconds)` after each run instead. `report(now)`
gives the achieved rate over the window since the previous report, and the totals;
node_runner.loop_status turns it into a diagnostic_msgs/DiagnosticStatus for /diagnostics.

What counts as an overrun:
- tick: the time since the previous run is more than (1 + tolerance) periods, i.e. the loop
  came late or a period went by without a run (rclpy timers skip the periods they missed);
  `missed` adds the periods that went by without a run, round(interval / period) - 1.
- ran: one run took longer than the period, so the next input (the next frame) had to wait;
  `missed` adds the whole periods it took, floor(seconds / period).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LoopReport:
    """One window of a loop: the rate it achieved and its overruns (totals since the start)."""

    expected_rate: float | None  # Hz; None for a loop without a period (lockstep)
    rate: float  # runs per second in the window (nan before a whole window)
    runs: int  # runs in the window
    window: float  # seconds the window lasted
    overruns: int  # overruns since the start
    new_overruns: int  # overruns in the window
    missed: int  # periods missed since the start
    worst: float  # longest interval (tick) or run (ran) in the window, seconds; nan if none
    total_runs: int  # runs since the start


class LoopMonitor:
    """Counts the runs and overruns of a loop with period `period` seconds (None: count runs
    and the rate only, never an overrun)."""

    def __init__(self, period: float | None, tolerance: float = 0.5,
                 now: float | None = None) -> None:
        if period is not None and not period > 0.0:
            raise ValueError(f'a loop period must be positive, not {period}')
        self.period = period
        self.tolerance = tolerance
        self.runs = 0
        self.overruns = 0
        self.missed = 0
        self.last = math.nan  # the latest interval (tick) or run (ran), seconds
        self.last_missed = 0  # periods the latest run missed
        self._previous: float | None = None  # start of the previous run (tick)
        self._window_start = now
        self._window_runs = 0
        self._window_overruns = 0
        self._worst = math.nan

    def tick(self, now: float) -> int:
        """A run of a timer loop starts at `now`; returns the periods missed before it (0: on
        time, more: an overrun)."""
        previous, self._previous = self._previous, now
        self._count(now)
        if previous is None:
            return 0
        interval = self.last = now - previous
        self._longest(interval)
        if self.period is None or interval <= (1.0 + self.tolerance) * self.period:
            self.last_missed = 0
            return 0
        return self._overrun(max(1, round(interval / self.period) - 1))

    def ran(self, now: float, seconds: float) -> int:
        """A run of an input-driven loop ended at `now` after `seconds`; returns the whole
        periods it took (0: it fitted in one period, more: an overrun)."""
        self._count(now - seconds)
        self.last = seconds
        self._longest(seconds)
        if self.period is None or seconds <= self.period:
            self.last_missed = 0
            return 0
        return self._overrun(max(1, math.floor(seconds / self.period)))

    def report(self, now: float) -> LoopReport:
        """The window since the previous report (or the first run), and the totals; starts
        the next window at `now`."""
        start = self._window_start if self._window_start is not None else now
        window = now - start
        rate = self._window_runs / window if window > 0.0 else math.nan
        report = LoopReport(
            expected_rate=None if self.period is None else 1.0 / self.period,
            rate=rate, runs=self._window_runs, window=window, overruns=self.overruns,
            new_overruns=self._window_overruns, missed=self.missed, worst=self._worst,
            total_runs=self.runs)
        self._window_start = now
        self._window_runs = self._window_overruns = 0
        self._worst = math.nan
        return report

    def overrun_text(self, what: str) -> str:
        """The warning for the latest overrun of `what` ('the realtime loop')."""
        missed = self.last_missed
        return (f'{what} overran: {self.last * 1e3:.2f} ms against a period of '
                f'{self.period * 1e3:.3f} ms ({missed} period{"s" if missed != 1 else ""} '
                f'missed; {self.overruns} overruns, {self.missed} missed periods in all)')

    def _count(self, start: float) -> None:
        if self._window_start is None:
            self._window_start = start
        self.runs += 1
        self._window_runs += 1

    def _longest(self, seconds: float) -> None:
        if math.isnan(self._worst) or seconds > self._worst:
            self._worst = seconds

    def _overrun(self, missed: int) -> int:
        self.last_missed = missed
        self.overruns += 1
        self._window_overruns += 1
        self.missed += missed
        return missed
