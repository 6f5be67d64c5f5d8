"""The environments' rgb_array rendering: the table as `foosball video` draws it."""

from __future__ import annotations

import numpy as np

from foosball_sim.drawing import MatchDrawing, score_caption
from foosball_sim.game import Game

RENDER_MODES = ('rgb_array',)
RENDER_WIDTH = 640  # pixels of a rendered frame (16:9)


def check_render_mode(render_mode: str | None) -> str | None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f'render_mode must be None or one of {RENDER_MODES}, not '
                         f'{render_mode!r}')
    return render_mode


def draw_frame(drawing: MatchDrawing, game: Game, home: str, away: str) -> np.ndarray:
    caption = score_caption(home, away, game.score, game.elapsed, game.rules.time_limit)
    return np.ascontiguousarray(drawing.draw(game.physics, caption)[:, :, ::-1])

