"""A match as a picture: the synthetic camera's top-down view of the table with a score line.

`foosball video` draws recorded matches with it, and the Gymnasium and PettingZoo
environments' `render()` (render_mode 'rgb_array') draw the running game.
"""

from __future__ import annotations

import cv2
import numpy as np

from foosball_core.table import Table
from foosball_sim.camera import CameraConfig, SyntheticCamera
from foosball_sim.physics import TablePhysics


class MatchDrawing:
    """Draws a TablePhysics with a caption, `width` pixels wide (16:9)."""

    def __init__(self, table: Table, width: int = 960) -> None:
        height = round(width * 9 / 16)
        margin = max(8, round(40 * width / 960))
        self.camera = SyntheticCamera(table, CameraConfig(width=width, height=height,
                                                          margin_px=margin))
        self.scale = width / 960

    def draw(self, physics: TablePhysics, caption: str = '') -> np.ndarray:
        """The picture (BGR uint8, H x W x 3) of the table as it is, the caption on top."""
        frame = self.camera.render(physics)
        if caption:
            origin = (round(12 * self.scale), round(28 * self.scale))
            size = 0.8 * self.scale
            cv2.putText(frame, caption, origin, cv2.FONT_HERSHEY_SIMPLEX, size, (0, 0, 0),
                        max(1, round(4 * self.scale)), cv2.LINE_AA)
            cv2.putText(frame, caption, origin, cv2.FONT_HERSHEY_SIMPLEX, size,
                        (255, 255, 255), max(1, round(2 * self.scale)), cv2.LINE_AA)
        return frame


def score_caption(home: str, away: str, score, elapsed: float, time_limit: float) -> str:
    return (f'{home} {int(score[0])} : {int(score[1])} {away}    '
            f'{elapsed:6.2f} s / {time_limit:g} s')
