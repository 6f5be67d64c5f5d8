"""Telling a shutdown race from a real error in a node's main(), and bounding the shutdown.

A SIGINT can land while rclpy converts a message inside the executor; the KeyboardInterrupt
then surfaces as a RuntimeError from rclpy's internals instead. Installed before rclpy.init(),
these handlers are the ones rclpy chains to, so a node can ask whether a shutdown signal came.

A shutdown that hangs (spinning that does not end after the signal, a destroy that blocks in
the middleware) must not keep the process alive until the launcher escalates to SIGKILL: the
ShutdownWatchdog, armed by the signal or when the teardown begins, ends the process after a
bounded grace period, printing why and where each thread was to stderr.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import select
import signal
import sys
import threading
from collections.abc import Callable

BACKSTOP = 2.0  # s after the grace: faulthandler's C thread ends the process (GIL held)


class ShutdownWatchdog:
    """Ends the process `grace` seconds after `arm()` unless `disarm()` comes first.

    Lock-free, so that a signal handler may arm it: arming writes a byte into a pipe that a
    daemon thread, started here, blocks on. When the grace runs out, the thread writes the
    reason and every thread's stack to stderr and calls os._exit(exit_code): the code the
    process would have ended with (0 after a signal or a normal end, as run_node returns).
    Should the thread itself not get to run (a hang that holds the GIL), faulthandler's own
    thread ends the process BACKSTOP seconds later with exit code 1.
    """

    def __init__(self, grace: float, name: str,
                 exit: Callable[[int], None] = os._exit) -> None:
        self.grace = grace
        self.name = name
        self.exit_code = 0
        self.reason: str | None = None
        self._exit = exit
        self._read, self._write = os.pipe()
        self._thread = threading.Thread(target=self._watch, name='shutdown-watchdog',
                                        daemon=True)
        self._thread.start()

    def arm(self, reason: str) -> None:
        """Start the grace period (the first call counts; later ones do nothing)."""
        if self.reason is None:
            self.reason = reason
            os.write(self._write, b'a')

    def disarm(self) -> None:
        """The shutdown finished: the watchdog stops and never fires."""
        with contextlib.suppress(OSError):
            os.write(self._write, b'd')

    def _watch(self) -> None:
        if os.read(self._read, 1) != b'a':
            return  # disarmed before it was armed
        # No usable stderr: the Python watchdog alone.
        with contextlib.suppress(RuntimeError, ValueError, AttributeError, OSError):
            faulthandler.dump_traceback_later(self.grace + BACKSTOP, exit=True)
        ready, _, _ = select.select([self._read], [], [], self.grace)
        if ready:  # disarmed in time
            faulthandler.cancel_dump_traceback_later()
            return
        message = (f'[{self.name}] shutdown hung: {self.reason} {self.grace:g} s ago and it has '
                   f'not finished; exiting now with exit code {self.exit_code}. '
                   'Where each thread was:\n')
        try:
            os.write(2, message.encode())
            faulthandler.dump_traceback(file=2, all_threads=True)
        except (OSError, ValueError):
            pass
        self._exit(self.exit_code)


def program_name() -> str:
    """The running executable's name ('sim_node'), for messages printed without a logger."""
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else 'python'


class ShutdownSignals:
    """Records SIGINT and SIGTERM; SIGINT still raises KeyboardInterrupt as by default. With a
    watchdog, either signal arms it."""

    def __init__(self, watchdog: ShutdownWatchdog | None = None) -> None:
        self.received: int | None = None
        self.watchdog = watchdog
        signal.signal(signal.SIGINT, self._on_interrupt)
        signal.signal(signal.SIGTERM, self._on_terminate)

    def _record(self, signum: int) -> None:
        self.received = signum
        if self.watchdog is not None:
            self.watchdog.arm(f'{signal.Signals(signum).name} arrived')

    def _on_interrupt(self, signum, frame) -> None:
        self._record(signum)
        raise KeyboardInterrupt

    def _on_terminate(self, signum, frame) -> None:
        self._record(signum)  # rclpy itself shuts the context down on SIGTERM
