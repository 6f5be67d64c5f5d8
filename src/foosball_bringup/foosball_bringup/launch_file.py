"""ROS 2 YAML launch files, parsed and evaluated into the processes to run (no rclpy).

The subset of the ROS 2 YAML launch format that `foosball launch` runs (docs/usage.md):

  launch:                               the root: a list of actions
  - arg: {name, default, description, choice: [{value}]}
  - let: {name, value}
  - log: {message}
  - set_env: {name, value}  /  unset_env: {name}
  - include: {file, arg: [{name, value}]}
  - group: {scoped, children: [...]}
  - timer: {period, children: [...]}     the children start `period` seconds later
  - push-ros-namespace: {namespace}
  - node: {pkg, exec, name, namespace, exec_name, args, ros_args, output, on_exit, env,
           param: [{name, value} | {from: FILE} | {name, param: [...]}],
           remap: [{from, to}]}
  - executable: {cmd, name, cwd, env, output, on_exit}

Every action takes `if:` / `unless:`. Substitutions: $(var NAME), $(env NAME [DEFAULT]),
$(find-pkg-share PKG), $(find-pkg-prefix PKG), $(find-exec NAME), $(dirname), $(filename),
$(anon NAME), $(eval EXPR). Anything else is refused with an error that names it, never ignored.

Every file is first checked against what the ROS 2 Jazzy YAML launch frontend accepts
(JAZZY_ACTIONS, recorded from its source): what `ros2 launch` would refuse (an unknown key,
an unknown substitution, a command line shlex cannot split) is refused here too, so the same
files run under both. Command lines (`cmd`, `args`, `ros_args`) are split as ros2 launch splits
them: the literal text between substitutions with shlex, each piece on its own; a
substitution's value is one argument (or part of one), never split.

Evaluation follows `ros2 launch`: actions are evaluated in file order, an `arg` takes the value
given on the command line or by an including file, else its default; an included file sees
the includer's arguments plus its `arg` list; `group` (scoped by default) keeps what its
children set to itself. Parameters are typed as ros2 launch types them: YAML scalars keep
their type, strings are YAML-parsed after substitution (`'3.0'` becomes a double).
"""

from __future__ import annotations

import math
import os
import re
import shlex
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import yaml

LAUNCH_SUFFIXES = ('.launch.yaml', '.launch.yml', '.yaml', '.yml')


class LaunchError(Exception):
    """A launch file that cannot be run; the message says why and where."""


class UnsupportedConstructError(LaunchError):
    """A construct of the ROS 2 launch format that this launcher does not implement."""


class FrontendError(LaunchError):
    """What the ROS 2 Jazzy YAML launch frontend refuses: `ros2 launch` could not run it."""


# --- what the ROS 2 Jazzy YAML launch frontend accepts ------------------------------------------
# The keys each entity's parse method reads, in launch 3.4.3 (ros2/launch) and launch_ros 0.26.6
# (ros2/launch_ros). launch_yaml's Entity.assert_entity_completely_parsed refuses any other key
# ("Unexpected key(s) found in `arg`: {'choices'}"). tests/bringup/test_launch_frontend.py
# records them with the source file of each and checks this table against that record.

_ACTION_KEYS = frozenset({'if', 'unless'})  # launch/action.py Action.parse
# launch/actions/execute_process.py ExecuteProcess.parse (node reads them too, cmd aside)
_PROCESS_KEYS = frozenset({
    'cwd', 'name', 'on_exit', 'launch-prefix', 'output', 'respawn', 'respawn_max_retries',
    'respawn_delay', 'sigkill_timeout', 'sigterm_timeout', 'shell', 'emulate_tty', 'env'})
JAZZY_ACTIONS: dict[str, frozenset[str]] = {
    kind: _ACTION_KEYS | keys for kind, keys in {
        'arg': frozenset({'name', 'default', 'description', 'choice'}),
        'let': frozenset({'name', 'value'}),
        'log': frozenset({'message'}),
        'set_env': frozenset({'name', 'value'}),
        'unset_env': frozenset({'name'}),
        'append_env': frozenset({'name', 'value', 'prepend', 'separator'}),
        'reset_env': frozenset(),
        'reset': frozenset({'keep'}),
        'shutdown': frozenset({'reason'}),
        'group': frozenset({'scoped', 'forwarding', 'keep', 'children'}),
        'timer': frozenset({'period', 'cancel_on_shutdown', 'children'}),
        'include': frozenset({'file', 'arg'}),
        'executable': _PROCESS_KEYS | {'cmd'},
        'node': _PROCESS_KEYS | {'pkg', 'exec', 'name', 'node-name', 'exec_name', 'namespace',
                                 'args', 'ros_args', 'param', 'remap'},
        'push-ros-namespace': frozenset({'namespace'}),
        'push_ros_namespace': frozenset({'namespace'}),
    }.items()}
# Actions the Jazzy frontend also has (launch_ros), which `foosball launch` refuses as unsupported.
JAZZY_OTHER_ACTIONS = frozenset({
    'set_parameter', 'set_parameters_from_file', 'set_remap', 'set_use_sim_time',
    'set_ros_log_dir', 'ros_timer', 'node_container', 'load_composable_node'})
# The entities inside an entity's list attribute; None: Jazzy does not check their keys.
JAZZY_SUB_ENTITIES: dict[tuple[str, str], frozenset[str] | None] = {
    ('arg', 'choice'): None,  # declare_launch_argument.py reads `value` only
    ('include', 'arg'): frozenset({'name', 'value'}),
    ('group', 'keep'): frozenset({'name', 'value'}),
    ('reset', 'keep'): frozenset({'name', 'value'}),
    ('executable', 'env'): frozenset({'name', 'value'}),
    ('node', 'env'): frozenset({'name', 'value'}),
    ('node', 'remap'): frozenset({'from', 'to'}),
}
# launch_ros/actions/node.py parse_nested_parameters: a parameters file, or a named parameter
# (nested ones under `param` take the same keys, less `from` and `allow_substs`).
JAZZY_PARAM_FILE_KEYS = frozenset({'from', 'allow_substs'})
JAZZY_PARAM_KEYS = frozenset({'name', 'type', 'value', 'param'})
# Substitutions exposed by launch (launch/substitutions/) and launch_ros (substitutions/).
JAZZY_SUBSTITUTIONS = frozenset({
    'var', 'env', 'dirname', 'filename', 'find-exec', 'eval', 'anon', 'command',
    'file-content', 'if', 'not', 'and', 'or', 'any', 'all', 'equals', 'not-equals',
    'launch_log_dir', 'log_dir', 'find-pkg-prefix', 'find-pkg-share', 'exec-in-pkg', 'param'})
# Attributes the frontend takes as plain text, without substitutions.
_PLAIN_TEXT_KEYS = frozenset({'description'})
_COMMAND_LINE_KEYS = frozenset({'cmd', 'args', 'ros_args'})
_HINTS = {
    ('arg', 'choices'): 'write the allowed values as choice: [{value: A}, {value: B}]',
}


# --- substitutions --------------------------------------------------------------------------


@dataclass(frozen=True)
class Substitution:
    """`$(name arg ...)`; each argument is itself a list of text and substitutions."""

    name: str
    args: tuple[tuple[str | Substitution, ...], ...]


def parse_substitutions(text: str) -> list[str | Substitution]:
    """Split text into literal parts and `$(...)` substitutions (nested allowed)."""
    parts, end = _parse_text(text, 0, stop=None)
    if end != len(text):
        raise LaunchError(f'unbalanced parenthesis in {text!r}')
    return parts


def _parse_text(text: str, i: int, stop: str | None) -> tuple[list[str | Substitution], int]:
    """Parse until `stop` (a set of characters, or None for the end); return (parts, index)."""
    parts: list[str | Substitution] = []
    literal = []
    while i < len(text):
        if text.startswith('\\$(', i):
            literal.append('$(')
            i += 3
        elif text.startswith('$(', i):
            if literal:
                parts.append(''.join(literal))
                literal = []
            substitution, i = _parse_substitution(text, i + 2)
            parts.append(substitution)
        elif stop is not None and text[i] in stop:
            break
        else:
            literal.append(text[i])
            i += 1
    if literal:
        parts.append(''.join(literal))
    return parts, i


def _parse_substitution(text: str, i: int) -> tuple[Substitution, int]:
    start = i
    while i < len(text) and (text[i].isalnum() or text[i] in '-_'):
        i += 1
    name = text[start:i]
    if not name:
        raise LaunchError(f'empty substitution name in {text!r}')
    args = []
    while True:
        while i < len(text) and text[i].isspace():
            i += 1
        if i >= len(text):
            raise LaunchError(f'unterminated substitution $({name} ...) in {text!r}')
        if text[i] == ')':
            return Substitution(name, tuple(args)), i + 1
        if text[i] in '\'"':
            quote = text[i]
            arg, i = _parse_text(text, i + 1, stop=quote)
            if i >= len(text):
                raise LaunchError(f'unterminated quote in {text!r}')
            i += 1
        else:
            arg, i = _parse_text(text, i, stop=' \t\n)')
        args.append(tuple(arg))


# --- the Jazzy frontend's checks ---------------------------------------------------------------


def check_frontend(document: dict, file_name: str) -> None:
    """Refuse what ros2 launch's Jazzy YAML frontend refuses when it parses the file (every
    action, whatever its condition; included files are checked when they are read)."""
    _check_actions(document.get('launch') or [], f'{file_name}: launch')


def _check_actions(actions, where: str) -> None:
    if not isinstance(actions, list):
        return  # the evaluator says what is wrong
    for index, action in enumerate(actions):
        if not isinstance(action, dict) or len(action) != 1:
            continue
        ((kind, entity),) = action.items()
        here = f'{where}[{index}].{kind}'
        if kind in JAZZY_OTHER_ACTIONS:
            continue  # known to ros2 launch; the evaluator refuses it as unsupported
        if kind not in JAZZY_ACTIONS:
            raise FrontendError(f'{here}: {kind!r} is no action of the ROS 2 Jazzy YAML launch '
                                'frontend (ros2 launch refuses the file)')
        if isinstance(entity, dict):
            _check_entity(kind, entity, JAZZY_ACTIONS[kind], here)
            if 'if' in entity and 'unless' in entity:  # launch/action.py Action.parse
                raise FrontendError(f'{here}: `if` and `unless` on one action: the ROS 2 Jazzy '
                                    "launch frontend refuses the file (\"if and unless "
                                    "conditions can't be used simultaneously\")")
            if kind in ('group', 'timer'):
                if 'children' not in entity:  # launch_yaml entity.py Entity.children
                    raise FrontendError(f'{here}: `{kind}` without `children`: the ROS 2 '
                                        'Jazzy YAML launch frontend refuses the file')
                _check_actions(entity.get('children'), f'{here}.children')


def _check_entity(kind: str, entity: dict, allowed: frozenset[str], where: str) -> None:
    unknown = sorted(set(entity) - allowed)
    if unknown:
        hint = _HINTS.get((kind, unknown[0]))
        raise FrontendError(
            f'{where}: key {unknown[0]!r} is not accepted by the ROS 2 Jazzy YAML launch '
            f'frontend, so ros2 launch refuses the file (`{kind}` takes: '
            f'{", ".join(sorted(allowed))})' + (f'; {hint}' if hint else ''))
    for key, value in entity.items():
        here = f'{where}.{key}'
        if key == 'param' or (kind, key) in JAZZY_SUB_ENTITIES:
            items = _entity_list(value, kind, key, here)
            for i, item in enumerate(items):
                if key == 'param':
                    _check_param(item, f'{here}[{i}]', top=kind == 'node')
                elif JAZZY_SUB_ENTITIES[(kind, key)] is not None:
                    _check_entity(key, item, JAZZY_SUB_ENTITIES[(kind, key)], f'{here}[{i}]')
        elif key != 'children' and key not in _PLAIN_TEXT_KEYS:
            _check_text(value, here, command_line=key in _COMMAND_LINE_KEYS)


def _entity_list(value, kind: str, key: str, where: str) -> list[dict]:
    """launch_yaml's Entity.get_attr(data_type=List[Entity]): a list whose first item is a
    mapping (anything else is a TypeError there)."""
    if not (isinstance(value, list) and value and all(isinstance(v, dict) for v in value)):
        raise FrontendError(f'{where}: `{kind}` takes {key!r} as a non-empty list of mappings '
                            'in the ROS 2 Jazzy YAML launch frontend')
    return value


def _check_param(param: dict, where: str, *, top: bool) -> None:
    allowed = JAZZY_PARAM_FILE_KEYS if top and 'from' in param else JAZZY_PARAM_KEYS
    _check_entity('param', param, allowed, where)  # nested `param` items: top=False


def _check_text(value, where: str, *, command_line: bool) -> None:
    """Substitutions the frontend knows; command lines that its shlex split takes."""
    if isinstance(value, list):
        for item in value:
            _check_text(item, where, command_line=False)
        return
    if not isinstance(value, str):
        return
    try:
        parts = parse_substitutions(value)
    except LaunchError as error:
        raise LaunchError(f'{where}: {error}') from None
    _check_substitution_names(parts, where)
    if command_line:
        split_command_line(parts, where)


def _check_substitution_names(parts, where: str) -> None:
    for part in parts:
        if isinstance(part, Substitution):
            if part.name not in JAZZY_SUBSTITUTIONS:
                hint = " (write $(env NAME '') for an optional variable)" \
                    if part.name == 'optenv' else ''
                raise FrontendError(f'{where}: $({part.name} ...) is no substitution of the ROS 2 '
                                    f'Jazzy launch frontend (ros2 launch refuses the file){hint}')
            for arg in part.args:
                _check_substitution_names(arg, where)


def split_command_line(parts: list[str | Substitution],
                       where: str) -> list[list[str | Substitution]]:
    """Command-line arguments as ros2 launch forms them (ExecuteProcess._parse_cmdline): the
    text between substitutions split with shlex, each piece on its own; a substitution joins
    the text it touches and its value is never split."""
    arguments: list[list[str | Substitution]] = []
    argument: list[str | Substitution] = []
    for part in parts:
        if isinstance(part, Substitution):
            argument.append(part)
            continue
        try:
            tokens = shlex.split(part)
        except ValueError as error:
            raise FrontendError(
                f'{where}: shlex cannot split {part!r} ({error}); ros2 launch splits the text '
                'between substitutions on its own, so a quote must open and close within it'
            ) from None
        if not tokens:
            arguments.append(argument)
            argument = []
            continue
        if part[0].isspace() and argument:
            arguments.append(argument)
            argument = []
        argument.append(tokens[0])
        if len(tokens) > 1:
            arguments.append(argument)
            arguments.extend([token] for token in tokens[1:-1])
            argument = [tokens[-1]]
        if part[-1].isspace():
            arguments.append(argument)
            argument = []
    if argument:
        arguments.append(argument)
    return arguments


# --- the plan: what to run --------------------------------------------------------------------


@dataclass
class Argument:
    """A declared launch argument."""

    name: str
    default: str | None
    description: str
    choices: list[str] | None
    file: Path


@dataclass
class ProcessSpec:
    """One process of the launch: a node or an executable, fully evaluated."""

    label: str  # prefix of its output lines
    cmd: list[str]
    env: dict[str, str | None]  # changes to the launcher's environment (None: unset)
    cwd: str | None = None
    on_exit_shutdown: bool = False  # its clean exit ends the launch (ROS 2 on_exit: shutdown)
    origin: str = ''  # file and action it comes from, for messages
    delay: float = 0.0  # seconds after the launch starts (inside `timer` actions)

    def environment(self) -> dict[str, str]:
        env = dict(os.environ)
        for name, value in self.env.items():
            if value is None:
                env.pop(name, None)
            else:
                env[name] = value
        return env

    def command_line(self) -> str:
        return shlex.join(self.cmd)


@dataclass
class LaunchPlan:
    """The evaluated launch: processes in start order, the declared arguments, log messages."""

    processes: list[ProcessSpec] = field(default_factory=list)
    arguments: list[Argument] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


@dataclass
class _Context:
    file: Path
    configurations: dict[str, str]
    env: dict[str, str | None]
    namespace: str = ''
    delay: float = 0.0

    def child(self, file: Path | None = None) -> _Context:
        return _Context(file or self.file, dict(self.configurations), dict(self.env),
                        self.namespace, self.delay)


# --- locating files and executables ----------------------------------------------------------


def launch_dir() -> Path:
    """Where launch files are found by name: the launch/ of the configuration tree in use (a
    checkout's config/ has one; the installed tree has not), else share/foosball_bringup/launch."""
    from foosball_core.share import config_dir, package_share

    in_tree = config_dir() / 'launch'
    share = package_share('foosball_bringup')
    return in_tree if in_tree.is_dir() or share is None else share / 'launch'


def available_launch_files() -> list[str]:
    directory = launch_dir()
    return sorted(p.name for p in directory.glob('*.launch.yaml')) if directory.is_dir() else []


def resolve_launch_file(name: str) -> Path:
    """A path as given, else a name in launch_dir() (with or without `.launch.yaml`)."""
    path = Path(name)
    if path.is_file():
        return path.resolve()
    candidates = [launch_dir() / name] + [launch_dir() / f'{name}{s}' for s in LAUNCH_SUFFIXES]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    known = ', '.join(available_launch_files()) or 'none'
    raise LaunchError(f'launch file {name!r} not found (neither a file nor in {launch_dir()}; '
                      f'available: {known})')


def package_prefix(package: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        return Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise LaunchError(f'package {package!r} not found (is the workspace built and '
                          f'scripts/env.sh sourced?)') from None


def package_share(package: str) -> Path:
    return package_prefix(package) / 'share' / package


def node_executable(package: str, executable: str) -> str:
    """Where `ros2 run PACKAGE EXECUTABLE` finds the executable: PREFIX/lib/PACKAGE/."""
    directory = package_prefix(package) / 'lib' / package
    path = directory / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        found = sorted(p.name for p in directory.iterdir()) if directory.is_dir() else []
        raise LaunchError(f'package {package!r} has no executable {executable!r} '
                          f'(it has: {", ".join(found) or "none"})')
    return str(path)


# --- evaluation ----------------------------------------------------------------------------


TRUE_WORDS = ('true', '1')
FALSE_WORDS = ('false', '0')


def _truth(value: str, where: str) -> bool:
    word = value.strip().lower()
    if word in TRUE_WORDS:
        return True
    if word in FALSE_WORDS:
        return False
    raise LaunchError(f'{where}: condition must be true/false or 1/0, not {value!r}')


class _Evaluator:
    def __init__(self, plan: LaunchPlan, lenient: bool, resolve: bool) -> None:
        self.plan = plan
        self.lenient = lenient  # missing required args become '' (for --show-args)
        self.resolve = resolve  # look executables up (off for parse-only checks)
        self.labels: dict[str, int] = {}

    # -- substitutions --

    def substitute(self, value, ctx: _Context, where: str) -> str:
        """Evaluate a scalar attribute to a string."""
        if isinstance(value, bool):
            return 'true' if value else 'false'
        if isinstance(value, int | float):
            return str(value)
        if not isinstance(value, str):
            raise LaunchError(f'{where}: expected a string, got {type(value).__name__}')
        try:
            parts = parse_substitutions(value)
        except LaunchError as error:
            raise LaunchError(f'{where}: {error}') from None
        return self._evaluate(parts, ctx, where)

    def command_line(self, value, ctx: _Context, where: str) -> list[str]:
        """Evaluate a `cmd`, `args` or `ros_args` attribute into arguments, as ros2 launch."""
        if not isinstance(value, str):
            value = self.substitute(value, ctx, where)
        try:
            parts = parse_substitutions(value)
        except LaunchError as error:
            raise LaunchError(f'{where}: {error}') from None
        return [self._evaluate(argument, ctx, where)
                for argument in split_command_line(parts, where)]

    def _evaluate(self, parts, ctx: _Context, where: str) -> str:
        out = []
        for part in parts:
            out.append(part if isinstance(part, str) else self._apply(part, ctx, where))
        return ''.join(out)

    def _apply(self, sub: Substitution, ctx: _Context, where: str) -> str:
        args = [self._evaluate(arg, ctx, where) for arg in sub.args]

        def need(low: int, high: int) -> None:
            if not low <= len(args) <= high:
                raise LaunchError(f'{where}: $({sub.name}) takes {low}'
                                  + (f' to {high}' if high != low else '')
                                  + f' arguments, got {len(args)}')

        name = sub.name
        if name == 'var':
            need(1, 1)
            if args[0] not in ctx.configurations:
                raise LaunchError(f'{where}: $(var {args[0]}): no launch argument or variable '
                                  f'{args[0]!r} (declare it with `arg` or `let`)')
            return ctx.configurations[args[0]]
        if name == 'env':
            need(1, 2)
            value = ctx.env[args[0]] if args[0] in ctx.env else os.environ.get(args[0])
            if value is None:
                if len(args) == 2:
                    return args[1]
                raise LaunchError(f'{where}: $(env {args[0]}): environment variable not set')
            return value
        if name == 'find-pkg-share':
            need(1, 1)
            return str(package_share(args[0]))
        if name == 'find-pkg-prefix':
            need(1, 1)
            return str(package_prefix(args[0]))
        if name == 'find-exec':
            need(1, 1)
            found = shutil.which(args[0])
            if found is None:
                raise LaunchError(f'{where}: $(find-exec {args[0]}): not on PATH')
            return found
        if name == 'dirname':
            need(0, 0)
            return str(ctx.file.parent)
        if name == 'filename':
            need(0, 0)
            return str(ctx.file)
        if name == 'anon':
            need(1, 1)
            return f'{args[0]}_{os.getpid()}_{uuid.uuid4().hex[:8]}'
        if name == 'eval':
            need(1, 1)
            try:
                # As ros2 launch's PythonExpression: the math module's names are in scope.
                return str(eval(args[0], {'math': math}, dict(vars(math))))
            except Exception as error:
                raise LaunchError(f'{where}: $(eval {args[0]!r}) failed: {error}') from None
        raise UnsupportedConstructError(
            f'{where}: unsupported substitution $({name} ...); supported: var, env, '
            'find-pkg-share, find-pkg-prefix, find-exec, dirname, filename, anon, eval')

    # -- helpers --

    @staticmethod
    def attributes(entity, kind: str, allowed: set[str], where: str) -> dict:
        if entity is None:
            entity = {}
        if not isinstance(entity, dict):
            raise LaunchError(f'{where}: `{kind}` takes a mapping of attributes, '
                              f'got {type(entity).__name__}')
        unknown = sorted(set(entity) - allowed - {'if', 'unless'})
        if unknown:
            raise UnsupportedConstructError(
                f'{where}: unsupported attribute{"s" if len(unknown) > 1 else ""} '
                f'{", ".join(repr(u) for u in unknown)} of `{kind}` (supported: '
                f'{", ".join(sorted(allowed | {"if", "unless"}))})')
        return entity

    @staticmethod
    def required(entity: dict, key: str, kind: str, where: str):
        if key not in entity:
            raise LaunchError(f'{where}: `{kind}` needs the attribute {key!r}')
        return entity[key]

    def condition(self, entity: dict, ctx: _Context, where: str) -> bool:
        if 'if' in entity and not _truth(self.substitute(entity['if'], ctx, where), where):
            return False
        return not ('unless' in entity
                    and _truth(self.substitute(entity['unless'], ctx, where), where))

    def unique_label(self, base: str) -> str:
        count = self.labels.get(base, 0) + 1
        self.labels[base] = count
        return base if count == 1 else f'{base}-{count}'

    # -- actions --

    def run_file(self, path: Path, ctx: _Context) -> None:
        self.plan.files.append(path)
        try:
            document = yaml.safe_load(path.read_text())
        except OSError as error:
            raise LaunchError(f'cannot read launch file {path}: {error}') from None
        except yaml.YAMLError as error:
            raise LaunchError(f'{path}: not valid YAML: {error}') from None
        if not isinstance(document, dict) or 'launch' not in document:
            raise LaunchError(f'{path}: not a ROS 2 YAML launch file (the top level must be a '
                              'mapping with the key `launch`)')
        extra = sorted(set(document) - {'launch'})
        if extra:
            raise FrontendError(f'{path}: unsupported top-level keys {extra} (the ROS 2 Jazzy '
                                'YAML launch frontend takes one root, `launch`)')
        check_frontend(document, path.name)
        self.run_actions(document['launch'] or [], ctx, f'{path.name}: launch')

    def run_actions(self, actions, ctx: _Context, where: str) -> None:
        if not isinstance(actions, list):
            raise LaunchError(f'{where}: expected a list of actions')
        for index, action in enumerate(actions):
            here = f'{where}[{index}]'
            if not isinstance(action, dict) or len(action) != 1:
                raise LaunchError(f'{here}: each action is a mapping with one key (its kind), '
                                  f'got {action!r}')
            ((kind, entity),) = action.items()
            handler = self.ACTIONS.get(kind)
            if handler is None:
                raise UnsupportedConstructError(
                    f'{here}: unsupported launch action {kind!r} (supported: '
                    f'{", ".join(sorted(self.ACTIONS))})')
            getattr(self, handler)(entity, ctx, f'{here}.{kind}')

    def action_arg(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'arg', {'name', 'default', 'description', 'choice'},
                                 where)
        name = self.substitute(self.required(entity, 'name', 'arg', where), ctx, where)
        default = (self.substitute(entity['default'], ctx, where) if 'default' in entity
                   else None)
        choices = None
        if 'choice' in entity:
            # As declare_launch_argument.py: `choice: [{value: A}, ...]`, plain text values.
            choices = []
            for i, choice in enumerate(entity['choice']):
                here = f'{where}.choice[{i}]'
                choice = self.attributes(choice, 'choice', {'value'}, here)
                choices.append(str(self.required(choice, 'value', 'choice', here)))
            if default is not None and '$(' not in str(entity['default']) \
                    and default not in choices:
                raise LaunchError(f'{where}: the default {default!r} of {name!r} is not one of '
                                  f'its choices {choices}')
        self.plan.arguments.append(Argument(name, default, str(entity.get('description', '')),
                                            choices, ctx.file))
        if not self.condition(entity, ctx, where):
            return
        if name not in ctx.configurations:
            if default is None:
                if not self.lenient:
                    raise LaunchError(f'{ctx.file.name}: launch argument {name!r} is required '
                                      f'(give it as {name}:=VALUE)')
                default = ''
            ctx.configurations[name] = default
        value = ctx.configurations[name]
        if choices is not None and value not in choices and not self.lenient:
            raise LaunchError(f'{ctx.file.name}: launch argument {name!r} is {value!r}, '
                              f'expected one of {choices}')

    def action_let(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'let', {'name', 'value'}, where)
        if self.condition(entity, ctx, where):
            name = self.substitute(self.required(entity, 'name', 'let', where), ctx, where)
            ctx.configurations[name] = self.substitute(
                self.required(entity, 'value', 'let', where), ctx, where)

    def action_log(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'log', {'message'}, where)
        if self.condition(entity, ctx, where):
            self.plan.messages.append(
                self.substitute(self.required(entity, 'message', 'log', where), ctx, where))

    def action_set_env(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'set_env', {'name', 'value'}, where)
        if self.condition(entity, ctx, where):
            name = self.substitute(self.required(entity, 'name', 'set_env', where), ctx, where)
            ctx.env[name] = self.substitute(self.required(entity, 'value', 'set_env', where),
                                            ctx, where)

    def action_unset_env(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'unset_env', {'name'}, where)
        if self.condition(entity, ctx, where):
            name = self.substitute(self.required(entity, 'name', 'unset_env', where), ctx,
                                   where)
            ctx.env[name] = None

    def action_push_ros_namespace(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'push-ros-namespace', {'namespace'}, where)
        if self.condition(entity, ctx, where):
            namespace = self.substitute(
                self.required(entity, 'namespace', 'push-ros-namespace', where), ctx, where)
            ctx.namespace = join_namespace(ctx.namespace, namespace)

    def action_group(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'group', {'scoped', 'children', 'forwarding'}, where)
        if not self.condition(entity, ctx, where):
            return
        scoped = _truth(self.substitute(entity.get('scoped', True), ctx, where), where)
        if 'forwarding' in entity and not _truth(
                self.substitute(entity['forwarding'], ctx, where), where):
            raise UnsupportedConstructError(
                f'{where}: `group` with forwarding: false is not supported (launch arguments '
                'always reach the children)')
        self.run_actions(entity.get('children') or [], ctx.child() if scoped else ctx,
                         f'{where}.children')

    def action_timer(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'timer', {'period', 'children'}, where)
        if not self.condition(entity, ctx, where):
            return
        text = self.substitute(self.required(entity, 'period', 'timer', where), ctx, where)
        try:
            period = float(text)
        except ValueError:
            raise LaunchError(f'{where}: period must be a number of seconds, not {text!r}') \
                from None
        if period < 0 or not math.isfinite(period):
            raise LaunchError(f'{where}: period must be a number of seconds >= 0, not {text!r}')
        child = ctx.child()
        child.delay += period
        self.run_actions(entity.get('children') or [], child, f'{where}.children')

    def action_include(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'include', {'file', 'arg'}, where)
        if not self.condition(entity, ctx, where):
            return
        target = Path(self.substitute(self.required(entity, 'file', 'include', where), ctx,
                                      where))
        if not target.is_absolute():
            target = ctx.file.parent / target
        if not target.is_file():
            raise LaunchError(f'{where}: included file {target} not found')
        child = ctx.child(target.resolve())
        for i, arg in enumerate(entity.get('arg') or []):
            here = f'{where}.arg[{i}]'
            arg = self.attributes(arg, 'arg', {'name', 'value'}, here)
            name = self.substitute(self.required(arg, 'name', 'arg', here), ctx, here)
            child.configurations[name] = self.substitute(
                self.required(arg, 'value', 'arg', here), ctx, here)
        if len(self.plan.files) > 50:
            raise LaunchError(f'{where}: more than 50 files included (a recursive include?)')
        self.run_file(target.resolve(), child)

    def _env_list(self, entity: dict, ctx: _Context, where: str) -> dict[str, str | None]:
        env = dict(ctx.env)
        for i, item in enumerate(entity.get('env') or []):
            here = f'{where}.env[{i}]'
            item = self.attributes(item, 'env', {'name', 'value'}, here)
            env[self.substitute(self.required(item, 'name', 'env', here), ctx, here)] = \
                self.substitute(self.required(item, 'value', 'env', here), ctx, here)
        return env

    def _process_options(self, entity: dict, ctx: _Context, where: str) -> bool:
        """Check output / respawn / on_exit; return whether on_exit is shutdown."""
        if 'output' in entity:
            output = self.substitute(entity['output'], ctx, where)
            if output != 'screen':
                raise UnsupportedConstructError(
                    f"{where}: output: {output!r} is not supported (only 'screen': every "
                    'process prints to the console, prefixed with its name)')
        if 'respawn' in entity and _truth(self.substitute(entity['respawn'], ctx, where), where):
            raise UnsupportedConstructError(f'{where}: respawn: true is not supported')
        if 'on_exit' not in entity:
            return False
        on_exit = self.substitute(entity['on_exit'], ctx, where)
        if on_exit != 'shutdown':
            raise UnsupportedConstructError(
                f"{where}: on_exit: {on_exit!r} is not supported (only 'shutdown')")
        return True

    def action_node(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(
            entity, 'node', {'pkg', 'exec', 'name', 'namespace', 'exec_name', 'args',
                             'ros_args', 'output', 'on_exit', 'respawn', 'env', 'param',
                             'remap'}, where)
        if not self.condition(entity, ctx, where):
            return
        package = self.substitute(self.required(entity, 'pkg', 'node', where), ctx, where)
        executable = self.substitute(self.required(entity, 'exec', 'node', where), ctx, where)
        shutdown = self._process_options(entity, ctx, where)
        path = node_executable(package, executable) if self.resolve else executable
        cmd = [path]
        if 'args' in entity:
            cmd += self.command_line(entity['args'], ctx, f'{where}.args')
        ros_args: list[str] = []
        name = self.substitute(entity['name'], ctx, where) if 'name' in entity else None
        if name:
            ros_args += ['-r', f'__node:={name}']
        namespace = join_namespace(ctx.namespace, self.substitute(entity['namespace'], ctx,
                                                                  where)
                                   if 'namespace' in entity else '')
        if namespace and namespace != '/':
            ros_args += ['-r', f'__ns:={namespace}']
        for item in self._parameters(entity.get('param') or [], ctx, f'{where}.param', ''):
            ros_args += item
        for i, remap in enumerate(entity.get('remap') or []):
            here = f'{where}.remap[{i}]'
            remap = self.attributes(remap, 'remap', {'from', 'to'}, here)
            source = self.substitute(self.required(remap, 'from', 'remap', here), ctx, here)
            target = self.substitute(self.required(remap, 'to', 'remap', here), ctx, here)
            ros_args += ['-r', f'{source}:={target}']
        if 'ros_args' in entity:
            ros_args += self.command_line(entity['ros_args'], ctx, f'{where}.ros_args')
        if ros_args:
            cmd += ['--ros-args', *ros_args]
        label = self.substitute(entity['exec_name'], ctx, where) if 'exec_name' in entity \
            else name or executable
        self.plan.processes.append(ProcessSpec(
            label=self.unique_label(label), cmd=cmd, env=self._env_list(entity, ctx, where),
            on_exit_shutdown=shutdown, origin=f'{where} ({package}/{executable})',
            delay=ctx.delay))

    def _parameters(self, params, ctx: _Context, where: str, prefix: str) -> list[list[str]]:
        """Command-line items for `param` entries, in their order (later ones win)."""
        if not isinstance(params, list):
            raise LaunchError(f'{where}: expected a list of parameters')
        items = []
        for i, param in enumerate(params):
            here = f'{where}[{i}]'
            param = self.attributes(param, 'param', {'name', 'value', 'from', 'param'}, here)
            if 'from' in param:
                if set(param) - {'from'}:
                    raise LaunchError(f'{here}: `param` with `from` takes no other attribute')
                path = Path(self.substitute(param['from'], ctx, here))
                if not path.is_absolute():
                    path = ctx.file.parent / path
                if not path.is_file():
                    raise LaunchError(f'{here}: parameters file {path} not found')
                items.append(['--params-file', str(path.resolve())])
                continue
            name = self.substitute(self.required(param, 'name', 'param', here), ctx, here)
            if 'param' in param:
                items += self._parameters(param['param'], ctx, f'{here}.param',
                                          f'{prefix}{name}.')
                continue
            value = self.parameter_value(self.required(param, 'value', 'param', here), ctx,
                                         here)
            items.append(['-p', f'{prefix}{name}:={format_parameter(value, here)}'])
        return items

    def parameter_value(self, value, ctx: _Context, where: str):
        """A parameter's value typed as ros2 launch types it."""
        if isinstance(value, list):
            return [self.parameter_value(v, ctx, where) for v in value]
        if isinstance(value, bool | int | float):
            return value
        text = self.substitute(value, ctx, where)
        try:
            parsed = yaml.safe_load(text)
        except yaml.YAMLError:
            return text
        if parsed is None:
            return text
        if isinstance(parsed, bool | int | float | str):
            return parsed
        if isinstance(parsed, list) and all(isinstance(v, bool | int | float | str)
                                            for v in parsed):
            return parsed
        return text

    def action_executable(self, entity, ctx: _Context, where: str) -> None:
        entity = self.attributes(entity, 'executable',
                                 {'cmd', 'name', 'cwd', 'env', 'output', 'on_exit', 'respawn'},
                                 where)
        if not self.condition(entity, ctx, where):
            return
        cmd = self.command_line(self.required(entity, 'cmd', 'executable', where), ctx,
                                f'{where}.cmd')
        if not cmd:
            raise LaunchError(f'{where}: empty cmd')
        shutdown = self._process_options(entity, ctx, where)
        label = self.substitute(entity['name'], ctx, where) if 'name' in entity \
            else Path(cmd[0]).name
        cwd = self.substitute(entity['cwd'], ctx, where) if 'cwd' in entity else None
        self.plan.processes.append(ProcessSpec(
            label=self.unique_label(label), cmd=cmd, env=self._env_list(entity, ctx, where),
            cwd=cwd, on_exit_shutdown=shutdown, origin=f'{where} ({cmd[0]})', delay=ctx.delay))

    ACTIONS: ClassVar[dict[str, str]] = {
        'arg': 'action_arg',
        'let': 'action_let',
        'log': 'action_log',
        'set_env': 'action_set_env',
        'unset_env': 'action_unset_env',
        'push-ros-namespace': 'action_push_ros_namespace',
        'push_ros_namespace': 'action_push_ros_namespace',
        'group': 'action_group',
        'include': 'action_include',
        'node': 'action_node',
        'executable': 'action_executable',
        'timer': 'action_timer',
    }


def join_namespace(base: str, namespace: str) -> str:
    """ROS namespace rules: an absolute namespace replaces the pushed one."""
    namespace = namespace.strip()
    if namespace.startswith('/'):
        joined = namespace
    elif namespace:
        joined = f'{base.rstrip("/")}/{namespace}'
    else:
        joined = base
    if joined and not joined.startswith('/'):
        joined = '/' + joined
    return joined.rstrip('/') or ('/' if joined else '')


def format_parameter(value, where: str) -> str:
    """A parameter value as `-p name:=VALUE` takes it (YAML; strings quoted where YAML would
    read them as another type)."""
    if isinstance(value, list):
        if not value:
            raise LaunchError(f'{where}: an empty list cannot be passed to a ROS 2 node (its '
                              'type cannot be told); leave the parameter out instead')
        kinds = {type(v) for v in value}
        if kinds == {int, float}:
            value = [float(v) for v in value]
        elif len(kinds) > 1:
            raise LaunchError(f'{where}: list parameter mixes types: {value!r}')
        return '[' + ', '.join(format_parameter(v, where) for v in value) + ']'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return '.nan'
        if math.isinf(value):
            return '.inf' if value > 0 else '-.inf'
        return repr(value)
    text = str(value)
    if _PLAIN.match(text) and _plain_string(text):
        return text
    return "'" + text.replace("'", "''") + "'"


_PLAIN = re.compile(r'^[A-Za-z_/~][A-Za-z0-9_./~+@%-]*$')


def _plain_string(text: str) -> bool:
    """True when YAML reads the unquoted text back as the same string (not a bool, null...)."""
    try:
        return yaml.safe_load(text) == text
    except yaml.YAMLError:
        return False


def parse_cli_arguments(items: list[str]) -> dict[str, str]:
    """`name:=value` items of the command line."""
    arguments = {}
    for item in items:
        name, separator, value = item.partition(':=')
        if not separator or not name:
            raise LaunchError(f'launch arguments are given as name:=value, not {item!r}')
        arguments[name] = value
    return arguments


def plan_launch(path: Path, arguments: dict[str, str] | None = None, *, lenient: bool = False,
                resolve: bool = True) -> LaunchPlan:
    """Evaluate a launch file with command-line arguments into the processes to start.

    Raises LaunchError (UnsupportedConstructError for constructs outside the supported subset)
    before anything is started. `lenient` lets required arguments be missing (to list them).
    """
    arguments = dict(arguments or {})
    plan = LaunchPlan()
    evaluator = _Evaluator(plan, lenient=lenient, resolve=resolve)
    evaluator.run_file(Path(path).resolve(), _Context(Path(path).resolve(), dict(arguments), {}))
    declared = {argument.name for argument in plan.arguments}
    unknown = sorted(set(arguments) - declared)
    if unknown and not lenient:
        raise LaunchError(f'unknown launch argument{"s" if len(unknown) > 1 else ""} '
                          f'{", ".join(unknown)} (declared: {", ".join(sorted(declared))})')
    return plan
