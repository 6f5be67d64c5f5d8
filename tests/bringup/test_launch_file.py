"""Parsing and evaluating ROS 2 YAML launch files into command lines (nothing is started)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from bringup_support import run_foosball
from conftest import REPO_ROOT, package_executable

from foosball_bringup.launch_file import (
    LaunchError,
    UnsupportedConstructError,
    format_parameter,
    join_namespace,
    parse_substitutions,
    plan_launch,
    resolve_launch_file,
)

SIM_PARAMS = REPO_ROOT / 'config' / 'params' / 'sim.yaml'


# sim_node's wait_for in sim_match: both agents on their inputs and targets (docs/nodes.md).
WAIT_FOR_AGENTS = ("wait_for:='home_agent subscribes /table/state; "
                   'home_agent publishes /home/rod_targets; '
                   'away_agent subscribes /table/state; '
                   "away_agent publishes /away/rod_targets'")


def write(tmp_path: Path, text: str, name: str = 'test.launch.yaml') -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def ros_args(spec) -> list[str]:
    return spec.cmd[spec.cmd.index('--ros-args') + 1:]


def test_sim_match_plan():
    plan = plan_launch(resolve_launch_file('sim_match'),
                       {'home_agent': 'ea', 'away_agent': 'ib', 'time_limit': '3'})
    recorder, sim, home, away = plan.processes
    assert [p.label for p in plan.processes] == ['recorder', 'sim_node', 'home_agent',
                                                 'away_agent']
    assert sim.cmd[0] == package_executable('foosball_sim', 'sim_node')
    assert home.cmd[0] == package_executable('foosball_agents', 'agent_node')
    assert recorder.cmd[0] == package_executable('foosball_bag', 'recorder_node')
    # The params file first, then the inline parameters (later ones win), typed as ros2
    # launch types them: time_limit is a double even when given as 3.
    assert ros_args(sim) == ['-r', '__node:=sim_node', '--params-file', str(SIM_PARAMS),
                             '-p', 'mode:=lockstep', '-p', 'seed:=0', '-p', 'time_limit:=3.0',
                             '-p', 'goal_limit:=0', '-p', 'shutdown_when_finished:=true',
                             '-p', WAIT_FOR_AGENTS[:-1] + '; recorder subscribes /ball '
                             "/rods/state /game/state /clock /home/rod_targets /away/rod_targets'"]
    assert ros_args(home) == ['-r', '__node:=home_agent', '-p', 'agent:=ea', '-p', 'team:=home',
                              '-p', 'wait_subscribers:=2', '-p', "agent_config:=''",
                              '-p', 'seed:=0', '-p', 'table_state:=true']
    assert '-p' in ros_args(away) and 'agent:=ib' in ros_args(away)
    assert sim.on_exit_shutdown and not any(p.on_exit_shutdown for p in (recorder, home, away))
    assert (recorder.delay, sim.delay, home.delay, away.delay) == (0.0, 0.0, 1.0, 1.0)
    assert "custom_data:=['launch=sim_match', 'home_agent=ea', 'away_agent=ib', 'seed=0', " \
           "'mode=lockstep']" in ros_args(recorder)
    no_bag = plan_launch(resolve_launch_file('sim_match.launch.yaml'),
                         {'record': 'false', 'start_delay': '0'})
    assert [p.label for p in no_bag.processes] == ['sim_node', 'home_agent', 'away_agent']
    assert ros_args(no_bag.processes[0])[-2:] == ['-p', WAIT_FOR_AGENTS]  # no recorder
    assert all(p.delay == 0.0 for p in no_bag.processes)


def test_sim_realtime_includes_sim_match_in_realtime_mode():
    plan = plan_launch(resolve_launch_file('sim_realtime'), {'home_agent': 'sb'})
    sim = next(p for p in plan.processes if p.label == 'sim_node')
    assert 'mode:=realtime' in ros_args(sim)
    assert [f.name for f in plan.files] == ['sim_realtime.launch.yaml', 'sim_match.launch.yaml']


def test_launch_files_are_found_by_path_or_name(tmp_path):
    by_name = resolve_launch_file('sim_match')
    assert by_name == REPO_ROOT / 'config' / 'launch' / 'sim_match.launch.yaml'
    assert resolve_launch_file(str(by_name)) == by_name
    with pytest.raises(LaunchError, match=r"'nope' not found .*available: sim_match"):
        resolve_launch_file('nope')


def test_arguments_defaults_choices_and_unknown_names(tmp_path):
    path = write(tmp_path, """
        launch:
        - arg: {name: colour, default: red, choice: [{value: red}, {value: blue}]}
        - arg: {name: size}
        - let: {name: label, value: '$(var colour)-$(var size)'}
        - executable: {cmd: 'echo $(var label)', name: show}
        """)
    plan = plan_launch(path, {'size': '3'})
    assert plan.processes[0].cmd == ['echo', 'red-3']
    assert plan_launch(path, {'size': '3', 'colour': 'blue'}).processes[0].cmd == ['echo',
                                                                                   'blue-3']
    with pytest.raises(LaunchError, match="argument 'size' is required"):
        plan_launch(path, {})
    with pytest.raises(LaunchError, match=r"'colour' is 'green', expected one of \['red'"):
        plan_launch(path, {'size': '1', 'colour': 'green'})
    with pytest.raises(LaunchError, match='unknown launch argument sise'):
        plan_launch(path, {'size': '1', 'sise': '2'})
    lenient = plan_launch(path, {}, lenient=True)
    assert [(a.name, a.default) for a in lenient.arguments] == [('colour', 'red'),
                                                                ('size', None)]


def test_substitutions(tmp_path, monkeypatch):
    monkeypatch.setenv('FOOSBALL_TEST_VALUE', 'from-env')
    monkeypatch.delenv('FOOSBALL_TEST_UNSET', raising=False)
    path = write(tmp_path, """
        launch:
        - arg: {name: n, default: '4'}
        - executable:
            cmd: >-
              echo $(env FOOSBALL_TEST_VALUE) $(env FOOSBALL_TEST_UNSET fallback)
              x$(env FOOSBALL_TEST_UNSET '')x $(dirname) $(filename)
              $(find-pkg-share foosball_sim) $(eval '$(var n) * 2.5') \\$(var n)
        """)
    (process,) = plan_launch(path).processes
    share = str(Path(package_executable('foosball_sim', 'sim_node')).parents[2] / 'share'
                / 'foosball_sim')
    assert process.cmd == ['echo', 'from-env', 'fallback', 'xx', str(tmp_path),
                           str(tmp_path / 'test.launch.yaml'), share, '10.0', '$(var', 'n)']
    parts = parse_substitutions("a$(var x)b$(eval '$(var y) + 1')")
    assert parts[0] == 'a' and parts[1].name == 'var' and parts[3].name == 'eval'
    with pytest.raises(LaunchError, match=r'\$\(var missing\): no launch argument'):
        plan_launch(write(tmp_path, 'launch:\n- log: {message: $(var missing)}\n', 'b.yaml'))


@pytest.mark.parametrize(('text', 'construct'), [
    ('- node_container: {pkg: x, exec: y, name: z}\n', "unsupported launch action "
                                                        "'node_container'"),
    ('- set_parameter: {name: x, value: 1}\n', "unsupported launch action 'set_parameter'"),
    ('- node: {pkg: foosball_sim, exec: sim_node, launch-prefix: gdb}\n',
     "unsupported attribute 'launch-prefix' of `node`"),
    ('- node: {pkg: foosball_sim, exec: sim_node, respawn: true}\n', 'respawn: true'),
    ('- node: {pkg: foosball_sim, exec: sim_node, output: log}\n', "output: 'log'"),
    ('- node: {pkg: foosball_sim, exec: sim_node, on_exit: restart}\n', "on_exit: 'restart'"),
    ('- executable: {cmd: "echo $(command ls)"}\n', 'unsupported substitution $(command'),
    ('- group: {forwarding: false, children: []}\n', 'forwarding: false'),
    ('- node:\n    pkg: foosball_sim\n    exec: sim_node\n    param:\n'
     '    - {from: x.yaml, allow_substs: true}\n', "unsupported attribute 'allow_substs'"),
])
@pytest.mark.slow
def test_unsupported_constructs_are_refused_by_name(tmp_path, text, construct):
    path = write(tmp_path, 'launch:\n' + text)
    with pytest.raises(UnsupportedConstructError) as error:
        plan_launch(path)
    assert construct in str(error.value)
    assert 'test.launch.yaml: launch[0]' in str(error.value)
    result = run_foosball('launch', str(path))
    assert result.returncode == 2 and construct in result.stderr
    assert 'Traceback' not in result.stderr


def test_parameters_remaps_namespaces_and_env(tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    seed: 3\n')
    path = write(tmp_path, """
        launch:
        - arg: {name: limit, default: '2'}
        - push-ros-namespace: {namespace: table}
        - set_env: {name: FOOSBALL_TEST_ENV, value: 'on'}
        - node:
            pkg: foosball_sim
            exec: sim_node
            name: sim
            namespace: left
            args: '--extra arg'
            env: [{name: ONLY_HERE, value: '1'}]
            param:
            - {name: time_limit, value: $(var limit)}
            - from: params.yaml
            - {name: mode, value: realtime}
            - {name: word, value: "'3'"}
            - {name: flag, value: 'true'}
            - {name: teams, value: [home, away]}
            - {name: gains, value: [1, 2.5]}
            - name: camera
              param:
              - {name: enabled, value: false}
            remap:
            - {from: /game/state, to: /test/game_state}
            ros_args: --log-level debug
        """)
    (process,) = plan_launch(path).processes
    assert process.cmd[1:3] == ['--extra', 'arg']
    assert ros_args(process) == [
        '-r', '__node:=sim', '-r', '__ns:=/table/left',
        '-p', 'time_limit:=2', '--params-file', str(params), '-p', 'mode:=realtime',
        '-p', "word:='3'", '-p', 'flag:=true', '-p', 'teams:=[home, away]',
        '-p', 'gains:=[1.0, 2.5]', '-p', 'camera.enabled:=false',
        '-r', '/game/state:=/test/game_state', '--log-level', 'debug']
    env = process.environment()
    assert env['FOOSBALL_TEST_ENV'] == 'on' and env['ONLY_HERE'] == '1'
    assert process.label == 'sim'


def test_empty_list_parameters_are_refused(tmp_path):
    path = write(tmp_path, """
        launch:
        - node: {pkg: foosball_sim, exec: sim_node, param: [{name: topics, value: []}]}
        """)
    with pytest.raises(LaunchError, match='empty list'):
        plan_launch(path)


def test_includes_groups_conditions_and_timers(tmp_path):
    write(tmp_path, """
        launch:
        - arg: {name: who}
        - arg: {name: greeting, default: hello}
        - executable: {cmd: 'echo $(var greeting) $(var who)', name: inner}
        """, 'inner.launch.yaml')
    path = write(tmp_path, """
        launch:
        - arg: {name: extra, default: 'false'}
        - let: {name: greeting, value: hi}
        - include:
            file: $(dirname)/inner.launch.yaml
            arg: [{name: who, value: world}]
        - group:
            children:
            - let: {name: greeting, value: scoped}
            - executable: {cmd: 'echo $(var greeting)', name: grouped}
        - executable: {cmd: 'echo $(var greeting)', name: after}
        - executable: {cmd: 'echo extra', name: extra, if: $(var extra)}
        - executable: {cmd: 'echo plain', name: plain, unless: $(var extra)}
        - timer:
            period: 1.5
            children:
            - timer:
                period: 0.5
                children:
                - executable: {cmd: 'echo late', name: late, on_exit: shutdown}
        - executable: {cmd: 'echo dup', name: after}
        """)
    plan = plan_launch(path)
    commands = {p.label: p.cmd for p in plan.processes}
    assert commands['inner'] == ['echo', 'hi', 'world']  # the includer's let reaches it
    assert commands['grouped'] == ['echo', 'scoped']
    assert commands['after'] == ['echo', 'hi']  # the group's let stayed inside it
    assert 'extra' not in commands and commands['plain'] == ['echo', 'plain']
    late = next(p for p in plan.processes if p.label == 'late')
    assert late.delay == 2.0 and late.on_exit_shutdown
    assert [p.label for p in plan.processes][-1] == 'after-2'
    with_extra = plan_launch(path, {'extra': 'true'})
    assert 'extra' in {p.label for p in with_extra.processes}
    with pytest.raises(LaunchError, match='condition must be true/false'):
        plan_launch(path, {'extra': 'maybe'})


def test_missing_files_packages_and_executables_are_reported(tmp_path):
    cases = {
        "- include: {file: nowhere.launch.yaml}\n": 'included file',
        "- node: {pkg: no_such_package, exec: x}\n": "package 'no_such_package' not found",
        "- node: {pkg: foosball_sim, exec: nope}\n": "package 'foosball_sim' has no executable "
                                                     "'nope' (it has: sim_node)",
        "- node: {pkg: foosball_sim, exec: sim_node, param: [{from: none.yaml}]}\n":
            'parameters file',
        "- node: {exec: sim_node}\n": "`node` needs the attribute 'pkg'",
    }
    for text, words in cases.items():
        with pytest.raises(LaunchError, match=words.replace('(', r'\(').replace(')', r'\)')):
            plan_launch(write(tmp_path, 'launch:\n' + text))
    with pytest.raises(LaunchError, match='not a ROS 2 YAML launch file'):
        plan_launch(write(tmp_path, 'nodes: []\n'))


def test_helpers():
    assert join_namespace('', 'a') == '/a' and join_namespace('/a', 'b') == '/a/b'
    assert join_namespace('/a', '/c') == '/c' and join_namespace('/a', '') == '/a'
    assert format_parameter('yes', 'w') == "'yes'"  # YAML would read a bool
    assert format_parameter('', 'w') == "''" and format_parameter("it's", 'w') == "'it''s'"
    assert format_parameter(float('inf'), 'w') == '.inf'


def test_show_args_and_print():
    shown = run_foosball('launch', 'sim_match', '--show-args')
    assert shown.returncode == 0, shown.stderr
    assert 'home_agent: agent of the home team' in shown.stdout
    assert "(default: 'sb')" in shown.stdout
    printed = run_foosball('launch', '--print', 'sim_match', 'time_limit:=3')
    assert printed.returncode == 0, printed.stderr
    assert '[sim_node]  (on_exit: shutdown)' in printed.stdout
    assert 'time_limit:=3.0' in printed.stdout
