"""Each package of the design brief is built, indexed by ament and importable."""

from __future__ import annotations

import importlib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from conftest import REPO_ROOT

PYTHON_PACKAGES = [
    'foosball_sim', 'foosball_agents', 'foosball_vision', 'foosball_bridge', 'foosball_bringup',
]


def read_manifest(package: str) -> ET.Element:
    return ET.parse(REPO_ROOT / 'src' / package / 'package.xml').getroot()


@pytest.mark.parametrize('package', [*PYTHON_PACKAGES, 'foosball_interfaces'])
def test_manifest_is_format_3_and_named_after_its_directory(package):
    manifest = read_manifest(package)
    assert manifest.get('format') == '3'
    assert manifest.findtext('name') == package
    expected = 'ament_cmake' if package == 'foosball_interfaces' else 'ament_python'
    assert manifest.find('export/build_type').text == expected


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_python_package_is_installed_indexed_and_importable(package):
    share = Path(get_package_share_directory(package))
    assert (share / 'package.xml').is_file()
    module = importlib.import_module(package)
    installed_under = Path(get_package_prefix(package)).resolve()
    assert installed_under in Path(module.__file__).resolve().parents, (
        f'{package} imported from {module.__file__}, not from its colcon install prefix')


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_console_scripts_land_where_ros2_run_looks(package):
    manifest_scripts = (REPO_ROOT / 'src' / package / 'setup.py').read_text()
    lib_dir = Path(get_package_prefix(package)) / 'lib' / package
    for line in manifest_scripts.splitlines():
        if ' = ' in line and ':main' in line:
            executable = line.strip().strip("',").split(' = ')[0]
            assert (lib_dir / executable).is_file(), f'{executable} missing from {lib_dir}'


def test_interface_types_are_generated():
    from foosball_interfaces.msg import BallState, GameState, RodTargets
    from foosball_interfaces.srv import ResetGame

    assert len(RodTargets().slide) == 4 and len(RodTargets().spin) == 4
    assert BallState().position_stddev == 0.0
    assert GameState.PHASE_FINISHED == 4
    assert hasattr(ResetGame.Request(), 'seed') and hasattr(ResetGame.Response(), 'message')
