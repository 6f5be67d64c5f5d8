"""Package metadata and entry points: setup.cfg. Data files: the learned agents' checkpoints into
share/foosball_agents/models, taken from the workspace's models/ at build time (the checkout
keeps one tree for every package)."""

import os
from glob import glob

from setuptools import setup

PACKAGE = 'foosball_agents'
os.chdir(os.path.dirname(os.path.abspath(__file__)))  # data files are relative to this directory

setup(data_files=[
    ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
    (f'share/{PACKAGE}', ['package.xml']),
    (f'share/{PACKAGE}/models',
     sorted(glob('../../models/learned.*') + glob('../../models/guided_*')
            + glob('../../models/ppo_*'))),
])
