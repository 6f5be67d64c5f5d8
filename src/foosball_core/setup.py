"""Package metadata and entry points: setup.cfg. Data files: the configuration tree (table
description, hardware, cameras, vision, agents, training, experiments, parameter files; the
launch files are foosball_bringup's) into share/foosball_core/config, taken from the workspace's
config/ at build time (the checkout keeps one tree for every package)."""

import os
from pathlib import Path

from setuptools import setup

HERE = Path(__file__).resolve().parent
WORKSPACE = HERE.parents[1]
os.chdir(HERE)  # setuptools takes data files relative to the package directory


def tree(source: str, target: str, pattern: str = '**/*',
         exclude: tuple[str, ...] = ()) -> list[tuple[str, list[str]]]:
    """(install directory, files) for every file under WORKSPACE/source matching pattern and
    outside the `exclude` subdirectories, installed below target with the same layout."""
    root = WORKSPACE / source
    if not root.is_dir():
        raise SystemExit(f'{root} not found: build from the workspace (colcon build in its root)')
    groups: dict[str, list[str]] = {}
    for path in sorted(root.glob(pattern)):
        relative = path.relative_to(root)
        if path.is_file() and '__pycache__' not in path.parts and relative.parts[0] not in exclude:
            directory = Path(target) / path.parent.relative_to(root)
            groups.setdefault(str(directory), []).append(os.path.relpath(path, HERE))
    return sorted(groups.items())


PACKAGE = 'foosball_core'
STANDARD = [('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
            (f'share/{PACKAGE}', ['package.xml'])]

setup(data_files=STANDARD
      + tree('config', 'share/foosball_core/config', exclude=('launch',)))
