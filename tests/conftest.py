"""Shared fixtures. DDS isolation: scripts/env.sh sets LOCALHOST discovery and a per-run domain;
the `ros_domain` fixture gives each multi-process test a domain of its own on top of that."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
NODES_DIR = Path(__file__).resolve().parent / 'nodes'

_isolated = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
if not _isolated or 'ROS_DOMAIN_ID' not in os.environ:
    pytest.exit(
        'ROS environment not isolated: run the tests with `make test` (or `source scripts/env.sh`'
        ' first), which keeps DDS discovery on loopback and picks a ROS_DOMAIN_ID for the run.',
        returncode=4,
    )

_domain_offsets = itertools.count(1)
# pytest-xdist's workers share the machine: each takes its own slice of the 100 domains, so no
# two tests running at once ever share one.
_WORKER = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0').removeprefix('gw') or 0)
_WORKERS = max(1, int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1')))
_DOMAINS_PER_WORKER = 100 // _WORKERS


_RUN_DOMAIN = int(os.environ['ROS_DOMAIN_ID'])  # the run's, from scripts/env.sh


def next_domain() -> int:
    """A ROS_DOMAIN_ID (1-100) no other test of this run is using now: the run's domain plus
    a counter, within this worker's slice of the domains."""
    offset = (_RUN_DOMAIN + next(_domain_offsets)) % _DOMAINS_PER_WORKER
    return 1 + _WORKER * _DOMAINS_PER_WORKER + offset


if _WORKERS > 1:  # tests without a domain of their own use their worker's first one
    os.environ['ROS_DOMAIN_ID'] = str(1 + _WORKER * _DOMAINS_PER_WORKER)


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A ROS_DOMAIN_ID for this test alone, exported to every process the test starts."""
    domain_id = next_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    return domain_id


NODE_STOP_TIMEOUT = 10  # s a started process has to end after SIGTERM before it is killed


@pytest.fixture
def node_process(ros_domain: int) -> Iterator:
    """Start helper processes in the test's domain; every one is stopped when the test ends."""
    started: list[subprocess.Popen] = []

    def start(args: list[str], **kwargs) -> subprocess.Popen:
        process = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kwargs
        )
        started.append(process)
        return process

    yield start
    for process in started:
        if process.poll() is None:
            process.terminate()
    for process in started:
        try:
            process.wait(timeout=NODE_STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            # Not a failure of the test, but a node should end on SIGTERM: say which one.
            warnings.warn(f'{" ".join(map(str, process.args))} outlived SIGTERM by '
                          f'{NODE_STOP_TIMEOUT} s and was killed', stacklevel=1)


@pytest.fixture
def python_node(node_process):
    """Start one of tests/nodes/*.py as a separate ROS node process."""

    def start(script: str, *args: str) -> subprocess.Popen:
        return node_process([sys.executable, str(NODES_DIR / script), *args])

    return start


def package_executable(package: str, executable: str) -> str:
    """Path of an installed node executable, where `ros2 run PACKAGE EXECUTABLE` finds it."""
    from ament_index_python.packages import get_package_prefix

    return str(Path(get_package_prefix(package)) / 'lib' / package / executable)


@pytest.fixture
def agent_node(node_process):
    """Start the installed agent_node under its own node name with parameters."""

    def start(name: str, **parameters):
        args = [package_executable('foosball_agents', 'agent_node'), '--ros-args',
                '-r', f'__node:={name}']
        for key, value in parameters.items():
            value = str(value).lower() if isinstance(value, bool) else value
            args += ['-p', f'{key}:={value}']
        return node_process(args)

    return start


@pytest.fixture
def ros_node(node_process):
    """Start an installed node executable with --ros-args parameters, in the test's domain."""

    def start(package: str, executable: str, **parameters) -> subprocess.Popen:
        args = [package_executable(package, executable), '--ros-args']
        for name, value in parameters.items():
            if isinstance(value, bool):
                value = str(value).lower()
            elif isinstance(value, list | tuple):
                value = '[' + ','.join(f"'{v}'" for v in value) + ']'
            args += ['-p', f'{name}:={value}']
        return node_process(args)

    return start


@pytest.fixture
def test_node(ros_domain):
    """An rclpy node of the test process itself, in the test's own domain."""
    import rclpy

    rclpy.init(domain_id=ros_domain)
    node = rclpy.create_node('test_observer')
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def every_step(balls: dict[int, tuple[float, float]], last: int) -> bool:
    """Whether lockstep_game's balls hold every step from 0 to `last` (a count would also
    pass with step 0 in and the last one still on its way)."""
    return all(step in balls for step in range(last + 1))


def spin_until(node, condition, timeout: float, processes=()) -> None:
    """Spin a test node until condition() holds; fail if a process dies or time runs out."""
    import time

    import rclpy

    deadline = time.monotonic() + timeout
    while not condition():
        for process in processes:
            assert process.poll() is None, process.stdout.read()
        assert time.monotonic() < deadline, 'timed out'
        rclpy.spin_once(node, timeout_sec=0.05)


def call_until_answered(spin_once, client, request, timeout: float = 20.0,
                        resend_after: float = 3.0):
    """Call a service, sending the request again while unanswered; spin_once() spins the
    caller's node or executor once (a short timeout). The server's discovery of the client's
    response reader can lag behind wait_for_service / service_is_ready on a busy machine: Fast
    DDS then drops the response, and only a new request gets one."""
    import time

    start = time.monotonic()
    futures = [client.call_async(request)]
    while time.monotonic() - start < timeout:
        spin_once()
        answered = [future for future in futures if future.done()]
        if answered:
            return answered[0]
        if time.monotonic() - start > resend_after * len(futures):
            futures.append(client.call_async(request))
    raise AssertionError(f'no answer from {client.srv_name} in {timeout} s '
                         f'({len(futures)} requests sent)')


@pytest.fixture
def lockstep_game(test_node, ros_node):
    """Start a lockstep sim_node and watch it from the test node: returns (sim process,
    {step: ball (x, y)}, [GameState]) once the test has received step 0, so agents started
    afterwards cannot make sim_node publish a step before our subscriptions are matched."""
    from rclpy.qos import (
        QoSDurabilityPolicy,
        QoSHistoryPolicy,
        QoSProfile,
        QoSReliabilityPolicy,
    )

    from foosball_interfaces.msg import BallState, GameState

    every = QoSProfile(history=QoSHistoryPolicy.KEEP_ALL,
                       reliability=QoSReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)

    def start(seed: int, time_limit: float, **params):
        """`params`: more sim_node parameters (wait_for, ...)."""
        balls: dict[int, tuple[float, float]] = {}
        games: list = []
        test_node.create_subscription(
            BallState, '/ball',
            lambda m: balls.__setitem__(
                round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) * 120),
                (m.x, m.y)), every)
        test_node.create_subscription(GameState, '/game/state', games.append, latched)
        sim = ros_node('foosball_sim', 'sim_node', seed=seed, time_limit=time_limit,
                       mode='lockstep', **params)
        spin_until(test_node, lambda: 0 in balls and games, timeout=30, processes=(sim,))
        return sim, balls, games

    return start


@pytest.fixture
def one_torch_thread():
    """torch on one thread for the test (as the trainers run), restored afterwards."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def wait_until(condition, timeout: float, step=None, interval: float = 0.01,
               describe=None) -> None:
    """Poll condition() until it holds (calling step() between polls, if given); fail after
    `timeout` seconds with describe()'s text: a condition wait instead of a fixed sleep."""
    import time

    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, (
            f'timed out after {timeout:g} s' + (f': {describe()}' if describe else ''))
        if step is not None:
            step()
        time.sleep(interval)


# The fixtures that start ROS 2 processes or join DDS: a test using one is a `ros` test, marked
# or not, so that `make test-fast` (-m 'not ros and not slow') never waits on discovery.
ROS_FIXTURES = frozenset({'ros_domain', 'node_process', 'python_node', 'agent_node',
                          'ros_node', 'test_node', 'lockstep_game'})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if ROS_FIXTURES.intersection(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.ros)
