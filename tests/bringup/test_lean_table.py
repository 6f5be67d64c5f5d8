"""The table computer without the laboratory: every distribution that requirements.lock has and
requirements-table.lock has not (torch, pymunk, Ray, Gymnasium, the RL tools, ...) and the
laboratory's packages (simulator, evaluation, learning) made unimportable in every process
(tests/bringup/lean/sitecustomize.py), the table's modules import, every registered agent
decides, and table.launch.yaml runs camera, tracker, bridge (on the emulator's pty), agent,
recorder and viewer to a clean stop, recording a bag an independent reader reads."""

from __future__ import annotations

import importlib.metadata
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import REPO_ROOT, package_executable, wait_until
from test_launch_ros import Output

pytestmark = pytest.mark.ros

LEAN = Path(__file__).with_name('lean')
LAB_PACKAGES = ('foosball_sim', 'foosball_evaluation', 'foosball_learning')
TABLE_PACKAGES = ('foosball_core', 'foosball_vision', 'foosball_bridge', 'foosball_agents',
                  'foosball_bag', 'foosball_viewer')


def pinned(lock: str) -> set[str]:
    lines = (REPO_ROOT / lock).read_text().splitlines()
    return {line.split('==')[0] for line in lines if '==' in line}


def top_level_modules(distribution: str) -> set[str]:
    dist = importlib.metadata.distribution(distribution)
    listed = dist.read_text('top_level.txt')
    if listed:
        return set(listed.split())
    return {path.parts[0].removesuffix('.py') for path in dist.files or ()
            if path.parts[0] not in ('..', 'bin') and not path.parts[0].endswith(
                ('.dist-info', '.data', '.pth')) and (len(path.parts) > 1 or path.suffix == '.py')}


def lab_only_modules() -> set[str]:
    modules = set(LAB_PACKAGES)
    for distribution in pinned('requirements.lock') - pinned('requirements-table.lock'):
        modules |= top_level_modules(distribution)
    return modules - {'__pycache__'}


@pytest.fixture(scope='module')
def table_env() -> dict[str, str]:
    blocked = lab_only_modules()
    assert {'torch', 'pymunk', 'ray', 'gymnasium', 'stable_baselines3'} <= blocked
    return {**os.environ, 'FOOSBALL_BLOCKED_MODULES': ','.join(sorted(blocked)),
            'PYTHONPATH': f'{LEAN}{os.pathsep}{os.environ.get("PYTHONPATH", "")}'}


def test_the_table_lock_is_within_the_full_lock():
    full = dict(line.split('==') for line in (REPO_ROOT / 'requirements.lock').read_text()
                .splitlines() if '==' in line)
    table = dict(line.split('==') for line in (REPO_ROOT / 'requirements-table.lock')
                 .read_text().splitlines() if '==' in line)
    assert {name: full.get(name) for name in table} == table


def test_the_blocker_blocks(table_env):
    result = subprocess.run([sys.executable, '-c', 'import torch'], env=table_env,
                            capture_output=True, text=True, check=False)
    assert result.returncode != 0 and 'not on the table computer' in result.stderr


def test_table_modules_import_and_every_agent_decides(table_env):
    script = f'''
import importlib, pkgutil, sys
import numpy as np
for package in {TABLE_PACKAGES!r} + ('foosball_bringup',):
    module = importlib.import_module(package)
    for info in pkgutil.walk_packages(module.__path__, package + '.'):
        if info.name == 'foosball_agents.networks':
            continue  # the torch modules: read only for a .pt checkpoint
        if package == 'foosball_bringup' and info.name.rsplit('.', 1)[1] not in (
                'cli', 'launcher', 'launch_file'):
            continue  # the laboratory's subcommands
        importlib.import_module(info.name)
from foosball_agents.registry import AGENT_NAMES, load_agent_params, make_agent
from foosball_core.table import Team, load_table
from foosball_core.types import JointState, Observation, RodTargets
table = load_table()
for name in AGENT_NAMES:
    agent = make_agent(name, table, load_agent_params(name), seed=1)
    observation = Observation(Team.AWAY, 0, 0.0, np.array((0.3, 0.2)), np.array((-1.5, 0.4)),
                              True, JointState.zeros(), JointState.zeros(), RodTargets.hold(),
                              0, 0)
    targets = agent.act(observation)
    assert np.all(np.isfinite(targets.slide)) and np.all(np.isfinite(targets.spin)), name
print(len(AGENT_NAMES), list(AGENT_NAMES))
'''
    result = subprocess.run([sys.executable, '-c', script], env=table_env, capture_output=True,
                            text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr[-4000:]
    count = int(result.stdout.split()[0])
    assert count >= 8 and "'learned'" in result.stdout and "'rhea'" in result.stdout


def write_footage(path: Path, seconds: float = 20.0) -> Path:
    """An MJPG clip at 120 fps standing in for the overhead camera (felt and a moving ball)."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), 120.0, (320, 180))
    for index in range(int(seconds * 120)):
        frame = np.full((180, 320, 3), (40, 120, 40), np.uint8)
        cv2.circle(frame, (40 + index % 240, 90), 5, (0, 140, 255), -1)
        writer.write(frame)
    writer.release()
    return path


def test_table_launch_runs_without_the_laboratory(table_env, tmp_path, ros_domain):
    env = {**table_env, 'ROS_DOMAIN_ID': str(ros_domain)}
    port, bag = tmp_path / 'mcu', tmp_path / 'table_run'
    foosball = package_executable('foosball_bringup', 'foosball')
    emulator = subprocess.Popen([foosball, 'mcu-emulator', '--link', str(port)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    launch = None
    try:
        wait_until(port.exists, 30, describe='the emulator pty')
        launch = subprocess.Popen(
            [foosball, 'launch', 'table', f'video_file:={write_footage(tmp_path / "clip.avi")}',
             f'port:={port}', 'calibration:=', 'agent:=learned', f'bag:={bag}',
             'viewer:=true', 'viewer_port:=0'],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        output = Output(launch)
        # Every stage at work: the recorder has written a first message of the tracker's
        # ball, the bridge's rod state and the agent's targets (it says so at each topic's first
        # message), the bridge drives and the viewer serves.
        ready = ('recording /ball ', 'recording /rods/state ', 'recording /away/rod_targets ',
                 'motors enabled', 'Foxglove: open')
        wait_until(lambda: all(line in output.text for line in ready)
                   or launch.poll() is not None, 120, describe='the table running')
        assert launch.poll() is None, output.text
        launch.send_signal(signal.SIGINT)
        output.finish(timeout=60)
    finally:
        for process in (launch, emulator):
            if process is not None and process.poll() is None:
                process.kill()
    assert launch.returncode == 0, output.text
    for name in ('camera_node', 'tracker_node', 'bridge_node', 'away_agent', 'recorder',
                 'viewer'):
        assert re.search(rf'process has finished cleanly \[pid \d+\]: {name}$', output.text,
                         re.M), (name, output.text)
    assert 'Traceback' not in output.text and 'not on the table computer' not in output.text
    from rosbags.rosbag2 import Reader  # an independent reader

    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts.get('/ball', 0) > 0 and counts.get('/rods/state', 0) > 0, counts
    assert counts.get('/away/rod_targets', 0) > 0, counts


def test_a_laboratory_subcommand_says_what_is_missing(table_env):
    result = subprocess.run([package_executable('foosball_bringup', 'foosball'), 'match', 'sb',
                             'ib'], env=table_env, capture_output=True, text=True, timeout=120,
                            check=False)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("foosball match: needs 'foosball_")
    assert 'not installed here' in result.stderr and 'Traceback' not in result.stderr
