"""The serial link and the bridge's control logic against the emulator over a real pty.

The emulator runs in a thread of the test that owns the pty's master side; the link opens the
slave device with pyserial exactly as on the table. No ROS here (see test_bridge_node.py).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from conftest import wait_until

from foosball_bridge.calibration import load_hardware
from foosball_bridge.controller import BridgeController, BridgeSettings, TeamState
from foosball_bridge.emulator import EmulatorServer, Firmware
from foosball_bridge.link import LinkEvent, LinkState, Reply, SerialLink, open_serial
from foosball_bridge.protocol import Heartbeat, Hello, Status
from foosball_core.table import Team
from foosball_core.types import RodTargets


class EmulatorThread:
    """An EmulatorServer served from a thread; faults are requested, the thread applies them."""

    def __init__(self, tmp_path, **options) -> None:
        self.events: list[dict] = []
        firmware_options = {key: options.pop(key) for key in ('report_positions', 'homing_time')
                            if key in options}
        self.server = EmulatorServer(
            lambda: Firmware(log=self.events.append, **firmware_options),
            link=str(tmp_path / 'tty'), log=self.events.append, seed=1, **options)
        self.link_path = str(tmp_path / 'tty')
        self._requests: list[Callable[[], None]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> EmulatorThread:
        self.server.open()
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5)
        self.server.close()

    def request(self, action: Callable[[], None]) -> None:
        self._requests.append(action)

    def _run(self) -> None:
        while not self._stop.is_set():
            while self._requests:
                self._requests.pop(0)()
            self.server.serve_once(0.002)


@pytest.fixture
def emulator(tmp_path) -> Iterator[Callable[..., EmulatorThread]]:
    started = []

    def start(**options) -> EmulatorThread:
        thread = EmulatorThread(tmp_path, **options).__enter__()
        started.append(thread)
        return thread

    yield start
    for thread in started:
        thread.__exit__()


@pytest.fixture
def make_link() -> Iterator[Callable[..., SerialLink]]:
    links = []

    def make(port: str, **options) -> SerialLink:
        options = {'reply_timeout': 0.2, 'backoff_min': 0.05, 'backoff_max': 0.2, **options}
        link = SerialLink(port, 921600, Hello(watchdog_ms=1000), **options)
        link.start()
        links.append(link)
        return link

    yield make
    for link in links:
        link.close()


def wait_for(condition, timeout: float = 10.0, **options) -> None:
    """wait_until with this file's default timeout (ten seconds: ample under load)."""
    wait_until(condition, timeout, **options)


def test_the_link_greets_the_firmware_and_measures_the_round_trip(emulator, make_link):
    emu = emulator()
    link = make_link(emu.link_path)
    items: list = []
    wait_for(lambda: items.extend(link.poll()) or any(
        isinstance(i, LinkEvent) and i.up for i in items))
    up = next(i for i in items if isinstance(i, LinkEvent))
    assert up.status.firmware_text == '1.0.0'
    assert link.send(Heartbeat()) is not None
    wait_for(lambda: items.extend(link.poll()) or sum(isinstance(i, Reply) for i in items) >= 2)
    reply = [i for i in items if isinstance(i, Reply)][-1]
    assert isinstance(reply.message, Status) and reply.rtt is not None and reply.rtt < 1.0
    stats = link.stats()
    assert stats.state == LinkState.UP and stats.frames_sent == stats.frames_received == 2
    assert 0 < stats.rtt_mean < 1.0


def test_a_frame_is_written_in_order_before_send_returns(emulator, make_link):
    """send() writes from the caller's thread: no wait for the I/O thread, frames in order."""
    emu = emulator()
    link = make_link(emu.link_path)
    wait_for(lambda: link.stats().state == LinkState.UP)
    indexes = [link.send(Heartbeat()) for _ in range(20)]
    written = [link.written_at(index) for index in indexes]
    assert None not in written, written
    assert written == sorted(written)


def test_a_missing_device_is_retried_with_growing_back_off(tmp_path, make_link):
    attempts: list[float] = []

    def opener(port: str, baud: int, write_timeout: float):
        attempts.append(time.monotonic())
        return open_serial(port, baud, write_timeout)

    link = make_link(str(tmp_path / 'nothing'), backoff_min=0.02, backoff_max=0.16,
                     opener=opener)
    wait_for(lambda: len(attempts) >= 5)  # the back-off has reached its cap and stayed there
    stats = link.stats()
    assert stats.state == LinkState.DOWN and 'cannot open' in stats.last_error
    assert link.send(Heartbeat()) is None  # nothing is queued while down
    # 0.02 + 0.04 + 0.08 + 0.16 + 0.16 ...: a handful of attempts, not hundreds.
    assert link._backoff == 0.16
    gaps = np.diff(attempts[:5])  # each wait at least the back-off scheduled
    assert (gaps >= np.array([0.02, 0.04, 0.08, 0.16]) - 1e-3).all(), gaps


def test_a_vanished_device_is_reconnected(emulator, make_link):
    emu = emulator()
    link = make_link(emu.link_path)
    wait_for(lambda: link.state == LinkState.UP)
    emu.request(emu.server.vanish)
    events: list = []
    wait_for(lambda: events.extend(i for i in link.poll() if isinstance(i, LinkEvent))
             or any(not e.up for e in events))
    assert link.state != LinkState.UP
    emu.request(emu.server.reappear)
    wait_for(lambda: link.state == LinkState.UP)
    stats = link.stats()
    assert stats.connects == 2 and stats.disconnects == 1


def test_a_silent_device_is_detected_and_the_link_resumes(emulator, make_link):
    emu = emulator()
    link = make_link(emu.link_path)
    wait_for(lambda: link.state == LinkState.UP)
    emu.request(emu.server.toggle_mute)
    wait_for(lambda: link.state != LinkState.UP, step=lambda: link.send(Heartbeat()))
    assert 'stopped answering' in link.stats().last_error
    wait_for(lambda: 'no answer to HELLO' in link.stats().last_error)  # unanswered HELLOs
    emu.request(emu.server.toggle_mute)
    wait_for(lambda: link.state == LinkState.UP)
    assert link.stats().connects == 2


def test_corrupted_replies_are_counted_and_the_link_stays_up(emulator, make_link):
    emu = emulator(corrupt=0.3, drop=0.05)
    link = make_link(emu.link_path, reply_timeout=0.5)
    wait_for(lambda: link.state == LinkState.UP)
    replies = []
    for _ in range(150):
        link.send(Heartbeat())
        time.sleep(0.005)
        replies += [i for i in link.poll() if isinstance(i, Reply)]
    # Every request answered or timed out (reply_timeout), or the link dropped them all.
    wait_for(lambda: not link._pending and not link._outbound)
    replies += [i for i in link.poll() if isinstance(i, Reply)]
    stats = link.stats()
    assert stats.crc_errors + stats.bad_frames > 10
    assert stats.reply_timeouts > 10
    assert len(replies) > 50 and all(isinstance(r.message, Status) for r in replies)
    assert link.state == LinkState.UP or stats.connects > 1


# --- the bridge's control logic over the pty ------------------------------------------------


def run_controller_until(controller: BridgeController, condition, before_tick=None,
                         timeout: float = 20.0, describe=None) -> None:
    """Tick the controller at its send rate (calling before_tick(now) first) until
    condition() holds."""

    def tick() -> None:
        now = time.monotonic()
        if before_tick is not None:
            before_tick(now)
        controller.tick(now)

    wait_until(condition, timeout, step=tick, interval=controller.dt, describe=describe)


def test_the_controller_homes_enables_streams_steps_then_holds_and_disables(emulator,
                                                                            make_link):
    emu = emulator(report_positions=True, homing_time=0.2)
    hardware = load_hardware().with_driven(['away'])
    link = make_link(emu.link_path)
    settings = BridgeSettings(send_rate=100.0, heartbeat_rate=20.0, target_timeout=0.3,
                              hold_timeout=0.3)
    reports = []
    controller = BridgeController(hardware, link, settings,
                                  lambda level, key, text: reports.append(text))
    targets = RodTargets(np.array([0.1, -0.05, 0.02, 9.0]), np.array([0.5, -0.3, 0.0, 1.0]))
    expected = hardware.targets_to_steps(Team.AWAY, targets)
    away_measured = [0.1, -0.05, 0.02, 0.1275]

    def at_the_targets() -> bool:
        firmware = emu.server.firmware
        position, _, source = controller.joint_state(time.monotonic())
        return (firmware.homed == 0xF0 and firmware.enabled == 0xF0
                and all(firmware.motors.steps(c) == steps for c, steps in expected.items())
                and source == 'measured'
                and np.allclose(position[Team.AWAY, :4], away_measured, rtol=0, atol=1e-4))

    run_controller_until(controller, at_the_targets,
                         lambda now: controller.set_targets(Team.AWAY, targets, now),
                         describe=lambda: (emu.server.firmware.homed,
                                           emu.server.firmware.enabled, reports[-3:]))
    firmware = emu.server.firmware
    assert firmware.homed == 0xF0 and firmware.enabled == 0xF0
    assert expected[4] == (4650, -255)
    for channel, steps in expected.items():
        assert firmware.motors.steps(channel) == steps
    assert expected[7][0] == 100  # the attack rod's 9 m clamped to its travel
    position, _, source = controller.joint_state(time.monotonic())
    assert source == 'measured'
    np.testing.assert_allclose(position[Team.AWAY, :4], away_measured, atol=1e-4)
    assert controller.set_targets(Team.HOME, targets, time.monotonic()) is False

    away = controller.teams[Team.AWAY]
    run_controller_until(controller, lambda: away.state != TeamState.ACTIVE)  # stale: hold
    assert away.state == TeamState.HOLDING
    assert firmware.enabled == 0xF0
    run_controller_until(controller, lambda: away.state != TeamState.HOLDING)  # still stale
    assert away.state == TeamState.DISABLED
    run_controller_until(controller, lambda: firmware.enabled == 0)  # disabled
    assert any('holding' in r for r in reports) and any('disabling' in r for r in reports)

    assert controller.emergency_stop()
    assert firmware.estop


def test_the_controller_sets_the_firmware_up_through_a_lossy_link(emulator, make_link):
    """Lost ENABLE/HOME/CONFIGURE frames or acknowledgements are sent again."""
    emu = emulator(corrupt=0.25, drop=0.1, homing_time=0.1)
    hardware = load_hardware().with_driven(['home_goalkeeper'])
    link = make_link(emu.link_path, reply_timeout=0.3)
    controller = BridgeController(hardware, link, BridgeSettings(
        send_rate=100.0, heartbeat_rate=20.0, target_timeout=5.0, command_timeout=0.1))
    targets = RodTargets(np.array([0.2, 0.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0, 0.0]))

    def firmware() -> Firmware:
        return emu.server.firmware

    expected = hardware.targets_to_steps(Team.HOME, targets)[0]
    run_controller_until(
        controller, lambda: (firmware().homed & 1 and firmware().enabled == 1
                             and firmware().motors.steps(0) == expected),
        lambda now: controller.set_targets(Team.HOME, targets, now),
        describe=lambda: (firmware().homed, firmware().enabled))
    assert firmware().motors.limits[0].maximum == hardware.rods[0].slide.limits_in_steps().maximum
    assert emu.server.counts['corrupted_tx'] + emu.server.counts['dropped_rx'] > 0
