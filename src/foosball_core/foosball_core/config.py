"""The one strict configuration loader: YAML mappings into frozen dataclasses.

Every config of the project (agents, camera, detector, filter, tracker, networks, training
runs) goes through `config_from_mapping`: unknown keys are refused with the valid ones named,
values must fit the field types, and each error names the file and the field. Every YAML
file the project reads as configuration (the table, hardware, calibrations, parameter files,
training and evaluation runs, the detector's model description) is read by
`load_yaml_mapping`, so that invalid YAML or a document that is no mapping names the file;
KEY=VALUE items of the command lines are read by `parse_key_values`. (rosbag2's metadata.yaml
and the launch files are file formats with their own readers, foosball_bag and launch_file.)
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    'ConfigError',
    'apply_overrides',
    'config_from_file',
    'config_from_mapping',
    'config_to_mapping',
    'deep_copy',
    'load_config',
    'load_yaml_mapping',
    'parse_key_values',
    'yaml_value',
]


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the file and the field."""


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> dict[str, Any]:
    """A configuration file: the YAML mapping at `path` with `key=value` overrides."""
    return apply_overrides(load_yaml_mapping(path), overrides)


def load_yaml_mapping(path: str | Path, missing_ok: bool = False) -> dict[str, Any]:
    """The YAML mapping in the file at `path`: an empty file gives {}, so does a missing one
    when `missing_ok` (else FileNotFoundError); invalid YAML or a document that is not a
    mapping is a ConfigError naming the file."""
    path = Path(path)
    if missing_ok and not path.is_file():
        return {}
    with open(path) as stream:
        try:
            raw = yaml.safe_load(stream)
        except yaml.YAMLError as error:
            raise ConfigError(f'{path}: not valid YAML: {error}') from error
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise ConfigError(f'{path}: expected a mapping of options, not {type(raw).__name__}')
    return dict(raw)


def config_from_file(cls: type, path: str | Path, missing_ok: bool = False,
                     nested: Mapping[str, Callable[[Any], Any]] | None = None,
                     ignore: Iterable[str] = ()):
    """A config dataclass from the YAML file at `path` (load_yaml_mapping, then
    config_from_mapping): options left out, or an empty file, keep the defaults; errors
    name the file and the field."""
    return config_from_mapping(cls, load_yaml_mapping(path, missing_ok), str(path),
                               nested=nested, ignore=ignore)


def yaml_value(text: str) -> Any:
    """A KEY=VALUE item's value read as YAML (`true`, `0.5`, `[1, 2]`, `name`); empty is None."""
    return yaml.safe_load(text) if text.strip() else None


def _not_key_value(item: str) -> str:
    return f'override {item!r} is not key=value'


def parse_key_values(items: Iterable[str], read_value: Callable[[str], Any] = yaml_value,
                     invalid: Callable[[str], str] = _not_key_value) -> list[tuple[str, Any]]:
    """The one KEY=VALUE parser of the command lines: (key, value) per item in order, the key
    stripped, the value read by `read_value` (YAML by default). An item without `=` or with
    an empty key is a ConfigError with the message `invalid(item)`."""
    pairs = []
    for item in items:
        key, sep, text = item.partition('=')
        if not sep or not key.strip():
            raise ConfigError(invalid(item))
        pairs.append((key.strip(), read_value(text)))
    return pairs


def apply_overrides(mapping: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A copy of `mapping` with `--set` overrides applied: `key=value`, a dotted key for a
    nested option (`network.frames=4`), the value read as YAML (`true`, `0.5`, `[1, 2]`)."""
    result = deep_copy(mapping)
    overrides = list(overrides)
    for override, (key, value) in zip(overrides, parse_key_values(overrides), strict=True):
        *parents, leaf = key.split('.')
        node = result
        for parent in parents:
            child = node.setdefault(parent, {})
            if not isinstance(child, dict):
                raise ConfigError(f'override {override!r}: {parent!r} is not a mapping')
            node = child
        node[leaf] = value
    return result


def deep_copy(mapping: Mapping[str, Any]) -> dict[str, Any]:
    return {key: deep_copy(value) if isinstance(value, Mapping) else value
            for key, value in mapping.items()}


def config_from_mapping(cls: type, mapping: Mapping[str, Any], where: str = 'config',
                        nested: Mapping[str, Callable[[Any], Any]] | None = None,
                        ignore: Iterable[str] = ()):
    """A frozen config dataclass from a YAML mapping, strictly: unknown keys are rejected
    with the valid ones named, values must fit the field types (an int is accepted for a
    float, a list for a tuple), and `nested` fields are built by their own function from
    their sub-mapping; a field typed as a dataclass is built from its sub-mapping by this
    loader (null or {} gives its defaults). Keys in `ignore` are skipped (e.g. `algorithm`).
    Errors are ConfigError (a ValueError) and read `<where>: <field>: ...`."""
    if not isinstance(mapping, Mapping):
        raise ConfigError(f'{where}: expected a mapping, not {mapping!r}')
    nested = dict(nested or {})
    fields = {field.name: field for field in dataclasses.fields(cls)}
    ignored = set(ignore)
    unknown = sorted(set(mapping) - set(fields) - ignored)
    if unknown:
        raise ConfigError(f'{where}: unknown options {unknown}; valid options: '
                         f'{", ".join(sorted(fields))}')
    hints = typing.get_type_hints(cls)
    values = {}
    for key, value in mapping.items():
        if key in ignored:
            continue
        if key in nested:
            try:
                values[key] = nested[key](value if value is not None else {})
            except (TypeError, ValueError) as error:
                # A nested loader's message may name the field already (`network: ...`).
                inner = str(error).removeprefix(f'{key}: ')
                raise ConfigError(f'{where}: {key}: {inner}') from error
        else:
            values[key] = _coerce(value, hints[key], f'{where}: {key}')
    try:
        return cls(**values)
    except (TypeError, ValueError) as error:
        raise ConfigError(f'{where}: {error}') from error


def _coerce(value: Any, hint: Any, where: str) -> Any:
    """`value` checked against a field type (int, float, bool, str, X | None, tuple[X, ...])."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _coerce(value, option, where)
            except ValueError as error:
                errors.append(str(error))
        raise ConfigError(errors[0] if errors else f'{where}: unexpected {value!r}')
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f'{where} must be a list, not {value!r}')
        (item, *_rest) = typing.get_args(hint)
        return tuple(_coerce(element, item, where) for element in value)
    if hint is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f'{where} must be a number, not {value!r}')
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():  # 2e6 in YAML is a float
            return int(value)
        raise ConfigError(f'{where} must be an integer, not {value!r}')
    if hint in (bool, str):
        if isinstance(value, hint):
            return value
        raise ConfigError(f'{where} must be {hint.__name__}, not {value!r}')
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):  # a nested section
        if isinstance(value, hint):
            return value
        return config_from_mapping(hint, {} if value is None else value, where)
    return value


def config_to_mapping(config: Any) -> dict[str, Any]:
    """A config dataclass as plain YAML values (tuples as lists, nested configs as dicts)."""
    result = {}
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if hasattr(value, 'to_dict'):
            value = value.to_dict()
        elif dataclasses.is_dataclass(value):
            value = config_to_mapping(value)
        elif isinstance(value, tuple):
            value = list(value)
        result[field.name] = value
    return result
