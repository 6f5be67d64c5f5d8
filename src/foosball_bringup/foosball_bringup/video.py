"""Match videos: the synthetic camera's top-down view of a recorded match, with a score line.

  foosball video BAG [-o match.mp4] [--fps 60]

Each recorded simulation step (its /ball or /ball/truth, /rods/state and /game/state, matched
by stamp) is put back on a TablePhysics and rendered by foosball_sim.camera.SyntheticCamera;
the score and clock are drawn on top. No ROS needed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

GAME_TOPIC = '/game/state'
RODS_TOPIC = '/rods/state'
BALL_TOPICS = ('/ball/truth', '/ball')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', help='bag directory (rosbag2, MCAP)')
    parser.add_argument('-o', '--output', default=None, help='MP4 path (default: BAG/match.mp4)')
    parser.add_argument('--fps', type=int, default=60,
                        help='frames per second of the video; steps are skipped to match '
                             '(default: 60, every other 120 Hz step)')
    parser.add_argument('--width', type=int, default=960, help='frame width (default: 960)')
    parser.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')


def run(args: argparse.Namespace) -> int:
    from foosball_bag.bag import BagError

    output = Path(args.output) if args.output else Path(args.bag) / 'match.mp4'
    try:
        frames = render_bag_video(args.bag, output, args.fps, args.width, args.table)
    except BagError as error:
        raise SystemExit(f'foosball video: {error}') from None
    print(f'{output} ({frames} frames at {args.fps} fps)')
    return 0


def recorded_states(path):
    """(ball (x, y, vx, vy), joint positions (2, 8), game state message) per recorded step, in
    stamp order; steps lacking one of the three are skipped."""
    import numpy as np

    from foosball_bag.bag import Bag, BagError
    from foosball_core.messages import stamp_ns

    balls, rods, games = {}, {}, {}
    with Bag(path) as bag:
        topics = {c.topic for c in bag.connections}
        ball_topic = next((t for t in BALL_TOPICS if t in topics), None)
        if ball_topic is None or RODS_TOPIC not in topics or GAME_TOPIC not in topics:
            raise BagError(f'{bag.path}: a video needs {GAME_TOPIC}, {RODS_TOPIC} and /ball '
                           f'(topics: {", ".join(sorted(topics))})')
        for connection, _, msg in bag.decoded([ball_topic, RODS_TOPIC, GAME_TOPIC]):
            stamp = stamp_ns(msg.header.stamp)
            if connection.topic == ball_topic:
                balls[stamp] = (msg.x, msg.y, msg.vx, msg.vy)
            elif connection.topic == RODS_TOPIC:
                rods[stamp] = np.asarray(msg.position, dtype=float).reshape(2, -1)
            else:
                games[stamp] = msg
    for stamp in sorted(games):
        if stamp in balls and stamp in rods:
            yield balls[stamp], rods[stamp], games[stamp]


def render_bag_video(path, output: Path, fps: int = 60, width: int = 960,
                     table_path: str | None = None) -> int:
    """Write the match in the bag at `path` as an MP4; return the number of frames."""
    import cv2

    from foosball_bag.bag import Bag
    from foosball_core.table import ROD_COUNT, Team, load_table
    from foosball_sim.drawing import MatchDrawing, score_caption
    from foosball_sim.physics import TablePhysics

    table = load_table(table_path)
    with Bag(path) as bag:
        custom = bag.info.custom_data
    home, away = custom.get('home_agent', 'home'), custom.get('away_agent', 'away')
    drawing = MatchDrawing(table, width)
    height = drawing.camera.config.height
    physics = TablePhysics(table)
    every = max(1, round(table.physics.rate / fps))
    output.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(output), cv2.VideoWriter_fourcc(*'mp4v'), fps, (width, height))
    if not writer.isOpened():
        raise RuntimeError(f'cannot write {output}: no MP4 encoder in this OpenCV build')
    frames = 0
    try:
        for index, (ball, joints, game) in enumerate(recorded_states(path)):
            if index % every:
                continue
            for team in Team:
                physics.set_joints(team, joints[team, :ROD_COUNT], joints[team, ROD_COUNT:])
            physics.set_ball(*ball)
            caption = score_caption(home, away, (game.home_score, game.away_score),
                                    game.elapsed, game.time_limit)
            writer.write(drawing.draw(physics, caption))
            frames += 1
    finally:
        writer.release()
    return frames
