"""Helpers of the vision tests: synthetic cameras and frames, table grids, ROS spinning."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from foosball_core.table import ROD_COUNT, Table, Team
from foosball_sim.camera import CameraConfig, SyntheticCamera
from foosball_sim.physics import TablePhysics

# The real Leonhart tournament footage (kickertech/foosball-dataset, clip 01; clip 02 is held
# out): not committable, tests skip without it (docs/vision.md says how to fetch it).
LEONHART_FRAMES = Path('/work/data/kickertech/data/leonhart/black-green/01/pictures')
# Hand corners (1920x1080, calibration order, home end at the bottom): the felt's edge at the
# white wall face on the sides and the far end, its visible end (the near wall's top edge)
# at the near end. One frame per camera position of clip 01 (frames 156-234, 241-367,
# 374-459). Frame 300's near-left corner is behind a rod's bumper: on the side line, +-4 px.
# The near-right corners of 156 and 420 are hidden by a corner block; re-read 2026-12-24 as
# where the near end meets the side line: the near end's felt -> wall step (half-way, grey
# profiles every 20 px over its right half) lies at v 895.4-897.3 (156) and 891.1-892.0 (420),
# and extended it meets the side line 9 and 8 px below the first readings (889, 884), which
# had taken the top of the block (with 884, frame 420's check found 5 of 8 rods, with 892 7).
LEONHART_HAND_CORNERS = {
    156: [(1297, 898), (1276, 222), (635, 219), (541, 889)],
    300: [(1244, 886), (1216, 212), (577, 212), (485, 884)],
    420: [(1259, 892), (1235, 217), (597, 215), (502, 888)],
}


def spoiled_corner(frame: np.ndarray, corners: np.ndarray, index: int,
                   radius: int = 30) -> np.ndarray:
    """The frame with a felt-coloured disc just outside field corner `index` (a leak of the
    felt region, or a green shirt at the corner): that corner and its edges are found off."""
    import cv2

    inside = np.zeros(frame.shape[:2], np.uint8)
    cv2.fillConvexPoly(inside, np.round(corners).astype(np.int32), 1)
    felt = np.median(frame[inside > 0].reshape(-1, 3), axis=0)
    outward = corners[index] - corners.mean(axis=0)
    centre = corners[index] + outward / np.linalg.norm(outward) * radius
    spoiled = frame.copy()
    cv2.circle(spoiled, tuple(int(v) for v in np.round(centre)), radius + 6,
               tuple(int(v) for v in felt), -1)
    return spoiled


def camera(table: Table, width: int = 640, height: int = 360, noise: float = 0.0,
           blur: bool = False, seed: int = 0, **options) -> SyntheticCamera:
    margin = options.pop('margin_px', round(12 * height / 360))
    config = CameraConfig(width=width, height=height, margin_px=margin, noise_stddev=noise,
                          motion_blur=blur, **options)
    return SyntheticCamera(table, config, seed=seed)


def lift_all_rods(table: Table, physics: TablePhysics) -> None:
    """Every rod at AVOID: the feet are only outlined and never hide the ball."""
    for team in Team:
        physics.set_joints(team, slide=np.zeros(ROD_COUNT),
                           spin=np.full(ROD_COUNT, table.spin_presets.avoid))


def field_grid(table: Table, nx: int = 13, ny: int = 9, inset: float = 0.0) -> np.ndarray:
    """(nx * ny, 2) table points over the field, `inset` metres in from the walls."""
    xs = np.linspace(inset, table.field.length - inset, nx)
    ys = np.linspace(inset, table.field.width - inset, ny)
    return np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)




def spin_for(node, seconds: float) -> None:
    import rclpy

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)


class ProcessOutput:
    """Collects a node process's output in a thread, so a test can wait for a log line."""

    def __init__(self, process) -> None:
        import threading

        self.process = process
        self._lines: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self._lines.append(line)

    @property
    def text(self) -> str:
        return ''.join(self._lines)

    def wait_for(self, needle: str, timeout: float, node=None) -> None:
        """Until `needle` appears in the output (spinning `node` meanwhile, if given)."""
        deadline = time.monotonic() + timeout
        while needle not in self.text:
            assert self.process.poll() is None or needle in self.text, (
                f'process ended without {needle!r}:\n{self.text}')
            assert time.monotonic() < deadline, f'no {needle!r} in:\n{self.text}'
            if node is not None:
                spin_for(node, 0.05)
            else:
                time.sleep(0.05)

    def finish(self) -> str:
        """Stop the process (it must still be running) and return all its output."""
        assert self.process.poll() is None, 'the node died:\n' + self.text
        self.process.terminate()
        self.process.wait(timeout=10)
        self._thread.join(timeout=5)
        return self.text
