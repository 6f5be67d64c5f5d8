"""bridge_node: the real table's rods on ROS 2, over the serial link to the microcontroller.

Takes sim_node's place as the consumer of /home/rod_targets and /away/rod_targets: converts the
team-relative joint targets of the driven rods (config/hardware.yaml) to motor steps, clamps
them to the limits, moves a setpoint towards them under the speed and acceleration limits and
streams it to the microcontroller at `send_rate` (docs/protocol.md). Publishes /rods/state
(the commanded estimate, or the firmware's measured positions when it reports them) and
/diagnostics (link state, frame errors, round-trip time, motor state). Serves ~/home.

Safety (docs/hardware.md): targets older than `target_timeout` make the rods hold where they
are, and after `hold_timeout` more the motors are disabled; invalid targets are rejected with a
throttled warning; a lost or silent device is retried with back-off and set up again when it
returns; on shutdown the motors get an emergency stop before anything else.

The control logic is foosball_bridge.controller.BridgeController (no ROS API): this module is
the ROS plumbing around it, its timers drive the controller with the time.
"""

from __future__ import annotations

import contextlib
import functools
import math
import sys
import time
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from foosball_bridge.calibration import load_hardware
from foosball_bridge.controller import ERROR, OK, WARN, BridgeController, BridgeSettings
from foosball_bridge.link import LinkState, SerialLink
from foosball_bridge.protocol import PROTOCOL_VERSION, Hello
from foosball_core.loop_monitor import LoopMonitor
from foosball_core.messages import joint_names, joint_state_msg, stamp_from_seconds
from foosball_core.node_runner import FoosballNode, loop_status, qos_profile, run_node
from foosball_core.rod_target_validation import check_rod_targets
from foosball_core.table import Team, load_table
from foosball_core.topics import BRIDGE_COMMANDS, DIAGNOSTICS, RODS_STATE, rod_targets_topic
from foosball_interfaces.msg import RodTargets as RodTargetsMsg

# s: fresh targets bring the next tick forward unless the previous targets did so less than this
# long ago (a burst of targets sends one frame, not one each)
MIN_TICK_INTERVAL = 0.001
LEVELS = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}


def _guarded(method):
    """Nothing raises out of a callback: an unexpected error is logged (throttled)."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except Exception as error:
            self.internal_errors += 1
            with contextlib.suppress(Exception):  # not even logging works: stay quiet
                self._warn(('internal', method.__name__),
                           f'internal error in {method.__name__}: {error!r}', error=True)
            return None

    return wrapper


class BridgeNode(FoosballNode):
    """The bridge on the ROS graph: its parameters, topics, ~/home service and the timers that
    drive the BridgeController."""

    def __init__(self) -> None:
        super().__init__('bridge_node')
        self.declare_parameter('hardware_config', '')
        self.declare_parameter('table_config', '')
        self.declare_parameter('port', '')  # '' = hardware.yaml's
        self.declare_parameter('baud', 0)  # 0 = hardware.yaml's
        self.declare_parameter('driven', Parameter.Type.STRING_ARRAY)  # unset = hardware.yaml's
        self.declare_parameter('send_rate', 120.0)
        self.declare_parameter('publish_rate', 120.0)
        self.declare_parameter('heartbeat_rate', 10.0)
        self.declare_parameter('diagnostics_period', 1.0)
        self.declare_parameter('target_timeout', 0.25)
        self.declare_parameter('hold_timeout', 1.0)
        self.declare_parameter('reply_timeout', 0.25)
        self.declare_parameter('reconnect_min', 0.1)
        self.declare_parameter('reconnect_max', 2.0)
        self.declare_parameter('firmware_watchdog', 0.5)
        self.declare_parameter('home_on_connect', True)
        self.declare_parameter('homing_timeout', 30.0)
        self.declare_parameter('use_measured_positions', True)
        self.declare_parameter('echo_commands', False)
        self.declare_parameter('send_on_targets', True)

        for name in ('send_rate', 'publish_rate', 'heartbeat_rate', 'diagnostics_period',
                     'target_timeout', 'hold_timeout', 'reply_timeout', 'reconnect_min',
                     'reconnect_max', 'homing_timeout'):
            if not self._param(name) > 0:
                raise ValueError(f'parameter {name} must be positive, not {self._param(name)}')
        self.internal_errors = 0
        self.table = load_table(self._param('table_config') or None)
        hardware = load_hardware(self._param('hardware_config') or None, self.table)
        driven = self.get_parameter_or('driven', None)
        if driven is not None and driven.type_ != Parameter.Type.NOT_SET:
            hardware = hardware.with_driven(driven.value)
        self.hardware = hardware
        settings = BridgeSettings(
            send_rate=self._param('send_rate'),
            heartbeat_rate=self._param('heartbeat_rate'),
            target_timeout=self._param('target_timeout'),
            hold_timeout=self._param('hold_timeout'),
            home_on_connect=self._param('home_on_connect'),
            homing_timeout=self._param('homing_timeout'),
            use_measured=self._param('use_measured_positions'),
            command_timeout=self._param('reply_timeout'),
        )
        watchdog_ms = round(self._param('firmware_watchdog') * 1000)
        self.link = SerialLink(
            self._param('port') or hardware.port, self._param('baud') or hardware.baud,
            Hello(PROTOCOL_VERSION, watchdog_ms), reply_timeout=self._param('reply_timeout'),
            backoff_min=self._param('reconnect_min'), backoff_max=self._param('reconnect_max'))
        self.controller = BridgeController(hardware, self.link, settings, self._report)
        self._names = joint_names(self.table)

        self.rods_pub = self.create_publisher(JointState, RODS_STATE.name, qos_profile(RODS_STATE))
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name,
                                                     qos_profile(DIAGNOSTICS))
        for team in Team:
            targets = rod_targets_topic(team)
            self.create_subscription(
                RodTargetsMsg, targets.name,
                lambda msg, team=team: self._on_targets(team, msg), qos_profile(targets))
        self.create_service(Trigger, '~/home', self._on_home)
        # ~/commands: each RodTargets again once the first SET_TARGETS frame carrying it was
        # written to the port, stamped with that moment (system clock): when the command for
        # an answer left the bridge (`foosball bench latency`).
        self.commands_pub = (self.create_publisher(RodTargetsMsg, BRIDGE_COMMANDS.name,
                                                   qos_profile(BRIDGE_COMMANDS))
                             if self._param('echo_commands') else None)
        self._unechoed: deque[tuple[int, RodTargetsMsg, float]] = deque(maxlen=64)
        # At equal rates one timer does both (each rclpy callback costs more than the work).
        publish_rate = self._param('publish_rate')
        self._publish_with_tick = publish_rate == settings.send_rate
        self.loop = LoopMonitor(1.0 / settings.send_rate)  # the tick's period, overruns
        self._tick_timer = self.create_timer(1.0 / settings.send_rate, self._on_tick)
        # Fresh targets go out at once, not at the next tick (up to a period later): the tick is
        # brought forward (its setpoint step shortened to the time since the previous one) and
        # the stream goes on a period after it.
        self.send_on_targets = bool(self._param('send_on_targets'))
        self._last_tick = -math.inf
        self._last_targets_tick = -math.inf  # the last tick brought forward by targets
        if not self._publish_with_tick:
            self.create_timer(1.0 / publish_rate, self._on_publish)
        self.create_timer(self._param('diagnostics_period'), self._on_diagnostics)
        self.link.start()
        self.get_logger().info(
            f'bridge to {self.link.port} at {self.link.baud} baud, driving '
            f'{[r.name for r in hardware.driven_rods]}, {settings.send_rate:g} Hz')

    def _now(self) -> float:
        return time.monotonic()

    def _report(self, level: int, key, text: str) -> None:
        if level == OK:
            self.get_logger().info(text)
        else:
            self._warn(key, text, error=level == ERROR)

    # --- callbacks ------------------------------------------------------------------------

    @_guarded
    def _on_targets(self, team: Team, msg: RodTargetsMsg) -> None:
        verdict = check_rod_targets(self.table, team, msg.team, msg.slide, msg.spin)
        if verdict.warning:
            self._warn(verdict.warning_key, verdict.warning)
        if verdict.rejected:
            self.controller.rejected_targets += 1
            return
        accepted = self.controller.set_targets(team, verdict.targets, self._now(),
                                               msg if self.commands_pub is not None else None)
        if accepted and self.send_on_targets:
            # Not only after the timer's tick: at equal rates the timer (reset a period after
            # the previous targets) often fires just before the next targets arrive, which
            # would then wait a whole period.
            now = self._now()
            if now - self._last_targets_tick >= MIN_TICK_INTERVAL:
                self._last_targets_tick = now
                self._tick_timer.reset()
                self._tick(now, now - self._last_tick)

    @_guarded
    def _on_tick(self) -> None:
        self._tick(self._now())

    def _tick(self, now: float, since: float | None = None) -> None:
        """A control tick: by the timer, or brought forward by fresh targets (`since` the
        previous tick, a step shorter than the period)."""
        if self.loop.tick(now):
            self._warn('overrun', self.loop.overrun_text('the send loop'))
        self._last_tick = now
        self.controller.tick(now, since)
        if self._publish_with_tick:
            self._on_publish()
        if self.commands_pub is not None:
            self._echo_commands()

    def _echo_commands(self) -> None:
        """Publish on ~/commands the targets whose SET_TARGETS frame has been written."""
        now = self._now()
        while self.controller.sent:
            index, _, msg = self.controller.sent.popleft()
            self._unechoed.append((index, msg, now))
        wall_offset = time.time() - time.monotonic()  # the link's clock is monotonic
        while self._unechoed:
            index, msg, queued = self._unechoed[0]
            written = self.link.written_at(index)
            if written is None and now - queued < 1.0:
                return  # not written yet (frames go out in order): the next tick
            self._unechoed.popleft()
            if written is None:
                continue  # never written (the link went down): no command left
            echo = RodTargetsMsg(team=msg.team, step=msg.step, slide=msg.slide, spin=msg.spin)
            echo.header.stamp = stamp_from_seconds(written + wall_offset)
            self.commands_pub.publish(echo)

    @_guarded
    def _on_publish(self) -> None:
        position, velocity, _ = self.controller.joint_state(self._now())
        self.rods_pub.publish(joint_state_msg(self._names, position, velocity,
                                              self.get_clock().now().to_msg()))

    @_guarded
    def _on_diagnostics(self) -> None:
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        for level, message, name, values in self.controller.diagnostics(self._now()):
            if name == 'motors':
                values['internal errors'] = str(self.internal_errors)
            array.status.append(DiagnosticStatus(
                level=LEVELS[level], name=f'bridge_node: {name}', message=message,
                hardware_id=self.link.port,
                values=[KeyValue(key=key, value=value) for key, value in values.items()]))
        array.status.append(loop_status('bridge_node: loop', self.loop.report(self._now()),
                                        self.link.port))
        self.diagnostics_pub.publish(array)

    def _on_home(self, request: Trigger.Request, response: Trigger.Response):
        try:
            response.message = self.controller.request_home(self._now())
            response.success = not response.message.startswith('link')
        except Exception as error:
            response.success, response.message = False, f'internal error: {error!r}'
        return response

    # --- shutdown -------------------------------------------------------------------------

    def stop_motors(self) -> None:
        """Emergency-stop the motors and close the link; never raises."""
        try:
            if self.link.state == LinkState.UP:
                acked = self.controller.emergency_stop()
                self._shutdown_log('shutdown: motors stopped (emergency stop '
                                   f'{"acknowledged" if acked else "sent, not acknowledged"})')
            else:
                self.controller.stop()
                self._shutdown_log('shutdown with the link down: the firmware watchdog stops '
                                   'the motors')
        except Exception as error:
            self._shutdown_log(f'shutdown: stopping the motors failed: {error!r}')
        finally:
            self.link.close()

    def _shutdown_log(self, text: str) -> None:
        """Log while shutting down: after a signal the context (and /rosout) is gone."""
        if self.context.ok():
            self.get_logger().info(text)
        else:
            print(f'[bridge_node] {text}', file=sys.stderr, flush=True)


def main(args=None) -> None:
    # The motors get their emergency stop before anything else goes away.
    run_node(BridgeNode, args=args, before_destroy=BridgeNode.stop_motors)


if __name__ == '__main__':
    main()
