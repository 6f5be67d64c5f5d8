"""viewer_node, seen from outside: an independent Foxglove WebSocket client (the `websockets`
package speaking the SDK's protocol, scenes decoded with google.protobuf from the schema the
server advertises) watches a lockstep game; the MarkerArrays the recorder took decode with the
project's reader, rosbags' and the mcap library's; a non-loopback address is refused."""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import os
import re
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from bringup_support import foosball_command

from foosball_bag.bag import Bag

pytestmark = pytest.mark.ros

# The Foxglove SDK speaks v1 of the Foxglove WebSocket protocol under the name foxglove.sdk.v1
# (the protocol's first name was foxglove.websocket.v1); offered both, it picks its own.
SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
MESSAGE_DATA = 0x01  # the binary opcode of a message on a subscription
SCENES_WANTED = 20


def protobuf_class(channel: dict):
    """The message class of a protobuf channel, from its advertised FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel['schema']))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel['schemaName']))


async def watch_scene(port: int, wanted: int, timeout: float) -> tuple[list[dict], list]:
    """Connect, subscribe to /table/scene, return (the advertised channels, `wanted` decoded
    SceneUpdates)."""
    import websockets

    deadline = time.monotonic() + timeout
    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS) as ws:
        assert ws.subprotocol in SUBPROTOCOLS
        channels: list[dict] = []
        scene_class = None
        updates = []
        while len(updates) < wanted:
            message = await asyncio.wait_for(ws.recv(), deadline - time.monotonic())
            if isinstance(message, str):
                op = json.loads(message)
                if op['op'] == 'advertise':
                    channels += op['channels']
                    scene = [c for c in op['channels'] if c['topic'] == '/table/scene']
                    if scene and scene_class is None:
                        assert scene[0]['encoding'] == 'protobuf'
                        scene_class = protobuf_class(scene[0])
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                            {'id': 7, 'channelId': scene[0]['id']}]}))
                continue
            opcode, subscription, _ = struct.unpack_from('<BIQ', message)
            assert (opcode, subscription) == (MESSAGE_DATA, 7)
            updates.append(scene_class.FromString(message[13:]))
        return channels, updates


def wait_for_port(output: list[str], process, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        match = re.search(r'Foxglove: open ws://127\.0\.0\.1:(\d+)', ''.join(output))
        if match:
            return int(match.group(1))
        assert process.poll() is None, ''.join(output)
        time.sleep(0.1)
    raise AssertionError('the viewer never said where it serves:\n' + ''.join(output))


def reader_thread(process, lines: list[str]):
    import threading

    thread = threading.Thread(target=lambda: lines.extend(process.stdout), daemon=True)
    thread.start()
    return thread


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_a_client_watches_a_lockstep_game_and_the_bag_keeps_its_markers(node_process,
                                                                        tmp_path):
    bag = tmp_path / 'watched'
    process = node_process([foosball_command(), 'launch', 'sim_match', 'viewer:=true',
                            'viewer_port:=0', f'bag:={bag}', 'time_limit:=120',
                            'home_agent:=sb', 'away_agent:=ib', 'start_delay:=2'])
    lines: list[str] = []
    thread = reader_thread(process, lines)
    port = wait_for_port(lines, process, timeout=60)
    channels, updates = asyncio.run(watch_scene(port, SCENES_WANTED, timeout=90))
    process.terminate()  # the game stops part way; the recorder closes the bag
    assert process.wait(timeout=60) == 0, ''.join(lines)
    thread.join(timeout=5)

    # The graph's topics are offered as they are: CDR with their ros2msg definitions.
    offered = {c['topic']: c for c in channels}
    for topic, msgtype in (('/ball', 'foosball_interfaces/msg/BallState'),
                           ('/game/state', 'foosball_interfaces/msg/GameState')):
        assert offered[topic]['encoding'] == 'cdr'
        assert offered[topic]['schemaName'] == msgtype
        assert offered[topic]['schemaEncoding'] == 'ros2msg'

    with Bag(bag) as recorded:
        balls = {stamp_ns(msg.header.stamp): (msg.x, msg.y)
                 for _, _, msg in recorded.decoded(['/ball'])}
        markers = [msg for _, _, msg in recorded.decoded(['/table/markers'])]
        steps = {stamp_ns(msg.header.stamp): msg.step
                 for _, _, msg in recorded.decoded(['/game/state'])}
        decided = {(connection.topic.split('/')[1], msg.step): msg.decision_time
                   for connection, _, msg in recorded.decoded(['/home/rod_targets',
                                                               '/away/rod_targets'])}
    # Each scene shows the ball /ball had at the scene's stamp, exactly, and the decision
    # times of the targets that drove its step: each team's answer to the step before.
    matched = 0
    for update in updates:
        entities = {entity.id: entity for entity in update.entities}
        assert {'table', 'rods', 'ball', 'hud'} <= set(entities)
        assert len(entities['rods'].cubes) == 2 * 11  # 1 + 2 + 5 + 3 players a team
        if not entities['ball'].spheres:
            continue  # a scene sent before the first /ball reached the viewer (a loaded machine)
        stamp = entities['ball'].timestamp.seconds * 1_000_000_000 + \
            entities['ball'].timestamp.nanos
        ball = entities['ball'].spheres[0].pose.position
        assert entities['ball'].frame_id == 'table'
        if stamp in balls:  # the client may see steps after the recorder stopped
            assert (ball.x, ball.y) == balls[stamp]
            hud = ' '.join(text.text for text in entities['hud'].texts)
            for team in ('home', 'away'):
                before = decided.get((team, steps[stamp] - 1))
                if before is not None:
                    assert f'{team} decides in {before * 1e3:.2f} ms' in hud, hud
            matched += 1
    assert matched >= SCENES_WANTED // 2, (matched, len(updates))

    # The recorder took the viewer's MarkerArrays; every reader decodes the same ball.
    assert markers, 'no /table/markers in the bag'
    ours = [marker_ball(array) for array in markers]
    assert ours == rosbags_marker_balls(bag) == mcap_marker_balls(bag)
    assert sum(1 for stamp, x, y in ours if balls.get(stamp) == (x, y)) == len(ours)


def marker_ball(array) -> tuple[int, float, float]:
    (ball,) = [m for m in array.markers if m.ns == 'ball' and m.type == 2 and m.action == 0
               and m.color.a == 1.0]  # 2: SPHERE, 0: ADD; the truth ghost is translucent
    return stamp_ns(ball.header.stamp), ball.pose.position.x, ball.pose.position.y


def rosbags_marker_balls(bag) -> list[tuple[int, float, float]]:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == '/table/markers']
        return [marker_ball(reader.deserialize(data, connection.msgtype))
                for connection, _, data in reader.messages(connections=connections)]


def mcap_marker_balls(bag) -> list[tuple[int, float, float]]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (file,) = bag.glob('*.mcap')
    with open(file, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [marker_ball(message) for _, _, _, message in
                reader.iter_decoded_messages(topics=['/table/markers'])]


def test_a_non_loopback_address_is_refused_unless_allowed(ros_domain):
    viewer = [sys.executable, '-m', 'foosball_viewer.viewer_node', '--ros-args',
              '-p', 'port:=0']
    refused = subprocess.run([*viewer, '-p', 'host:=0.0.0.0'], capture_output=True,
                             text=True, timeout=60)
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "refusing to serve on '0.0.0.0'" in refused.stderr
    assert 'allow_remote:=true' in refused.stderr
    # Allowed, the check lets a non-loopback address through; 192.0.2.1 (TEST-NET-1) is not
    # this machine's, so the bind itself fails and nothing listens beyond loopback.
    allowed = subprocess.run([*viewer, '-p', 'host:=192.0.2.1', '-p', 'allow_remote:=true'],
                             capture_output=True, text=True, timeout=60)
    assert allowed.returncode == 1, allowed.stdout + allowed.stderr
    assert 'refusing' not in allowed.stderr
    assert 'cannot serve Foxglove on 192.0.2.1' in allowed.stderr


def test_every_thread_of_the_viewer_yields_to_the_game(node_process):
    """The viewer runs at niceness 10 (its DDS threads and the WebSocket server's included),
    so that the game's processes, whose latency matters, get the CPU first."""
    import os
    from pathlib import Path

    viewer = node_process([sys.executable, '-m', 'foosball_viewer.viewer_node', '--ros-args',
                           '-p', 'port:=0'])
    lines: list[str] = []
    thread = reader_thread(viewer, lines)
    wait_for_port(lines, viewer, timeout=60)
    tasks = list(Path(f'/proc/{viewer.pid}/task').iterdir())
    # /proc/PID/task/TID/stat: the 19th field (after the parenthesised name) is the niceness.
    niceness = {int(task.joinpath('stat').read_text().rsplit(')', 1)[1].split()[16])
                for task in tasks}
    viewer.terminate()
    assert viewer.wait(timeout=30) == 0, ''.join(lines)
    thread.join(timeout=5)
    started_at = os.getpriority(os.PRIO_PROCESS, 0)  # the viewer inherits the test's
    assert len(tasks) > 5 and niceness == {max(10, started_at)}, (len(tasks), niceness)


CHILD_PRIORITIES = """
import os, threading, time
from foosball_viewer.viewer_node import lower_priority, restore_priority
def threads():
    return sorted({os.getpriority(os.PRIO_PROCESS, int(task))
                   for task in os.listdir('/proc/self/task')})
threading.Thread(target=time.sleep, args=(5,), daemon=True).start()
lower_priority(10)
lowered = threads()
restore_priority(0)
print(lowered, threads())
"""


@pytest.mark.skipif(os.geteuid() != 0, reason='raising a priority back needs root (or '
                    'RLIMIT_NICE); elsewhere the viewer stays lowered')
def test_the_viewer_is_back_at_its_priority_to_shut_down():
    """restore_priority undoes lower_priority in every thread: a viewer shut down at
    niceness 10 on a busy machine took 4-7 s, past the launcher's 5 s before SIGTERM."""
    result = subprocess.run([sys.executable, '-c', CHILD_PRIORITIES], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ['[10]', '[0]'], result.stdout


PLAYBACK_CONTROL = 0x03  # the binary opcode of a client's playback control request
PLAY, PAUSE = 0, 1


def playback_request(command: int, speed: float, seek_ns: int | None, request_id: str) -> bytes:
    """A PlaybackControlRequest as the Foxglove app sends it (little-endian binary)."""
    request = request_id.encode()
    return struct.pack('<BBfBQI', PLAYBACK_CONTROL, command, speed, seek_ns is not None,
                       seek_ns or 0, len(request)) + request


async def control_playback(port: int, bag_start_ns: int) -> dict:
    """Watch the served bag: scenes while playing, none while paused, earlier ones after a
    seek back to the start."""
    import websockets

    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS) as ws:
        info = json.loads(await asyncio.wait_for(ws.recv(), 30))
        assert info['op'] == 'serverInfo'
        scene_class = None
        while scene_class is None:
            op = json.loads(await asyncio.wait_for(ws.recv(), 30))
            if op['op'] == 'advertise':
                channels = {c['topic']: c for c in op['channels']}
                scene_class = protobuf_class(channels['/table/scene'])
        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': 1, 'channelId': channels['/table/scene']['id']}]}))

        async def scene(timeout: float):
            while True:
                message = await asyncio.wait_for(ws.recv(), timeout)
                if isinstance(message, bytes) and message[0] == MESSAGE_DATA:
                    update = scene_class.FromString(message[13:])
                    (ball,) = [e for e in update.entities if e.id == 'ball']
                    return ball

        playing = [await scene(30) for _ in range(10)]
        await ws.send(playback_request(PAUSE, 1.0, None, 'pause'))
        drained = time.monotonic() + 0.5
        while time.monotonic() < drained:  # what was sent before the pause took effect
            with contextlib.suppress(TimeoutError):
                await scene(max(0.01, drained - time.monotonic()))
        paused = []
        with contextlib.suppress(TimeoutError):
            paused.append(await scene(1.0))
        await ws.send(playback_request(PLAY, 1.0, bag_start_ns, 'rewind'))
        rewound = await scene(30)
        return {'info': info, 'channels': channels, 'playing': playing, 'paused': paused,
                'rewound': rewound}


def ball_stamp(entity) -> int:
    return entity.timestamp.seconds * 1_000_000_000 + entity.timestamp.nanos


def test_foosball_view_serves_a_bag_with_playback_controls(node_process, tmp_path):
    from bringup_support import match_messages, write_bag

    from foosball_bag.bag import local_typestore
    from foosball_core.table import load_table
    from foosball_sim.match import run_match
    from foosball_sim.policies import ScriptedPolicy, TrackingBlocker

    table = load_table()
    record = run_match(ScriptedPolicy(table), TrackingBlocker(table), seed=3, table=table,
                       time_limit=10.0)
    messages = match_messages(local_typestore(), record, 1.0 / table.physics.rate,
                              all_states=True)
    write_bag(tmp_path / 'bag', messages)
    balls = {stamp_ns(msg.header.stamp): (msg.x, msg.y)
             for topic, _, msg, _ in messages if topic == '/ball'}
    start_ns = min(time_ns for *_, time_ns in messages)
    # 1,200 steps recorded at 1,000 a second of bag time: at 0.25x about 5 s of playing.
    process = node_process([foosball_command(), 'view', str(tmp_path / 'bag'), '--port', '0',
                            '--speed', '0.25'])
    lines: list[str] = []
    reader_thread(process, lines)
    port = wait_for_port(lines, process, timeout=60)
    seen = asyncio.run(control_playback(port, start_ns))

    assert 'playbackControl' in seen['info']['capabilities']
    assert seen['channels']['/ball']['encoding'] == 'cdr'
    assert seen['channels']['/ball']['schemaName'] == 'foosball_interfaces/msg/BallState'
    for ball in seen['playing']:
        position = ball.spheres[0].pose.position
        assert balls[ball_stamp(ball)] == (position.x, position.y)
    stamps = [ball_stamp(ball) for ball in seen['playing']]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert seen['paused'] == [], 'scenes kept coming while paused'
    assert ball_stamp(seen['rewound']) < stamps[0] + 50_000_000  # back at the bag's start

    snapshot = tmp_path / 'table.png'
    result = subprocess.run([foosball_command(), 'view', str(tmp_path / 'bag'), '--snapshot',
                             str(snapshot), '--at', '4'], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    import cv2

    picture = cv2.imread(str(snapshot))
    assert picture is not None and picture.shape[1] == 1400
    felt = np.all(np.abs(picture.astype(int) - (51, 115, 31)) < 40, axis=2)  # BGR of FELT
    assert felt.mean() > 0.1, 'the felt is not in the picture'


def test_the_committed_foxglove_layout_is_the_generated_one():
    """config/foxglove/foosball.json is what viewer_layout builds (rewrite it with
    `python -m foosball_viewer.viewer_layout`), and it shows the scene the viewer serves."""
    from foosball_viewer import viewer_layout
    from foosball_viewer.scene_messages import SCENE_CHANNEL

    committed = viewer_layout.layout_path().read_text()
    assert committed == viewer_layout.layout_json()
    assert f'"{SCENE_CHANNEL}"' in committed and '"ThreeDee"' in committed
