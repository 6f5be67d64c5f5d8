"""Package metadata, entry points and data files: setup.cfg."""

from setuptools import setup

setup()
