"""Bounded shutdown: once a shutdown signal arrives (or the teardown begins), a hung node
process still ends within the grace period, saying why and where it hung; a NodeExitError
ends run_node with its exit code. Each case runs in a subprocess (signal handlers,
os._exit)."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest

HEADER = """
    import sys, time
    from foosball_core.shutdown import ShutdownSignals, ShutdownWatchdog
"""


def start(code: str) -> subprocess.Popen:
    process = subprocess.Popen([sys.executable, '-c', textwrap.dedent(code)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == 'ready', process.communicate(timeout=30)
    return process


def finish(process: subprocess.Popen, timeout: float = 30.0) -> tuple[int, str, str]:
    out, err = process.communicate(timeout=timeout)
    return process.returncode, out, err


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_process_that_ignores_the_signal_ends_after_the_grace(signum):
    process = start(HEADER + """
    ShutdownSignals(ShutdownWatchdog(0.5, 'stubborn'))
    ready = False
    while True:  # swallows every KeyboardInterrupt: a shutdown that never ends
        try:
            if not ready:  # in the loop: the signal may come as soon as it is printed
                print('ready', flush=True)
                ready = True
            time.sleep(10)
        except KeyboardInterrupt:
            pass
    """)
    process.send_signal(signum)
    code, _, err = finish(process)
    assert code == 0, err
    name = signal.Signals(signum).name
    assert (f'[stubborn] shutdown hung: {name} arrived 0.5 s ago and it has not finished; '
            'exiting now with exit code 0') in err, err
    assert 'most recent call first' in err  # where each thread was


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='NativeExit is Linux only')
def test_a_hang_that_holds_the_gil_still_ends_with_the_exit_code_set_after_arming():
    process = start(HEADER + """
    import ctypes
    watchdog = ShutdownWatchdog(0.3, 'gil')
    watchdog.arm('the teardown began')
    watchdog.exit_code = 4  # set after arming, as run_node may
    print('ready', flush=True)
    ctypes.PyDLL(None).sleep(60)  # a C call that keeps the GIL: no Python thread runs
    print('woke', flush=True)
    """)
    code, out, err = finish(process)
    assert code == 4 and 'woke' not in out, (code, out, err)
    assert 'shutdown hung' not in err  # the Python watchdog could not run...
    assert 'Timeout (0:00:01.30' in err and 'most recent call first' in err  # ...faulthandler did


def test_a_disarmed_watchdog_never_fires():
    process = start(HEADER + """
    watchdog = ShutdownWatchdog(0.2, 'quick')
    watchdog.arm('test')
    watchdog.disarm()
    print('ready', flush=True)
    time.sleep(1.0)
    print('alive', flush=True)
    sys.exit(5)
    """)
    code, out, err = finish(process)
    assert code == 5 and 'alive' in out and 'shutdown hung' not in err, err


def test_run_node_bounds_a_hung_spin_a_hung_teardown_and_exits_with_node_exit_codes(
        ros_domain):
    common = """
    import sys, time
    import rclpy
    from foosball_core.node_runner import FoosballNode, NodeExitError, run_node, spin_until
    """
    stubborn = start(common + """
    def spin(node):
        ready = False
        while True:
            try:
                if not ready:
                    print('ready', flush=True)
                    ready = True
                time.sleep(0.05)
            except KeyboardInterrupt:
                pass

    run_node(lambda: FoosballNode('stubborn_spin'), spin=spin, shutdown_grace=0.5)
    """)
    stubborn.send_signal(signal.SIGINT)
    code, _, err = finish(stubborn)
    assert code == 0 and 'shutdown hung: SIGINT arrived 0.5 s ago' in err, err

    stuck = start(common + """
    class Stuck(FoosballNode):
        def __init__(self):
            super().__init__('stuck_teardown')
            print('ready', flush=True)

        def destroy_node(self):
            time.sleep(60)  # the middleware never returns

    run_node(Stuck, spin=spin_until(lambda node: True, linger=0.0), shutdown_grace=0.5)
    """)
    code, _, err = finish(stuck)
    assert code == 0 and 'shutdown hung: the teardown began 0.5 s ago' in err, err
    assert 'destroy_node' in err  # the stack shows where

    failing = start(common + """
    class Failing(FoosballNode):
        def __init__(self):
            super().__init__('failing')
            self.create_timer(0.01, self.fail)
            print('ready', flush=True)

        def fail(self):
            raise NodeExitError(3)

        def destroy_node(self):
            print('destroyed', flush=True)
            super().destroy_node()

    run_node(Failing)
    """)
    code, out, err = finish(failing)
    assert code == 3 and 'destroyed' in out and 'Traceback' not in err, (out, err)
