"""The camera-pipeline and table launch files: sim_pipeline plays a lockstep game on the
tracker's /ball at a useful rate, table_dry_run drives the microcontroller emulator through
bridge_node and stops cleanly at Ctrl-C, and table.launch.yaml (no hardware here) resolves."""

from __future__ import annotations

import contextlib
import json
import signal
import time

import numpy as np
import pytest
import rclpy
from bringup_support import run_foosball
from conftest import REPO_ROOT
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from test_launch_ros import spin_until, start_launch

from foosball_bag.bag import Bag
from foosball_bringup.bag_metrics import recorded_games
from foosball_bringup.launch_file import plan_launch, resolve_launch_file
from foosball_interfaces.msg import BallState, GameState

PROFILE = REPO_ROOT / 'config' / 'params' / 'fastdds_camera.xml'
LATCHED = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=20, reliability=QoSReliabilityPolicy.RELIABLE)


@pytest.fixture
def test_node(ros_domain):
    rclpy.init(domain_id=ros_domain)
    node = rclpy.create_node('pipeline_launch_test')
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def recorded(bag, topic: str, msgtype) -> list:
    with Bag(bag) as reader:
        return [deserialize_message(bytes(data), msgtype)
                for _, _, data in reader.messages([topic])]


# --- sim_pipeline ---------------------------------------------------------------------------

@pytest.mark.ros
def test_sim_pipeline_plays_a_lockstep_game_on_the_tracked_ball(ros_domain, tmp_path):
    bag = tmp_path / 'pipeline'
    started = time.monotonic()
    result = run_foosball('launch', 'sim_pipeline', 'home_agent:=sb', 'away_agent:=ib',
                          'time_limit:=3', 'seed:=2', f'bag:={bag}', 'start_delay:=2',
                          timeout=180)
    wall = time.monotonic() - started
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'game finished after 3.00 s' in result.stdout
    assert 'shutting down: sim_node ended (on_exit: shutdown)' in result.stdout
    assert 'died' not in result.stdout
    (game,) = recorded_games(bag)
    assert game.complete and game.finished and game.last_step == 360, game
    assert game.record.names == ('sb', 'ib')

    # Lockstep advanced without waiting on lost images: a state is published again only while
    # sim_node waits (0.5 s each), and without the Fast DDS profile most steps waited.
    states = recorded(bag, '/game/state', GameState)
    repeats = len([s for s in states if s.step > 0]) - len({s.step for s in states if s.step > 0})
    assert repeats <= 10, f'{repeats} states published again: the game stalled ({wall:.0f} s)'
    assert result.stdout.count('stepping with their last targets') <= 2, result.stdout

    # /ball is the tracker's (stamped with the step), /ball/truth sim_node's; one per step.
    truth = {stamp_ns(m): m for m in recorded(bag, '/ball/truth', BallState)}
    measured = {stamp_ns(m): m for m in recorded(bag, '/ball', BallState)}
    assert all(m.position_stddev == 0.0 for m in truth.values())
    assert any(m.position_stddev > 0.0 for m in measured.values())  # the tracker's, not truth
    pairs = [(m, truth[k]) for k, m in measured.items() if k in truth]
    assert len(pairs) >= 355, (len(pairs), len(measured), len(truth))
    seen = [(m, t) for m, t in pairs if m.visible]
    assert len(seen) >= 0.9 * len(pairs)
    errors = np.array([np.hypot(m.x - t.x, m.y - t.y) for m, t in seen])
    assert np.median(errors) < 0.003, np.median(errors)
    assert np.percentile(errors, 95) < 0.02, np.percentile(errors, 95)

    metrics = run_foosball('metrics', str(bag), '--json')
    assert metrics.returncode == 0, metrics.stderr
    (summary,) = json.loads(metrics.stdout)
    assert summary['ball_topic'] == '/ball/truth' and summary['names'] == {'home': 'sb',
                                                                            'away': 'ib'}


# --- the dry run of the real table -----------------------------------------------------------

class Emulator:
    """The emulator's JSON-lines log of the commands it received."""

    def __init__(self, path) -> None:
        self.path = path

    def events(self, kind: str) -> list[dict]:
        if not self.path.exists():
            return []
        events = []
        for line in self.path.read_text().splitlines():
            with contextlib.suppress(json.JSONDecodeError):  # a line being written
                events.append(json.loads(line))
        return [e for e in events if e.get('event') == kind]


@pytest.mark.ros
def test_table_dry_run_drives_the_emulator_and_stops_cleanly(test_node, node_process,
                                                             tmp_path):
    emulator = Emulator(tmp_path / 'mcu.jsonl')
    bag = tmp_path / 'dry_run'
    games: list[GameState] = []
    bridge_rods: list[tuple[float, np.ndarray]] = []  # (arrival, positions)
    sim_rods: list[tuple[float, np.ndarray]] = []
    diagnostics: dict[str, dict[str, str]] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    test_node.create_subscription(GameState, '/game/state', games.append, LATCHED)
    def collect(states: list):
        return lambda msg: states.append((time.monotonic(), np.array(msg.position)))

    test_node.create_subscription(JointState, '/bridge/rods/state', collect(bridge_rods),
                                  RELIABLE)
    test_node.create_subscription(JointState, '/rods/state', collect(sim_rods), RELIABLE)
    test_node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    # IB's targets are smooth (EA's, the default, jump with every decision), so that the two
    # rod models can be compared below.
    output = start_launch(node_process, 'table_dry_run', f'port:={tmp_path / "mcu"}',
                          f'emulator_log:={emulator.path}', f'bag:={bag}', 'time_limit:=120',
                          'agent:=ib', 'opponent_agent:=sb')

    def link(key: str) -> str:
        return diagnostics.get('bridge_node: link', {}).get(key, '')

    def away_positions(states: list) -> set[tuple]:
        return {tuple(np.round(position[8:], 4)) for _, position in states[-200:]}

    def driving() -> bool:
        targets = emulator.events('targets')
        return (len(games) > 0 and games[-1].step >= 360  # 3 s of the game
                and link('state') == 'up' and int(link('frames sent') or 0) > 100
                and len({json.dumps(e['targets'], sort_keys=True) for e in targets}) >= 10
                and len(away_positions(bridge_rods)) >= 10
                and len(away_positions(sim_rods)) >= 10)

    spin_until(test_node, driving, timeout=120, output=output)
    # Only the robot's (away) channels 4-7 are homed (again after a reply lost to a loaded
    # machine: each HOME names the same channels), enabled and driven.
    assert {e['mask'] for e in emulator.events('home')} == {0xF0}
    assert emulator.events('enable')[-1]['mask'] == 0xF0
    assert {c for e in emulator.events('targets') for c in e['targets']} <= {'4', '5', '6', '7'}
    assert np.allclose(bridge_rods[-1][1][:8], 0.0)  # the home side is not driven
    # The robot's rods moved as the bridge commanded them. (That the bridge's motor model and
    # sim_node's rods follow one law is tests/test_joints.py: compared here, two loops sampled
    # at load-dependent moments, it would test the machine's load, not the code.)
    away_slides = np.array([position[8:12] for _, position in bridge_rods])
    assert len({tuple(np.round(slides, 4)) for slides in away_slides}) >= 10

    output.process.send_signal(signal.SIGINT)
    assert output.finish(timeout=60) == 0, output.text
    assert 'shutting down: user interrupted with SIGINT' in output.text
    # The motors stop either way: by the acknowledged emergency stop, or (when a loaded
    # machine let the link time out just then) by the firmware's watchdog, which the emulator
    # logs once the bridge falls silent.
    if 'motors stopped (emergency stop acknowledged)' in output.text:
        assert emulator.events('estop'), output.text
    else:
        assert 'the firmware watchdog stops the motors' in output.text, output.text
        assert emulator.events('watchdog'), output.text
    assert 'died' not in output.text
    with Bag(bag) as reader:
        info = reader.info
    assert info.custom_data['launch'] == 'table_dry_run'
    assert info.custom_data['away_agent'] == 'ib' and info.custom_data['home_agent'] == 'sb'
    assert {'/ball', '/ball/truth', '/away/rod_targets'} <= {t.name for t in info.topics}


# --- the real table: resolved, nothing started ----------------------------------------------

def ros_args(spec) -> list[str]:
    return spec.cmd[spec.cmd.index('--ros-args') + 1:]


def test_table_launch_resolves_for_the_real_table():
    result = run_foosball('launch', '--print', 'table')
    assert result.returncode == 0, result.stdout + result.stderr
    labels = [line for line in result.stdout.splitlines() if line.startswith('[')]
    assert labels == ['[recorder]', '[camera_node]', '[tracker_node]', '[bridge_node]',
                      '[away_agent]']
    assert '-p device:=/dev/video0' in result.stdout
    assert '-p port:=/dev/ttyACM0' in result.stdout
    assert "'driven:=[away]'" in result.stdout
    assert '-p agent:=ea -p team:=away' in result.stdout
    assert '-p sync_inputs:=false' in result.stdout

    plan = plan_launch(resolve_launch_file('table'),
                       {'robot_team': 'home', 'agent': 'ib', 'record': 'false'})
    assert [p.label for p in plan.processes] == ['camera_node', 'tracker_node', 'bridge_node',
                                                 'home_agent']
    _, tracker, bridge, agent = plan.processes
    assert 'driven:=[home]' in ros_args(bridge) and 'team:=home' in ros_args(agent)
    assert any(a.endswith('config/real_camera_calibration.yaml')
               for a in ros_args(tracker))
    assert all(p.env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('params/fastdds_camera.xml')
               for p in plan.processes)

def test_dry_run_and_pipeline_resolve():
    plan = plan_launch(resolve_launch_file('table_dry_run'), {'time_limit': '5'})
    labels = [p.label for p in plan.processes]
    assert labels == ['mcu_emulator', 'recorder', 'tracker_node', 'bridge_node', 'away_agent',
                      'home_agent', 'sim_node']
    specs = dict(zip(labels, plan.processes, strict=True))
    assert 'camera_node' not in labels  # sim_node's camera stands in
    assert '--link /tmp/foosball-mcu-dry-run' in ' '.join(specs['mcu_emulator'].cmd)
    assert 'port:=/tmp/foosball-mcu-dry-run' in ros_args(specs['bridge_node'])
    assert '/rods/state:=/bridge/rods/state' in ros_args(specs['bridge_node'])
    assert "calibration_file:=''" in ros_args(specs['tracker_node'])
    sim = ros_args(specs['sim_node'])
    assert {'mode:=realtime', 'camera_enabled:=true', 'time_limit:=5.0'} <= set(sim)
    assert specs['sim_node'].on_exit_shutdown and specs['sim_node'].delay == 2.0

    pipeline = plan_launch(resolve_launch_file('sim_pipeline'), {'record_images': 'true'})
    assert [p.label for p in pipeline.processes] == ['recorder', 'sim_node', 'tracker_node',
                                                     'home_agent', 'away_agent']
    recorder, sim_node = pipeline.processes[:2]
    assert 'camera_enabled:=true' in ros_args(sim_node) and 'mode:=lockstep' in ros_args(
        sim_node)
    assert '/camera/image_raw' in ' '.join(ros_args(recorder))
    assert PROFILE.is_file()
    assert all(p.env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('params/fastdds_camera.xml')
               for p in pipeline.processes)
