"""`foosball evaluate`: a checkpoint against opponents on the held-out seeds, as a table, and
resumable with -o."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from foosball_bringup.gauntlet import HELD_OUT_SEED

ROOT = Path(__file__).resolve().parents[2]


def foosball(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'foosball_bringup.cli', *args],
                          capture_output=True, text=True, timeout=600, check=False)


@pytest.mark.slow
def test_evaluate_plays_the_checkpoint_on_held_out_seeds_and_resumes(tmp_path):
    checkpoint = ROOT / 'models' / 'learned.pt'
    result = foosball('evaluate', str(checkpoint), '--opponents', 'sb', 'ib', '--games', '2',
                      '--time-limit', '3', '--workers', '1', '-o', str(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    rows = [json.loads(line) for line in (tmp_path / 'games.jsonl').read_text().splitlines()]
    assert len(rows) == 4
    assert sorted({row['seed'] for row in rows}) == [HELD_OUT_SEED, HELD_OUT_SEED + 1]
    table = {line.split()[0]: line.split() for line in result.stdout.splitlines()
             if line.split()[:1] in (['sb'], ['ib'])}
    assert set(table) == {'sb', 'ib'}
    for opponent, cells in table.items():
        wins, draws, losses = map(int, cells[1].split('-'))
        assert wins + draws + losses == 2, (opponent, cells)
    # Again: nothing left to play, the same table.
    again = foosball('evaluate', str(checkpoint), '--opponents', 'sb', 'ib', '--games', '2',
                     '--time-limit', '3', '--workers', '1', '-o', str(tmp_path))
    assert again.returncode == 0 and len((tmp_path / 'games.jsonl').read_text().splitlines()) == 4
    assert [line for line in again.stdout.splitlines() if line.startswith(('sb ', 'ib '))] == \
        [line for line in result.stdout.splitlines() if line.startswith(('sb ', 'ib '))]


@pytest.mark.slow
def test_evaluate_refuses_what_it_cannot_play(tmp_path):
    missing = foosball('evaluate', str(tmp_path / 'nothing.pt'), '--games', '1')
    assert missing.returncode == 2 and 'no checkpoint file' in missing.stderr
    unknown = foosball('evaluate', 'sb', '--opponents', 'nobody', '--games', '1')
    assert unknown.returncode == 2 and 'nobody' in unknown.stderr
