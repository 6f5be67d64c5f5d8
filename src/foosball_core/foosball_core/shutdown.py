"""Telling a shutdown race from a real error in a node's main(), and bounding the shutdown.

A SIGINT can land while rclpy converts a message inside the executor; the KeyboardInterrupt
then surfaces as a RuntimeError from rclpy's internals instead. Installed before rclpy.init(),
these handlers are the ones rclpy chains to, so a node can ask whether a shutdown signal came.

A shutdown that hangs (spinning that does not end after the signal, a destroy that blocks in
the middleware) must not keep the process alive until the launcher escalates to SIGKILL: the
ShutdownWatchdog, armed by the signal or when the teardown begins, ends the process after a
bounded grace period, printing why and where each thread was to stderr.

A hang inside a C call that holds the GIL (rclpy's node teardown, waiting in the middleware,
has been seen to) stops every Python thread, the watchdog's included. For that case a POSIX
timer (NativeExit) calls libc's _exit on a thread of its own, which needs no GIL, with the same
exit code, just after faulthandler has printed every thread's stack.
"""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable

BACKSTOP = 1.0  # s after the grace: faulthandler's C thread prints the stacks (GIL held)
NATIVE_EXIT_DELAY = 0.25  # s after that dump: NativeExit ends the process (GIL held)


class _Timespec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [('it_interval', _Timespec), ('it_value', _Timespec)]


class _SigeventThread(ctypes.Structure):
    """Linux's struct sigevent for SIGEV_THREAD: 64 bytes, the function at offset 16."""

    _fields_ = [
        ('sigev_value', ctypes.c_void_p),
        ('sigev_signo', ctypes.c_int),
        ('sigev_notify', ctypes.c_int),
        ('function', ctypes.c_void_p),
        ('attribute', ctypes.c_void_p),
        ('_pad', ctypes.c_int * 8),
    ]


_SIGEV_THREAD = 2


class NativeExit:
    """A one-shot POSIX timer that ends the process with `_exit(code)` when it expires.

    glibc runs a SIGEV_THREAD timer's function on a thread it creates, with the timer's value
    as the argument; with libc's own _exit as the function, the process ends even while a C
    call holds the GIL. `NativeExit.create()` is None where that is not available (not Linux).
    """

    def __init__(self, libc: ctypes.CDLL) -> None:
        self._libc = libc
        self._timer: ctypes.c_void_p | None = None

    @classmethod
    def create(cls) -> NativeExit | None:
        if not sys.platform.startswith('linux'):
            return None
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.timer_create.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
            libc.timer_settime.argtypes = [
                ctypes.c_void_p,
                ctypes.c_int,
                ctypes.c_void_p,
                ctypes.c_void_p,
            ]
            libc.timer_delete.argtypes = [ctypes.c_void_p]
            ctypes.cast(libc._exit, ctypes.c_void_p)
        except (OSError, AttributeError):
            return None
        return cls(libc)

    def start(self, delay: float, code: int) -> bool:
        """End the process with `code` in `delay` seconds (replacing a timer already set)."""
        self.cancel()
        event = _SigeventThread(
            sigev_value=code & 0xFF,
            sigev_notify=_SIGEV_THREAD,
            function=ctypes.cast(self._libc._exit, ctypes.c_void_p),
        )
        timer = ctypes.c_void_p()
        if (
            self._libc.timer_create(time.CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer))
            != 0
        ):
            return False
        seconds = max(delay, 1e-3)
        when = _Itimerspec(it_value=_Timespec(int(seconds), int(seconds % 1 * 1e9)))
        if self._libc.timer_settime(timer, 0, ctypes.byref(when), None) != 0:
            self._libc.timer_delete(timer)
            return False
        self._timer = timer
        return True

    def cancel(self) -> None:
        if self._timer is not None:
            self._libc.timer_delete(self._timer)
            self._timer = None


class ShutdownWatchdog:
    """Ends the process `grace` seconds after `arm()` unless `disarm()` comes first.

    Arming writes a byte into a pipe that a daemon thread, started here, blocks on, so that a
    signal handler may arm it. When the grace runs out, the thread writes the reason and every
    thread's stack to stderr and calls os._exit(exit_code): the code the process would have
    ended with (0 after a signal or a normal end, as run_node returns). Should that thread not
    get to run (a hang in a C call that holds the GIL), faulthandler's own thread prints every
    stack BACKSTOP seconds later, and NativeExit ends the process with the same exit code
    NATIVE_EXIT_DELAY after that (where NativeExit is unavailable, faulthandler ends it with
    code 1).
    """

    def __init__(self, grace: float, name: str, exit: Callable[[int], None] = os._exit) -> None:
        self.grace = grace
        self.name = name
        self.reason: str | None = None
        self._exit_code = 0
        self._exit = exit
        self._native = NativeExit.create()
        self._backstop_at: float | None = None  # monotonic time NativeExit fires
        self._read, self._write = os.pipe()
        self._thread = threading.Thread(target=self._watch, name='shutdown-watchdog', daemon=True)
        self._thread.start()

    @property
    def exit_code(self) -> int:
        return self._exit_code

    @exit_code.setter
    def exit_code(self, code: int) -> None:
        self._exit_code = code
        if self._backstop_at is not None and self._native is not None:
            self._native.start(self._backstop_at - time.monotonic(), code)

    def arm(self, reason: str) -> None:
        """Start the grace period (the first call counts; later ones do nothing)."""
        if self.reason is not None:
            return
        self.reason = reason
        os.write(self._write, b'a')
        self._arm_backstop()

    def disarm(self) -> None:
        """The shutdown finished: the watchdog stops and never fires."""
        with contextlib.suppress(OSError):
            os.write(self._write, b'd')
        self._backstop_at = None
        if self._native is not None:
            self._native.cancel()
        with contextlib.suppress(RuntimeError, ValueError):
            faulthandler.cancel_dump_traceback_later()

    def _arm_backstop(self) -> None:
        native = self._native is not None and self._native.start(
            self.grace + BACKSTOP + NATIVE_EXIT_DELAY, self._exit_code
        )
        if native:
            self._backstop_at = time.monotonic() + self.grace + BACKSTOP + NATIVE_EXIT_DELAY
        # No usable stderr: the Python watchdog (and NativeExit) alone.
        with contextlib.suppress(RuntimeError, ValueError, AttributeError, OSError):
            faulthandler.dump_traceback_later(self.grace + BACKSTOP, exit=not native)

    def _watch(self) -> None:
        if os.read(self._read, 1) != b'a':
            return  # disarmed before it was armed
        ready, _, _ = select.select([self._read], [], [], self.grace)
        if ready:  # disarmed in time
            return
        message = (
            f'[{self.name}] shutdown hung: {self.reason} {self.grace:g} s ago and it has '
            f'not finished; exiting now with exit code {self._exit_code}. '
            'Where each thread was:\n'
        )
        try:
            os.write(2, message.encode())
            faulthandler.dump_traceback(file=2, all_threads=True)
        except (OSError, ValueError):
            pass
        self._exit(self._exit_code)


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
