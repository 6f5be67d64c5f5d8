"""Package metadata and entry points: setup.cfg. Data files: the learned ball detector into
share/foosball_vision/models, taken from the workspace's models/ at build time (the checkout
keeps one tree for every package)."""

import os
from pathlib import Path

from setuptools import setup

HERE = Path(__file__).resolve().parent
WORKSPACE = HERE.parents[1]
os.chdir(HERE)  # setuptools takes data files relative to the package directory


def tree(source: str, target: str, pattern: str = '**/*') -> list[tuple[str, list[str]]]:
    """(install directory, files) for every file under WORKSPACE/source matching pattern,
    installed below share/<package>/target with the same relative layout."""
    root = WORKSPACE / source
    if not root.is_dir():
        raise SystemExit(f'{root} not found: build from the workspace (colcon build in its root)')
    groups: dict[str, list[str]] = {}
    for path in sorted(root.glob(pattern)):
        if path.is_file() and '__pycache__' not in path.parts:
            directory = Path(target) / path.parent.relative_to(root)
            groups.setdefault(str(directory), []).append(os.path.relpath(path, HERE))
    return sorted(groups.items())


PACKAGE = 'foosball_vision'
STANDARD = [('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
            (f'share/{PACKAGE}', ['package.xml'])]

setup(data_files=STANDARD
      + tree('models', 'share/foosball_vision/models', 'ball_detector.*'))
