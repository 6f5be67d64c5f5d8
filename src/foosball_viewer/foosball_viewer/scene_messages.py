"""A Scene as the messages viewers read: a Foxglove SceneUpdate and a ROS MarkerArray.

Both carry the same primitives in the `table` frame, stamped with the state's time, one
Foxglove entity (one marker namespace) per scene part. Entities and markers never expire on
their own: each update replaces the previous one, and a marker that a part no longer has (the
trail before the ball moves) is deleted, so a bag replayed from any point shows the table.
"""

from __future__ import annotations

from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from foosball_core.messages import stamp_from_ns
from foosball_core.table import TABLE_FRAME
from foosball_viewer.scene import Label, Line, Scene, Shape

# The Foxglove channel of the scene (viewer_node live, foosball view from a bag, the layout).
SCENE_CHANNEL = '/table/scene'
PRIMITIVES = {'cube': CubePrimitive, 'cylinder': CylinderPrimitive, 'sphere': SpherePrimitive}
MARKER_TYPES = {'cube': Marker.CUBE, 'cylinder': Marker.CYLINDER, 'sphere': Marker.SPHERE}


def scene_update(scene: Scene) -> SceneUpdate:
    """The Foxglove SceneUpdate of a scene (foxglove.messages, protobuf on the wire)."""
    def pose(position, orientation=(0.0, 0.0, 0.0, 1.0)) -> Pose:
        x, y, z, w = orientation
        return Pose(position=Vector3(x=position[0], y=position[1], z=position[2]),
                    orientation=Quaternion(x=x, y=y, z=z, w=w))

    def colour(rgba) -> Color:
        return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])

    stamp = Timestamp(scene.stamp_ns // 1_000_000_000, scene.stamp_ns % 1_000_000_000)
    entities = []
    for part in scene.parts:
        kinds: dict[str, list] = {'cube': [], 'cylinder': [], 'sphere': []}
        for shape in part.shapes:
            size = Vector3(x=shape.size[0], y=shape.size[1], z=shape.size[2])
            extra = {'bottom_scale': 1.0, 'top_scale': 1.0} if shape.kind == 'cylinder' else {}
            kinds[shape.kind].append(PRIMITIVES[shape.kind](
                pose=pose(shape.position, shape.orientation), size=size,
                color=colour(shape.colour), **extra))
        lines = [LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=line.width,
                               points=[Point3(x=x, y=y, z=z) for x, y, z in line.points],
                               color=colour(line.colour), pose=pose((0.0, 0.0, 0.0)))
                 for line in part.lines]
        texts = [TextPrimitive(pose=pose(label.position), billboard=True,
                               font_size=label.size, color=colour(label.colour),
                               text=label.text)
                 for label in part.labels]
        entities.append(SceneEntity(
            timestamp=stamp, frame_id=TABLE_FRAME, id=part.name, frame_locked=True,
            cubes=kinds['cube'], cylinders=kinds['cylinder'], spheres=kinds['sphere'],
            lines=lines, texts=texts))
    return SceneUpdate(entities=entities)


class MarkerArrayBuilder:
    """MarkerArrays of successive scenes: ADD for every primitive, DELETE for those gone.

    A primitive's Marker is made once and only refilled when the primitive changed (the
    table's never does), since building ROS messages field by field is what costs."""

    def __init__(self) -> None:
        self._markers: dict[tuple[str, str], tuple[Shape | Line | Label, Marker]] = {}
        self._shown: set[tuple[str, str]] = set()

    def marker_array(self, scene: Scene) -> MarkerArray:
        stamp = stamp_from_ns(scene.stamp_ns)
        markers = []
        shown: set[tuple[str, str]] = set()
        for part in scene.parts:
            for item in (*part.shapes, *part.lines, *part.labels):
                key = (part.name, item.name)
                cached = self._markers.get(key)
                if cached is None:
                    marker = Marker(ns=part.name, id=len(self._markers), action=Marker.ADD,
                                    frame_locked=True)
                    marker.header.frame_id = TABLE_FRAME
                    marker.pose.orientation.w = 1.0
                    _fill(marker, item)
                elif cached[0] != item:
                    marker = cached[1]
                    _fill(marker, item)
                else:
                    marker = cached[1]
                self._markers[key] = (item, marker)
                marker.header.stamp = stamp
                shown.add(key)
                markers.append(marker)
        for key in sorted(self._shown - shown):
            gone = Marker(ns=key[0], id=self._markers[key][1].id, action=Marker.DELETE)
            gone.header.stamp = stamp
            gone.header.frame_id = TABLE_FRAME
            markers.append(gone)
        self._shown = shown
        return MarkerArray(markers=markers)


def _fill(marker: Marker, item: Shape | Line | Label) -> None:
    """A marker's type, geometry and colour from a scene primitive."""
    r, g, b, a = item.colour
    marker.color.r, marker.color.g, marker.color.b, marker.color.a = r, g, b, a
    if isinstance(item, Shape):
        marker.type = MARKER_TYPES[item.kind]
        _set_pose(marker.pose, item.position, item.orientation)
        marker.scale.x, marker.scale.y, marker.scale.z = item.size
    elif isinstance(item, Line):
        marker.type = Marker.LINE_STRIP
        marker.scale.x = item.width
        marker.points = [Point(x=x, y=y, z=z) for x, y, z in item.points]
    else:
        marker.type = Marker.TEXT_VIEW_FACING
        _set_pose(marker.pose, item.position)
        marker.scale.z = item.size
        marker.text = item.text


def _set_pose(pose, position, orientation=(0.0, 0.0, 0.0, 1.0)) -> None:
    pose.position.x, pose.position.y, pose.position.z = position
    (pose.orientation.x, pose.orientation.y, pose.orientation.z,
     pose.orientation.w) = orientation
