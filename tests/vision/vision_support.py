"""Helpers of the vision tests: synthetic cameras and frames, table grids, ROS spinning."""

from __future__ import annotations

import time

import numpy as np

from foosball_core.table import ROD_COUNT, Table, Team
from foosball_sim.camera import CameraConfig, SyntheticCamera
from foosball_sim.physics import TablePhysics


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
