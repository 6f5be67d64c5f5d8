"""Package metadata and entry points: setup.cfg. Data files: the launch files into
share/foosball_bringup/launch, taken from the workspace's config/launch/ at build time (the
checkout keeps one tree for every package)."""

import os
from glob import glob

from setuptools import setup

PACKAGE = 'foosball_bringup'
os.chdir(os.path.dirname(os.path.abspath(__file__)))  # data files are relative to this directory

setup(data_files=[
    ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
    (f'share/{PACKAGE}', ['package.xml']),
    (f'share/{PACKAGE}/launch', sorted(glob('../../config/launch/*.launch.yaml'))),
    ('bin', ['bin/foosball']),  # `foosball` on PATH once the install space is sourced
])
