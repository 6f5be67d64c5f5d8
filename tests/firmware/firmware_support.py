"""The two implementations of the microcontroller side behind one interface, for the
firmware-in-the-loop scenarios: the Python emulator (`foosball mcu-emulator --link`, what
`python -m foosball_bridge.emulator` runs) and the C firmware in the simavr harness
(firmware/build/foosball_sim, the contract in firmware/README.md). Both put a pty behind a
symlink that bridge_node or a SerialLink opens. Also: Host, a SerialLink with the handshake
and request helpers the protocol-level scenarios use, and the `device` fixture.

No ROS here: tests that start bridge_node get their ROS fixtures from tests/conftest.py.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT, wait_until
from pinlog import AXES, StepEvents, read_pin_log, step_events

from foosball_bridge.calibration import HardwareConfig, load_hardware
from foosball_bridge.link import LinkEvent, LinkState, Reply, SerialLink, open_serial
from foosball_bridge.protocol import (
    CHANNELS,
    AxisLimits,
    Configure,
    Enable,
    Heartbeat,
    Hello,
    Home,
    Message,
    Nack,
    SetTargets,
    Status,
)

FIRMWARE_BUILD = REPO_ROOT / 'firmware' / 'build'
SIM = FIRMWARE_BUILD / 'foosball_sim'
ELF = FIRMWARE_BUILD / 'foosball_firmware.elf'
# The firmware is built from its own hardware description (slides at 400 steps per turn: the
# Mega cannot sustain config/hardware.yaml's 40 000 steps/s on 16 axes; firmware/README.md);
# the host must CONFIGURE it from the same file. The emulator takes the project's.
FIRMWARE_HARDWARE = REPO_ROOT / 'firmware' / 'config' / 'hardware.yaml'
PROJECT_HARDWARE = REPO_ROOT / 'config' / 'hardware.yaml'
ALL = (1 << CHANNELS) - 1
# Simulated seconds per wall second the harness is held to (foosball_sim --speed): slow enough
# that this 2-core machine keeps it with both cores busy with other work and the suite's two
# workers beside it (0.5 fell to 0.38 x so; firmware/README.md: the simulation alone runs
# several times real time), so that every host-side rate and timeout, divided by it, reaches
# the firmware as the protocol's in the firmware's own time. FOOSBALL_SIM_SPEED overrides it
# (e.g. to measure what a machine keeps).
SIM_SPEED = float(os.environ.get('FOOSBALL_SIM_SPEED', '0.25'))
# The share of a run's wall time the harness may fall behind before the run counts as
# distorted (it catches up stalls under 50 ms; longer ones count as lag).
KEPT_UP_SHARE = 0.05


def generated_constant(name: str) -> int:
    """A number #defined in the firmware's generated hardware.h (e.g. HW_INDEX_WIDTH)."""
    import re

    text = (FIRMWARE_BUILD / 'generated' / 'hardware.h').read_text()
    match = re.search(rf'^#define {name} (-?\d+)[UL]*\b', text, re.MULTILINE)
    assert match, f'{name} not in hardware.h'
    return int(match.group(1))


def firmware_missing_reason() -> str | None:
    """Why the firmware cannot run here (None: it can)."""
    for path in (SIM, ELF):
        if not path.exists():
            return (f'{path.relative_to(REPO_ROOT)} is not built (needs gcc-avr, avr-libc, '
                    'simavr, libsimavr-dev: `bash scripts/setup.sh` installs and builds them)')
    return None


def require_firmware() -> None:
    """Skip without the built harness, except under CI=true where setup has installed the
    tools: there a missing harness is a failure, not a reason to skip."""
    reason = firmware_missing_reason()
    if reason is None:
        return
    if os.environ.get('CI', '').lower() == 'true':
        pytest.fail(f'CI=true but {reason}')
    pytest.skip(reason)


# --- the devices ------------------------------------------------------------------------------


class Device:
    """One microcontroller implementation behind a pty (the symlink `link`)."""

    kind: str
    link: Path
    process: subprocess.Popen
    hardware_config: Path  # what bridge_node and the scenarios CONFIGURE this device from
    speed = 1.0  # the device's seconds per wall second (the emulator runs on the wall clock)

    def wall(self, seconds: float) -> float:
        """Wall seconds that are `seconds` of the device's own time."""
        return seconds / self.speed

    def hardware(self) -> HardwareConfig:
        return load_hardware(self.hardware_config)

    def alive(self) -> bool:
        return self.process.poll() is None

    def close(self) -> None:
        """End the process (SIGTERM, then SIGKILL after 10 s) and close its stderr file."""
        if self.alive():
            self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self._stderr.close()

    def output(self) -> str:
        """What the process wrote to stderr so far."""
        self._stderr.seek(0)
        return self._stderr.read()


class EmulatorDevice(Device):
    """foosball_bridge.emulator as a process, reporting positions (--positions), logging its
    commands as JSON lines."""

    kind = 'emulator'
    hardware_config = PROJECT_HARDWARE

    def __init__(self, tmp_path: Path, *options: str) -> None:
        self.link = tmp_path / 'emulator.tty'
        self.log = tmp_path / 'emulator.jsonl'
        self._stderr = open(tmp_path / 'emulator.stderr', 'w+')  # noqa: SIM115
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'foosball_bridge.emulator', '--link', str(self.link),
             '--log', str(self.log), '--quiet', '--positions', '--homing-time', '0.2',
             '--seed', '3', *options],
            stdout=subprocess.DEVNULL, stderr=self._stderr, text=True)
        wait_until(lambda: self.link.exists() or not self.alive(), 20,
                   describe=lambda: 'the emulator made no pty')
        assert self.alive(), self.output()

    def events(self, kind: str | None = None) -> list[dict]:
        if not self.log.exists():
            return []
        events = [json.loads(line) for line in self.log.read_text().splitlines() if line]
        return [e for e in events if kind is None or e['event'] == kind]



class FirmwareDevice(Device):
    """The firmware ELF in the simavr harness, recording its pins; commands over stdin."""

    kind = 'firmware'
    hardware_config = FIRMWARE_HARDWARE

    def __init__(self, tmp_path: Path, *, bounce_us: int = 0, speed: float = SIM_SPEED,
                 start: list[int] | None = None) -> None:
        self.speed = speed
        self.link = tmp_path / 'firmware.tty'
        self.pins = tmp_path / 'pins.bin'
        self._stderr = open(tmp_path / 'harness.stderr', 'w+')  # noqa: SIM115
        # The harness' default start, written out: slides at their centre, spins 1000 steps
        # past an index.
        self.start = start or ([r.slide.zero_offset for r in self.hardware().rods]
                               + [1000] * CHANNELS)
        # True positions where the firmware counts step 0: the slides' home switch is at 0
        # (the contract); the spins' index edge is found by Host.park().
        self.zero = [0] * AXES
        self.homed_positions: list[int] = []  # true positions when homing completed
        self.homed_ns = 0  # simulated time of that
        args = [str(SIM), '--firmware', str(ELF), '--link', str(self.link),
                '--pins-log', str(self.pins), '--speed', str(speed),
                '--bounce-us', str(bounce_us), '--start', ','.join(map(str, self.start))]
        self.process = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        stderr=self._stderr, text=True, bufsize=1)
        ready = self._line(20)
        assert ready.startswith('READY '), f'harness said {ready!r}: {self.output()}'
        self.slave = ready.split(' ', 1)[1]
        self.started = (time.monotonic(), *self.sim_time())  # (wall s, simulated ns, lag ns)
        wait_until(lambda: self.link.exists(), 5, describe=lambda: 'no --link symlink')

    def _line(self, timeout: float) -> str:
        readable, _, _ = select.select([self.process.stdout], [], [], timeout)
        assert readable, f'harness silent for {timeout} s: {self.output()}'
        line = self.process.stdout.readline()
        assert line, f'harness exited ({self.process.poll()}): {self.output()}'
        return line.strip()

    def command(self, line: str, timeout: float = 5.0) -> str:
        """One harness command and its one-line answer."""
        assert self.alive(), self.output()
        self.process.stdin.write(line + '\n')
        self.process.stdin.flush()
        return self._line(timeout)

    def positions(self) -> tuple[int, list[int]]:
        """(simulated ns, the 16 true positions of the harness' motor model)."""
        words = self.command('position').split()
        assert words[0] == 'POSITION' and len(words) == 2 + AXES, words
        return int(words[1]), [int(w) for w in words[2:]]

    def sim_time(self) -> tuple[int, int]:
        """(simulated ns, lag ns behind the wall clock)."""
        words = self.command('time').split()
        assert words[0] == 'TIME', words
        return int(words[1]), int(words[2])

    def assert_kept_up(self, since: tuple[float, int, int] | None = None) -> None:
        """Fail unless the simulation kept to its --speed since `since` (a (wall, sim_ns,
        lag_ns) mark; default: its start): a lagging harness shows the firmware a host that
        is faster than the protocol's, and no check judged on it would mean anything."""
        wall0, sim0, lag0 = since or self.started
        sim_ns, lag_ns = self.sim_time()
        wall = time.monotonic() - wall0
        lag = (lag_ns - lag0) * 1e-9
        assert lag <= KEPT_UP_SHARE * wall, (
            f'the simulation could not keep --speed {self.speed:g}: {lag * 1e3:.0f} ms behind '
            f'in {wall:.1f} s of wall time ({(sim_ns - sim0) * 1e-9:.2f} s simulated, '
            f'{(sim_ns - sim0) * 1e-9 / wall:.3f} x); this machine is too busy for it '
            '(FOOSBALL_SIM_SPEED lower)')

    def mark_time(self) -> tuple[float, int, int]:
        """(wall s, simulated ns, lag ns) now, for assert_kept_up."""
        return (time.monotonic(), *self.sim_time())

    def set_estop(self, pressed: bool) -> None:
        assert self.command(f'estop {int(pressed)}') == 'OK'

    def set_bounce(self, microseconds: int) -> None:
        assert self.command(f'bounce {microseconds}') == 'OK'

    def records(self) -> np.ndarray:
        return read_pin_log(self.pins)

    def steps(self) -> list[StepEvents]:
        return step_events(self.records())

    def close(self) -> None:
        """`quit` first (the harness flushes its pin log and exits), then as any device."""
        if self.alive():
            with contextlib.suppress(OSError, ValueError):
                self.process.stdin.write('quit\n')
                self.process.stdin.flush()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout=5)
        super().close()


def start_device(kind: str, tmp_path: Path, **options) -> Device:
    """A fresh device of `kind` ('emulator' or 'firmware'). Options: bounce_us (firmware;
    the emulator has no switches and ignores it), speed (firmware: --speed), emulator_args."""
    if kind == 'emulator':
        return EmulatorDevice(tmp_path, *options.get('emulator_args', ()))
    require_firmware()
    return FirmwareDevice(tmp_path, bounce_us=options.get('bounce_us', 0),
                          speed=options.get('speed', SIM_SPEED))


# Fixtures (a test module imports them by these names; the fixtures' own names are the
# `name=` ones): device_kind, make_device, device.


@pytest.fixture(name='device_kind', params=[
    'emulator', pytest.param('firmware', marks=pytest.mark.slow)])
def device_kind_fixture(request) -> str:
    """'emulator' or 'firmware': the scenario runs against each."""
    if request.param == 'firmware':
        require_firmware()
    return request.param


@pytest.fixture(name='make_device')
def make_device_fixture(device_kind: str, tmp_path: Path) -> Iterator:
    """Start the parametrised device with options (see start_device); stopped at the end."""
    started: list[Device] = []

    def make(**options) -> Device:
        device = start_device(device_kind, tmp_path, **options)
        started.append(device)
        return device

    yield make
    for device in started:
        device.close()


@pytest.fixture(name='device')
def device_fixture(make_device) -> Device:
    """The parametrised device with default options."""
    return make_device()


# --- the host side ----------------------------------------------------------------------------


class Host:
    """The table computer's SerialLink on a device's pty, plus raw writes for the byte-level
    scenarios (through the same port, while no request is being written)."""

    def __init__(self, device: Device, *, watchdog_ms: int = 0,
                 reply_timeout: float = 0.5) -> None:
        """`reply_timeout` and every wait below are in the device's time (wall / speed)."""
        self.device = device
        self.handle = None
        self.link = SerialLink(str(device.link), 1_000_000, Hello(1, watchdog_ms),
                               reply_timeout=device.wall(reply_timeout), backoff_min=0.05,
                               backoff_max=0.2, opener=self._open)
        self.hello_status: Status | None = None
        self.replies: list[Reply] = []  # every reply polled, in order
        self.link.start()
        wait_until(lambda: self._poll() or self.link.state == LinkState.UP, 20,
                   describe=lambda: f'link {self.link.stats()}, device: {device.output()}')
        self._poll()

    def _open(self, port: str, baud: int, write_timeout: float):
        self.handle = open_serial(port, baud, write_timeout)
        return self.handle

    def _poll(self) -> bool:
        for item in self.link.poll():
            if isinstance(item, LinkEvent):
                if item.up:
                    self.hello_status = item.status
            else:
                self.replies.append(item)
        return False

    def close(self) -> None:
        self.link.close()

    def request(self, message: Message, timeout: float = 2.0) -> Message:
        """Send a request and return its reply (fails without one)."""
        reply = self.link.send_and_wait(message, self.device.wall(timeout))
        assert reply is not None, (f'no reply to {message} within {timeout} s (device time) '
                                   f'({self.link.stats()}); device: {self.device.output()}')
        self._poll()
        return reply.message

    def status(self) -> Status:
        status = self.request(Heartbeat())
        assert isinstance(status, Status), status
        return status

    def raw(self, data: bytes) -> None:
        """Bytes straight onto the wire (garbage, damaged or partial frames)."""
        self.handle.write(data)
        self.handle.flush()

    def mark(self) -> int:
        """A bookmark in the replies, for new_replies()."""
        self._poll()
        return len(self.replies)

    def new_replies(self, mark: int, expect: int, timeout: float = 1.0,
                    grace: float = 0.05) -> list[Reply]:
        """The replies that arrived since `mark` (for frames written raw: nothing else is in
        flight then, so they answer those): waits until `expect` are there or `timeout`
        passes, then `grace` more for any unexpected extra one (the device's time)."""
        deadline = time.monotonic() + self.device.wall(timeout)
        while len(self.replies) - mark < expect and time.monotonic() < deadline:
            time.sleep(0.005)
            self._poll()
        time.sleep(self.device.wall(grace))
        self._poll()
        return self.replies[mark:]

    # --- the set-up every motion scenario starts from ---------------------------------------

    def configure(self, limits: dict[int, tuple[AxisLimits, AxisLimits]]) -> None:
        for channel, (slide, spin) in limits.items():
            reply = self.request(Configure(channel, slide, spin))
            assert not isinstance(reply, Nack), (channel, reply)

    def home(self, mask: int = ALL, timeout: float = 30.0, send: bool = True) -> Status:
        """HOME the mask (unless already sent) and wait until STATUS says they are homed."""
        if send:
            reply = self.request(Home(mask))
            assert not isinstance(reply, Nack), reply
        statuses: list[Status] = []

        def done() -> bool:
            statuses.append(self.status())
            return statuses[-1].homed & mask == mask and not statuses[-1].homing & mask

        wait_until(done, self.device.wall(timeout), interval=0.05,
                   describe=lambda: f'{statuses[-1] if statuses else None}')
        if isinstance(self.device, FirmwareDevice):
            self.device.homed_positions = self.device.positions()[1]
        return statuses[-1]

    def park(self) -> None:
        """Slides to the low end of their range, spins to step 0, and wait for them; for the
        firmware this finds where its spins count 0 in the harness' true positions."""
        limits = configured_limits(self.device)
        reply = self.set_targets({c: (limits[c][0].minimum, 0) for c in range(CHANNELS)})
        assert not isinstance(reply, Nack), reply
        still = wait_still(self.device, self)
        if isinstance(self.device, FirmwareDevice):
            self.device.zero = [0] * CHANNELS + list(still[CHANNELS:])

    def enable(self, mask: int = ALL) -> None:
        reply = self.request(Enable(mask))
        assert not isinstance(reply, Nack), reply

    def set_targets(self, targets: dict[int, tuple[int, int]]) -> Message:
        return self.request(SetTargets(targets))


def configured_limits(device: Device) -> dict[int, tuple[AxisLimits, AxisLimits]]:
    """CONFIGURE's limits of every channel from the device's hardware description (what
    bridge_node sends)."""
    return {r.channel: (r.slide.limits_in_steps(), r.spin.limits_in_steps())
            for r in device.hardware().rods}


def axis_limits(limits: dict[int, tuple[AxisLimits, AxisLimits]], axis: int) -> AxisLimits:
    """The limits of axis 0-15 (0-7 slide channel 0-7, 8-15 spin)."""
    return limits[axis % CHANNELS][axis // CHANNELS]


def ready_host(device: Device, *, watchdog_ms: int = 0) -> Host:
    """A host that said HELLO, configured every channel from the device's hardware
    description, homed and enabled them all."""
    host = Host(device, watchdog_ms=watchdog_ms)
    host.configure(configured_limits(device))
    host.home()
    host.enable()
    host.park()
    return host


def device_positions(device: Device, host: Host | None) -> list[int]:
    """The 16 axes' step counts (emulator: its STATUS positions; firmware: the harness' true
    positions from where the firmware counts 0)."""
    if isinstance(device, FirmwareDevice):
        return [p - z for p, z in zip(device.positions()[1], device.zero, strict=True)]
    assert host is not None
    status = host.status()
    assert status.positions is not None, 'the emulator runs with --positions'
    return [p[0] for p in status.positions] + [p[1] for p in status.positions]


def device_sleep(device: Device, seconds: float) -> None:
    """Let `seconds` of the device's own time pass: simulated time for the firmware (simavr
    on a shared machine runs slower than the wall clock, and the stops and the watchdog are
    judged in its time), the wall clock for the emulator."""
    if not isinstance(device, FirmwareDevice):
        time.sleep(seconds)
        return
    start = device.sim_time()[0]
    while device.sim_time()[0] - start < seconds * 1e9:
        time.sleep(0.005)


def wait_still(device: Device, host: Host, timeout: float = 10.0) -> list[int]:
    """Wait until the device's positions stop changing (0.1 s of its time apart; `timeout` in
    its time too); returns them."""
    seen = [device_positions(device, host)]

    def still() -> bool:
        device_sleep(device, 0.1)
        if isinstance(device, FirmwareDevice):
            host.status()  # a host keeps its watchdog fed while it waits
        seen.append(device_positions(device, host))
        return seen[-1] == seen[-2]

    wait_until(still, device.wall(timeout), interval=0, describe=lambda: f'{seen[-2:]}')
    return seen[-1]
