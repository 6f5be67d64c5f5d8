"""Emulate the table's microcontroller on a pseudo terminal, speaking docs/protocol.md.

Prints the device path of the pty's slave side (the line alone on stdout, e.g. /dev/pts/7) and,
with --link, points a symlink at it; run bridge_node with `port:=` that path. The emulated
motors follow the targets under speed and acceleration limits (those of CONFIGURE, or 50000
steps/s and 1e6 steps/s^2), so the positions it reports (--positions, as later firmware with
encoders does) move like a real rod. Homing takes --homing-time seconds and sets the step
count to 0.

Faults: --drop and --corrupt lose or damage frames (both ways) with a probability;
--mute-after stops answering (SIGUSR1 toggles it); --vanish-after closes the pty as an
unplugged USB device does (so does SIGUSR2), and --reappear-after opens a fresh one (a rebooted
microcontroller, under the same --link) that many seconds later. --log writes every command
and fault as JSON lines.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import select
import signal
import sys
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path

import numpy as np

from foosball_bridge.protocol import (
    CHANNELS,
    PROTOCOL_VERSION,
    AxisLimits,
    Configure,
    Enable,
    ErrorCode,
    EStop,
    Frame,
    FrameDecoder,
    Heartbeat,
    Hello,
    Home,
    ProtocolError,
    SetTargets,
    Status,
    StatusFlags,
    channels_of,
    decode_message,
    encode_frame,
    is_request,
)
from foosball_bridge.protocol import Ack as AckMsg
from foosball_bridge.protocol import Nack as NackMsg
from foosball_core.joints import JointController

FIRMWARE = (1, 0, 0)
MODEL_DT = 0.001  # s, motor model substep
# s without a byte after which a partial frame is discarded (docs/protocol.md, as the firmware)
PARTIAL_FRAME_TIMEOUT = 0.020
DEFAULT_LIMITS = AxisLimits(-(2**31), 2**31 - 1, 50_000, 1_000_000)


class MotorModel:
    """Eight channels of two axes (slide, spin) in steps, each driven time-optimally to its
    target under its speed and acceleration limits (foosball_core.joints.JointController)."""

    def __init__(self) -> None:
        self.position = np.zeros(2 * CHANNELS)  # [slide 0..7, spin 0..7]
        self.velocity = np.zeros(2 * CHANNELS)
        self.target = np.zeros(2 * CHANNELS)
        self.limits: list[AxisLimits] = [DEFAULT_LIMITS] * (2 * CHANNELS)
        self._rebuild()

    def configure(self, channel: int, slide: AxisLimits, spin: AxisLimits) -> None:
        self.limits[channel] = slide
        self.limits[CHANNELS + channel] = spin
        self._rebuild()

    def _rebuild(self) -> None:
        self._controller = JointController(
            np.array([limit.max_speed for limit in self.limits], dtype=float),
            np.array([limit.max_acceleration for limit in self.limits], dtype=float), MODEL_DT)

    def in_range(self, channel: int, slide: int, spin: int) -> bool:
        a, b = self.limits[channel], self.limits[CHANNELS + channel]
        return a.minimum <= slide <= a.maximum and b.minimum <= spin <= b.maximum

    def set_target(self, channel: int, slide: float, spin: float) -> None:
        self.target[channel] = slide
        self.target[CHANNELS + channel] = spin

    def stop(self, channels: list[int]) -> None:
        """Stop at once where the axes are (targets follow)."""
        for axis in (*channels, *(CHANNELS + c for c in channels)):
            self.velocity[axis] = 0.0
            self.target[axis] = self.position[axis]

    def place(self, channel: int, slide: float, spin: float) -> None:
        self.position[[channel, CHANNELS + channel]] = (slide, spin)
        self.velocity[[channel, CHANNELS + channel]] = 0.0
        self.target[[channel, CHANNELS + channel]] = (slide, spin)

    def step(self, moving: np.ndarray) -> None:
        """One substep; axes not in `moving` (a boolean mask of 16) stay put."""
        held = self.position.copy()
        self._controller.step(self.position, self.velocity, self.target)
        self.position[~moving] = held[~moving]
        self.velocity[~moving] = 0.0

    def steps(self, channel: int) -> tuple[int, int]:
        return (round(self.position[channel]), round(self.position[CHANNELS + channel]))


class Firmware:
    """The microcontroller's logic: answers frames, runs the motors, the watchdog and homing.
    No I/O: feed it frames with handle(), advance its time with advance()."""

    def __init__(self, *, firmware: tuple[int, int, int] = FIRMWARE,
                 report_positions: bool = False, homing_time: float = 0.5,
                 start_homed: bool = False, clock: Callable[[], float] = time.monotonic,
                 log: Callable[[dict], None] | None = None) -> None:
        self.firmware = firmware
        self.report_positions = report_positions
        self.homing_time = homing_time
        self._clock = clock
        self._log = log or (lambda event: None)
        self.started = clock()
        self.motors = MotorModel()
        self.enabled = 0
        self.homed = (1 << CHANNELS) - 1 if start_homed else 0
        self.homing: dict[int, float] = {}  # channel -> time homing completes
        self.estop = False
        self.watchdog_tripped = False
        self.watchdog = 0.0  # s; 0 = off (HELLO sets it)
        self.last_frame = self.started
        self.rx_crc_errors = 0
        self.rx_bad_frames = 0
        self._model_time = self.started

    # --- frames ---------------------------------------------------------------------------

    def handle(self, frame: Frame) -> bytes:
        """The reply frame to one received frame."""
        now = self._clock()
        self.advance(now)
        self.last_frame = now
        try:
            if not is_request(frame.type):
                raise ProtocolError(ErrorCode.UNKNOWN_TYPE, f'0x{frame.type:02x} is no request')
            message = decode_message(frame)
            reply = self._apply(message)
        except ProtocolError as error:
            self.rx_bad_frames += 1
            self._log({'event': 'nack', 'type': frame.type, 'error': error.code.name,
                       'why': str(error)})
            reply = NackMsg(frame.type, error.code)
        return encode_frame(reply.TYPE, frame.seq, reply.encode())

    def _apply(self, message):
        if isinstance(message, Hello):
            self.watchdog = message.watchdog_ms / 1000.0
            self._log({'event': 'hello', 'version': message.version,
                       'watchdog_ms': message.watchdog_ms})
            return self.status()
        if isinstance(message, Heartbeat):
            return self.status()
        if isinstance(message, SetTargets):
            self._set_targets(message)
        elif isinstance(message, Enable):
            self._enable(message.mask)
        elif isinstance(message, Home):
            if self.estop:
                raise ProtocolError(ErrorCode.ESTOPPED, 'emergency stop latched')
            for channel in channels_of(message.mask):
                self.homing[channel] = self._clock() + self.homing_time
                self.homed &= ~(1 << channel)
            self.enabled |= message.mask
            self._log({'event': 'home', 'mask': message.mask})
        elif isinstance(message, EStop):
            self.estop = True
            self.motors.stop(list(range(CHANNELS)))
            self.enabled = 0
            self.homing.clear()
            self._log({'event': 'estop'})
        elif isinstance(message, Configure):
            self.motors.configure(message.channel, message.slide, message.spin)
            self._log({'event': 'configure', 'channel': message.channel,
                       'slide': list(vars(message.slide).values()),
                       'spin': list(vars(message.spin).values())})
        return AckMsg(message.TYPE)

    def _set_targets(self, message: SetTargets) -> None:
        if self.estop:
            raise ProtocolError(ErrorCode.ESTOPPED, 'emergency stop latched')
        for channel, (slide, spin) in message.targets.items():
            bit = 1 << channel
            if channel in self.homing:
                raise ProtocolError(ErrorCode.BUSY, f'channel {channel} is homing')
            if not self.homed & bit:
                raise ProtocolError(ErrorCode.NOT_HOMED, f'channel {channel} not homed')
            if not self.enabled & bit:
                raise ProtocolError(ErrorCode.DISABLED, f'channel {channel} disabled')
            if not self.motors.in_range(channel, slide, spin):
                raise ProtocolError(ErrorCode.OUT_OF_RANGE,
                                    f'channel {channel} target {slide}, {spin} out of range')
        changed = {}
        for channel, (slide, spin) in message.targets.items():
            old = (self.motors.target[channel], self.motors.target[CHANNELS + channel])
            if old != (slide, spin):
                changed[str(channel)] = [slide, spin]
            self.motors.set_target(channel, slide, spin)
        if changed:
            self._log({'event': 'targets', 'targets': changed})

    def _enable(self, mask: int) -> None:
        newly = mask & ~self.enabled
        dropped = self.enabled & ~mask
        self.motors.stop(channels_of(newly | dropped))  # no jump to a stale target
        self.enabled = mask
        if mask:
            self.estop = False
            self.watchdog_tripped = False
        self._log({'event': 'enable', 'mask': mask})

    def status(self) -> Status:
        flags = StatusFlags.NONE
        if self.estop:
            flags |= StatusFlags.ESTOP
        if self.watchdog_tripped:
            flags |= StatusFlags.WATCHDOG
        positions = (tuple(self.motors.steps(c) for c in range(CHANNELS))
                     if self.report_positions else None)
        homing = 0
        for channel in self.homing:
            homing |= 1 << channel
        return Status(PROTOCOL_VERSION, self.firmware, flags, self.enabled, self.homed, homing,
                      round((self._clock() - self.started) * 1000), self.rx_crc_errors,
                      self.rx_bad_frames, positions)

    # --- time -----------------------------------------------------------------------------

    def advance(self, now: float | None = None) -> None:
        """Run homing, the watchdog and the motors up to now."""
        now = self._clock() if now is None else now
        for channel, done in list(self.homing.items()):
            if now >= done:
                del self.homing[channel]
                self.homed |= 1 << channel
                self.motors.place(channel, 0.0, 0.0)
                self._log({'event': 'homed', 'channel': channel})
        if (self.watchdog > 0 and self.enabled and not self.homing
                and now - self.last_frame > self.watchdog):
            self.watchdog_tripped = True
            self.motors.stop(list(range(CHANNELS)))
            self.enabled = 0
            self._log({'event': 'watchdog', 'silent_s': round(now - self.last_frame, 3)})
        substeps = int((now - self._model_time) / MODEL_DT)
        if substeps <= 0:
            return
        self._model_time += substeps * MODEL_DT
        substeps = min(substeps, 2000)  # after a stall, catch up at most 2 s
        moving = np.array([bool(self.enabled >> (c % CHANNELS) & 1)
                           and (c % CHANNELS) not in self.homing for c in range(2 * CHANNELS)])
        if not moving.any():
            return
        for _ in range(substeps):
            self.motors.step(moving)


class EmulatorServer:
    """A Firmware behind a pty, with fault injection; run() serves until stop is set."""

    def __init__(self, make_firmware: Callable[[], Firmware], *, link: str | None = None,
                 drop: float = 0.0, corrupt: float = 0.0, seed: int | None = None,
                 log: Callable[[dict], None] | None = None,
                 announce: Callable[[str], None] | None = None) -> None:
        self.make_firmware = make_firmware
        self.firmware = make_firmware()
        self.link = Path(link) if link else None
        self.drop = drop
        self.corrupt = corrupt
        self.rng = random.Random(seed)
        self.log = log or (lambda event: None)
        self.announce = announce or (lambda path: None)
        self.muted = False
        self.master: int | None = None
        self.slave: int | None = None
        self.path: str | None = None
        self.decoder = FrameDecoder()
        self._last_byte_at = 0.0
        self.counts = {'dropped_rx': 0, 'dropped_tx': 0, 'corrupted_rx': 0, 'corrupted_tx': 0,
                       'overflow_tx': 0}

    # --- pty ------------------------------------------------------------------------------

    def open(self) -> str:
        """Open a fresh pty (and point the link at it); the slave's path."""
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self.decoder = FrameDecoder()
        if self.link is not None:
            temporary = self.link.with_name(self.link.name + '.new')
            with contextlib.suppress(FileNotFoundError):
                temporary.unlink()
            temporary.symlink_to(self.path)
            temporary.replace(self.link)  # atomic: a reader never sees no link mid-swap
        self.log({'event': 'open', 'path': self.path})
        self.announce(self.path)
        return self.path

    def vanish(self) -> None:
        """Close the pty like an unplugged device: the other side reads EIO."""
        if self.master is None:
            return
        if self.link is not None:
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.master = self.slave = None
        self.log({'event': 'vanish', 'path': self.path})

    def reappear(self) -> str:
        """A rebooted microcontroller on a fresh pty."""
        self.firmware = self.make_firmware()
        return self.open()

    def close(self) -> None:
        self.vanish()

    # --- serving --------------------------------------------------------------------------

    def toggle_mute(self) -> None:
        self.muted = not self.muted
        self.log({'event': 'mute' if self.muted else 'unmute'})

    def serve_once(self, timeout: float) -> None:
        """Wait up to timeout for input, answer it, run the motors."""
        if self.master is None:
            time.sleep(timeout)
            return
        readable, _, _ = select.select([self.master], [], [], timeout)
        if readable:
            try:
                data = os.read(self.master, 4096)
            except (BlockingIOError, InterruptedError):
                data = b''
            except OSError:  # EIO: nobody has the slave open; our own slave fd prevents it
                data = b''
            if data:
                self._received(data)
        self.firmware.advance()

    def _received(self, data: bytes) -> None:
        now = time.monotonic()
        if self.decoder.pending and now - self._last_byte_at > PARTIAL_FRAME_TIMEOUT:
            self.decoder.reset()  # the rest of that frame is not coming
        self._last_byte_at = now
        frames = self.decoder.feed(data)
        if self.muted:
            return
        for frame in frames:
            if self.drop and self.rng.random() < self.drop:
                self.counts['dropped_rx'] += 1
                self.log({'event': 'fault', 'kind': 'drop_rx', 'type': frame.type})
                continue
            if self.corrupt and self.rng.random() < self.corrupt:
                # Damaged on the way in: the firmware's CRC check throws it away.
                self.counts['corrupted_rx'] += 1
                self.log({'event': 'fault', 'kind': 'corrupt_rx', 'type': frame.type})
                continue
            reply = self.firmware.handle(frame)
            self._send(reply)
        self.firmware.rx_crc_errors = self.decoder.stats.crc_errors + self.counts['corrupted_rx']

    def _send(self, data: bytes) -> None:
        if self.drop and self.rng.random() < self.drop:
            self.counts['dropped_tx'] += 1
            self.log({'event': 'fault', 'kind': 'drop_tx'})
            return
        if self.corrupt and self.rng.random() < self.corrupt:
            damaged = bytearray(data)
            index = self.rng.randrange(1, len(damaged))
            damaged[index] ^= 1 << self.rng.randrange(8)
            data = bytes(damaged)
            self.counts['corrupted_tx'] += 1
            self.log({'event': 'fault', 'kind': 'corrupt_tx', 'byte': index})
        try:
            os.write(self.master, data)
        except (BlockingIOError, OSError):  # nobody reads the other side: the buffer is full
            self.counts['overflow_tx'] += 1


# --- command line -------------------------------------------------------------------------


def _version(text: str) -> tuple[int, int, int]:
    parts = [int(part) for part in text.split('.')]
    if len(parts) != 3 or not all(0 <= part <= 255 for part in parts):
        raise argparse.ArgumentTypeError(f'expected MAJOR.MINOR.PATCH, got {text!r}')
    return tuple(parts)


def _probability(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f'a probability is within [0, 1], not {value}')
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--link', metavar='PATH',
                        help='create a symlink PATH to the pty (replaced on reappear)')
    parser.add_argument('--log', metavar='FILE', help='write events as JSON lines to FILE')
    parser.add_argument('--positions', action='store_true',
                        help='report measured positions in STATUS (later firmware)')
    parser.add_argument('--firmware', type=_version, default=FIRMWARE, metavar='X.Y.Z',
                        help='firmware version to report (default %(default)s)')
    parser.add_argument('--homed', action='store_true', help='start with every channel homed')
    parser.add_argument('--homing-time', type=float, default=0.5, metavar='S',
                        help='seconds a HOME takes (default %(default)s)')
    parser.add_argument('--drop', type=_probability, default=0.0, metavar='P',
                        help='drop each received frame and each reply with probability P')
    parser.add_argument('--corrupt', type=_probability, default=0.0, metavar='P',
                        help='damage each frame, received or sent, with probability P (a '
                             'received one fails the CRC; a reply gets a flipped bit)')
    parser.add_argument('--seed', type=int, default=None, help='seed of the fault injection')
    parser.add_argument('--mute-after', type=float, default=None, metavar='S',
                        help='stop answering after S seconds (SIGUSR1 toggles muting)')
    parser.add_argument('--mute-for', type=float, default=None, metavar='S',
                        help='answer again S seconds after muting (default: never)')
    parser.add_argument('--vanish-after', type=float, default=None, metavar='S',
                        help='close the pty after S seconds (SIGUSR2 does so at once)')
    parser.add_argument('--reappear-after', type=float, default=None, metavar='S',
                        help='S seconds after vanishing, open a fresh pty as a rebooted '
                             'device (default: exit)')
    parser.add_argument('--quiet', action='store_true', help='no event log on stderr')


def run(args: argparse.Namespace) -> int:
    log_file = open(args.log, 'a', buffering=1) if args.log else None  # noqa: SIM115
    start = time.monotonic()
    lock = threading.Lock()

    def log(event: dict) -> None:
        event = {'t': round(time.monotonic() - start, 4), **event}
        line = json.dumps(event)
        with lock:
            if log_file is not None:
                log_file.write(line + '\n')
            if not args.quiet and event.get('event') not in ('targets', 'fault'):
                print(f'mcu-emulator: {line}', file=sys.stderr, flush=True)

    def announce(path: str) -> None:
        print(path, flush=True)

    def make_firmware() -> Firmware:
        return Firmware(firmware=args.firmware, report_positions=args.positions,
                        homing_time=args.homing_time, start_homed=args.homed, log=log)

    server = EmulatorServer(make_firmware, link=args.link, drop=args.drop,
                            corrupt=args.corrupt, seed=args.seed, log=log, announce=announce)
    requests: list[str] = []
    stop = threading.Event()

    def on_signal(signum, frame) -> None:
        if signum == signal.SIGUSR1:
            requests.append('mute')
        elif signum == signal.SIGUSR2:
            requests.append('vanish')
        else:
            stop.set()

    for signum in (signal.SIGUSR1, signal.SIGUSR2, signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, on_signal)
    mute_at = start + args.mute_after if args.mute_after is not None else None
    unmute_at = None
    vanish_at = start + args.vanish_after if args.vanish_after is not None else None
    reappear_at = None
    server.open()
    try:
        while not stop.is_set():
            server.serve_once(0.002)
            now = time.monotonic()
            while requests:
                request = requests.pop(0)
                if request == 'mute':
                    server.toggle_mute()
                else:
                    vanish_at = now
            if mute_at is not None and now >= mute_at:
                mute_at = None
                if not server.muted:
                    server.toggle_mute()
                if args.mute_for is not None:
                    unmute_at = now + args.mute_for
            if unmute_at is not None and now >= unmute_at:
                unmute_at = None
                if server.muted:
                    server.toggle_mute()
            if vanish_at is not None and now >= vanish_at:
                vanish_at = None
                server.vanish()
                if args.reappear_after is None:
                    break
                reappear_at = now + args.reappear_after
            if reappear_at is not None and now >= reappear_at:
                reappear_at = None
                server.reappear()
    finally:
        server.close()
        log({'event': 'exit', **server.counts})
        if log_file is not None:
            log_file.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='mcu-emulator', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
