"""`foosball bench latency`: the real table's path in real time, from a camera frame to the rod
command that answers it.

Each run is `foosball launch table_dry_run` as it is (sim_node in real time with its camera ->
tracker_node -> the robot's agent_node -> bridge_node -> the microcontroller emulator's pty;
the opponent's agent_node plays on the simulator) with two additions: bridge_node's
echo_commands (its ~/commands topic echoes the targets each SET_TARGETS frame first carried,
stamped with the moment the frame was written to the port) and latency_probe_node, which
records the DDS source timestamp (the system time the publisher wrote it) of every frame,
/ball, RodTargets and command. A frame is followed by its step: the image's stamp is the
step's time, the tracker's /ball keeps it, the agents' RodTargets name it (`step`), and the
command carries the targets' step. Per frame of step k:

  frame -> command      the frame's publication to the write of the SET_TARGETS frame that
                        carries the robot's answer to it (end to end)
  frame -> /ball        tracker_node (transport of the 691 KB image included)
  /ball -> targets      per agent: the tracker's /ball of step k to the agent's RodTargets
  targets -> command    bridge_node: the robot's RodTargets to the written SET_TARGETS frame
  decision              per agent: the time its policy took (RodTargets.decision_time), the
                        share of /ball -> targets that is the agent's own code

The frame's publication is the start: the simulated camera renders the frame first (sim_node's
time, not the pipeline's), as a real camera exposes and reads it out before its driver stamps
it. Figures are reported, never judged (the run does not fail), but each stage whose max is
over the 8.3 ms frame is named, with how many frames were. No rclpy here: everything runs as
subprocesses.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

FRAME_BUDGET_MS = 1000.0 / 120.0  # one camera frame
STEP_NS = 1e9 / 120.0


@dataclass
class Stage:
    label: str
    ms: np.ndarray

    def row(self) -> str:
        if not len(self.ms):
            return f'  {self.label:<44}{0:>7}{"-":>9}{"-":>9}{"-":>9}'
        p50, p99 = np.percentile(self.ms, [50, 99])
        return (f'  {self.label:<44}{len(self.ms):>7}{p50:>9.2f}{p99:>9.2f}'
                f'{self.ms.max():>9.2f}')

    def over_budget(self) -> int:
        """How many of its frames took longer than one camera frame."""
        return int((self.ms > FRAME_BUDGET_MS).sum())

    def verdict(self) -> str | None:
        """A line naming the stage if its max is over the frame, else None."""
        over = self.over_budget()
        if not over:
            return None
        return (f'  OVER the {FRAME_BUDGET_MS:.1f} ms frame: {self.label}, max '
                f'{self.ms.max():.2f} ms, {over} of {len(self.ms)} frames over')


@dataclass
class RunResult:
    agent: str
    opponent: str
    team: str
    frames: int
    stages: list[Stage] = field(default_factory=list)
    end_to_end: Stage | None = None
    without_command: int = 0


class LatencyRunError(RuntimeError):
    """A dry run that did not finish, with the end of its output."""


def _bridge_params(directory: Path, overrides: dict | None = None) -> Path:
    """config/params/bridge.yaml with echo_commands on (and `overrides`)."""
    from foosball_core.config import load_yaml_mapping
    from foosball_core.table import config_dir

    params = load_yaml_mapping(config_dir() / 'params' / 'bridge.yaml')
    values = params.setdefault('/**', {}).setdefault('ros__parameters', {})
    values.update(overrides or {})
    values['echo_commands'] = True
    path = directory / 'bridge.yaml'
    path.write_text(yaml.safe_dump(params))
    return path


def _fastdds_env() -> dict[str, str]:
    """The dry run's Fast DDS profile for the probe as well (one transport setup)."""
    from foosball_core.table import config_dir

    env = dict(os.environ)
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(config_dir() / 'params' / 'fastdds_camera.xml')
    return env


class _Probe:
    """latency_probe_node as a subprocess; its output is kept for error messages."""

    def __init__(self, output: Path) -> None:
        self.lines: list[str] = []
        self.ready = threading.Event()
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'foosball_bringup.latency_probe_node', '--ros-args',
             '-p', f'output:={output}'],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=_fastdds_env())
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line.rstrip())
            if 'latency probe ready' in line:
                self.ready.set()

    def stop(self, timeout: float = 10.0) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            return self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


def run_dry_run(agent: str, opponent: str, seconds: float, seed: int, team: str,
                timeout: float, bridge: dict | None = None) -> RunResult:
    """One table_dry_run with the probe; the figures of its frames."""
    with tempfile.TemporaryDirectory(prefix='foosball-bench-latency-') as tmp:
        directory = Path(tmp)
        output = directory / 'probe.tsv'
        probe = _Probe(output)
        try:
            if not probe.ready.wait(60.0):
                raise LatencyRunError('latency_probe_node did not start:\n'
                                      + '\n'.join(probe.lines[-15:]))
            command = [sys.executable, '-m', 'foosball_bringup.cli', 'launch', '--color',
                       'never', 'table_dry_run', f'agent:={agent}',
                       f'opponent_agent:={opponent}', f'time_limit:={seconds:g}',
                       f'seed:={seed}', f'robot_team:={team}', 'record:=false',
                       f'port:={directory / "mcu"}',
                       f'bridge_params:={_bridge_params(directory, bridge)}']
            try:
                result = subprocess.run(command, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, timeout=timeout,
                                        check=False)
            except subprocess.TimeoutExpired as expired:
                out = expired.stdout or ''
                out = out.decode(errors='replace') if isinstance(out, bytes) else out
                raise LatencyRunError(f'table_dry_run did not end within {timeout:g} s:\n'
                                      + _tail(out)) from None
            if result.returncode != 0 or 'game finished' not in result.stdout:
                raise LatencyRunError(f'table_dry_run exited with {result.returncode}:\n'
                                      + _tail(result.stdout))
        finally:
            probe.stop()
        if not output.is_file():
            raise LatencyRunError('latency_probe_node wrote nothing:\n'
                                  + '\n'.join(probe.lines[-15:]))
        rows = [line.split('\t') for line in output.read_text().splitlines() if line]
    return analyse(rows, agent, opponent, team)


def analyse(rows: list[list[str]], agent: str, opponent: str, team: str) -> RunResult:
    """The stages of the probe's rows (kind, key, stamp_ns, source_ns)."""
    other = 'home' if team == 'away' else 'away'
    frames: dict[int, int] = {}
    balls: dict[int, int] = {}
    targets: dict[str, dict[int, int]] = defaultdict(dict)
    commands: dict[int, int] = {}
    decisions: dict[str, dict[int, int]] = defaultdict(dict)
    for kind, key, stamp, source in rows:
        key, stamp, source = int(key), int(stamp), int(source)
        if kind == 'frame':
            frames.setdefault(round(key / STEP_NS), source)
        elif kind == 'ball':
            balls.setdefault(round(key / STEP_NS), source)
        elif kind.startswith('targets_'):
            targets[kind.removeprefix('targets_')].setdefault(key, source)
        elif kind.startswith('decision_') and stamp > 0:  # 0: rods held without deciding
            decisions[kind.removeprefix('decision_')].setdefault(key, stamp)
        elif kind == f'command_{team}':
            commands.setdefault(key, stamp)  # the echo's stamp: when the frame was written

    def stage(label: str, ends: dict[int, int], starts: dict[int, int]) -> Stage:
        steps = sorted(set(ends) & set(starts))
        return Stage(label, np.array([(ends[k] - starts[k]) / 1e6 for k in steps]))

    result = RunResult(agent, opponent, team, len(frames))
    result.end_to_end = stage('frame -> rod command (end to end)', commands, frames)
    result.stages = [
        stage('frame -> /ball (tracker_node)', balls, frames),
        stage(f'/ball -> {team} targets ({agent}, the robot)', targets[team], balls),
        stage(f'{team} targets -> rod command (bridge_node)', commands, targets[team]),
        stage(f'/ball -> {other} targets ({opponent}, simulator)', targets[other], balls),
        Stage(f'{team} decision ({agent} policy, in agent_node)',
              np.array([ns / 1e6 for _, ns in sorted(decisions[team].items())])),
        Stage(f'{other} decision ({opponent} policy, in agent_node)',
              np.array([ns / 1e6 for _, ns in sorted(decisions[other].items())])),
    ]
    # Answers with no SET_TARGETS frame of their own, once commands flow (before, the motors
    # are homing or not enabled yet).
    first = min(commands, default=None)
    answered = {k for k in set(targets[team]) & set(frames) if first is not None and k > first}
    result.without_command = len(answered - set(commands))
    return result


def _tail(text: str, lines: int = 15) -> str:
    return '\n'.join(text.strip().splitlines()[-lines:])


def print_result(result: RunResult, seconds: float, out=sys.stdout) -> None:
    print(f'\nrobot {result.agent} ({result.team}) vs {result.opponent}: table_dry_run, '
          f'{seconds:g} s in real time, {result.frames} frames', file=out)
    print(f'  {"from -> to":<44}{"count":>7}{"p50 ms":>9}{"p99 ms":>9}{"max ms":>9}', file=out)
    print(result.end_to_end.row(), file=out)
    for item in result.stages:
        print(item.row(), file=out)
    if result.without_command:
        print(f'  {result.without_command} answered frames had no command of their own (newer '
              'targets reached the bridge before its next SET_TARGETS frame)', file=out)
    ms = result.end_to_end.ms
    if len(ms):
        p99 = np.percentile(ms, 99)
        verdict = 'within' if p99 <= FRAME_BUDGET_MS else 'over'
        print(f'  end to end p99 {p99:.2f} ms: {verdict} the {FRAME_BUDGET_MS:.1f} ms frame '
              'budget', file=out)
    verdicts = [line for item in (result.end_to_end, *result.stages)
                if (line := item.verdict()) is not None]
    for line in verdicts:
        print(line, file=out)
    if not verdicts:
        print(f'  every stage\'s max within the {FRAME_BUDGET_MS:.1f} ms frame', file=out)


def parse_overrides(items: list[str]) -> dict:
    """bridge_node parameters from KEY=VALUE items (YAML values) as a dict; a ValueError
    (ConfigError) for an item that is not KEY=VALUE."""
    from foosball_core.config import parse_key_values

    return dict(parse_key_values(
        items, invalid=lambda item: f'a bridge parameter is KEY=VALUE, not {item!r}'))


def report(agents: list[str], opponent: str, seconds: float, seed: int, team: str,
           timeout: float, bridge: dict | None = None, out=sys.stdout) -> int:
    print(f'latency on the real table\'s path (table_dry_run: camera frames -> tracker_node -> '
          f'agent_node -> bridge_node -> emulator), {os.cpu_count()} CPUs; DDS source '
          'timestamps and the time each SET_TARGETS frame was written'
          + (f'; bridge_node {bridge}' if bridge else ''), file=out, flush=True)
    status = 0
    for agent in agents:
        try:
            result = run_dry_run(agent, opponent, seconds, seed, team, timeout, bridge)
        except LatencyRunError as error:
            print(f'\nrobot {agent}: failed', file=out)
            print(error, file=sys.stderr)
            status = 1
            continue
        print_result(result, seconds, out)
        out.flush()
    return status
