"""The launch files use only what the ROS 2 Jazzy YAML launch frontend accepts, and
`foosball launch` refuses what that frontend refuses, so the same files run under `ros2 launch`.

The frontend's rules are recorded below from its Jazzy source (ros2/launch tag 3.4.3, commit
09403fcebedb68dd259e9ab6b35bd8712b6596ec; ros2/launch_ros tag 0.26.6, commit
62c56e53e86812023697fe330c83d327f54e7b18): an entity whose mapping holds a key its parse
method never reads is refused by launch_yaml/launch_yaml/entity.py
`Entity.assert_entity_completely_parsed` ("Unexpected key(s) found in `arg`: {'choices'}"),
which launch/launch/frontend/expose.py runs after every action's parse. Neither package is on
the project's package index: their sources at those commits are in tests/third_party (its
README), and the real parser checks every launch file, every refusal below, and the cases
where `foosball launch` must refuse whatever the real parser refuses.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from bringup_support import run_foosball
from conftest import REPO_ROOT

from foosball_bringup import launch_file
from foosball_bringup.launch_file import (
    FrontendError,
    LaunchError,
    UnsupportedConstructError,
    plan_launch,
)

LAUNCH_FILES = sorted((REPO_ROOT / 'config' / 'launch').glob('*.launch.yaml'))
TEST_LAUNCH_FILES = sorted((REPO_ROOT / 'tests' / 'bringup' / 'launch').glob('*.launch.yaml'))
THIRD_PARTY = REPO_ROOT / 'tests' / 'third_party'

IF_UNLESS = {'if', 'unless'}  # launch/launch/action.py Action.parse
# launch/launch/actions/execute_process.py ExecuteProcess.parse (launch_ros's node calls it
# with ignore=['cmd'])
PROCESS = {'cwd', 'name', 'on_exit', 'launch-prefix', 'output', 'respawn',
           'respawn_max_retries', 'respawn_delay', 'sigkill_timeout', 'sigterm_timeout', 'shell',
           'emulate_tty', 'env'}
PUSH_ROS_NAMESPACE = 'launch_ros 0.26.6 launch_ros/launch_ros/actions/push_ros_namespace.py'
# action: (the keys its parse reads, where), in launch 3.4.3 unless it says launch_ros
RECORDED_ACTIONS = {
    'arg': ({'name', 'default', 'description', 'choice'},
            'launch/launch/actions/declare_launch_argument.py'),
    'let': ({'name', 'value'}, 'launch/launch/actions/set_launch_configuration.py'),
    'log': ({'message'}, 'launch/launch/actions/log_info.py'),
    'set_env': ({'name', 'value'}, 'launch/launch/actions/set_environment_variable.py'),
    'unset_env': ({'name'}, 'launch/launch/actions/unset_environment_variable.py'),
    'append_env': ({'name', 'value', 'prepend', 'separator'},
                   'launch/launch/actions/append_environment_variable.py'),
    'reset_env': (set(), 'launch/launch/actions/reset_environment.py'),
    'reset': ({'keep'}, 'launch/launch/actions/reset_launch_configurations.py'),
    'shutdown': ({'reason'}, 'launch/launch/actions/shutdown_action.py'),
    'group': ({'scoped', 'forwarding', 'keep', 'children'},
              'launch/launch/actions/group_action.py (children: launch_yaml entity.py)'),
    'timer': ({'period', 'cancel_on_shutdown', 'children'},
              'launch/launch/actions/timer_action.py'),
    'include': ({'file', 'arg'}, 'launch/launch/actions/include_launch_description.py'),
    'executable': (PROCESS | {'cmd'}, 'launch/launch/actions/execute_process.py'),
    'node': (PROCESS | {'pkg', 'exec', 'name', 'node-name', 'exec_name', 'namespace', 'args',
                        'ros_args', 'param', 'remap'},
             'launch_ros 0.26.6 launch_ros/launch_ros/actions/node.py Node.parse'),
    'push-ros-namespace': ({'namespace'}, PUSH_ROS_NAMESPACE),
    'push_ros_namespace': ({'namespace'}, PUSH_ROS_NAMESPACE),
}
# Exposed by launch_ros 0.26.6 (launch_ros/launch_ros/actions/), not run by `foosball launch`.
RECORDED_OTHER_ACTIONS = {'set_parameter', 'set_parameters_from_file', 'set_remap',
                          'set_use_sim_time', 'set_ros_log_dir', 'ros_timer', 'node_container',
                          'load_composable_node'}
# (entity, list attribute): keys of its items; None: the frontend never checks them.
RECORDED_SUB_ENTITIES = {
    ('arg', 'choice'): None,  # declare_launch_argument.py: choice.get_attr('value') only
    ('include', 'arg'): {'name', 'value'},  # include_launch_description.py
    ('group', 'keep'): {'name', 'value'},  # group_action.py
    ('reset', 'keep'): {'name', 'value'},  # reset_launch_configurations.py
    ('executable', 'env'): {'name', 'value'},  # execute_process.py
    ('node', 'env'): {'name', 'value'},  # execute_process.py, through Node.parse
    ('node', 'remap'): {'from', 'to'},  # launch_ros node.py
}
# launch_ros node.py Node.parse_nested_parameters: {from, allow_substs}, or a named parameter
RECORDED_PARAM_FILE = {'from', 'allow_substs'}
RECORDED_PARAM = {'name', 'type', 'value', 'param'}
# @expose_substitution in launch/launch/substitutions/ and launch_ros/launch_ros/substitutions/
RECORDED_SUBSTITUTIONS = {
    'var', 'env', 'dirname', 'filename', 'find-exec', 'eval', 'anon', 'command', 'file-content',
    'if', 'not', 'and', 'or', 'any', 'all', 'equals', 'not-equals', 'launch_log_dir', 'log_dir',
    'find-pkg-prefix', 'find-pkg-share', 'exec-in-pkg', 'param'}


def test_the_launcher_checks_what_the_jazzy_source_defines():
    assert {kind: set(keys) for kind, keys in launch_file.JAZZY_ACTIONS.items()} == {
        kind: keys | IF_UNLESS for kind, (keys, _source) in RECORDED_ACTIONS.items()}
    assert launch_file.JAZZY_OTHER_ACTIONS == RECORDED_OTHER_ACTIONS
    assert {k: v and set(v) for k, v in launch_file.JAZZY_SUB_ENTITIES.items()} == \
        RECORDED_SUB_ENTITIES
    assert launch_file.JAZZY_PARAM_FILE_KEYS == RECORDED_PARAM_FILE
    assert launch_file.JAZZY_PARAM_KEYS == RECORDED_PARAM
    assert launch_file.JAZZY_SUBSTITUTIONS == RECORDED_SUBSTITUTIONS


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_every_launch_file_passes_the_frontend_check(path):
    plan_launch(path, resolve=False)  # the check runs on every file read, included ones too
    plan_launch(path, {'viewer': 'true'} if 'viewer_port' in path.read_text() else {},
                resolve=False)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'test.launch.yaml'
    path.write_text('launch:\n' + textwrap.dedent(text))
    return path


# What the Jazzy frontend refuses: (launch entries, words of the one-line error).
REFUSED = {
    'choices': ("- arg: {name: mode, default: a, choices: [a, b]}\n",
                "launch[0].arg: key 'choices' is not accepted by the ROS 2 Jazzy"),
    'node key': ("- node: {pkg: foosball_sim, exec: sim_node, nmae: x}\n",
                 "launch[0].node: key 'nmae'"),
    'include arg key': ("- include: {file: x.yaml, arg: [{name: a, value: b, default: c}]}\n",
                        "launch[0].include.arg[0]: key 'default'"),
    'remap key': ("- node: {pkg: p, exec: e, remap: [{from: a, to: b, via: c}]}\n",
                  "launch[0].node.remap[0]: key 'via'"),
    'env key': ("- executable: {cmd: ls, env: [{name: A, val: b}]}\n",
                "launch[0].executable.env[0]: key 'val'"),
    'param from and name': ("- node: {pkg: p, exec: e, param: [{from: f.yaml, name: x}]}\n",
                            "launch[0].node.param[0]: key 'name'"),
    'param file with a value': ("- node: {pkg: p, exec: e, param: [{from: f.yaml, value: 1}]}\n",
                                "launch[0].node.param[0]: key 'value'"),
    'nested param from': ("- node: {pkg: p, exec: e, param: [{name: a, param: [{from: f}]}]}\n",
                          "launch[0].node.param[0].param[0]: key 'from'"),
    'empty entity list': ("- node: {pkg: p, exec: e, remap: []}\n",
                          "takes 'remap' as a non-empty list of mappings"),
    'unknown action': ("- nodes: {pkg: p, exec: e}\n", "'nodes' is no action of the ROS 2"),
    'optenv': ("- log: {message: 'x$(optenv HOME)'}\n", '$(optenv ...) is no substitution'),
    'quote across a substitution': (
        "- executable: {cmd: \"sh -c 'sleep $(var t); true'\"}\n",
        "launch[0].executable.cmd: shlex cannot split \"sh -c 'sleep \" (No closing quotation)"),
    'inactive branch': ("- group:\n    if: 'false'\n    children:\n"
                        "    - arg: {name: a, choices: [x]}\n",
                        "launch[0].group.children[0].arg: key 'choices'"),
    'group without children': ("- group: {scoped: 'true'}\n",
                               "launch[0].group: `group` without `children`"),
    'timer without children': ("- timer: {period: '1'}\n",
                               "launch[0].timer: `timer` without `children`"),
    'nested group without children': ("- group:\n    children:\n"
                                      "    - group: {scoped: 'false'}\n",
                                      "launch[0].group.children[0].group: `group` without"),
    'if and unless': ("- log: {message: x, if: 'true', unless: 'false'}\n",
                      "launch[0].log: `if` and `unless` on one action"),
    'if and unless, inactive': ("- let: {name: a, value: b, if: 'false', unless: 'true'}\n",
                                "launch[0].let: `if` and `unless` on one action"),
}


@pytest.mark.parametrize('case', REFUSED.values(), ids=REFUSED.keys())
def test_foosball_launch_refuses_what_the_frontend_refuses(tmp_path, case):
    text, words = case
    with pytest.raises(FrontendError) as error:
        plan_launch(write(tmp_path, text), resolve=False)
    message = str(error.value)
    assert message.startswith('test.launch.yaml: ') and words in message
    assert '\n' not in message


def test_the_refusal_is_one_line_naming_file_entity_and_key(tmp_path):
    path = write(tmp_path, REFUSED['choices'][0])
    result = run_foosball('launch', str(path), '--print')
    assert result.returncode == 2 and result.stdout == ''
    (line,) = result.stderr.splitlines()
    assert line.startswith("foosball launch: test.launch.yaml: launch[0].arg: key 'choices'")
    assert 'choice: [{value: A}, {value: B}]' in line  # how to write it instead


def test_choices_are_still_checked(tmp_path):
    path = write(tmp_path, "- arg: {name: mode, default: a, choice: [{value: a}, {value: b}]}\n")
    assert plan_launch(path, {'mode': 'b'}).arguments[0].choices == ['a', 'b']
    with pytest.raises(LaunchError, match=r"'mode' is 'c', expected one of \['a', 'b'\]"):
        plan_launch(path, {'mode': 'c'})
    with pytest.raises(LaunchError, match=r"mode' is 'x', expected one of \['lockstep'"):
        plan_launch(REPO_ROOT / 'config' / 'launch' / 'sim_match.launch.yaml', {'mode': 'x'},
                    resolve=False)


def test_command_lines_are_split_as_ros2_launch_splits_them(tmp_path):
    path = write(tmp_path, """\
        - arg: {name: options, default: '--a 1'}
        - arg: {name: empty, default: ''}
        - executable: {cmd: "run 'one two' x$(var options)y $(var empty) $(var options) end"}
        """)
    (process,) = plan_launch(path).processes
    # Each substitution's value stays one argument (or part of one), as under ros2 launch.
    assert process.cmd == ['run', 'one two', 'x--a 1y', '', '--a 1', 'end']


def test_options_may_follow_the_file():
    result = run_foosball('launch', 'sim_match', '--print', 'bag:=/tmp/x', 'record:=true')
    assert result.returncode == 0, result.stderr
    assert 'output:=/tmp/x' in result.stdout and '[sim_node]' in result.stdout


# More files for the side-by-side check: (launch entries, whether the real parser takes them).
# Where it refuses, `foosball launch` must refuse too; where it takes them, `foosball launch`
# runs them or says it does not support the construct (it runs a subset of ROS 2 launch).
SIDE_BY_SIDE = {
    'arg without name': ('- arg: {default: a}\n', False),
    'unclosed substitution': ("- log: {message: '$(var a'}\n", False),
    'choice with another key': ('- arg: {name: m, default: a, choice: [{value: a, x: 1}]}\n',
                                True),
    'choice without value': ('- arg: {name: m, default: a, choice: [{x: a}]}\n', False),
    'env without a name': ("- log: {message: '$(env)'}\n", False),
    'eval': ("- log: {message: \"$(eval '1+1')\"}\n", True),
    'find-pkg-share with two': ("- log: {message: '$(find-pkg-share a b)'}\n", False),
    'anon without a name': ("- log: {message: '$(anon)'}\n", False),
    'dirname with an argument': ("- log: {message: '$(dirname x)'}\n", False),
    'group forwarding': ("- group: {forwarding: 'false', children: [{log: {message: a}}]}\n",
                         True),
    'children as a mapping': ('- group:\n    children: {log: {message: a}}\n', False),
    'include without file': ('- include: {arg: [{name: a, value: b}]}\n', False),
    'include arg as a mapping': ('- include: {file: x.yaml, arg: {name: a, value: b}}\n', False),
    'log without message': ('- log: {}\n', False),
    'node without exec': ('- node: {pkg: p}\n', False),
    'param as a mapping': ('- node: {pkg: p, exec: e, param: {name: a, value: b}}\n', False),
    'param with a condition': ("- node: {pkg: p, exec: e, param: [{name: a, value: b, "
                               "if: 'true'}]}\n", False),
    'param with a type': ("- node: {pkg: p, exec: e, param: [{name: a, value: '1', "
                          "type: str}]}\n", True),
    'remap without to': ('- node: {pkg: p, exec: e, remap: [{from: a}]}\n', False),
    'timer without period': ('- timer:\n    children:\n    - log: {message: hi}\n', False),
    'timer period a word': ('- timer: {period: abc, children: [{log: {message: a}}]}\n', False),
    'let and log': ("- let: {name: a, value: b}\n- log: {message: '$(var a)'}\n", True),
}


# Run in a process of its own: importing `launch` makes every logger created afterwards a
# LaunchLogger that does not propagate (launch/logging/__init__.py), which would blind the
# later tests of the same worker that read logs.
REAL_PARSER = """
import json, sys
import launch_ros, launch_yaml
print(json.dumps({'modules': [launch_yaml.__file__, launch_ros.__file__]}))
for path in sys.argv[1:]:
    try:
        root, parser = launch_yaml.Parser.load(path)
        parser.parse_description(root)
        error = None
    except Exception as caught:
        error = f'{type(caught).__name__}: {caught}'
    print(json.dumps({'path': path, 'error': error}))
"""


@pytest.fixture(scope='module')
def real_verdicts(tmp_path_factory) -> dict[str, str | None]:
    """What the Jazzy frontend (tests/third_party/ros2_launch, the commits recorded above; with
    launch_ros loaded, so that its actions and substitutions are there) says to every launch
    file, REFUSED case and SIDE_BY_SIDE case, keyed by file path or case name: None where it
    loads and parses the file as `ros2 launch FILE` does before it runs anything, else the
    error."""
    scratch = tmp_path_factory.mktemp('real_parser')
    paths = {str(path): str(path) for path in LAUNCH_FILES + TEST_LAUNCH_FILES}
    for cases in (REFUSED, SIDE_BY_SIDE):
        for index, (name, (text, *_)) in enumerate(cases.items()):
            case_dir = scratch / f'{"refused" if cases is REFUSED else "side"}_{index}'
            case_dir.mkdir()
            paths[name] = str(write(case_dir, text))
    environment = dict(os.environ)
    search = [str(THIRD_PARTY / 'ros2_launch'), str(THIRD_PARTY / 'stand_ins')]
    environment['PYTHONPATH'] = os.pathsep.join(
        search + [p for p in sys.path if p] + [environment.get('PYTHONPATH', '')])
    environment['AMENT_PREFIX_PATH'] = os.pathsep.join(filter(None, [
        str(THIRD_PARTY / 'ros2_launch'), environment.get('AMENT_PREFIX_PATH', '')]))
    result = subprocess.run([sys.executable, '-c', REAL_PARSER, *paths.values()],
                            capture_output=True, text=True, env=environment, timeout=300,
                            check=False)
    assert result.returncode == 0, result.stderr
    first, *lines = (json.loads(line) for line in result.stdout.splitlines())
    assert all(Path(module).is_relative_to(THIRD_PARTY) for module in first['modules']), first
    by_path = {line['path']: line['error'] for line in lines}
    return {key: by_path[path] for key, path in paths.items()}


@pytest.mark.parametrize('path', LAUNCH_FILES + TEST_LAUNCH_FILES, ids=lambda p: p.name)
def test_the_real_jazzy_parser_takes_every_launch_file(real_verdicts, path):
    assert real_verdicts[str(path)] is None


@pytest.mark.parametrize('name', REFUSED)
def test_the_real_jazzy_parser_refuses_what_foosball_launch_refuses(real_verdicts, name):
    assert real_verdicts[name] is not None


@pytest.mark.parametrize('name', SIDE_BY_SIDE)
def test_foosball_launch_refuses_whatever_the_real_parser_refuses(real_verdicts, tmp_path,
                                                                  name):
    text, taken = SIDE_BY_SIDE[name]
    assert (real_verdicts[name] is None) == taken, real_verdicts[name]
    path = write(tmp_path, text)
    if not taken:
        with pytest.raises(LaunchError):
            plan_launch(path, resolve=False)
    else:  # runs under ros2 launch; `foosball launch` runs it, or says it does not support it
        with contextlib.suppress(UnsupportedConstructError):
            plan_launch(path, resolve=False)
