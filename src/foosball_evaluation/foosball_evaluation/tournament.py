"""Games to play and how to play one: round-robin tournaments (thesis chapter 5) and
one-parameter experiments (section 3.2).

A game is fully described by a GameSpec; its seed is derived from the run's seed and the
game's identity, so the same spec gives the same row serially, in a process pool or on Ray.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from foosball_core.table import Table, Team, load_table
from foosball_evaluation.metrics import team_metrics
from foosball_sim.match import run_match

HEATMAP_BINS = (24, 14)  # ball-position histogram per game: 5 cm cells over 1.2 x 0.68 m


@dataclass(frozen=True)
class Entrant:
    """An agent with hyperparameters; the same agent with other parameters is another."""

    agent: str
    params: dict = field(default_factory=dict, hash=False, compare=True)
    label: str = ''

    def __post_init__(self) -> None:
        if not self.label:
            described = ','.join(f'{k}={v}' for k, v in sorted(self.params.items()))
            object.__setattr__(self, 'label', f'{self.agent}({described})' if described
                               else self.agent)

    @classmethod
    def parse(cls, text: str) -> Entrant:
        """`ea`, `ea:population=30,generations=2` or `fast=ea:look_ahead=0.05`."""
        label = ''
        if '=' in text.split(':', 1)[0]:
            label, text = text.split('=', 1)
        agent, _, rest = text.partition(':')
        params = {}
        for item in filter(None, rest.split(',')):
            key, sep, value = item.partition('=')
            if not sep:
                raise ValueError(f'entrant {text!r}: parameter {item!r} is not key=value')
            params[key.strip()] = _parse_value(value.strip())
        return cls(agent.strip(), params, label)

    @classmethod
    def from_dict(cls, raw: dict | str) -> Entrant:
        if isinstance(raw, str):
            return cls.parse(raw)
        return cls(raw['agent'], dict(raw.get('params') or {}), raw.get('label', ''))

    def as_dict(self) -> dict:
        return {'label': self.label, 'agent': self.agent, 'params': self.params}


def _parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


@dataclass(frozen=True)
class GameSpec:
    """One game of a run."""

    home: Entrant
    away: Entrant
    index: int  # the n-th game of this pairing
    seed: int
    time_limit: float = 120.0
    goal_limit: int = 10
    group: str = ''  # experiments: the parameter value this game measures
    variant: str = ''  # experiments: the side ('home' or 'away') playing that value

    @property
    def key(self) -> str:
        """Identity of the game within its run (resume skips keys already played)."""
        return f'{self.group}|{self.home.label}|{self.away.label}|{self.index}'


def derive_seed(run_seed: int, *identity: object) -> int:
    """A 63-bit seed from the run seed and a game's identity, stable across processes."""
    text = json.dumps([run_seed, *identity], sort_keys=True, default=str)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], 'little') >> 1


def round_robin(entrants: list[Entrant], games_per_pair: int, run_seed: int,
                time_limit: float = 120.0, goal_limit: int = 10) -> list[GameSpec]:
    """Every ordered pair of distinct entrants and every entrant against itself, N games each
    (Figure 5.1 includes the diagonal)."""
    labels = [e.label for e in entrants]
    if len(set(labels)) != len(labels):
        raise ValueError(f'entrant labels must be unique: {labels}')
    return [GameSpec(home, away, index, derive_seed(run_seed, home.label, away.label, index),
                     time_limit, goal_limit)
            for home in entrants for away in entrants for index in range(games_per_pair)]


def parameter_sweep(agent: str, parameter: str, values: list, opponent: Entrant,
                    games_per_value: int, run_seed: int, base_params: dict | None = None,
                    time_limit: float = 120.0, goal_limit: int = 10) -> list[GameSpec]:
    """Section 3.2: one parameter varied over `values`, the rest at defaults, against a fixed
    opponent. The variant plays home in even games and away in odd ones."""
    specs = []
    for value in values:
        variant = Entrant(agent, {**(base_params or {}), parameter: value})
        group = f'{parameter}={value}'
        for index in range(games_per_value):
            home, away = (variant, opponent) if index % 2 == 0 else (opponent, variant)
            specs.append(GameSpec(home, away, index,
                                  derive_seed(run_seed, group, opponent.label, index),
                                  time_limit, goal_limit, group,
                                  'home' if index % 2 == 0 else 'away'))
    return specs


@cache
def _table(path: str | None) -> Table:
    return load_table(path)


def play_game(spec: GameSpec, table_path: str | None = None) -> dict:
    """Play one game in this process and return its result row (JSON-serialisable).

    Everything but the `timing` field is a function of the spec alone.
    """
    from foosball_agents.registry import make_agent

    table = _table(table_path)
    started = time.perf_counter()
    home = make_agent(spec.home.agent, table, spec.home.params, derive_seed(spec.seed, 'home'))
    away = make_agent(spec.away.agent, table, spec.away.params, derive_seed(spec.seed, 'away'))
    record = run_match(home, away, spec.seed, table, spec.time_limit, spec.goal_limit,
                       names=(spec.home.label, spec.away.label))
    histogram, _, _ = np.histogram2d(
        record.ball_trace[:, 0], record.ball_trace[:, 1], bins=HEATMAP_BINS,
        range=((0.0, table.field.length), (0.0, table.field.width)))
    row = {
        'key': spec.key,
        'group': spec.group,
        'variant': spec.variant,
        'index': spec.index,
        'seed': spec.seed,
        'home': spec.home.as_dict(),
        'away': spec.away.as_dict(),
        'time_limit': spec.time_limit,
        'goal_limit': spec.goal_limit,
        'score': list(record.score),
        'goal_times': [list(times) for times in record.goal_times],
        'duration': record.duration,
        'stall_resets': record.stall_resets,
        'heatmap': histogram.astype(int).tolist(),
    }
    timing = {'wall_seconds': time.perf_counter() - started}
    for team in Team:
        metrics = team_metrics(record, team, table.field.length).as_dict()
        for name in ('decision_p50_ms', 'decision_p99_ms', 'decision_max_ms'):
            timing[f'{team.label}_{name}'] = metrics.pop(name)
        row[team.label + '_metrics'] = metrics
    row['timing'] = timing
    return row
