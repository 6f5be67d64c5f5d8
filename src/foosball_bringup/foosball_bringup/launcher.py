"""Run a ROS 2 YAML launch file: one process per node, output prefixed per node.

  foosball launch sim_match home_agent:=ea away_agent:=ib time_limit:=30
  foosball launch config/launch/sim_match.launch.yaml --show-args
  foosball launch sim_match --print          (the commands, nothing started)

FILE is a path or a name in config/launch/ (`sim_match` finds sim_match.launch.yaml).
Arguments are name:=value; options may go anywhere (`sim_match --print bag:=x`). The supported
subset of the format is in launch_file.py and docs/usage.md; anything else is refused with a
message naming it, and so is anything ros2 launch's Jazzy YAML frontend would refuse.

Ending: Ctrl-C or SIGTERM stops every process (SIGINT, then SIGTERM and SIGKILL after
--sigint-timeout / --sigterm-timeout seconds) and exits 0 when all stopped cleanly. A process
that dies (non-zero exit or a signal) is reported with its exit code and brings the launch
down with exit code 1 (unless --keep-going). A process marked `on_exit: shutdown` (ROS 2's
replacement of ROS 1's required="true") that exits 0 ends the launch with 0, e.g. sim_node
with shutdown_when_finished once the game is over. Other processes exiting 0 are reported and
the launch goes on; it ends with 0 once no process is left.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from foosball_bringup.launch_file import (
    LaunchError,
    LaunchPlan,
    ProcessSpec,
    parse_cli_arguments,
    plan_launch,
    resolve_launch_file,
)

COLOURS = ('\033[32m', '\033[36m', '\033[35m', '\033[33m', '\033[34m', '\033[92m', '\033[96m',
           '\033[95m', '\033[93m', '\033[94m')
RESET = '\033[0m'
BOLD_RED = '\033[1;31m'
POLL_PERIOD = 0.02  # seconds between checks of the processes
CLEAN_SHUTDOWN_CODES = (0, -signal.SIGINT, -signal.SIGTERM)
_PR_SET_PDEATHSIG = 1


class _IntermixedOptions:
    """A parser that takes options between its positionals (argparse's intermixed parsing):
    `FILE --print name:=value` as `--print FILE name:=value`."""

    _intermixing = False

    def parse_known_args(self, args=None, namespace=None):
        if self._intermixing:  # parse_known_intermixed_args calls back here
            return super().parse_known_args(args, namespace)
        self._intermixing = True
        try:
            return self.parse_known_intermixed_args(args, namespace)
        finally:
            self._intermixing = False


def add_arguments(parser: argparse.ArgumentParser) -> None:
    if not isinstance(parser, _IntermixedOptions):
        parser.__class__ = type(f'Intermixed{type(parser).__name__}',
                                (_IntermixedOptions, type(parser)), {})
    parser.add_argument('file', metavar='FILE',
                        help='launch file: a path, or a name in config/launch/')
    parser.add_argument('arguments', nargs='*', metavar='name:=value',
                        help='launch arguments (options may go before, between or after)')
    parser.add_argument('-s', '--show-args', action='store_true',
                        help='list the launch arguments and their defaults, start nothing')
    parser.add_argument('-p', '--print', action='store_true', dest='print_only',
                        help='print the processes and their command lines, start nothing')
    parser.add_argument('--keep-going', action='store_true',
                        help='a process that dies does not bring the launch down (the exit '
                             'code is still 1 at the end)')
    parser.add_argument('--sigint-timeout', type=float, default=5.0,
                        help='seconds after SIGINT before SIGTERM (default: %(default)s)')
    parser.add_argument('--sigterm-timeout', type=float, default=5.0,
                        help='seconds after SIGTERM before SIGKILL (default: %(default)s)')
    parser.add_argument('--color', choices=('auto', 'always', 'never'), default='auto',
                        help='colour the prefixes (default: auto, when output is a terminal)')


def run(args: argparse.Namespace) -> int:
    try:
        path = resolve_launch_file(args.file)
        arguments = parse_cli_arguments(args.arguments)
        if args.show_args:
            show_arguments(plan_launch(path, arguments, lenient=True, resolve=False))
            return 0
        plan = plan_launch(path, arguments)
    except LaunchError as error:
        print(f'foosball launch: {error}', file=sys.stderr)
        return 2
    if args.print_only:
        for spec in plan.processes:
            marker = '  (on_exit: shutdown)' if spec.on_exit_shutdown else ''
            print(f'[{spec.label}]{marker}\n  {spec.command_line()}')
        return 0
    colour = args.color == 'always' or (args.color == 'auto' and sys.stdout.isatty()
                                        and 'NO_COLOR' not in os.environ)
    launcher = Launcher(plan, colour=colour, keep_going=args.keep_going,
                        sigint_timeout=args.sigint_timeout, sigterm_timeout=args.sigterm_timeout)
    return launcher.run()


def show_arguments(plan: LaunchPlan) -> None:
    if not plan.arguments:
        print('no launch arguments')
        return
    print('Arguments (pass arguments as name:=value):')
    for argument in plan.arguments:
        default = ('(required)' if argument.default is None
                   else f"(default: '{argument.default}')")
        print(f'\n    {argument.name}: {argument.description or "no description"}')
        if argument.choices:
            print(f'        choices: {", ".join(argument.choices)}')
        print(f'        {default}   [{argument.file.name}]')


@dataclass
class _Running:
    spec: ProcessSpec
    process: subprocess.Popen
    reader: threading.Thread
    colour: str
    exit_code: int | None = None
    signals_sent: list[str] = field(default_factory=list)


def _load_prctl():
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_prctl = _load_prctl()  # looked up here: after fork, the child must not load libraries


def _die_with_parent() -> None:
    """In the child: get SIGTERM if the launcher dies without stopping us (Linux)."""
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM))


class Launcher:
    """Starts the plan's processes, relays their output and supervises their ends."""

    def __init__(self, plan: LaunchPlan, *, colour: bool = False, keep_going: bool = False,
                 sigint_timeout: float = 5.0, sigterm_timeout: float = 5.0,
                 stream=None) -> None:
        self.plan = plan
        self.colour = colour
        self.keep_going = keep_going
        self.sigint_timeout = sigint_timeout
        self.sigterm_timeout = sigterm_timeout
        self.stream = stream or sys.stdout
        self._lock = threading.Lock()
        self._running: list[_Running] = []
        self._signals: list[int] = []

    # --- output ---------------------------------------------------------------------------

    def _write(self, text: str) -> None:
        with self._lock:
            try:
                self.stream.write(text + '\n')
                self.stream.flush()
            except (BrokenPipeError, ValueError):
                pass

    def info(self, text: str) -> None:
        self._write(f'[INFO] [launch]: {text}')

    def error(self, text: str) -> None:
        prefix = f'{BOLD_RED}[ERROR]{RESET}' if self.colour else '[ERROR]'
        self._write(f'{prefix} [launch]: {text}')

    def _relay(self, running: _Running) -> None:
        label = f'[{running.spec.label}]'
        prefix = f'{running.colour}{label}{RESET} ' if self.colour else f'{label} '
        for line in running.process.stdout:
            self._write(prefix + line.rstrip('\n'))

    # --- processes ------------------------------------------------------------------------

    def _start(self, index: int, spec: ProcessSpec) -> _Running:
        process = subprocess.Popen(
            spec.cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, errors='replace', bufsize=1, cwd=spec.cwd,
            env=self._child_env(spec),
            # Own session: a terminal's Ctrl-C reaches the launcher only, which then stops
            # each process once, in order (a second SIGINT would interrupt rclpy's shutdown).
            start_new_session=True, preexec_fn=_die_with_parent)
        running = _Running(spec, process, threading.Thread(target=lambda: None),
                           COLOURS[index % len(COLOURS)])
        running.reader = threading.Thread(target=self._relay, args=(running,), daemon=True)
        running.reader.start()
        self.info(f'process started with pid [{process.pid}]: {spec.label}')
        return running

    @staticmethod
    def _child_env(spec: ProcessSpec) -> dict[str, str]:
        env = spec.environment()
        env.setdefault('PYTHONUNBUFFERED', '1')
        env.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
        return env

    def _signal(self, running: _Running, signum: int) -> None:
        if running.process.poll() is not None:
            return
        running.signals_sent.append(signal.Signals(signum).name)
        with contextlib.suppress(ProcessLookupError):
            running.process.send_signal(signum)

    def _on_signal(self, signum, _frame) -> None:
        self._signals.append(signum)

    # --- supervision ----------------------------------------------------------------------

    def run(self) -> int:
        """Start everything, wait for the end, stop everything; return the exit code."""
        for message in self.plan.messages:
            self.info(message)
        if not self.plan.processes:
            self.info('nothing to launch')
            return 0
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT,
                                                                     signal.SIGTERM)}
        try:
            return self._supervise()
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)

    def _supervise(self) -> int:
        failed = False
        reason = None
        started = time.monotonic()
        # In file order, those inside `timer` actions once their delay has passed.
        pending = sorted(enumerate(self.plan.processes), key=lambda item: item[1].delay)
        while reason is None:
            if self._signals:
                reason = f'user interrupted with {signal.Signals(self._signals.pop(0)).name}'
                break
            while pending and time.monotonic() - started >= pending[0][1].delay:
                index, spec = pending.pop(0)
                try:
                    self._running.append(self._start(index, spec))
                except OSError as error:
                    self.error(f'cannot start {spec.label} ({spec.cmd[0]}): {error}')
                    failed, reason = True, f'{spec.label} could not be started'
                    break
            if reason is None:
                failed_now, reason = self._check_exits()
                failed = failed or failed_now
            if reason is None:
                if not pending and all(r.exit_code is not None for r in self._running):
                    reason = 'all processes have ended'
                else:
                    time.sleep(POLL_PERIOD)
        if self._alive():
            self.info(f'shutting down: {reason}')
        if not self._shutdown():
            failed = True
        for running in self._running:
            running.reader.join(timeout=2.0)
        return 1 if failed else 0

    def _check_exits(self) -> tuple[bool, str | None]:
        """Report processes that ended since the last look; (any died, reason to stop)."""
        failed = False
        for running in self._running:
            if running.exit_code is not None:
                continue
            code = running.process.poll()
            if code is None:
                continue
            running.exit_code = code
            if code == 0:
                self.info(f'process has finished cleanly [pid {running.process.pid}]: '
                          f'{running.spec.label}')
                if running.spec.on_exit_shutdown:
                    return failed, f'{running.spec.label} ended (on_exit: shutdown)'
            else:
                self.error(f'process has died [pid {running.process.pid}, exit code '
                           f'{code}{_signal_note(code)}]: {running.spec.label}: '
                           f'{running.spec.command_line()}')
                failed = True
                if not self.keep_going:
                    return failed, f'{running.spec.label} died'
        return failed, None

    def _alive(self) -> list[_Running]:
        return [r for r in self._running if r.exit_code is None and r.process.poll() is None]

    def _shutdown(self) -> bool:
        """SIGINT every live process, escalate to SIGTERM and SIGKILL; True when all of them
        ended cleanly (exit 0 or by the signal sent)."""
        stopping = self._alive()
        steps = [(signal.SIGINT, self.sigint_timeout), (signal.SIGTERM, self.sigterm_timeout),
                 (signal.SIGKILL, 5.0)]
        clean = True
        for step, (signum, timeout) in enumerate(steps):
            alive = [r for r in stopping if r.process.poll() is None]
            if not alive:
                break
            if step > 0:
                for running in alive:
                    self.error(f"process[{running.spec.label}] failed to terminate "
                               f"{steps[step - 1][1]:g} s after receiving "
                               f"'{steps[step - 1][0].name}', escalating to '{signum.name}'")
                clean = False
            for running in alive:
                self._signal(running, signum)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and any(r.process.poll() is None for r in alive):
                if self._signals:  # another Ctrl-C: escalate at once
                    self._signals.pop(0)
                    break
                time.sleep(POLL_PERIOD)
        for running in stopping:
            code = running.process.wait()
            running.exit_code = code
            if code in CLEAN_SHUTDOWN_CODES:
                self.info(f'process has finished cleanly [pid {running.process.pid}]: '
                          f'{running.spec.label}')
            else:
                clean = False
                self.error(f'process has died [pid {running.process.pid}, exit code {code}'
                           f'{_signal_note(code)}] while shutting down: {running.spec.label}')
        return clean


def _signal_note(code: int) -> str:
    if code < 0:
        try:
            return f', killed by {signal.Signals(-code).name}'
        except ValueError:
            return ''
    return ''
