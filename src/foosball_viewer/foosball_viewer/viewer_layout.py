"""The Foxglove layout of a running or recorded match (config/foxglove/foosball.json), built
with the SDK's layout types so that its topics and fields are the project's own.

  python -m foosball_viewer.viewer_layout [PATH]     rewrite the committed layout

Panels: the 3D table (/table/scene; /table/markers, the same scene, off), the ball's velocity,
the agents' decision times, the score and game state, /diagnostics, and the raw /ball.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from foosball_core.table import TABLE_FRAME, config_dir, load_table
from foosball_core.topics import (
    AWAY_ROD_TARGETS,
    BALL,
    GAME_STATE,
    HOME_ROD_TARGETS,
    TABLE_MARKERS,
)
from foosball_viewer.scene_messages import SCENE_CHANNEL


def layout_path() -> Path:
    return config_dir() / 'foxglove' / 'foosball.json'


def build_layout():
    import foxglove.layouts as fl

    field = load_table().field
    three_d = fl.ThreeDeePanel(title='table', config=fl.ThreeDeeConfig(
        follow_tf=TABLE_FRAME, fixed_frame=TABLE_FRAME, follow_mode='follow-none',
        camera_state=fl.ThreeDeeCameraState(
            distance=1.8, perspective=True, phi=50.0, theta_offset=-90.0,
            target=(field.length / 2, field.width / 2, 0.0), target_offset=(0.0, 0.0, 0.0),
            target_orientation=(0.0, 0.0, 0.0, 1.0), fovy=45.0, near=0.01, far=50.0),
        topics={SCENE_CHANNEL: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                TABLE_MARKERS.name: fl.BaseRendererRosMarkerTopicSettings(visible=False)}))
    ball_velocity = fl.PlotPanel(title='ball velocity (m/s)', config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f'{BALL.name}.vx', label='vx'),
        fl.PlotSeries(value=f'{BALL.name}.vy', label='vy')]))
    decisions = fl.PlotPanel(title='decision time (s)', config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f'{HOME_ROD_TARGETS.name}.decision_time', label='home'),
        fl.PlotSeries(value=f'{AWAY_ROD_TARGETS.name}.decision_time', label='away')]))
    score = fl.PlotPanel(title='score', config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f'{GAME_STATE.name}.home_score', label='home'),
        fl.PlotSeries(value=f'{GAME_STATE.name}.away_score', label='away')]))
    game = fl.RawMessagesPanel(title='game state',
                               config=fl.RawMessagesConfig(topic_path=GAME_STATE.name))
    ball = fl.RawMessagesPanel(title='ball', config=fl.RawMessagesConfig(topic_path=BALL.name))
    diagnostics = fl.DiagnosticsSummaryPanel(title='diagnostics')

    def column(*panels):
        return fl.SplitContainer(direction='column', items=[
            fl.SplitItem(proportion=1, content=panel) for panel in panels])

    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=3, content=column(three_d, fl.SplitContainer(
            direction='row', items=[fl.SplitItem(proportion=1, content=ball_velocity),
                                    fl.SplitItem(proportion=1, content=decisions)]))),
        fl.SplitItem(proportion=1, content=column(score, game, ball, diagnostics)),
    ]))


def layout_json() -> str:
    """The layout as the committed file holds it (indented JSON, one trailing newline)."""
    return json.dumps(json.loads(build_layout().to_json()), indent=2, sort_keys=True) + '\n'


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    path = Path(argv[0]) if argv else layout_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(layout_json())
    print(path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
