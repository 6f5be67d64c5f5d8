"""Serve a recorded bag to Foxglove: every topic as recorded, and the table in 3D.

  foosball view BAG                       ws://127.0.0.1:8765, playing at recorded speed
  foosball view BAG --speed 4 --paused    start paused; Foxglove's controls play it
  foosball view BAG --snapshot table.png --at 5.0    the scene at 5 s of game time, a PNG

Foxglove's playback controls work over the WebSocket (play, pause, speed, seek): the server
advertises the bag's time range. Every recorded topic is served as it was recorded (CDR, the
bag's own ros2msg definitions), and /table/scene (foxglove.SceneUpdate) is made from the
bag's /table/state or /ball, /rods/state and /game/state, as viewer_node makes it live. A
bag that has /table/markers (recorded beside viewer_node) shows them too. No ROS needed.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

SCENE_RATE = 30.0  # scene updates per second of bag time
TIME_PERIOD_NS = 50_000_000  # the playback position is sent to clients this often (bag time)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', help='bag directory (rosbag2, MCAP)')
    parser.add_argument('--port', type=int, default=8765,
                        help='WebSocket port (default: 8765; 0 picks a free one)')
    parser.add_argument('--host', default='127.0.0.1',
                        help='address to bind to (default: 127.0.0.1, this machine only)')
    parser.add_argument('--allow-remote', action='store_true',
                        help='allow a non-loopback --host: anyone who reaches it sees the bag')
    parser.add_argument('--speed', type=float, default=1.0,
                        help='playback speed, a factor of recorded time (default: 1)')
    parser.add_argument('--paused', action='store_true', help='start paused')
    parser.add_argument('--loop', action='store_true', help='start again at the end')
    parser.add_argument('--snapshot', metavar='PNG', default=None,
                        help='write the scene at --at seconds as a picture and exit')
    parser.add_argument('--at', type=float, default=None,
                        help='game seconds (the game clock) of --snapshot (default: the end)')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')


def run(args: argparse.Namespace) -> int:
    from foosball_bag.bag import Bag, BagError
    from foosball_core.addresses import is_loopback

    if not args.speed > 0:
        raise SystemExit(f'foosball view: --speed must be > 0, not {args.speed}')
    if not is_loopback(args.host) and not args.allow_remote:
        raise SystemExit(f'foosball view: refusing to serve on {args.host!r}: not a loopback '
                         'address; pass --allow-remote to bind there on purpose')
    try:
        with Bag(args.bag) as bag:
            if args.snapshot:
                return write_snapshot(bag, Path(args.snapshot), args.at, args.table)
            return serve(bag, args)
    except BagError as error:
        raise SystemExit(f'foosball view: {error}') from None


class Playback:
    """Where the player is and what the clients asked for; the server's listener thread
    writes it, the player loop reads it."""

    def __init__(self, start_ns: int, end_ns: int, speed: float, paused: bool) -> None:
        self.start_ns, self.end_ns = start_ns, end_ns
        self.speed = speed
        self.paused = paused
        self.ended = False
        self.position_ns = start_ns
        self.seek_ns: int | None = None  # a seek not yet carried out
        self.changed = threading.Event()
        self.lock = threading.Lock()

    def state(self, request_id: str | None = None, did_seek: bool = False):
        from foxglove.websocket import PlaybackState, PlaybackStatus

        status = (PlaybackStatus.Ended if self.ended else
                  PlaybackStatus.Paused if self.paused else PlaybackStatus.Playing)
        return PlaybackState(status=status, current_time=self.position_ns,
                             playback_speed=self.speed, did_seek=did_seek,
                             request_id=request_id)

    def on_playback_control_request(self, request):
        """The Foxglove listener's callback: play, pause, speed, seek."""
        from foxglove.websocket import PlaybackCommand

        with self.lock:
            self.paused = request.playback_command == PlaybackCommand.Pause
            if request.playback_speed > 0:
                self.speed = float(request.playback_speed)
            did_seek = request.seek_time is not None
            if did_seek:
                self.seek_ns = min(max(int(request.seek_time), self.start_ns), self.end_ns)
                self.position_ns = self.seek_ns
                self.ended = False
            elif not self.paused and self.ended:  # play at the end: from the start again
                self.seek_ns = self.position_ns = self.start_ns
                self.ended = False
            self.changed.set()
            return self.state(request.request_id, did_seek)


class BagScenes:
    """The scene of a bag's states as they are played: decodes the snapshot topics only."""

    def __init__(self, bag, table) -> None:
        from foosball_bag.bag import bag_typestore
        from foosball_viewer.scene import SNAPSHOT_TOPICS, SnapshotReader, TableScene

        self.store = bag_typestore(bag.connections)
        self.topics = {topic.name for topic in SNAPSHOT_TOPICS}
        self.reader = SnapshotReader(table)
        self.scene = TableScene(table)
        self.latest: dict[str, object] = {}

    def take(self, connection, data) -> None:
        if connection.topic in self.topics:
            self.latest[connection.topic] = self.store.deserialize_cdr(bytes(data),
                                                                       connection.msgtype)

    def elapsed(self) -> float:
        """The game clock of the newest game state, seconds (0 before one)."""
        from foosball_core.topics import GAME_STATE, TABLE_STATE

        game = self.latest.get(GAME_STATE.name)
        if game is None and TABLE_STATE.name in self.latest:
            game = self.latest[TABLE_STATE.name].game
        return 0.0 if game is None else float(game.elapsed)

    def current(self):
        snapshot = self.reader.snapshot(self.latest)
        return None if snapshot is None else self.scene.scene(snapshot)


def serve(bag, args: argparse.Namespace) -> int:
    import foxglove
    from foxglove.channels import SceneUpdateChannel
    from foxglove.websocket import Capability

    from foosball_core.table import load_table
    from foosball_viewer.scene_messages import SCENE_CHANNEL

    info = bag.info
    if not info.message_count:
        raise SystemExit(f'foosball view: {bag.path} has no messages')
    table = load_table(args.table)
    playback = Playback(info.start_ns, info.end_ns, args.speed, args.paused)
    context = foxglove.Context()
    channels = {}
    for connection in bag.connections:
        if connection.topic not in channels:
            channels[connection.topic] = foxglove.Channel(
                connection.topic, message_encoding='cdr', context=context,
                schema=foxglove.Schema(name=connection.msgtype, encoding='ros2msg',
                                       data=connection.msgdef.data.encode()))
    scene_channel = SceneUpdateChannel(SCENE_CHANNEL, context=context)
    server = foxglove.start_server(
        name=f'foosball view {bag.path.name}', host=args.host, port=args.port,
        context=context, capabilities=[Capability.PlaybackControl, Capability.Time],
        server_listener=playback, playback_time_range=(info.start_ns, info.end_ns))
    print(f'Foxglove: open ws://{args.host}:{server.port} ({bag.path.name}: '
          f'{info.duration:.1f} s, {info.message_count} messages); Ctrl-C ends', flush=True)
    try:
        play(bag, table, playback, server, channels, scene_channel, args.loop)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


def play(bag, table, playback: Playback, server, channels, scene_channel, loop: bool) -> None:
    """Publish the bag's messages at their recorded pace (scaled by the speed) until Ctrl-C,
    following pause, seek and speed changes."""
    from foosball_viewer.scene_messages import scene_update

    scenes = BagScenes(bag, table)
    scene_period_ns = int(1e9 / SCENE_RATE)
    while True:
        with playback.lock:
            paused, start = playback.paused or playback.ended, playback.position_ns
            playback.seek_ns = None
            playback.changed.clear()
        if paused:
            playback.changed.wait()
            continue
        scenes.latest.clear()
        anchor_bag, anchor_wall, speed = start, time.monotonic(), playback.speed
        next_scene = next_time = start
        for connection, bag_ns, data in bag.messages(start_ns=start):
            if playback.changed.is_set():
                break  # paused, sought or a new speed: start over from the new position
            delay = (bag_ns - anchor_bag) / 1e9 / speed - (time.monotonic() - anchor_wall)
            if delay > 0 and playback.changed.wait(delay):
                break
            channels[connection.topic].log(bytes(data), log_time=bag_ns)
            scenes.take(connection, data)
            playback.position_ns = bag_ns
            if bag_ns >= next_scene:
                next_scene = bag_ns + scene_period_ns
                scene = scenes.current()
                if scene is not None:
                    scene_channel.log(scene_update(scene), log_time=bag_ns)
            if bag_ns >= next_time:
                next_time = bag_ns + TIME_PERIOD_NS
                server.broadcast_time(bag_ns)
        else:
            with playback.lock:
                if loop:
                    playback.position_ns = playback.start_ns
                else:
                    playback.ended = True
                    playback.position_ns = playback.end_ns
            server.broadcast_playback_state(playback.state())


def write_snapshot(bag, output: Path, at: float | None, table_path: str | None) -> int:
    """The scene once the game clock reaches `at` seconds (default: the bag's end), as a
    PNG."""
    from foosball_core.table import load_table
    from foosball_viewer.scene_image import render_scene

    scenes = BagScenes(bag, load_table(table_path))
    scene = None
    next_scene = None
    for connection, bag_ns, data in bag.messages(scenes.topics):
        scenes.take(connection, data)
        if next_scene is None or bag_ns >= next_scene:  # the trail grows as when playing
            next_scene = bag_ns + int(1e9 / SCENE_RATE)
            scene = scenes.current()
        if at is not None and scene is not None and scenes.elapsed() >= at:
            break
    if scenes.latest:
        scene = scenes.current()
    if scene is None:
        print(f'foosball view: {bag.path} has no ball or game state', file=sys.stderr)
        return 1
    render_scene(scene, output)
    print(f'{output}')
    return 0
