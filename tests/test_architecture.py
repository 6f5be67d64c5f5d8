"""The package architecture, checked from the source (docs/architecture.md):

- core logic never imports rclpy (only *_node modules and the few ROS tools do);
- packages import each other one way only: core <- sim, agents, vision, bridge, bag <- viewer,
  evaluation <- learning <- bringup (no import of a sibling or of a higher layer), counting
  imports written as strings (`'foosball_x.module'`, `'foosball_x.module:function'`: the
  command table, entry points, trainers) as imports;
- no import cycle between modules, counting imports inside functions too, so a function-local
  import cannot hide one;
- foosball_core imports none of pymunk, numba, torch or OpenCV, and the real-table packages
  (vision, bridge) load with pymunk unimportable;
- every package.xml lists, as exec_depend, what its code imports (and no foosball package
  that it does not import), and foosball_bringup every package its launch files start nodes of;
- `foosball --help` imports no subcommand module.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import pytest
from conftest import REPO_ROOT

SRC = REPO_ROOT / 'src'

# Modules that are ROS processes or ROS plumbing by nature, besides the *_node modules.
ROS_TOOL_MODULES = {
    ('foosball_bringup', 'demo.py'),
    ('foosball_bag', 'recorder.py'),
    ('foosball_bag', 'replay.py'),
    ('foosball_core', 'node_runner.py'),
}

# The foosball packages each package may import (foosball_interfaces, messages only, is open
# to all of them).
ALLOWED_IMPORTS: dict[str, set[str]] = {
    'foosball_core': set(),
    'foosball_sim': {'foosball_core'},
    'foosball_agents': {'foosball_core'},
    'foosball_vision': {'foosball_core'},
    'foosball_bridge': {'foosball_core'},
    'foosball_bag': {'foosball_core'},
    'foosball_viewer': {'foosball_core', 'foosball_bag'},
    'foosball_evaluation': {'foosball_core', 'foosball_sim', 'foosball_agents',
                            'foosball_vision'},
    'foosball_learning': {'foosball_core', 'foosball_sim', 'foosball_agents',
                          'foosball_evaluation'},
    'foosball_bringup': {'foosball_core', 'foosball_sim', 'foosball_agents', 'foosball_vision',
                         'foosball_bridge', 'foosball_bag', 'foosball_viewer',
                         'foosball_evaluation', 'foosball_learning'},
}
FORBIDDEN_IN_CORE = {'pymunk', 'numba', 'torch', 'cv2'}

# rosdep keys of the Python modules the code imports (what package.xml must name).
ROSDEP_KEYS = {
    'cv2': 'python3-opencv',
    'foxglove': 'foxglove_sdk_pip',  # PyPI's foxglove-sdk, as rosdep names pip packages
    'gymnasium': 'python3-gymnasium',
    'matplotlib': 'python3-matplotlib',
    'mpl_toolkits': 'python3-matplotlib',  # matplotlib's 3D axes
    'mcap': 'python3-mcap',
    'numba': 'python3-numba',
    'numpy': 'python3-numpy',
    'onnxruntime': 'python3-onnxruntime-pip',  # rosdep's key for PyPI's CPU onnxruntime
    'pettingzoo': 'python3-pettingzoo',
    'pymunk': 'python3-pymunk',
    'ray': 'python3-ray',
    'rosbags': 'python3-rosbags',
    'scipy': 'python3-scipy',
    'serial': 'python3-serial',
    'torch': 'python3-torch',
    'tqdm': 'python3-tqdm',
    'websockets': 'python3-websockets',
    'yaml': 'python3-yaml',
}
ROS_PACKAGES = {
    'ament_index_python', 'builtin_interfaces', 'diagnostic_msgs', 'foosball_interfaces',
    'geometry_msgs',
    'rcl_interfaces', 'rclpy', 'rosgraph_msgs', 'sensor_msgs', 'std_msgs', 'std_srvs',
    'visualization_msgs',
}


def python_packages() -> list[str]:
    return sorted(path.parent.name for path in SRC.glob('foosball_*/setup.py'))


def module_files(package: str) -> list[Path]:
    return sorted((SRC / package / package).rglob('*.py'))


def module_name(path: Path) -> str:
    """src/foosball_x/foosball_x/a/b.py -> foosball_x.a.b (a package's __init__: its name)."""
    names = list(path.relative_to(SRC).with_suffix('').parts[1:])
    if names[-1] == '__init__':
        names.pop()
    return '.'.join(names)


# A module named in a string: 'foosball_x.a.b' or an entry point 'foosball_x.a.b:function'.
MODULE_STRING = re.compile(r'(foosball_[a-z_]+(?:\.[a-z_0-9]+)*)(?::[A-Za-z_][A-Za-z_0-9]*)?')


def imported_modules(path: Path, strings: bool = True) -> Iterator[str]:
    """Every module an import statement anywhere in the file names (functions included), and
    every module a string constant names whole (importlib's way: the command table, trainers,
    entry points, `python -m` lines) unless `strings` is False; `from a import b` yields a.b as
    well as a, so that a submodule counts. (The project uses no relative imports; a relative
    one fails this test suite loudly.)"""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if strings and isinstance(node, ast.Constant) and isinstance(node.value, str):
            if match := MODULE_STRING.fullmatch(node.value):
                yield match.group(1)
        elif isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f'{path}: relative import of {node.module!r}')
            yield node.module
            yield from (f'{node.module}.{alias.name}' for alias in node.names)


@cache
def all_modules() -> dict[str, Path]:
    return {module_name(path): path for package in python_packages()
            for path in module_files(package)}


def top_level_imports(package: str) -> set[str]:
    tops = set()
    for path in module_files(package):
        tops |= {name.split('.')[0] for name in imported_modules(path)}
    return {top for top in tops if top and top not in sys.stdlib_module_names} - {package}


def imports_rclpy(source: str) -> bool:
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import) and any(a.name.split('.')[0] == 'rclpy'
                                                 for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and (node.module or '').split('.')[0] == 'rclpy':
            return True
    return False


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed graph as a list of nodes (first repeated last), or None."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for target in sorted(graph.get(node, ())):
            if state.get(target) == 1:
                return [*path[path.index(target):], target]
            if target not in state and (found := visit(target)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def module_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports with an import statement (a package's __init__
    only where it is the module named, not for every submodule import)."""
    modules = all_modules()
    graph = {}
    for name, path in modules.items():
        targets = {target for target in imported_modules(path, strings=False)
                   if target in modules}
        # `from pkg.mod import X` also yields pkg.mod.X; keep only real modules, and drop the
        # parent package when a submodule of it was named.
        graph[name] = {t for t in targets if t != name and not any(
            other.startswith(t + '.') for other in targets)}
    return graph


# --- the tests ------------------------------------------------------------------------------


def test_only_node_modules_import_rclpy():
    offenders = []
    for path in sorted(SRC.glob('foosball_*/foosball_*/**/*.py')):
        allowed = path.stem.endswith('_node') or (path.parent.name, path.name) in ROS_TOOL_MODULES
        if not allowed and imports_rclpy(path.read_text()):
            offenders.append(str(path.relative_to(REPO_ROOT)))
    assert not offenders, f'core modules importing rclpy: {offenders}'


def test_the_ros_tool_list_names_only_modules_that_import_rclpy():
    stale = sorted(f'{package}/{name}' for package, name in ROS_TOOL_MODULES
                   if not imports_rclpy((SRC / package / package / name).read_text()))
    assert not stale, f'ROS_TOOL_MODULES lists modules that never import rclpy: {stale}'


def test_checker_detects_both_import_forms():
    assert imports_rclpy('import rclpy')
    assert imports_rclpy('from rclpy.node import Node')
    assert not imports_rclpy('import rclpyx\nfrom numpy import rclpy')


def test_every_python_package_has_a_layer():
    assert set(python_packages()) == set(ALLOWED_IMPORTS)


@pytest.mark.parametrize('package', sorted(ALLOWED_IMPORTS))
def test_packages_import_only_the_layers_below(package):
    imported = {top for top in top_level_imports(package) if top.startswith('foosball_')}
    forbidden = imported - ALLOWED_IMPORTS[package] - {'foosball_interfaces'}
    assert not forbidden, f'{package} imports {sorted(forbidden)} (docs/architecture.md)'


def test_no_import_cycle_between_modules_even_inside_functions():
    cycle = find_cycle(module_graph())
    assert cycle is None, 'import cycle: ' + ' -> '.join(cycle)


def test_cycle_finder_finds_a_cycle_and_passes_a_tree():
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b', 'c'}, 'b': {'c'}, 'c': set()}) is None


def test_modules_named_in_strings_count(tmp_path):
    module = tmp_path / 'foosball_x' / 'foosball_x' / 'm.py'
    module.parent.mkdir(parents=True)
    module.write_text("COMMANDS = {'a': ('foosball_y.n', 'help')}\n"
                      "ENTRY = 'foosball_z.m:main'\nTEXT = 'foosball_w is a word here'\n")
    named = set(imported_modules(module))
    assert {'foosball_y.n', 'foosball_z.m'} <= named
    assert not any(name.startswith('foosball_w') for name in named)


def test_function_local_imports_count(tmp_path):
    module = tmp_path / 'foosball_x' / 'foosball_x' / 'm.py'
    module.parent.mkdir(parents=True)
    module.write_text('def f():\n    from foosball_y.n import g\n    return g\n')
    assert 'foosball_y.n' in set(imported_modules(module))


def test_core_imports_no_heavy_library():
    heavy = top_level_imports('foosball_core') & FORBIDDEN_IN_CORE
    assert not heavy, f'foosball_core imports {sorted(heavy)}'


def test_vision_and_bridge_load_without_pymunk():
    """Every module of the real-table packages imports with pymunk unimportable, and none of
    them loads the simulator."""
    modules = [name for name in all_modules()
               if name.split('.')[0] in ('foosball_vision', 'foosball_bridge')]
    script = (
        'import importlib, sys\n'
        'sys.modules["pymunk"] = None  # import pymunk now raises ImportError\n'
        f'for name in {modules!r}:\n'
        '    importlib.import_module(name)\n'
        'loaded = sorted(m for m in sys.modules if m.split(".")[0] == "foosball_sim")\n'
        'assert not loaded, loaded\n'
        'print("ok", len(' f'{modules!r}' '))\n'
    )
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith('ok')


def test_the_pymunk_block_itself_works():
    result = subprocess.run(
        [sys.executable, '-c',
         'import sys; sys.modules["pymunk"] = None; import foosball_sim.physics'],
        capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and 'pymunk' in result.stderr


def exec_depends(package: str) -> set[str]:
    root = ElementTree.parse(SRC / package / 'package.xml').getroot()
    return {element.text.strip() for element in root.iter('exec_depend')}


@pytest.mark.parametrize('package', sorted(ALLOWED_IMPORTS))
def test_package_xml_lists_what_the_code_imports(package):
    imported = top_level_imports(package)
    unknown = sorted(imported - set(ROSDEP_KEYS) - ROS_PACKAGES
                     - {p for p in imported if p.startswith('foosball_')})
    assert not unknown, f'{package} imports {unknown}: add their rosdep keys to this test'
    needed = {ROSDEP_KEYS.get(top, top) for top in imported}
    declared = exec_depends(package)
    missing = sorted(needed - declared)
    assert not missing, f'{package}/package.xml lacks exec_depend {missing}'
    launched = launch_packages() if package == 'foosball_bringup' else set()
    stale = sorted(declared - needed - launched)
    assert not stale, f'{package}/package.xml depends on {stale}, which its code never imports'


def launch_packages() -> set[str]:
    """The packages whose nodes foosball_bringup's launch files start (`pkg:`)."""
    packages = set()
    for path in sorted((REPO_ROOT / 'config' / 'launch').glob('*.launch.yaml')):
        packages |= set(re.findall(r'^\s*-?\s*pkg:\s*([A-Za-z_0-9]+)', path.read_text(), re.M))
    return packages


def test_bringup_depends_on_every_package_its_launch_files_start():
    started = launch_packages()
    assert {'foosball_sim', 'foosball_agents', 'foosball_bag'} <= started  # the finder works
    missing = sorted(started - exec_depends('foosball_bringup'))
    assert not missing, f'foosball_bringup/package.xml lacks exec_depend {missing} (launch files)'


def test_foosball_help_imports_no_subcommand():
    script = (
        'import contextlib, io, sys\n'
        'from foosball_bringup import cli\n'
        'with contextlib.redirect_stdout(io.StringIO()) as out:\n'
        '    try:\n'
        '        cli.main(["--help"])\n'
        '    except SystemExit:\n'
        '        pass\n'
        'assert "tournament" in out.getvalue(), out.getvalue()\n'
        'print(sorted(m for m in sys.modules if m.startswith("foosball_")))\n'
    )
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "['foosball_bringup', 'foosball_bringup.cli']"
