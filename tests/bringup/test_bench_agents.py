"""`foosball bench agents` times entrants with parameters against a chosen opponent."""

from __future__ import annotations

import pytest

from foosball_bringup import cli


def test_bench_agents_passes_parameters_and_the_opponent(capsys):
    assert cli.main(['bench', 'agents', 'sb', 'learned:min_gain=1e9', '--seconds', '0.5',
                     '--opponent', 'sb']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith('machine: ') and 'reference loop' in lines[0]
    assert 'vs sb' in lines[1]
    rows = {line.split()[0]: line.split() for line in lines[3:]}
    assert set(rows) == {'sb', 'learned(min_gain=1000000000.0)'}
    assert all(row[1] == '60' for row in rows.values())  # 0.5 s at 120 Hz, every decision


def test_bench_agents_refuses_a_parameter_the_agent_does_not_have():
    with pytest.raises(ValueError, match='look_ahead'):
        cli.main(['bench', 'agents', 'sb:look_ahead=0.1', '--seconds', '0.1'])
