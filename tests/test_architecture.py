"""Core logic never imports rclpy: only *_node modules (and ROS tools in bringup) may."""

from __future__ import annotations

import ast

from conftest import REPO_ROOT

# Modules that are ROS processes by nature, besides the *_node modules.
ROS_TOOL_MODULES = {'demo.py', 'launcher.py', 'recorder.py', 'replay.py'}


def imports_rclpy(source: str) -> bool:
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import) and any(a.name.split('.')[0] == 'rclpy'
                                                 for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and (node.module or '').split('.')[0] == 'rclpy':
            return True
    return False


def test_only_node_modules_import_rclpy():
    offenders = []
    for path in sorted((REPO_ROOT / 'src').glob('foosball_*/foosball_*/**/*.py')):
        allowed = path.stem.endswith('_node') or (
            path.parent.name == 'foosball_bringup' and path.name in ROS_TOOL_MODULES)
        if not allowed and imports_rclpy(path.read_text()):
            offenders.append(str(path.relative_to(REPO_ROOT)))
    assert not offenders, f'core modules importing rclpy: {offenders}'


def test_checker_detects_both_import_forms():
    assert imports_rclpy('import rclpy')
    assert imports_rclpy('from rclpy.node import Node')
    assert not imports_rclpy('import rclpyx\nfrom numpy import rclpy')
