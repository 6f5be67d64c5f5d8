"""Package metadata and entry points: setup.cfg. Data files: the learned ball detector into
share/foosball_vision/models, taken from the workspace's models/ at build time (the checkout
keeps one tree for every package)."""

import os
from glob import glob

from setuptools import setup

PACKAGE = 'foosball_vision'
os.chdir(os.path.dirname(os.path.abspath(__file__)))  # data files are relative to this directory

setup(data_files=[
    ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
    (f'share/{PACKAGE}', ['package.xml']),
    (f'share/{PACKAGE}/models', sorted(glob('../../models/ball_detector.*')
                                       + glob('../../models/ball_proposals.*'))),
])
