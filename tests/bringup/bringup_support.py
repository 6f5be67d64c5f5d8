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
    project's typestore and the recorder's writer (chunks of 0.5 s of bag time, CRCs)."""
    from foosball_bag.bag import local_typestore, message_definition
    from foosball_bag.bag_storage import bag_writer

    store = local_typestore()
    writer = bag_writer(path, fsync=False)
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
                   skip_ball: tuple[int, ...] = (), all_states: bool = False,
                   ) -> list[tuple[str, str, object, int]]:
    """The /game/state, /ball and targets messages sim_node and two lockstep agents would
    publish for an in-process match record (the state after each step, the kickoff ball at
    the centre for step 0; goals from the record's goal times); with `all_states` also
    /clock and /rods/state, as sim_node publishes them."""
    header = store.types['std_msgs/msg/Header']
    time_type = store.types['builtin_interfaces/msg/Time']
    game_type = store.types['foosball_interfaces/msg/GameState']
    ball_type = store.types['foosball_interfaces/msg/BallState']
    targets_type = store.types['foosball_interfaces/msg/RodTargets']
    clock_type = store.types['rosgraph_msgs/msg/Clock']
    joints_type = store.types['sensor_msgs/msg/JointState']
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
        if all_states:
            messages.append(('/clock', 'rosgraph_msgs/msg/Clock', clock_type(clock=msg_stamp),
                             bag_ns - 2000))
            messages.append(('/rods/state', 'sensor_msgs/msg/JointState', joints_type(
                header=header(stamp=msg_stamp, frame_id=''), name=['j'],
                position=np.zeros(1), velocity=np.zeros(1), effort=np.zeros(0)),
                bag_ns - 1000))
        if step not in skip_ball:
            x, y = (float(v) for v in record.ball_trace[step - 1]) if step else (0.6, 0.34)
            messages.append(('/ball', 'foosball_interfaces/msg/BallState', ball_type(
                header=header(stamp=msg_stamp, frame_id='table'), x=x, y=y, vx=0.0, vy=0.0,
                visible=True, position_stddev=0.0), bag_ns + 1000))
        if step < record.steps:
            for team, topic in enumerate(('/home/rod_targets', '/away/rod_targets')):
                messages.append((topic, 'foosball_interfaces/msg/RodTargets', targets_type(
                    header=header(stamp=msg_stamp, frame_id=''), team=team, step=step,
                    slide=np.zeros(4), spin=np.zeros(4), decision_time=0.0),
                    bag_ns + 200_000 * (team + 1)))
    return messages
