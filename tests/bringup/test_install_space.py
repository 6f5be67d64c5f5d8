"""The workspace installed like ROS packages runs from its install space alone: built into an
install base outside the checkout, with the checkout hidden (an empty file system mounted over
it, in a mount namespace of the test's own), `foosball launch table_dry_run`, `foosball launch
sim_match` with a bag and `foosball match learned ib` run from another directory and find the
launch files, parameter files, table description and models in share/ through the ament
index."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import REPO_ROOT

pytestmark = [pytest.mark.ros, pytest.mark.slow]

HIDDEN_CHECKOUT = Path(__file__).with_name('hidden_checkout.sh')
VENV = REPO_ROOT / '.venv'


def namespaces_available() -> bool:
    if shutil.which('unshare') is None:
        return False
    probe = subprocess.run(['unshare', '-m', 'true'], capture_output=True, check=False)
    return probe.returncode == 0


@pytest.fixture(scope='module')
def install_base(tmp_path_factory) -> Path:
    """colcon build of src/ into an install base outside the checkout, the venv the only
    underlay (the checkout's own install/ is not on any path)."""
    if not namespaces_available():
        pytest.skip('`unshare -m` is not permitted here: the checkout cannot be hidden')
    base = tmp_path_factory.mktemp('installed')
    environment = {'HOME': os.environ.get('HOME', str(base)),
                   'PATH': f'{VENV}/bin:/usr/bin:/bin', 'VIRTUAL_ENV': str(VENV),
                   'CMAKE_PREFIX_PATH': str(VENV), 'AMENT_PREFIX_PATH': str(VENV)}
    build = subprocess.run(
        [str(VENV / 'bin' / 'colcon'), '--log-base', str(base / 'log'), 'build',
         '--base-paths', str(REPO_ROOT / 'src'), '--build-base', str(base / 'build'),
         '--install-base', str(base / 'install'),
         '--event-handlers', 'console_direct-', 'console_cohesion-', 'status-', 'summary-',
         '--cmake-args', f'-DPython3_EXECUTABLE={VENV}/bin/python', '-DBUILD_TESTING=OFF'],
        env=environment, capture_output=True, text=True, timeout=900, check=False)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return base / 'install'


def run_installed(install: Path, work: Path, command: str, timeout: float = 180):
    """Run a shell command line with the install space sourced and the checkout hidden."""
    work.mkdir(exist_ok=True)
    return subprocess.run(
        ['unshare', '-m', str(HIDDEN_CHECKOUT), str(REPO_ROOT), str(install), str(work),
         'bash', '-c', command],
        capture_output=True, text=True, timeout=timeout, check=False)


def test_the_checkout_is_hidden_and_the_install_space_has_the_data(install_base, tmp_path):
    result = run_installed(install_base, tmp_path / 'work', (
        f'ls -A {REPO_ROOT}; python -c "'
        'from foosball_core.share import config_dir, data_file; '
        'from foosball_bringup.launch_file import launch_dir; '
        "print(config_dir()); print(launch_dir()); "
        "print(data_file('models/learned.npz', 'foosball_agents')); "
        "print(data_file('models/ball_detector.onnx', 'foosball_vision'))\""))
    assert result.returncode == 0, result.stderr
    listing, config, launch, learned, detector = result.stdout.split()
    assert listing == '.venv'  # nothing else of the checkout is there
    assert config == str(install_base / 'foosball_core/share/foosball_core/config')
    assert launch == str(install_base / 'foosball_bringup/share/foosball_bringup/launch')
    assert learned == str(install_base / 'foosball_agents/share/foosball_agents/models'
                          / 'learned.npz')
    assert detector == str(install_base / 'foosball_vision/share/foosball_vision/models'
                           / 'ball_detector.onnx')


def test_match_of_the_learned_agents_runs_from_the_install_space(install_base, tmp_path):
    """learned and guided, each loading its own network from the install space."""
    result = run_installed(install_base, tmp_path / 'work',
                           'foosball match learned guided --games 1 --time-limit 3')
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'learned' in result.stdout and 'guided' in result.stdout
    assert 'W-D-L' in result.stdout


def test_sim_match_records_a_bag_from_the_install_space(install_base, tmp_path, ros_domain):
    bag = tmp_path / 'work' / 'match'
    result = run_installed(install_base, tmp_path / 'work', (
        f'foosball launch sim_match home_agent:=sb away_agent:=ib time_limit:=3 bag:={bag} '
        'start_delay:=2'))
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'game finished after 3.00 s' in result.stdout
    from rosbags.rosbag2 import Reader  # an independent reader of the bag

    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/game/state'] >= 361 and counts['/home/rod_targets'] >= 360, counts


def test_table_dry_run_runs_from_the_install_space(install_base, tmp_path, ros_domain):
    work = tmp_path / 'work'
    result = run_installed(install_base, work, (
        f'foosball launch table_dry_run time_limit:=4 port:={work / "mcu"} '
        f'bag:={work / "dry_run"}'))
    assert result.returncode == 0, result.stdout + result.stderr
    for process in ('mcu_emulator', 'bridge_node', 'tracker_node', 'away_agent', 'recorder'):
        assert 'process has finished cleanly' in result.stdout and process in result.stdout
    assert 'died' not in result.stdout
    printed = run_installed(install_base, work, 'foosball launch --print table_dry_run')
    assert printed.returncode == 0, printed.stderr
    assert str(install_base / 'foosball_core/share/foosball_core/config/params') in printed.stdout
    assert str(REPO_ROOT / 'config') not in printed.stdout
