"""The bridge's control logic without ROS: rod targets in, frames to the microcontroller out.

BridgeController clamps each team's targets to the hardware limits, moves a setpoint towards
them under the speed and acceleration limits and streams it as SET_TARGETS frames; it sets the
firmware up after every (re)connect (limits, homing, enabling, commands resent until
acknowledged), holds the rods on stale targets and disables the motors after `hold_timeout`
more, and reports what it does. bridge_node's timers drive it with the time, so tests run it
against the emulator without a ROS graph.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from foosball_bridge.calibration import HardwareConfig
from foosball_bridge.link import LinkEvent, LinkState, Reply, SerialLink
from foosball_bridge.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Configure,
    Enable,
    ErrorCode,
    EStop,
    Heartbeat,
    Home,
    MsgType,
    Nack,
    SetTargets,
    Status,
    StatusFlags,
    channels_of,
)
from foosball_core.joints import JointController
from foosball_core.table import ROD_COUNT, Team
from foosball_core.types import RodTargets

OK, WARN, ERROR = 0, 1, 2  # report levels (bridge_node maps them to diagnostic levels)


class TeamState(StrEnum):
    IDLE = 'idle'  # no targets yet: motors disabled
    ACTIVE = 'active'  # fresh targets: following them
    HOLDING = 'holding'  # targets older than target_timeout: rods held where they were
    DISABLED = 'disabled'  # stale for hold_timeout more: motors disabled


@dataclass
class BridgeSettings:
    send_rate: float = 120.0  # Hz, SET_TARGETS frames (and setpoint steps)
    heartbeat_rate: float = 10.0  # Hz, HEARTBEAT frames (STATUS replies)
    target_timeout: float = 0.25  # s after the last valid targets before the rods hold
    hold_timeout: float = 1.0  # s of holding before the motors are disabled
    home_on_connect: bool = True  # home driven channels the firmware reports not homed
    homing_timeout: float = 30.0  # s a HOME may take
    use_measured: bool = True  # publish the firmware's measured positions when it has them
    command_timeout: float = 0.25  # s before an unacknowledged ENABLE/HOME/CONFIGURE is resent


@dataclass
class _Team:
    state: TeamState = TeamState.IDLE
    received: float | None = None  # when the last valid targets arrived
    targets: np.ndarray | None = None  # (8,) clamped joint targets
    hold: np.ndarray | None = None  # (8,) where the rods are held
    unsent: object = None  # what the latest targets came with (set_targets' `origin`) until
    # a SET_TARGETS frame carries them


@dataclass
class _Command:
    """A state-changing request (ENABLE, HOME, CONFIGURE) awaiting its acknowledgement."""

    message: object
    index: int
    sent_at: float
    attempts: int = 1


Report = Callable[[int, str, str], None]  # (level, throttle key, text)


class BridgeController:
    """Targets in, frames out: the bridge's logic without ROS. Call tick() at send_rate."""

    def __init__(self, hardware: HardwareConfig, link: SerialLink, settings: BridgeSettings,
                 report: Report | None = None) -> None:
        self.hw = hardware
        self.link = link
        self.settings = settings
        self.report = report or (lambda level, key, text: None)
        self.dt = 1.0 / settings.send_rate
        shape = (2, 2 * ROD_COUNT)
        self.position = np.zeros(shape)  # commanded estimate (the setpoint streamed)
        self.velocity = np.zeros(shape)
        self.target = np.zeros(shape)
        self._low = hardware.joint_array('minimum')
        self._high = hardware.joint_array('maximum')
        self._controller = JointController(hardware.joint_array('max_speed'),
                                           hardware.joint_array('max_acceleration'), self.dt)
        self._rod_mask = {r.channel: self._joints_of([r]) for r in hardware.rods}
        self.teams = {team: _Team() for team in hardware.driven_teams}
        self.status: Status | None = None
        self.status_at = -math.inf
        self.measured: np.ndarray | None = None  # (2, 8) from the last STATUS with positions
        self.measured_velocity = np.zeros(shape)
        self.measured_mask = np.zeros(shape, dtype=bool)  # joints of the homed channels
        self.measured_at = -math.inf
        self.nacks: dict[str, int] = {}
        self.rejected_targets = 0
        # (request index, team, origin) of the SET_TARGETS frames that first carried a team's
        # targets: when a command for an answer left (bridge_node's echo_commands)
        self.sent: deque[tuple[int, Team, object]] = deque(maxlen=64)
        self._sent_enable: int | None = None  # mask of the last ENABLE; None: send again
        self._enable_index = 0  # link request index of that ENABLE
        self._homing = 0  # channels we asked to home and that have not finished
        self._home_index = 0
        self._home_deadline = math.inf
        self._setup_pending = False
        self._last_uptime: int | None = None
        self._setup_status: Status | None = None
        self._commands: dict[str, _Command] = {}  # by purpose: 'enable', 'home', 'configure 4'
        self._next_heartbeat = -math.inf
        self._stopped = False

    def _joints_of(self, rods) -> np.ndarray:
        mask = np.zeros((2, 2 * ROD_COUNT), dtype=bool)
        for r in rods:
            mask[r.team, r.rod] = mask[r.team, ROD_COUNT + r.rod] = True
        return mask

    def _channels_mask(self, channels: int) -> np.ndarray:
        mask = np.zeros((2, 2 * ROD_COUNT), dtype=bool)
        for channel in channels_of(channels):
            mask |= self._rod_mask[channel]
        return mask

    # --- inputs ---------------------------------------------------------------------------

    def set_targets(self, team: Team, targets: RodTargets, now: float,
                    origin: object = None) -> bool:
        """Accept a team's validated targets (clamped to the hardware limits); False if the
        team has no driven rods (the targets are ignored). `origin` (the message, say) is
        handed back in `sent` with the request index of the first SET_TARGETS frame that
        carries these targets."""
        entry = self.teams.get(team)
        if entry is None:
            return False
        entry.targets = self.hw.clamp_targets(team, targets)
        entry.received = now
        entry.unsent = origin
        return True

    def request_home(self, now: float) -> str:
        """Home every driven channel (the ~/home service)."""
        if self.link.state != LinkState.UP:
            return f'link is {self.link.state.value}: cannot home now'
        self._home(self.hw.driven_mask, now)
        return f'homing channels {channels_of(self.hw.driven_mask)}'

    def stop(self) -> None:
        """Send nothing more (shutdown)."""
        self._stopped = True

    def emergency_stop(self, timeout: float = 0.15, attempts: int = 3) -> bool:
        """Stop every motor (ESTOP), sent until acknowledged (a few tries); no frame follows."""
        self._stopped = True
        for _ in range(attempts):
            reply = self.link.send_and_wait(EStop(), timeout)
            if reply is not None and isinstance(reply.message, Ack):
                return True
            if self.link.state != LinkState.UP:
                break
        return False

    # --- the control tick -----------------------------------------------------------------

    def tick(self, now: float, dt: float | None = None) -> None:
        """One control step: replies, team states, commands, the setpoints moved by one
        period towards the targets (by `dt` seconds when shorter: a tick brought forward by
        fresh targets keeps the speed and acceleration limits) and their SET_TARGETS frame."""
        if self._stopped:
            return
        for item in self.link.poll():
            if isinstance(item, LinkEvent):
                self._on_link_event(item, now)
            else:
                self._on_reply(item, now)
        self._update_teams(now)
        if self.link.state != LinkState.UP:
            self.velocity[:] = 0.0
            return
        if self._setup_pending:
            self._setup(now)
        self._retry_commands(now)
        if self._homing and now > self._home_deadline:
            self.report(ERROR, 'homing', f'homing of channels {channels_of(self._homing)} did '
                                         f'not finish within {self.settings.homing_timeout:g} s')
            self._homing = 0
        moving_channels = 0
        if not self._homing:
            desired = self._desired_enable()
            if desired != self._sent_enable:
                self._enable(desired, now)
            moving_channels = desired
        self._step_setpoints(moving_channels, dt)
        if moving_channels:
            low, high = self._low, self._high
            setpoint = np.clip(self.position, low, high)
            rods = [r for r in self.hw.driven_rods if moving_channels >> r.channel & 1]
            index = self.link.send(SetTargets(self.hw.joints_to_steps(setpoint, rods)))
            for team, entry in self.teams.items():
                if (index is not None and entry.unsent is not None
                        and entry.state == TeamState.ACTIVE
                        and moving_channels & self.hw.team_mask(team)):
                    self.sent.append((index, team, entry.unsent))
                    entry.unsent = None
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0 / self.settings.heartbeat_rate
            self.link.send(Heartbeat())

    def _update_teams(self, now: float) -> None:
        timeout, hold = self.settings.target_timeout, self.settings.hold_timeout
        for team, entry in self.teams.items():
            if entry.received is None:
                continue
            age = now - entry.received
            if age <= timeout:
                state = TeamState.ACTIVE
            elif age <= timeout + hold:
                state = TeamState.HOLDING
            else:
                state = TeamState.DISABLED
            if state == entry.state:
                continue
            if state == TeamState.HOLDING:
                entry.hold = self.position[team].copy()
                self.report(WARN, ('stale', team), f'{team.label} targets are {age:.2f} s old: '
                                                   'holding the rods')
            elif state == TeamState.DISABLED:
                self.report(WARN, ('disabled', team), f'no {team.label} targets for {age:.2f} s:'
                                                      ' disabling the motors')
            elif entry.state != TeamState.IDLE:
                self.report(OK, ('resumed', team), f'{team.label} targets again: resuming')
            entry.state = state

    def _desired_enable(self) -> int:
        homed = self.status.homed if self.status is not None else 0
        mask = 0
        for team, entry in self.teams.items():
            if entry.state in (TeamState.ACTIVE, TeamState.HOLDING):
                mask |= self.hw.team_mask(team)
        return mask & homed

    def _enable(self, mask: int, now: float) -> None:
        newly = mask & ~(self._sent_enable or 0)
        index = self._command('enable', Enable(mask), now)
        if index is None:
            return
        if self._sent_enable is None or newly:
            self.report(OK, 'enable', f'motors enabled on channels {channels_of(mask)}'
                        if mask else 'motors disabled')
        self._sent_enable = mask
        self._enable_index = index
        # Rods that start moving start from rest, where the firmware says they are if it can.
        self._resync(self._channels_mask(newly), now)

    def _resync(self, joints: np.ndarray, now: float) -> None:
        if self._measured_fresh(now):
            measured = joints & self.measured_mask
            self.position[measured] = self.measured[measured]
        self.velocity[joints] = 0.0
        self.target[joints] = self.position[joints]

    def _step_setpoints(self, moving_channels: int, dt: float | None = None) -> None:
        """Advance the setpoints of the moving rods towards their targets (rate limits)."""
        moving = self._channels_mask(moving_channels)
        for team, entry in self.teams.items():
            if entry.state == TeamState.ACTIVE and entry.targets is not None:
                self.target[team] = entry.targets
            elif entry.state == TeamState.HOLDING and entry.hold is not None:
                self.target[team] = entry.hold
        held = self.position.copy()
        self._controller.step(self.position, self.velocity, self.target,
                              None if dt is None else min(dt, self.dt))
        self.position[~moving] = held[~moving]
        self.velocity[~moving] = 0.0

    def _measured_fresh(self, now: float) -> bool:
        """Measured positions from a recent STATUS (a few heartbeats old at most)."""
        horizon = max(0.5, 3.0 / self.settings.heartbeat_rate)
        return (self.measured is not None and now - self.measured_at < horizon
                and self.link.state == LinkState.UP)

    # --- replies --------------------------------------------------------------------------

    def _on_link_event(self, event: LinkEvent, now: float) -> None:
        if event.up:
            self.report(OK, 'link', f'microcontroller on {self.link.port}: {event.detail}')
            self._last_uptime = None
            self._setup_pending = True
            self._setup_status = event.status
        else:
            self.report(ERROR, 'link', f'link to {self.link.port} lost: {event.detail}; '
                                       'reconnecting')
            self._sent_enable = None
            self._homing = 0
            self._commands.clear()
            self.velocity[:] = 0.0

    def _command(self, key: str, message, now: float) -> int | None:
        """Send a state-changing request and keep it until acknowledged (see
        _retry_commands); a newer request of the same purpose replaces it."""
        index = self.link.send(message)
        if index is not None:
            self._commands[key] = _Command(message, index, now)
        return index

    def _retry_commands(self, now: float) -> None:
        """Resend the requests whose frame or acknowledgement was lost (they are idempotent)."""
        for key, command in list(self._commands.items()):
            if now - command.sent_at < self.settings.command_timeout:
                continue
            index = self.link.send(command.message)
            if index is None:
                return
            command.index, command.sent_at = index, now
            command.attempts += 1
            if key == 'enable':
                self._enable_index = index
            elif key == 'home':
                self._home_index = index
            self.report(WARN, ('retry', key), f'no acknowledgement of {key}: sent again '
                                              f'(attempt {command.attempts})')

    def _setup(self, now: float) -> None:
        """After (re)connecting: limits to the firmware, then homing where it is needed."""
        self._setup_pending = False
        self._sent_enable = None
        for r in self.hw.driven_rods:
            self._command(f'configure {r.channel}', Configure(
                r.channel, r.slide.limits_in_steps(), r.spin.limits_in_steps()), now)
        status = self._setup_status or self.status
        homed = status.homed if status is not None else 0
        missing = self.hw.driven_mask & ~homed
        if missing and self.settings.home_on_connect:
            self._home(missing, now)
        elif missing:
            self.report(WARN, 'not homed', f'channels {channels_of(missing)} are not homed and '
                                           'home_on_connect is off: call ~/home')
        if self._measured_fresh(now):
            self._resync(np.ones_like(self._low, dtype=bool), now)

    def _home(self, mask: int, now: float) -> None:
        index = self._command('home', Home(self._homing | mask), now)
        if index is None:
            return
        self._homing |= mask
        self._home_index = index
        self._home_deadline = now + self.settings.homing_timeout
        self._sent_enable = None
        self.report(OK, 'homing', f'homing channels {channels_of(mask)}')

    def _on_reply(self, reply: Reply, now: float) -> None:
        message = reply.message
        if isinstance(message, Ack | Nack) and reply.request_index is not None:
            for key, command in list(self._commands.items()):
                if command.index == reply.request_index:
                    del self._commands[key]
        if isinstance(message, Status):
            self._on_status(message, reply, now)
        elif isinstance(message, Nack):
            self._on_nack(message)

    def _on_status(self, status: Status, reply: Reply, now: float) -> None:
        if self._last_uptime is not None and status.uptime_ms + 1000 < self._last_uptime:
            self.report(WARN, 'reboot', 'the microcontroller restarted: setting it up again')
            self._setup_pending = True
            self._setup_status = status
            self._homing = 0
        self._last_uptime = status.uptime_ms
        self.status, self.status_at = status, now
        if status.positions is not None and self.settings.use_measured:
            measured = self.hw.steps_to_joints(status.positions)
            if self.measured is not None and now > self.measured_at:
                self.measured_velocity = (measured - self.measured) / (now - self.measured_at)
            self.measured, self.measured_at = measured, now
            # A channel's step count means nothing before it is homed.
            self.measured_mask = self._channels_mask(status.homed & ~status.homing)
        # Only a STATUS asked for after a command shows its effect (frames are in order).
        requested = reply.request_index or 0
        if self._homing and requested > self._home_index:
            done = self._homing & status.homed & ~status.homing
            if done:
                self._homing &= ~done
                joints = self._channels_mask(done)
                home = self.hw.steps_to_joints({c: (0, 0) for c in channels_of(done)})
                self.position[joints] = home[joints]
                self._resync(joints, now)
                self.report(OK, 'homed', f'channels {channels_of(done)} homed')
        if (not self._homing and self._sent_enable is not None
                and requested > self._enable_index and status.enabled != self._sent_enable):
            why = ' (watchdog)' if status.flags & StatusFlags.WATCHDOG else ''
            why += ' (emergency stop latched)' if status.flags & StatusFlags.ESTOP else ''
            self.report(WARN, 'enable mismatch',
                        f'firmware reports motors {channels_of(status.enabled)} enabled, '
                        f'expected {channels_of(self._sent_enable)}{why}: enabling again')
            self._sent_enable = None

    def _on_nack(self, nack: Nack) -> None:
        name = nack.error_name
        self.nacks[name] = self.nacks.get(name, 0) + 1
        try:
            request = MsgType(nack.request).name
        except ValueError:
            request = f'0x{nack.request:02x}'
        self.report(WARN, ('nack', request, name), f'microcontroller refused {request}: {name}')
        if nack.request == MsgType.SET_TARGETS and nack.error in (
                ErrorCode.DISABLED, ErrorCode.NOT_HOMED):
            self._sent_enable = None  # the firmware lost our state; the next STATUS shows why
        elif nack.request == MsgType.HOME:
            self._homing = 0  # refused (emergency stop): the STATUS tells what is homed
            self._sent_enable = None

    # --- outputs --------------------------------------------------------------------------

    def joint_state(self, now: float) -> tuple[np.ndarray, np.ndarray, str]:
        """(2, 8) positions and velocities for /rods/state, and their source: 'measured' when
        the firmware reports positions (used for its homed channels; the others keep the
        commanded estimate), else 'commanded'."""
        if self.settings.use_measured and self._measured_fresh(now) and self.measured_mask.any():
            mask = self.measured_mask
            return (np.where(mask, self.measured, self.position),
                    np.where(mask, self.measured_velocity, self.velocity), 'measured')
        return self.position, self.velocity, 'commanded'

    def diagnostics(self, now: float) -> list[tuple[int, str, str, dict[str, str]]]:
        """(level, message, name, values) of the link and of the motors."""
        stats = self.link.stats()
        status = self.status

        def ms(seconds: float) -> str:
            return f'{seconds * 1000:.2f}' if seconds == seconds else 'n/a'

        link_values = {
            'state': stats.state.value, 'port': self.link.port, 'baud': str(self.link.baud),
            'firmware': status.firmware_text if status else 'unknown',
            'protocol': f'{stats.firmware_version or "unknown"} (host {PROTOCOL_VERSION})',
            'frames sent': str(stats.frames_sent), 'frames received': str(stats.frames_received),
            'crc errors': str(stats.crc_errors), 'dropped bytes': str(stats.dropped_bytes),
            'bad frames': str(stats.bad_frames), 'reply timeouts': str(stats.reply_timeouts),
            'unmatched replies': str(stats.unmatched_replies),
            'connects': str(stats.connects), 'disconnects': str(stats.disconnects),
            'rtt last ms': ms(stats.rtt_last), 'rtt mean ms': ms(stats.rtt_mean),
            'rtt max ms': ms(stats.rtt_max),
            'nacks': str(sum(self.nacks.values())),
            **{f'nack {name}': str(count) for name, count in sorted(self.nacks.items())},
            'device crc errors': str(status.rx_crc_errors) if status else 'n/a',
            'last error': stats.last_error,
        }
        if stats.state == LinkState.UP:
            link = (OK, f'up: firmware {link_values["firmware"]}')
        else:
            link = (ERROR, f'{stats.state.value}: {stats.last_error or "connecting"}')
        _, _, source = self.joint_state(now)
        motor_values = {
            'driven channels': str(channels_of(self.hw.driven_mask)),
            'enabled (commanded)': str(channels_of(self._sent_enable or 0)),
            'enabled (reported)': str(channels_of(status.enabled)) if status else 'n/a',
            'homed': str(channels_of(status.homed)) if status else 'n/a',
            'homing': str(channels_of(self._homing)),
            'emergency stop': str(bool(status and status.flags & StatusFlags.ESTOP)),
            'watchdog tripped': str(bool(status and status.flags & StatusFlags.WATCHDOG)),
            'positions': source,
            'rejected targets': str(self.rejected_targets),
        }
        for team, entry in self.teams.items():
            motor_values[f'{team.label} state'] = entry.state.value
            age = now - entry.received if entry.received is not None else math.inf
            motor_values[f'{team.label} target age s'] = f'{age:.3f}'
        states = {entry.state for entry in self.teams.values()}
        if status is not None and status.flags & StatusFlags.ESTOP:
            motors = (ERROR, 'emergency stop latched')
        elif self._homing:
            motors = (WARN, f'homing {channels_of(self._homing)}')
        elif states <= {TeamState.ACTIVE}:
            motors = (OK, 'following targets')
        else:
            motors = (WARN, ', '.join(f'{t.label} {e.state.value}' for t, e in self.teams.items()))
        return [(*link, 'link', link_values), (*motors, 'motors', motor_values)]
