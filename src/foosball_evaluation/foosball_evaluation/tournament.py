"""Games to play: round-robin tournaments (thesis chapter 5) and one-parameter experiments
(section 3.2).

Each game's seed is derived from the run's seed and the game's identity (derive_seed), and
foosball_evaluation.game plays it, so the same spec gives the same row serially, in a process
pool or on Ray.
"""

from __future__ import annotations

from foosball_evaluation.game import Entrant, GameSpec, derive_seed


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
