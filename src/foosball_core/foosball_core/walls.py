"""The table's walls as the physics sees them: capsules along the outside of the field.

Shared by the simulator and the agents' forward model, so both bounce the ball off the same
surfaces.
"""

from __future__ import annotations

from dataclasses import dataclass

from foosball_core.table import Table

WALL_RADIUS = 0.03  # thickness of the wall capsules (only their surface matters)
NET_RESTITUTION = 0.1  # the goal net swallows the ball


@dataclass(frozen=True)
class WallSegment:
    """A static capsule: the segment from start to end, thickened by radius."""

    start: tuple[float, float]
    end: tuple[float, float]
    radius: float
    restitution: float


def wall_segments(table: Table) -> list[WallSegment]:
    """The table's walls as capsules running along the outside of the field, so that their
    surface is the field edge: side walls, end walls broken by the goal mouths, and a pocket
    behind each mouth whose net swallows the ball. Shared by the simulator and the agents'
    forward model."""
    field = table.field
    length, width, depth = field.length, field.width, field.goal_depth
    y0, y1 = field.goal_y_range
    r = WALL_RADIUS
    walls = [
        ((-depth - r, -r), (length + depth + r, -r)),  # side wall along y = 0
        ((-depth - r, width + r), (length + depth + r, width + r)),  # along y = width
        ((-r, -r), (-r, y0 - r)),  # home end wall, either side of the mouth
        ((-r, y1 + r), (-r, width + r)),
        ((length + r, -r), (length + r, y0 - r)),  # away end wall
        ((length + r, y1 + r), (length + r, width + r)),
    ]
    nets = [
        ((-depth - r, y0 - r), (-r, y0 - r)),  # home pocket: sides and back
        ((-depth - r, y1 + r), (-r, y1 + r)),
        ((-depth - r, y0 - r), (-depth - r, y1 + r)),
        ((length + r, y0 - r), (length + depth + r, y0 - r)),  # away pocket
        ((length + r, y1 + r), (length + depth + r, y1 + r)),
        ((length + depth + r, y0 - r), (length + depth + r, y1 + r)),
    ]
    return ([WallSegment(a, b, r, field.wall_restitution) for a, b in walls]
            + [WallSegment(a, b, r, NET_RESTITUTION) for a, b in nets])
