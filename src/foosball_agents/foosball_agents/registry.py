"""The one place that names agents: name -> (policy class, config dataclass).

agent_node, the match tools and the tournament build agents only through make_agent, with
parameters from config/agents/<name>.yaml (load_agent_params):

    agent: ib
    params: {rottmin: 0.03, rottmax: 0.06}

A policy class takes (table, config, seed); its config is a frozen dataclass whose defaults
are the thesis' final values, so a parameter left out of the YAML takes its default.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import yaml

from foosball_agents.learned import DQNAgent, DQNAgentConfig
from foosball_agents.planners import (
    CoordinateSearchAgent,
    CoordinateSearchConfig,
    EAConfig,
    EvolutionaryAgent,
    RandomSearchConfig,
    RHEAConfig,
    RollingHorizonAgent,
)
from foosball_agents.reference import (
    InterpolatedBlock,
    InterpolatedBlockConfig,
    SimpleBlock,
    SimpleBlockConfig,
)
from foosball_core.table import Table, config_dir
from foosball_core.types import Policy

_AGENTS: dict[str, tuple[type, type]] = {
    'sb': (SimpleBlock, SimpleBlockConfig),  # thesis 2.2.3, Algorithm 1
    'ib': (InterpolatedBlock, InterpolatedBlockConfig),  # thesis 2.2.3, Algorithm 2
    'rs': (EvolutionaryAgent, RandomSearchConfig),  # thesis 3.1.2
    'ea': (EvolutionaryAgent, EAConfig),  # thesis 3.1.1, Table 3.2
    'rhea': (RollingHorizonAgent, RHEAConfig),  # thesis 3.1.3, Table 3.4
    'cs': (CoordinateSearchAgent, CoordinateSearchConfig),  # the learned agent's teacher
    'dqn': (DQNAgent, DQNAgentConfig),  # a trained checkpoint (thesis 4, docs/learning.md)
    # Further agents: one line each (plus its import above), with a config/agents/<name>.yaml.
}

AGENT_NAMES: tuple[str, ...] = tuple(_AGENTS)


def _entry(name: str) -> tuple[type, type]:
    try:
        return _AGENTS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f'unknown agent {name!r}; valid agents: {", ".join(AGENT_NAMES)}') from None


def agent_config_path(name: str) -> Path:
    """config/agents/<name>.yaml in the project's config directory."""
    _entry(name)
    return config_dir() / 'agents' / f'{name}.yaml'


def _checked_params(name: str, params: dict | None, source: str = '') -> dict:
    """The params with unknown keys and ill-typed values rejected (ValueError) and ints
    accepted for float fields."""
    _, config_class = _entry(name)
    where = f' in {source}' if source else ''
    if params is None:
        return {}
    if not isinstance(params, dict):
        raise ValueError(f'agent {name!r}: params{where} must be a mapping, not {params!r}')
    fields = {field.name: field for field in dataclasses.fields(config_class)}
    unknown = sorted(set(params) - set(fields))
    if unknown:
        raise ValueError(f'agent {name!r}: unknown parameters {unknown}{where}; valid '
                         f'parameters: {", ".join(fields)}')
    hints = typing.get_type_hints(config_class)
    checked = {}
    for key, value in params.items():
        hint = hints.get(key)
        if hint is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if hint in (float, int, bool, str) and not (
                isinstance(value, hint) and not (hint is int and isinstance(value, bool))):
            raise ValueError(f'agent {name!r}: parameter {key!r}{where} must be '
                             f'{hint.__name__}, not {value!r}')
        checked[key] = value
    return checked


def check_agent_params(name: str, params: dict | None) -> dict:
    """The params of a named agent, checked as make_agent checks them (ValueError naming
    the unknown or ill-typed ones), so a config can be refused before anything runs."""
    return _checked_params(name, params)


def load_agent_params(name: str, path: str | Path | None = None) -> dict:
    """An agent's parameters from its YAML file (default config/agents/<name>.yaml).

    The file holds `agent: <name>` and `params: {...}`. A missing default file gives {} (all
    defaults); a missing explicit path raises FileNotFoundError. A file naming another agent,
    unknown keys or ill-typed values raise ValueError.
    """
    _entry(name)
    explicit = path is not None
    path = Path(path) if explicit else agent_config_path(name)
    if not explicit and not path.is_file():
        return {}
    with open(path) as stream:
        raw = yaml.safe_load(stream) or {}
    if not isinstance(raw, dict):
        raise ValueError(f'{path}: expected a mapping with keys agent and params')
    extra = sorted(set(raw) - {'agent', 'params'})
    if extra:
        raise ValueError(f'{path}: unknown keys {extra}; expected agent and params')
    if raw.get('agent', name) != name:
        raise ValueError(f'{path} configures agent {raw.get("agent")!r}, not {name!r}')
    return _checked_params(name, raw.get('params'), str(path))


def make_agent(name: str, table: Table, params: dict | None = None, seed: int = 0) -> Policy:
    """A new policy of the named agent; parameters not given take the config defaults."""
    policy_class, config_class = _entry(name)
    config = config_class(**_checked_params(name, params))
    return policy_class(table, config, seed=seed)
