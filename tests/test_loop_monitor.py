"""foosball_core.loop_monitor: runs, overruns and the achieved rate of a loop (no ROS), and
node_runner.loop_status, the DiagnosticStatus made of it."""

from __future__ import annotations

import math

import pytest

from foosball_core.loop_monitor import LoopMonitor

PERIOD = 0.01


def test_ticks_on_time_are_no_overrun_and_give_the_rate():
    loop = LoopMonitor(PERIOD, now=0.0)
    for k in range(1, 101):
        assert loop.tick(k * PERIOD + (0.004 if k % 2 else 0.0)) == 0  # jitter within 1.5 P
    report = loop.report(1.0)
    assert report.overruns == report.new_overruns == report.missed == 0
    assert report.runs == report.total_runs == 100
    assert report.rate == pytest.approx(100.0)
    assert report.expected_rate == pytest.approx(100.0)
    assert report.worst == pytest.approx(0.014)


def test_a_late_tick_is_an_overrun_with_the_periods_it_missed():
    loop = LoopMonitor(PERIOD)
    loop.tick(0.0)
    assert loop.tick(0.01) == 0
    assert loop.tick(0.026) == 1  # 1.6 periods: late
    assert loop.tick(0.066) == 3  # 4 periods: three went by without a run
    assert (loop.overruns, loop.missed, loop.last_missed) == (2, 4, 3)
    assert loop.overrun_text('the loop') == (
        'the loop overran: 40.00 ms against a period of 10.000 ms (3 periods missed; '
        '2 overruns, 4 missed periods in all)')
    assert loop.tick(0.076) == 0 and loop.last_missed == 0
    first = loop.report(0.08)
    assert (first.new_overruns, first.overruns, first.runs) == (2, 2, 5)
    assert first.worst == pytest.approx(0.04)
    assert first.rate == pytest.approx(5 / 0.08)
    loop.tick(0.086)
    second = loop.report(0.09)
    assert (second.new_overruns, second.overruns, second.runs, second.total_runs) == (0, 2, 1, 6)


def test_runs_longer_than_a_period_are_overruns():
    loop = LoopMonitor(PERIOD)
    assert loop.ran(0.005, 0.005) == 0
    assert loop.ran(0.030, 0.012) == 1
    assert loop.ran(0.100, 0.035) == 3
    report = loop.report(0.1)
    assert (report.overruns, report.missed, report.runs) == (2, 4, 3)
    assert report.worst == pytest.approx(0.035)
    assert report.rate == pytest.approx(3 / 0.1)  # the window starts with the first run


def test_a_loop_without_a_period_counts_runs_only():
    loop = LoopMonitor(None)
    for t in (0.0, 1.0, 5.0):
        assert loop.tick(t) == 0
    report = loop.report(6.0)
    assert report.expected_rate is None and report.overruns == 0 and report.runs == 3
    empty = LoopMonitor(None).report(1.0)
    assert empty.runs == 0 and math.isnan(empty.rate) and math.isnan(empty.worst)
    with pytest.raises(ValueError):
        LoopMonitor(0.0)


def test_loop_status_is_a_diagnostic_status():
    from foosball_core.node_runner import WARN, loop_status

    loop = LoopMonitor(PERIOD, now=0.0)
    loop.tick(0.0)
    loop.tick(0.05)
    status = loop_status('sim_node: loop', loop.report(0.1), 'hw')
    values = {kv.key: kv.value for kv in status.values}
    assert status.level[0] == WARN and status.name == 'sim_node: loop'
    assert status.hardware_id == 'hw'
    assert values['overruns'] == '1' and values['missed periods'] == '4'
    assert values['expected rate Hz'] == '100.0' and values['rate Hz'] == '20.0'
    assert values['longest ms'] == '50.000' and values['runs'] == '2'
    assert status.message.startswith('20.0 Hz of 100 Hz, 1 overruns')
    calm = loop_status('x', LoopMonitor(None).report(1.0))
    assert calm.level[0] == 0
    assert {kv.key: kv.value for kv in calm.values}['rate Hz'] == 'n/a'
