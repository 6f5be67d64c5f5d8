"""The topic table: every topic's default name, message type and QoS, defined once.

Every node creates its publishers and subscriptions from it (foosball_core.node_runner turns a
QosSpec into an rclpy QoSProfile), and the recorder and replay know the brief's topics by it.
The names are defaults, so ROS remapping still applies. No rclpy here (docs/nodes.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # only for the annotation: the CLI imports this module, keep it light
    from foosball_core.table import Team


@dataclass(frozen=True)
class QosSpec:
    """The QoS a topic's publishers offer: reliable or best effort, latched or not, keep last
    `depth`."""

    reliable: bool
    transient_local: bool
    depth: int


@dataclass(frozen=True)
class Topic:
    """One topic: default name, ROS type string ('pkg/msg/Name') and publisher QoS."""

    name: str
    type: str
    qos: QosSpec


@dataclass(frozen=True)
class Service:
    """One service: default name and ROS type string ('pkg/srv/Name')."""

    name: str
    type: str


# Ball, rods: every step matters in lockstep, so reliable with a queue for every state.
STATE_QOS = QosSpec(reliable=True, transient_local=False, depth=100)
# Rod targets: only the newest counts.
TARGETS_QOS = QosSpec(reliable=True, transient_local=False, depth=5)
# Game state, latched: a late subscriber (the CLI, the recorder) gets the current state at once.
LATCHED_QOS = QosSpec(reliable=True, transient_local=True, depth=10)
# Clock: reliable, so that both reliable and best-effort subscribers match.
CLOCK_QOS = QosSpec(reliable=True, transient_local=False, depth=1)
# Camera: rclpy's sensor-data profile; a late frame is worthless, never queue.
SENSOR_QOS = QosSpec(reliable=False, transient_local=False, depth=5)
# Viewer feeds: only the newest counts, and a viewer must never hold the game up (also what
# the viewer subscribes to any topic with).
VIEW_QOS = QosSpec(reliable=False, transient_local=False, depth=1)
# What the viewer subscribes to a latched topic with: its current value at once, then the newest.
VIEW_LATCHED_QOS = QosSpec(reliable=True, transient_local=True, depth=1)
# Diagnostics: the ROS default (reliable, keep last 10).
DEFAULT_QOS = QosSpec(reliable=True, transient_local=False, depth=10)

BALL = Topic('/ball', 'foosball_interfaces/msg/BallState', STATE_QOS)
BALL_TRUTH = Topic('/ball/truth', 'foosball_interfaces/msg/BallState', STATE_QOS)
RODS_STATE = Topic('/rods/state', 'sensor_msgs/msg/JointState', STATE_QOS)
HOME_ROD_TARGETS = Topic('/home/rod_targets', 'foosball_interfaces/msg/RodTargets',
                         TARGETS_QOS)
AWAY_ROD_TARGETS = Topic('/away/rod_targets', 'foosball_interfaces/msg/RodTargets',
                         TARGETS_QOS)
GAME_STATE = Topic('/game/state', 'foosball_interfaces/msg/GameState', LATCHED_QOS)
# Lockstep only: a step's ball, game state and joints in one message, for the agents.
TABLE_STATE = Topic('/table/state', 'foosball_interfaces/msg/TableState', STATE_QOS)
# sim_node's newest step for viewers, decimated in wall time, only while subscribed.
TABLE_VIEW = Topic('/table/view', 'foosball_interfaces/msg/TableView', VIEW_QOS)
CAMERA_IMAGE = Topic('/camera/image_raw', 'sensor_msgs/msg/Image', SENSOR_QOS)
CAMERA_INFO = Topic('/camera/camera_info', 'sensor_msgs/msg/CameraInfo', SENSOR_QOS)
# What image_transport's compressed plugin publishes beside the raw image (camera drivers).
CAMERA_COMPRESSED = Topic('/camera/image_raw/compressed', 'sensor_msgs/msg/CompressedImage',
                          SENSOR_QOS)
CLOCK = Topic('/clock', 'rosgraph_msgs/msg/Clock', CLOCK_QOS)
DIAGNOSTICS = Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', DEFAULT_QOS)
# The viewer's scene as RViz markers (published while anyone subscribes: RViz, the recorder).
TABLE_MARKERS = Topic('/table/markers', 'visualization_msgs/msg/MarkerArray', DEFAULT_QOS)

# bridge_node's echo of each command as it left for the port (/bridge_node/commands under its
# default name; `foosball bench latency`): a bench's topic, not the game's, so not in TOPICS.
BRIDGE_COMMANDS = Topic('~/commands', 'foosball_interfaces/msg/RodTargets', STATE_QOS)

GAME_RESET = Service('/game/reset', 'foosball_interfaces/srv/ResetGame')

# The design brief's topics by name, in its order: what the recorder records by default.
BRIEF_TOPICS: Mapping[str, Topic] = MappingProxyType({topic.name: topic for topic in (
    BALL, BALL_TRUTH, RODS_STATE, HOME_ROD_TARGETS, AWAY_ROD_TARGETS, GAME_STATE,
    CAMERA_IMAGE, CAMERA_INFO, CLOCK)})
# Every topic a foosball node publishes or subscribes to, by name.
TOPICS: Mapping[str, Topic] = MappingProxyType({**BRIEF_TOPICS, DIAGNOSTICS.name: DIAGNOSTICS,
                                                TABLE_STATE.name: TABLE_STATE,
                                                TABLE_VIEW.name: TABLE_VIEW,
                                                TABLE_MARKERS.name: TABLE_MARKERS,
                                                CAMERA_COMPRESSED.name: CAMERA_COMPRESSED})

_ROD_TARGETS = {'home': HOME_ROD_TARGETS, 'away': AWAY_ROD_TARGETS}


def rod_targets_topic(team: Team) -> Topic:
    """/home/rod_targets or /away/rod_targets: where that team's agent publishes."""
    return _ROD_TARGETS[team.label]
