"""The one game runner: what a game is (GameSpec) and how it is played (play_game).

`foosball match`, `foosball tournament`, `foosball experiment` and the training evaluation
(DQN and DAgger) all play their games through play_game, under one seed convention:

- A spec's `seed` is the game's seed (kickoffs, stall resets). The agent playing home is
  seeded `derive_seed(seed, 'home')` and the one playing away `derive_seed(seed, 'away')`:
  agent seeds belong to the side, so swapping the entrants swaps nothing else.
- A series (`foosball match A B --games N --seed S [--swap]`, training evaluation) plays
  games k = 0 .. N-1 with seed S + k; with swap, B plays home in the odd games.
- Tournaments and experiments (foosball_evaluation.tournament) give each game the seed
  `derive_seed(run_seed, *identity)`, so adding games or entrants keeps the seeds of the
  games already played.

The same spec gives the same row (all but its `timing`) in any process, by any command.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from foosball_core.config import parse_key_values
from foosball_core.table import Table, Team, load_table
from foosball_evaluation.metrics import TeamMetrics, team_metrics
from foosball_sim.match import run_match

HEATMAP_BINS = (24, 14)  # ball-position histogram per game: 5 cm cells over 1.2 x 0.68 m
DECISION_FIELDS = ('decision_p50_ms', 'decision_p99_ms', 'decision_max_ms')  # in `timing`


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
        params = dict(parse_key_values(
            filter(None, rest.split(',')), _parse_value,
            invalid=lambda item: f'entrant {text!r}: parameter {item!r} is not key=value'))
        return cls(agent.strip(), params, label)

    @classmethod
    def from_dict(cls, raw: dict | str) -> Entrant:
        if isinstance(raw, str):
            return cls.parse(raw)
        return cls(raw['agent'], dict(raw.get('params') or {}), raw.get('label', ''))

    def as_dict(self) -> dict:
        return {'label': self.label, 'agent': self.agent, 'params': self.params}


def _parse_value(text: str):
    """An entrant parameter's value: JSON (`30`, `0.05`, `true`, `[1, 2]`), else the text."""
    text = text.strip()
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


@dataclass(frozen=True)
class GameSpec:
    """One game, fully: who plays which side, its seed and its limits."""

    home: Entrant
    away: Entrant
    index: int  # the n-th game of this pairing
    seed: int  # the game's seed; the agents' seeds derive from it (agent_seed)
    time_limit: float = 120.0
    goal_limit: int = 10
    group: str = ''  # experiments: the parameter value this game measures
    variant: str = ''  # experiments: the side ('home' or 'away') playing that value

    @property
    def key(self) -> str:
        """Identity of the game within its run (resume skips keys already played)."""
        return f'{self.group}|{self.home.label}|{self.away.label}|{self.index}'


# Game seeds kept for judging agents (`foosball evaluate`): no training, training evaluation or
# selection plays them, so that a result on them is on games an agent has never seen.
HELD_OUT_SEEDS = range(900_000, 901_000)


def outside_held_out(seed: int) -> int:
    """`seed`, or, should a drawn seed fall among HELD_OUT_SEEDS, the first seed past them
    plus its offset: what training draws never lands on a held-out game."""
    if seed in HELD_OUT_SEEDS:
        return HELD_OUT_SEEDS.stop + (seed - HELD_OUT_SEEDS.start)
    return seed


def derive_seed(run_seed: int, *identity: object) -> int:
    """A 63-bit seed from the run seed and a game's identity, stable across processes."""
    text = json.dumps([run_seed, *identity], sort_keys=True, default=str)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], 'little') >> 1


def agent_seed(game_seed: int, team: Team) -> int:
    """The seed of the agent playing `team` in the game seeded `game_seed`."""
    return derive_seed(game_seed, team.label)


def series(first: Entrant, second: Entrant, games: int, seed: int, swap: bool = False,
           time_limit: float = 120.0, goal_limit: int = 10) -> list[GameSpec]:
    """Games k = 0 .. games-1 of two entrants, seeded seed + k; with swap, `second` plays
    home in the odd games (`foosball match`, training evaluation)."""
    specs = []
    for index in range(games):
        home, away = (second, first) if swap and index % 2 else (first, second)
        specs.append(GameSpec(home, away, index, seed + index, time_limit, goal_limit))
    return specs


@cache
def _table(path: str | None) -> Table:
    return load_table(path)


def play_game(spec: GameSpec, table_path: str | None = None) -> dict:
    """Play one game in this process and return its result row (JSON-serialisable).

    Everything but the `timing` field is a function of the spec (and the table) alone.
    """
    from foosball_agents.registry import make_agent

    table = _table(table_path)
    started = time.perf_counter()
    home = make_agent(spec.home.agent, table, spec.home.params, agent_seed(spec.seed, Team.HOME))
    away = make_agent(spec.away.agent, table, spec.away.params, agent_seed(spec.seed, Team.AWAY))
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
        for name in DECISION_FIELDS:
            timing[f'{team.label}_{name}'] = metrics.pop(name)
        row[team.label + '_metrics'] = metrics
    row['timing'] = timing
    return row


def row_metrics(row: dict, team: Team) -> TeamMetrics:
    """One side's metrics of a played row, its decision times taken back from `timing`."""
    decisions = {name: row['timing'][f'{team.label}_{name}'] for name in DECISION_FIELDS}
    return TeamMetrics(**row[f'{team.label}_metrics'], **decisions)


@dataclass(frozen=True)
class SeriesSummary:
    """One entrant's games of a series, summed up (what `foosball match` and `foosball
    evaluate` print): results, mean goals, dominance and AGS, and its decision p99s."""

    wins: int
    draws: int
    losses: int
    goals_for: float
    goals_against: float
    dominance: float
    average_goal_speed: float
    decision_p99_mean_ms: float
    decision_p99_max_ms: float

    @property
    def record(self) -> str:
        return f'{self.wins}-{self.draws}-{self.losses}'

    @property
    def win_rate(self) -> float:
        return self.wins / max(1, self.wins + self.draws + self.losses)


def summarize(games: list[TeamMetrics]) -> SeriesSummary:
    """The summary of one entrant's metrics over its games (at least one)."""
    results = [game.result for game in games]
    p99 = [game.decision_p99_ms for game in games]
    return SeriesSummary(
        results.count('win'), results.count('draw'), results.count('loss'),
        float(np.mean([game.goals_for for game in games])),
        float(np.mean([game.goals_against for game in games])),
        float(np.mean([game.dominance for game in games])),
        float(np.mean([game.average_goal_speed for game in games])),
        float(np.mean(p99)), float(max(p99)))
