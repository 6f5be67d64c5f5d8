"""The one place that names agents: name -> (policy class, config dataclass).

agent_node, the match tools and the tournament build agents only through make_agent, with
parameters from config/agents/<name>.yaml (load_agent_params):

    agent: ib
    params: {rottmin: 0.03, rottmax: 0.06}

A policy class takes (table, config, seed); its config is a frozen dataclass whose defaults
are the thesis' final values, so a parameter left out of the YAML takes its default.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from foosball_agents.guided import GuidedSearchAgent, GuidedSearchConfig
from foosball_agents.learned import CheckedAgent, CheckedAgentConfig, DQNAgent, DQNAgentConfig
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
from foosball_core.config import ConfigError, config_from_file, config_from_mapping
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
    'learned': (CheckedAgent, CheckedAgentConfig),  # a checkpoint checked on the forward model
    'guided': (GuidedSearchAgent, GuidedSearchConfig),  # Random Search with the network's picks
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


@dataclass(frozen=True)
class AgentFile:
    """config/agents/<name>.yaml: the agent it configures and its parameters."""

    agent: str | None = None
    params: dict | None = None  # checked against the agent's config by _checked_params


def _checked_params(name: str, params: dict | None, where: str = '') -> dict:
    """The params, checked by the config loader against the agent's config dataclass
    (ConfigError, a ValueError, naming `where` and the unknown or ill-typed field; ints
    are accepted for float fields)."""
    _, config_class = _entry(name)
    if params is None:
        return {}
    config = config_from_mapping(config_class, params, where or f'agent {name!r}')
    return {key: getattr(config, key) for key in params}


def check_agent_params(name: str, params: dict | None) -> dict:
    """The params of a named agent, checked as make_agent checks them (ValueError naming
    the unknown or ill-typed ones), so a config can be refused before anything runs."""
    return _checked_params(name, params)


def load_agent_params(name: str, path: str | Path | None = None) -> dict:
    """An agent's parameters from its YAML file (default config/agents/<name>.yaml).

    The file holds `agent: <name>` and `params: {...}`. A missing default file gives {} (all
    defaults); a missing explicit path raises FileNotFoundError. A file naming another agent,
    unknown keys or ill-typed values raise ConfigError (a ValueError) naming the file.
    """
    _entry(name)
    explicit = path is not None
    path = Path(path) if explicit else agent_config_path(name)
    file = config_from_file(AgentFile, path, missing_ok=not explicit)
    if file.agent not in (None, name):
        raise ConfigError(f'{path} configures agent {file.agent!r}, not {name!r}')
    return _checked_params(name, file.params, f'{path}: params')


def make_agent(name: str, table: Table, params: dict | None = None, seed: int = 0) -> Policy:
    """A new policy of the named agent; parameters not given take the config defaults."""
    policy_class, config_class = _entry(name)
    config = config_from_mapping(config_class, {} if params is None else params,
                                 f'agent {name!r}')
    return policy_class(table, config, seed=seed)
