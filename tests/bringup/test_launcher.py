"""The launcher's supervision, with small Python processes instead of ROS nodes: prefixed
output, how a launch ends (a death, on_exit: shutdown, SIGTERM), escalation to SIGTERM."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from bringup_support import foosball_command, run_foosball

# A stand-in for a node: prints, runs until SIGINT (or for SECONDS), then says so and exits 0.
NODE = textwrap.dedent("""
    import signal, sys, time
    name, seconds = sys.argv[1], float(sys.argv[2])
    def stop(signum, frame):
        print(f'{name} got {signal.Signals(signum).name}', flush=True)
        sys.exit(0)
    signal.signal(signal.SIGINT, stop)
    print(f'{name} running', flush=True)
    time.sleep(seconds)
    print(f'{name} done', flush=True)
    sys.exit(int(sys.argv[3]) if len(sys.argv) > 3 else 0)
    """)
STUBBORN = textwrap.dedent("""
    import signal, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print('stubborn running', flush=True)
    time.sleep(60)
    """)


def launch_file(tmp_path, *entries: str) -> str:
    (tmp_path / 'node.py').write_text(NODE)
    (tmp_path / 'stubborn.py').write_text(STUBBORN)
    lines = ['launch:']
    for entry in entries:
        lines.append(f'- executable: {{{entry}}}')
    path = tmp_path / 'test.launch.yaml'
    path.write_text('\n'.join(lines) + '\n')
    return str(path)


def node(name: str, seconds: float, code: int = 0, extra: str = '') -> str:
    cmd = f'{sys.executable} $(dirname)/node.py {name} {seconds} {code}'
    return f'cmd: "{cmd}", name: {name}' + (f', {extra}' if extra else '')


def started_pids(output: str) -> dict[str, int]:
    return {name: int(pid) for pid, name in
            re.findall(r'process started with pid \[(\d+)\]: (\S+)', output)}


def assert_gone(pids) -> None:
    for pid in pids:
        try:
            with open(f'/proc/{pid}/status') as status:
                assert 'zombie' in status.read()
        except FileNotFoundError:
            pass


def test_a_dying_node_brings_the_launch_down(tmp_path):
    path = launch_file(tmp_path, node('steady', 60), node('crasher', 0.3, 3))
    started = time.monotonic()
    result = run_foosball('launch', path, timeout=60)
    assert result.returncode == 1, result.stdout
    assert time.monotonic() - started < 20
    out = result.stdout
    assert '[steady] steady running' in out and '[crasher] crasher done' in out
    assert re.search(r'process has died \[pid \d+, exit code 3\]: crasher', out), out
    assert '[steady] steady got SIGINT' in out
    assert 'process has finished cleanly' in out and 'shutting down: crasher died' in out
    assert_gone(started_pids(out).values())


def test_keep_going_lets_the_others_run(tmp_path):
    path = launch_file(tmp_path, node('steady', 1.0), node('crasher', 0.1, 3))
    result = run_foosball('launch', '--keep-going', path, timeout=60)
    assert result.returncode == 1, result.stdout
    assert '[steady] steady done' in result.stdout  # ran to its own end
    assert 'all processes have ended' not in result.stdout.split('exit code 3')[0]


def test_the_launch_end_exiting_0_ends_the_launch_with_0(tmp_path):
    path = launch_file(tmp_path, node('steady', 60), node('quick', 0.1),
                       node('ender', 0.8, 0, 'on_exit: shutdown'))
    result = run_foosball('launch', path, timeout=60)
    assert result.returncode == 0, result.stdout
    out = result.stdout
    # quick's clean exit is reported and the launch goes on; ender's ends it.
    assert 'process has finished cleanly' in out.split('[ender] ender done')[0]
    assert 'shutting down: ender ended (on_exit: shutdown)' in out
    assert '[steady] steady got SIGINT' in out


def test_all_processes_ending_cleanly_ends_the_launch(tmp_path):
    path = launch_file(tmp_path, node('a', 0.2), node('b', 0.4))
    result = run_foosball('launch', path, timeout=60)
    assert result.returncode == 0, result.stdout
    assert '[a] a done' in result.stdout and '[b] b done' in result.stdout


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGINT])
def test_sigterm_or_ctrl_c_stops_every_process_and_exits_0(tmp_path, signum):
    path = launch_file(tmp_path, node('one', 60), node('two', 60))
    process = subprocess.Popen([foosball_command(), 'launch', path], stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        lines = []
        for line in process.stdout:
            lines.append(line)
            if sum('running' in seen for seen in lines) == 2:
                break
        process.send_signal(signum)
        out = ''.join(lines) + process.communicate(timeout=30)[0]
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, out
    assert f'shutting down: user interrupted with {signum.name}' in out
    assert '[one] one got SIGINT' in out and '[two] two got SIGINT' in out
    assert_gone(started_pids(out).values())


def test_a_process_ignoring_sigint_is_escalated(tmp_path):
    path = launch_file(tmp_path, f'cmd: "{sys.executable} $(dirname)/stubborn.py", '
                                 'name: stubborn', node('ender', 0.8, 0, 'on_exit: shutdown'))
    started = time.monotonic()
    result = run_foosball('launch', '--sigint-timeout', '0.5', path, timeout=60)
    assert time.monotonic() - started < 20
    assert result.returncode == 1, result.stdout
    assert ("process[stubborn] failed to terminate 0.5 s after receiving 'SIGINT', escalating "
            "to 'SIGTERM'") in result.stdout


def test_timers_delay_the_start(tmp_path):
    (tmp_path / 'node.py').write_text(NODE)
    path = tmp_path / 'timer.launch.yaml'
    path.write_text(textwrap.dedent(f"""
        launch:
        - executable: {{{node('first', 3)}}}
        - timer:
            period: 1.0
            children:
            - executable: {{{node('second', 0.1, 0, 'on_exit: shutdown')}}}
        """))
    started = time.monotonic()
    result = run_foosball('launch', str(path), timeout=60)
    assert result.returncode == 0, result.stdout
    assert time.monotonic() - started >= 1.0
    out = result.stdout
    assert out.index('[first] first running') < out.index('[second] second running')
    assert '[first] first got SIGINT' in out


def test_a_process_that_cannot_start_is_reported(tmp_path):
    (tmp_path / 'node.py').write_text(NODE)
    path = tmp_path / 'broken.launch.yaml'
    path.write_text(textwrap.dedent(f"""
        launch:
        - executable: {{{node('steady', 60)}}}
        - timer:
            period: 0.5
            children:
            - executable: {{cmd: /nonexistent/binary, name: broken}}
        """))
    result = run_foosball('launch', str(path), timeout=60)
    assert result.returncode == 1
    assert 'cannot start broken (/nonexistent/binary)' in result.stdout
    assert '[steady] steady got SIGINT' in result.stdout
