"""The one strict config loader (foosball_core.config) behind the agent, camera, vision and
network configs: unknown keys and ill-typed values are refused, and the error names the file
and the field."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import pytest

from foosball_agents.networks import NetworkConfig
from foosball_agents.registry import load_agent_params
from foosball_bridge.calibration import load_hardware
from foosball_bringup.latency_bench import parse_overrides
from foosball_core.calibration import Calibration, load_camera_info
from foosball_core.config import (
    ConfigError,
    apply_overrides,
    config_from_file,
    config_from_mapping,
    load_config,
    load_yaml_mapping,
    parse_key_values,
)
from foosball_core.table import load_table
from foosball_evaluation.game import Entrant
from foosball_sim.camera import CameraConfig, load_camera_config
from foosball_vision.tracking import VisionConfig, load_vision_config


def _raises(path, *parts):
    """pytest.raises for a ConfigError whose message starts with the file, then `parts`."""
    return pytest.raises(ConfigError, match=re.escape(': '.join([str(path), *parts])))


@pytest.mark.parametrize(('text', 'parts'), [
    ('latency: 2\n', ["unknown options ['latency']; valid options: ball_bgr, exposure"]),
    ('width: 640.5\n', ['width must be an integer, not 640.5']),
    ('motion_blur: yes please\n', ["motion_blur must be bool, not 'yes please'"]),
    ('ball_bgr: [0, 140, orange]\n', ["ball_bgr must be an integer, not 'orange'"]),
    ('margin_px: 180\n', ['camera margin_px 180 leaves no room']),  # __post_init__'s check
])
def test_camera_config_errors_name_the_file_and_the_field(tmp_path, text, parts):
    path = tmp_path / 'camera.yaml'
    path.write_text(text)
    with _raises(path, *parts):
        load_camera_config(path)


@pytest.mark.parametrize(('text', 'parts'), [
    ('detector: {hue: 3}\n', ['detector', "unknown options ['hue']; valid options:"]),
    ('filter: {gate_sigma: wide}\n', ['filter', "gate_sigma must be a number, not 'wide'"]),
    ('detector: {ball_hsv_low: 5}\n', ['detector', 'ball_hsv_low must be a list, not 5']),
    ('camera: {continuous: sometimes}\n', ['camera', "continuous must be bool, not 'sometimes'"]),
    ('tracker: {}\n', ["unknown options ['tracker']; valid options: ball_detector, camera, "
                          'detector, filter, net']),
])
def test_vision_config_errors_name_the_file_the_section_and_the_field(tmp_path, text, parts):
    path = tmp_path / 'vision.yaml'
    path.write_text(text)
    with _raises(path, *parts):
        load_vision_config(path)


@pytest.mark.parametrize(('text', 'parts'), [
    ('agent: ib\nparams: {rottmid: 0.02}\n',
     ['params', "unknown options ['rottmid']; valid options: rottmax, rottmin"]),
    ("agent: ib\nparams: {rottmin: '3 cm'}\n", ['params', "rottmin must be a number, not '3 cm'"]),
    ('agent: ib\nparms: {}\n', ["unknown options ['parms']; valid options: agent, params"]),
    ('agent: ib\nparams: [0.03]\n', ['params', 'expected a mapping, not [0.03]']),
])
def test_agent_file_errors_name_the_file_and_the_field(tmp_path, text, parts):
    path = tmp_path / 'ib.yaml'
    path.write_text(text)
    with _raises(path, *parts):
        load_agent_params('ib', path)


def test_errors_are_value_errors_and_files_that_are_no_mapping_are_named(tmp_path):
    assert issubclass(ConfigError, ValueError)
    path = tmp_path / 'broken.yaml'
    path.write_text('[1, 2]\n')
    with _raises(path, 'expected a mapping of options, not list'):
        load_vision_config(path)
    path.write_text('width: [\n')
    with _raises(path, 'not valid YAML'):
        load_camera_config(path)


def test_empty_and_missing_files_and_sections_give_the_defaults(tmp_path):
    empty = tmp_path / 'empty.yaml'
    empty.write_text('# nothing set\n')
    assert load_yaml_mapping(empty) == {}
    assert load_camera_config(empty) == CameraConfig()
    assert load_yaml_mapping(tmp_path / 'missing.yaml', missing_ok=True) == {}
    with pytest.raises(FileNotFoundError):
        load_yaml_mapping(tmp_path / 'missing.yaml')
    sections = tmp_path / 'vision.yaml'
    sections.write_text('detector:\nfilter: {lost_time: 2}\n')
    config = load_vision_config(sections)
    assert config.detector == VisionConfig().detector
    assert config.filter.lost_time == 2.0 and isinstance(config.filter.lost_time, float)


def test_network_config_keeps_layout_and_names_the_field():
    assert NetworkConfig.from_dict({'layout': 3, 'frames': 2}).layers == (512, 512)
    config = NetworkConfig(layers=(32, 16), frames=4)
    assert NetworkConfig.from_dict(config.to_dict()) == config  # a checkpoint's mapping
    with pytest.raises(ConfigError, match="network: layers must be an integer, not 'x'"):
        NetworkConfig.from_dict({'layers': [32, 'x']})
    with pytest.raises(ConfigError, match=r'net\.yaml: network: layout must be one of'):
        NetworkConfig.from_dict({'layout': 12}, where='net.yaml: network')


@dataclass(frozen=True)
class _Inner:
    gain: float = 1.0


@dataclass(frozen=True)
class _Outer:
    name: str = 'x'
    inner: _Inner = field(default_factory=_Inner)


def test_nested_dataclass_fields_are_loaded_strictly(tmp_path):
    assert config_from_mapping(_Outer, {'inner': {'gain': 2}}).inner == _Inner(2.0)
    assert config_from_mapping(_Outer, {'inner': None}).inner == _Inner()
    path = tmp_path / 'outer.yaml'
    path.write_text('inner: {gain: 2, loss: 1}\n')
    with _raises(path, 'inner', "unknown options ['loss']; valid options: gain"):
        config_from_file(_Outer, path)


def test_key_value_items_are_read_by_one_parser():
    assert parse_key_values(['a=1', ' b = [1, 2] ', 'c=', 'd=x=y', 'e=yes']) == [
        ('a', 1), ('b', [1, 2]), ('c', None), ('d', 'x=y'), ('e', True)]
    assert apply_overrides({'network': {'frames': 2, 'layers': [8]}},
                           ['network.frames=4', 'gamma=0.5']) == {
        'network': {'frames': 4, 'layers': [8]}, 'gamma': 0.5}
    assert parse_overrides(['baud=115200', 'port=/dev/ttyUSB0']) == {
        'baud': 115200, 'port': '/dev/ttyUSB0'}
    # Entrants keep their JSON values (labels and seeds of experiments already run).
    entrant = Entrant.parse('fast=ea: population = 30,look_ahead=0.05,x=.5')
    assert (entrant.label, entrant.params) == ('fast', {'population': 30, 'look_ahead': 0.05,
                                                        'x': '.5'})


@pytest.mark.parametrize(('parse', 'item', 'message'), [
    (lambda item: apply_overrides({}, [item]), 'reward', "override 'reward' is not key=value"),
    (lambda item: apply_overrides({'a': 1}, [item]), 'a.b=2',
     "override 'a.b=2': 'a' is not a mapping"),
    (lambda item: parse_overrides([item]), 'baud', "a bridge parameter is KEY=VALUE, not 'baud'"),
    (lambda item: parse_overrides([item]), ' =3', "a bridge parameter is KEY=VALUE, not ' =3'"),
    (lambda item: Entrant.parse(f'ea:{item}'), 'population',
     "entrant 'ea:population': parameter 'population' is not key=value"),
])
def test_items_that_are_not_key_value_are_refused_naming_them(parse, item, message):
    with pytest.raises(ValueError, match=f'^{re.escape(message)}$'):
        parse(item)


@pytest.mark.parametrize('load', [load_table, load_hardware, Calibration.load_yaml,
                                  load_camera_info, load_config],
                         ids=['table', 'hardware', 'camera calibration', 'camera_info',
                              'training config'])
def test_every_config_file_is_read_by_the_one_loader_naming_the_file(tmp_path, load):
    path = tmp_path / 'config.yaml'
    path.write_text('field: [\n')
    with _raises(path, 'not valid YAML'):
        load(path)
    path.write_text('- 1\n- 2\n')
    with _raises(path, 'expected a mapping of options, not list'):
        load(path)
