"""A Scene drawn as a picture (matplotlib, no display): the screenshot in docs/viewing.md and
`foosball view BAG --snapshot`, rendered from the same primitives Foxglove and RViz show."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from foosball_viewer.scene import Scene, Shape

# The unit cube's corners and faces (indices into the corners).
_CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
_FACES = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]


def rotation_matrix(quaternion) -> np.ndarray:
    x, y, z, w = quaternion
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def box_faces(shape: Shape) -> list[np.ndarray]:
    """The six faces of a shape's bounding box (cylinders and spheres drawn as boxes)."""
    corners = (_CORNERS * np.asarray(shape.size)) @ rotation_matrix(shape.orientation).T
    corners += np.asarray(shape.position)
    return [corners[list(face)] for face in _FACES]


def render_scene(scene: Scene, output: Path, width_px: int = 1400) -> None:
    """Write the scene, seen from above the home end at an angle, as a PNG."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    figure = plt.figure(figsize=(width_px / 100, width_px / 160), dpi=100)
    axes = figure.add_subplot(projection='3d', computed_zorder=False)
    for part in scene.parts:
        for shape in part.shapes:
            if shape.kind == 'sphere':
                axes.scatter(*shape.position, s=60, color=shape.colour, depthshade=False,
                             zorder=5)
                continue
            axes.add_collection3d(Poly3DCollection(
                box_faces(shape), facecolors=shape.colour, edgecolors=(0, 0, 0, 0.15),
                linewidths=0.3, zorder=1 if part.name == 'table' else 3))
        for line in part.lines:
            points = np.asarray(line.points)
            axes.plot(points[:, 0], points[:, 1], points[:, 2], color=line.colour, zorder=4)
        for label in part.labels:
            axes.text(*label.position, label.text, color='black', fontsize=11, zorder=6,
                      ha='center')
    axes.set_xlim(-0.1, 1.3)
    axes.set_ylim(-0.05, 0.95)
    axes.set_zlim(-0.05, 0.3)
    axes.set_box_aspect((1.4, 1.0, 0.35), zoom=1.2)
    axes.view_init(elev=38, azim=-75)
    axes.set_axis_off()
    figure.subplots_adjust(0, 0, 1, 1)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output)
    plt.close(figure)
