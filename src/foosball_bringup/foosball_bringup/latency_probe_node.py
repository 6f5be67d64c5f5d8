"""latency_probe_node: when each message on the real table's path was published, for
`foosball bench latency` (foosball_bringup.latency_bench).

Subscribes, with message info, to the frames (/camera/camera_info, published right after each
/camera/image_raw), the tracker's /ball, both teams' rod targets and bridge_node's ~/commands
(its echo of the targets each SET_TARGETS frame carried, stamped with the time the frame was
written: bridge_node's echo_commands). It records every message's stamp, step and DDS source
timestamp: the system time at which the publisher wrote it, so that the probe's own delays
count for nothing. At the end (SIGINT, SIGTERM) it writes them to `output` as tab-separated
lines `kind key stamp_ns source_ns`: kind is frame, ball, targets_<team> or command_<team>;
key is the step (targets, commands) or the stamp in ns (frames, balls). Each targets message
also gives a `decision_<team> step decision_ns source_ns` line: the time the agent's policy
took for it (RodTargets.decision_time), so that the bench tells the decision from the node's
and the transport's share of /ball -> targets.

    python -m foosball_bringup.latency_probe_node --ros-args -p output:=/tmp/probe.tsv
"""

from __future__ import annotations

from sensor_msgs.msg import CameraInfo

from foosball_core.messages import stamp_ns
from foosball_core.node_runner import FoosballNode, qos_profile, run_node
from foosball_core.table import Team
from foosball_core.topics import BALL, BRIDGE_COMMANDS, CAMERA_INFO, rod_targets_topic
from foosball_interfaces.msg import BallState
from foosball_interfaces.msg import RodTargets as RodTargetsMsg

COMMANDS_TOPIC = '/bridge_node/commands'


class LatencyProbe(FoosballNode):
    """Records (kind, key, stamp, source timestamp) of every message it receives."""

    def __init__(self) -> None:
        super().__init__('latency_probe')
        self.declare_parameter('output', '')
        self.declare_parameter('commands_topic', COMMANDS_TOPIC)
        self.output = self._param('output')
        if not self.output:
            raise ValueError('parameter output (the file to write) is required')
        self.rows: list[tuple[str, int, int, int]] = []
        self.create_subscription(
            CameraInfo, CAMERA_INFO.name,
            lambda msg, info: self._stamped('frame', msg, info), qos_profile(CAMERA_INFO))
        self.create_subscription(
            BallState, BALL.name, lambda msg, info: self._stamped('ball', msg, info),
            qos_profile(BALL, keep_all=True))
        for team in Team:
            topic = rod_targets_topic(team)
            self.create_subscription(
                RodTargetsMsg, topic.name,
                lambda msg, info, label=team.label: self._on_targets(label, msg, info),
                qos_profile(topic, keep_all=True))
        self.create_subscription(
            RodTargetsMsg, self._param('commands_topic'), self._on_command,
            qos_profile(BRIDGE_COMMANDS, keep_all=True))
        self.get_logger().info(f'latency probe ready, writing {self.output} at the end')

    def _stamped(self, kind: str, msg, info) -> None:
        stamp = stamp_ns(msg.header.stamp)
        self.rows.append((kind, stamp, stamp, info['source_timestamp']))

    def _stepped(self, kind: str, msg, info) -> None:
        self.rows.append((kind, int(msg.step), stamp_ns(msg.header.stamp),
                          info['source_timestamp']))

    def _on_targets(self, team: str, msg: RodTargetsMsg, info) -> None:
        self._stepped(f'targets_{team}', msg, info)
        self.rows.append((f'decision_{team}', int(msg.step), round(msg.decision_time * 1e9),
                          info['source_timestamp']))

    def _on_command(self, msg: RodTargetsMsg, info) -> None:
        team = Team(msg.team).label if msg.team in (Team.HOME, Team.AWAY) else str(msg.team)
        self._stepped(f'command_{team}', msg, info)

    def write(self) -> None:
        with open(self.output, 'w') as out:
            for row in self.rows:
                out.write('\t'.join(map(str, row)) + '\n')


def main(args=None) -> None:
    run_node(LatencyProbe, args=args, before_destroy=LatencyProbe.write)


if __name__ == '__main__':
    main()
