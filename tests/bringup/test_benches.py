"""`foosball bench ros` and `foosball bench latency` run through the CLI and print their
figures (which are reported, never checked: a busy machine must fail nothing), and the latency
analysis follows a frame by its step."""

from __future__ import annotations

import io
import re
import subprocess
import sys

import numpy as np
import pytest

from foosball_bringup.latency_bench import (
    FRAME_BUDGET_MS,
    STEP_NS,
    RunResult,
    Stage,
    analyse,
    print_result,
)
from foosball_bringup.ros_bench import FINISHED, parse_pair


def foosball(*args: str, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'foosball_bringup.cli', *args],
                          capture_output=True, text=True, timeout=timeout, check=False)


@pytest.mark.ros
@pytest.mark.slow
def test_bench_ros_plays_the_game_both_ways_and_prints_steps_per_second(ros_domain):
    result = foosball('bench', 'ros', 'sb:ib', '--seconds', '2', '--viewer', 'none', 'client',
                      timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    rows = [line for line in result.stdout.splitlines() if line.startswith('sb vs ib')]
    assert [row.split()[3] for row in rows] == ['none', 'client']
    for row in rows:
        in_process, over_ros = (float(x.replace(',', '')) for x in row.split()[4:6])
        assert in_process > 0 and over_ros > 0  # figures, whatever they are
        # Lockstep is deterministic: the same game both ways (a property, not a speed).
        assert 'same game' in row, result.stdout
    # The watching client really watched: it got scene updates during the game.
    scenes = re.search(r'the client got (\d+) scenes', rows[1])
    assert scenes and int(scenes[1]) > 0, rows[1]


@pytest.mark.ros
@pytest.mark.slow
def test_bench_latency_runs_the_dry_run_and_prints_the_stages(ros_domain):
    result = foosball('bench', 'latency', 'ib', '--seconds', '3', timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    for stage in ('frame -> rod command (end to end)', 'frame -> /ball (tracker_node)',
                  '/ball -> away targets (ib, the robot)',
                  'away targets -> rod command (bridge_node)',
                  '/ball -> home targets (ib, simulator)',
                  'away decision (ib policy, in agent_node)'):
        assert stage in result.stdout, result.stdout


def test_sim_nodes_finish_line_and_the_game_pairs_parse():
    line = ('[sim_node] [INFO] [1.2] [sim_node]: game finished after 30.00 s: 0:3; 3600 steps '
            'in 2.345 s of wall time from step 0 (1535 steps/s)')
    match = FINISHED.search(line)
    assert (match['home'], match['away'], match['steps'], match['wall']) == \
        ('0', '3', '3600', '2.345')
    assert parse_pair('ea:ib') == ('ea', 'ib')
    with pytest.raises(ValueError):
        parse_pair('ea')


def test_latency_analysis_follows_each_frame_by_its_step():
    ms = 1_000_000
    rows = []
    for step in range(1, 6):
        stamp = round(step * STEP_NS)
        frame = 1_000 * ms + step * 8 * ms  # when sim_node published the frame
        rows += [('frame', stamp, stamp, frame),
                 ('ball', stamp, stamp, frame + 2 * ms),
                 ('targets_away', step, 0, frame + 3 * ms),
                 ('decision_away', step, step * ms // 2, frame + 3 * ms),
                 ('targets_home', step, 0, frame + 4 * ms),
                 ('decision_home', step, 0, frame + 4 * ms)]  # held: no decision
        if step != 3:  # the bridge sent step 4's targets before step 3's went out
            rows.append(('command_away', step, frame + 5 * ms, frame + 6 * ms))
    result = analyse([list(map(str, row)) for row in rows], 'ib', 'sb', 'away')
    assert result.frames == 5
    np.testing.assert_allclose(result.end_to_end.ms, [5.0] * 4)
    tracker, robot, bridge, opponent, decision, opponent_decision = result.stages
    np.testing.assert_allclose(tracker.ms, [2.0] * 5)
    np.testing.assert_allclose(robot.ms, [1.0] * 5)
    np.testing.assert_allclose(bridge.ms, [2.0] * 4)
    np.testing.assert_allclose(opponent.ms, [2.0] * 5)
    np.testing.assert_allclose(decision.ms, [0.5, 1.0, 1.5, 2.0, 2.5])
    assert len(opponent_decision.ms) == 0  # held rods are no decisions
    assert result.without_command == 1


def test_latency_report_names_every_stage_whose_max_is_over_the_frame():
    within = Stage('frame -> /ball (tracker_node)', np.array([1.0, 2.0, 8.0]))
    over = Stage('/ball -> away targets (ea, the robot)', np.array([1.0, 3.0, 454.0, 9.0]))
    result = RunResult('ea', 'ib', 'away', 4, stages=[within, over],
                       end_to_end=Stage('frame -> rod command (end to end)',
                                        np.array([2.0, 4.0, 5.0])))
    out = io.StringIO()
    print_result(result, 20.0, out)
    lines = [line for line in out.getvalue().splitlines() if 'OVER' in line]
    assert lines == [f'  OVER the {FRAME_BUDGET_MS:.1f} ms frame: /ball -> away targets (ea, the '
                     'robot), max 454.00 ms, 2 of 4 frames over']
    result.stages = [within]
    out = io.StringIO()
    print_result(result, 20.0, out)
    assert "every stage's max within the 8.3 ms frame" in out.getvalue()
