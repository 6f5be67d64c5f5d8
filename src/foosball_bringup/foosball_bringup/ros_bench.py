"""`foosball bench ros`: the lockstep game over ROS against the same game in-process.

For each pair of agents, the seeded game is played twice:

- in-process: foosball_sim.match.run_match, the agents made as agent_node makes them
  (registry defaults, the game's seed), after a one-second warm-up game (numba's cache);
- over ROS: `foosball launch sim_match` with record:=false (record:=true with --record), i.e.
  sim_node and two agent_node processes exactly as the launch file starts them; with
  --viewer idle also viewer_node (no client), with --viewer client viewer_node and one
  Foxglove client (foxglove_client.WatchingClient, subscribed to the scene) connected before
  step 0 (start_delay 3 s with a viewer, so that the whole game is watched).

Steps per second count from step 0 to the end of the game. Over ROS they are sim_node's own
figure (its `game finished` line: steps, and wall time from the moment step 0 was answered),
so start-up, discovery and shutdown are excluded; the whole command's time is shown beside it.
The score of both games is compared as a sanity check (lockstep is deterministic, so they
should agree). Figures are reported, never judged: a slow machine fails nothing.

No rclpy here: the ROS side runs as subprocesses.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

VIEWERS = ('none', 'idle', 'client')
VIEWER_LINE = re.compile(r'Foxglove: open (ws://\S+)')
FINISHED = re.compile(
    r'game finished after (?P<elapsed>[\d.]+) s: (?P<home>\d+):(?P<away>\d+); '
    r'(?P<steps>\d+) steps in (?P<wall>[\d.]+) s of wall time from step 0')


@dataclass
class GameFigures:
    """One game's speed and result."""

    steps: int
    seconds: float  # wall time from step 0 to the end
    score: tuple[int, int]
    command_seconds: float | None = None  # the whole command (over ROS), start-up included
    scenes: int | None = None  # scene updates the watching client received

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.seconds if self.seconds > 0 else float('nan')


class RosGameError(RuntimeError):
    """The game over ROS did not finish (the launch failed or timed out); the message ends
    with the launch's last output lines."""


def parse_pair(text: str) -> tuple[str, str]:
    """'sb:ib' -> ('sb', 'ib'): home agent, away agent."""
    home, sep, away = text.partition(':')
    if not sep or not home or not away:
        raise ValueError(f'a game is HOME:AWAY (e.g. sb:ib), not {text!r}')
    return home.strip(), away.strip()


def play_in_process(home: str, away: str, seed: int, seconds: float) -> GameFigures:
    """The game as `foosball match` plays it, with agent_node's agents and seeds."""
    from foosball_agents.registry import load_agent_params, make_agent
    from foosball_core.table import load_table
    from foosball_sim.match import run_match

    table = load_table()

    def agents():
        return [make_agent(name, table, load_agent_params(name, None), seed=seed)
                for name in (home, away)]

    run_match(*agents(), seed=seed, table=table, time_limit=1.0)  # warm-up: numba, caches
    players = agents()
    started = time.perf_counter()
    record = run_match(*players, seed=seed, table=table, time_limit=seconds)
    wall = time.perf_counter() - started
    return GameFigures(record.steps, wall, record.score)


def launch_command(home: str, away: str, seed: int, seconds: float, record: bool,
                   bag: str | None = None, viewer: str = 'none') -> list[str]:
    """The `foosball launch sim_match ...` command line of the game over ROS."""
    arguments = [f'home_agent:={home}', f'away_agent:={away}', f'seed:={seed}',
                 f'time_limit:={seconds:g}', f'record:={str(record).lower()}',
                 f'start_delay:={0 if viewer == "none" else 3}']
    if viewer != 'none':
        arguments += ['viewer:=true', 'viewer_port:=0']
    if record and bag:
        arguments.append(f'bag:={bag}')
    return [sys.executable, '-m', 'foosball_bringup.cli', 'launch', '--color', 'never',
            'sim_match', *arguments]


def play_over_ros(home: str, away: str, seed: int, seconds: float, record: bool = False,
                  timeout: float = 600.0, viewer: str = 'none') -> GameFigures:
    """The game as `foosball launch sim_match` plays it; figures from sim_node's log."""
    import threading

    from foosball_viewer.foxglove_client import WatchingClient
    from foosball_viewer.scene_messages import SCENE_CHANNEL

    with tempfile.TemporaryDirectory(prefix='foosball-bench-ros-') as directory:
        command = launch_command(home, away, seed, seconds, record,
                                 os.path.join(directory, 'bag'), viewer)
        started = time.perf_counter()
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True)
        lines: list[str] = []
        client: list[WatchingClient] = []

        def read() -> None:
            for line in process.stdout:
                lines.append(line)
                match = VIEWER_LINE.search(line)
                if match and viewer == 'client' and not client:
                    client.append(WatchingClient(match[1], (SCENE_CHANNEL,)).start())

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        try:
            returncode = process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            raise RosGameError(f'{home} vs {away} over ROS did not end within '
                               f'{timeout:g} s:\n{tail("".join(lines))}') from None
        reader.join(timeout=5)
        command_seconds = time.perf_counter() - started
    output = ''.join(lines)
    match = FINISHED.search(output)
    if returncode != 0 or match is None:
        raise RosGameError(f'{home} vs {away} over ROS: the launch exited with '
                           f'{returncode} without a finished game:\n{tail(output)}')
    scenes = client[0].stop() if client else None
    if viewer == 'client' and not scenes:
        error = client[0].error if client else 'the viewer never said where it serves'
        raise RosGameError(f'{home} vs {away} over ROS: the client saw no scene ({error})')
    return GameFigures(int(match['steps']), float(match['wall']),
                       (int(match['home']), int(match['away'])), command_seconds, scenes)


def tail(text: str, lines: int = 15) -> str:
    return '\n'.join(text.strip().splitlines()[-lines:])


def report(pairs: list[tuple[str, str]], seed: int, seconds: float, record: bool,
           timeout: float, out=sys.stdout, viewers: tuple[str, ...] = ('none',)) -> int:
    """Play and print; 0, or 1 when a game over ROS did not finish."""
    print(f'lockstep over ROS (foosball launch sim_match record:={str(record).lower()}: '
          f'sim_node and two agent_node processes) vs in-process (run_match); seed {seed}, '
          f'{seconds:g} s games, {os.cpu_count()} CPUs; steps/s from step 0 to the end',
          file=out)
    print(f'{"game":<10}{"viewer":>8}{"in-process":>12}{"over ROS":>11}'
          f'{"ROS / in-process":>18}{"ROS command":>13}  result', file=out)
    status = 0
    for home, away in pairs:
        label = f'{home} vs {away}'
        local = play_in_process(home, away, seed, seconds)
        for viewer in viewers:
            try:
                ros = play_over_ros(home, away, seed, seconds, record, timeout, viewer)
            except RosGameError as error:
                print(f'{label:<10}{viewer:>8}{local.steps_per_second:>12,.0f}{"failed":>11}',
                      file=out)
                print(error, file=sys.stderr)
                status = 1
                continue
            same = (ros.score == local.score and ros.steps == local.steps)
            verdict = (f'same game ({ros.score[0]}:{ros.score[1]}, {ros.steps} steps)' if same
                       else f'DIFFERENT: in-process {local.score[0]}:{local.score[1]} in '
                       f'{local.steps} steps, over ROS {ros.score[0]}:{ros.score[1]} in '
                       f'{ros.steps}')
            if ros.scenes is not None:
                verdict += f'; the client got {ros.scenes} scenes'
            print(f'{label:<10}{viewer:>8}{local.steps_per_second:>12,.0f}'
                  f'{ros.steps_per_second:>11,.0f}'
                  f'{ros.steps_per_second / local.steps_per_second:>17.2f}x'
                  f'{ros.command_seconds:>12.1f}s  {verdict}', file=out, flush=True)
    return status
