"""Helpers of the bringup tests: the installed `foosball` command, bags written without ROS."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
from conftest import package_executable

LAUNCH_DIR = Path(__file__).resolve().parent / 'launch'


def foosball_command() -> str:
    return package_executable('foosball_bringup', 'foosball')


def run_foosball(*args: str, timeout: float = 60, **kwargs) -> subprocess.CompletedProcess:
    """Run `foosball ARGS` to its end; stdout and stderr captured apart."""
    return subprocess.run([foosball_command(), *args], capture_output=True, text=True,
                          timeout=timeout, check=False, **kwargs)


def stamp(seconds_ns: int) -> dict:
    return {'sec': seconds_ns // 1_000_000_000, 'nanosec': seconds_ns % 1_000_000_000}


def write_bag(path: Path, messages: list[tuple[str, str, object, int]],
              custom_data: dict[str, str] | None = None) -> None:
    """A rosbag2 MCAP bag of (topic, msgtype, rosbags message, bag time ns), written with the
    project's typestore as the recorder writes it."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from foosball_bringup.bag import BAG_VERSION, local_typestore, message_definition

    store = local_typestore()
    writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    for key, value in (custom_data or {}).items():
        writer.set_custom_data(key, value)
    connections = {}
    with writer:
        for topic, msgtype, message, time_ns in messages:
            if topic not in connections:
                msgdef, digest = message_definition(store, msgtype)
                connections[topic] = writer.add_connection(topic, msgtype, msgdef=msgdef,
                                                           rihs01=digest)
            writer.write(connections[topic], time_ns, store.serialize_cdr(message, msgtype))


def match_messages(store, record, dt: float, start_ns: int = 10**18, step_offset: int = 0,
                   skip_ball: tuple[int, ...] = ()) -> list[tuple[str, str, object, int]]:
    """The /game/state, /ball and targets messages sim_node and two lockstep agents would
    publish for an in-process match record (the state after each step; goals from the
    record's goal times)."""
    header = store.types['std_msgs/msg/Header']
    time_type = store.types['builtin_interfaces/msg/Time']
    game_type = store.types['foosball_interfaces/msg/GameState']
    ball_type = store.types['foosball_interfaces/msg/BallState']
    targets_type = store.types['foosball_interfaces/msg/RodTargets']
    goal_steps = [[round(t / dt) for t in times] for times in record.goal_times]
    messages = []
    score = [0, 0]
    for step in range(record.steps + 1):
        for team in (0, 1):
            score[team] += goal_steps[team].count(step)
        msg_stamp = time_type(**stamp(round((step_offset + step) * dt * 1e9)))
        bag_ns = start_ns + step * 1_000_000
        phase = 4 if step == record.steps else (0 if step == 0 else 1)
        messages.append(('/game/state', 'foosball_interfaces/msg/GameState', game_type(
            header=header(stamp=msg_stamp, frame_id='table'), step=step, elapsed=step * dt,
            home_score=score[0], away_score=score[1], phase=phase,
            time_limit=record.time_limit, goal_limit=record.goal_limit), bag_ns))
        if step >= 1 and step not in skip_ball:
            x, y = (float(v) for v in record.ball_trace[step - 1])
            messages.append(('/ball', 'foosball_interfaces/msg/BallState', ball_type(
                header=header(stamp=msg_stamp, frame_id='table'), x=x, y=y, vx=0.0, vy=0.0,
                visible=True, position_stddev=0.0), bag_ns + 1000))
        if step < record.steps:
            for team, topic in enumerate(('/home/rod_targets', '/away/rod_targets')):
                messages.append((topic, 'foosball_interfaces/msg/RodTargets', targets_type(
                    header=header(stamp=msg_stamp, frame_id=''), team=team, step=step,
                    slide=np.zeros(4), spin=np.zeros(4)), bag_ns + 200_000 * (team + 1)))
    return messages
