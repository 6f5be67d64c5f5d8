"""The environments' options (EnvConfig, the reward names), and the seeds and reset options
every environment reads alike: one table's opponent seed, a vector env's per-table seeds."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from foosball_agents.encoding import ACTION_MODES
from foosball_agents.registry import AGENT_NAMES
from foosball_core.table import Team

REWARDS = ('shaped', 'distance', 'goals')
# 'shaped': potential -SHAPING_SCALE * (ball's distance to the opponent's goal) / field length.
# Below 1 / (the farthest distance / length), so that no shaping outweighs a goal.
SHAPING_SCALE = 0.5
_SEED_LIMIT = 2**31 - 1
_OPPONENT_SEED_KEY = 0x0990  # mixed with the game seed for the opponent's seed


@dataclass(frozen=True)
class EnvConfig:
    """Options of the learning environments (frozen; the defaults follow thesis Table 4.1/4.2).

    team: the learner's side, 'home' or 'away' (it sees its own team frame either way).
    opponent, opponent_params: a registry agent (foosball_agents.registry) and its parameters
        (None: config/agents/<name>.yaml defaults). Not used by FoosballParallelEnv.
    handicap_frames: the opponent sees observations this many steps old (thesis 4.1.12).
    action_mode: 'relative' (15 per rod), 'absolute' (1 cm slide positions x 3 spins) or
        'residual' (15 per rod: Interpolated Block's slide target offset by 0, +-1/2 or +-1
        foot width, x 3 spins; IB's geometry as the starting point of a policy).
    reward: 'shaped' (the default: +1 for a goal scored, -1 for one conceded, plus the
        potential-based shaping phi(next) - phi(state), phi = -0.5 x the ball's distance to
        the opponent's goal / field length, phi = 0 once a goal ends the episode), 'distance'
        (thesis eq. 4.5, negated: every step's reward is negative, so it pays to end an
        episode early, conceding too) or 'goals' (eq. 4.6, +-1 on goals only). The shaping
        sums to phi(last) - phi(first) whatever the episode's length (Ng et al. 1999: it
        leaves the best policy unchanged), and as |phi| < 1 conceding is always worse than
        defending to the time limit, and scoring better.
    frames: frames stacked into one observation (thesis 4.1.10: 1, 4, 30, 60, 120).
    episode_seconds: truncation time (thesis Table 4.1: max episode length 30 s).
    action_repeat: simulation frames one step holds its action for (Gymnasium's frame skip),
        the frames' rewards summed; an episode's end within the repeat ends the step. 1 is
        the thesis' every-frame decision; the registered Foosball-v0 uses 8 (15 decisions a
        second, as config/train/ppo_residual.yaml).
    intercepts: append Interpolated Block's targets for the state to the observation, after
        the frame stack (foosball_agents.learned.InterceptInputs: per rod its slide target
        over the travel, clipped to +-1.5, then its spin target over pi / 2): the inputs of
        the project PPO's actor (NetworkConfig.intercepts), on in the registered Foosball-v0.
    """

    team: str = 'home'
    opponent: str = 'sb'
    opponent_params: Mapping[str, Any] | None = None
    handicap_frames: int = 0
    action_mode: str = 'relative'
    reward: str = 'shaped'
    frames: int = 1
    episode_seconds: float = 30.0
    action_repeat: int = 1
    intercepts: bool = False

    def __post_init__(self) -> None:
        if self.team not in ('home', 'away'):
            raise ValueError(f"team must be 'home' or 'away', not {self.team!r}")
        if self.opponent not in AGENT_NAMES:
            raise ValueError(f'unknown opponent {self.opponent!r}; valid agents: '
                             f'{", ".join(AGENT_NAMES)}')
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f'action_mode must be one of {ACTION_MODES}, not '
                             f'{self.action_mode!r}')
        if self.reward not in REWARDS:
            raise ValueError(f'reward must be one of {REWARDS}, not {self.reward!r}')
        if not isinstance(self.frames, int) or self.frames < 1:
            raise ValueError(f'frames must be an int >= 1, not {self.frames!r}')
        if not isinstance(self.handicap_frames, int) or self.handicap_frames < 0:
            raise ValueError(f'handicap_frames must be an int >= 0, not {self.handicap_frames!r}')
        if not isinstance(self.action_repeat, int) or self.action_repeat < 1:
            raise ValueError(f'action_repeat must be an int >= 1, not {self.action_repeat!r}')
        if not isinstance(self.intercepts, bool):
            raise ValueError(f'intercepts must be a bool, not {self.intercepts!r}')
        if not self.episode_seconds > 0:
            raise ValueError(f'episode_seconds must be > 0, not {self.episode_seconds!r}')

    @property
    def learner(self) -> Team:
        return Team.HOME if self.team == 'home' else Team.AWAY


def opponent_seed(game_seed: int) -> int:
    """The opponent policy's seed for a game seed (distinct from it, fixed by it)."""
    return int(np.random.SeedSequence((int(game_seed), _OPPONENT_SEED_KEY)).generate_state(1)[0])


def check_reset_options(options: dict | None) -> int | None:
    """The handicap_frames reset option (the only one), validated."""
    if not options:
        return None
    unknown = sorted(set(options) - {'handicap_frames'})
    if unknown:
        raise ValueError(f'unknown reset options {unknown}; valid: handicap_frames')
    frames = options['handicap_frames']
    if not isinstance(frames, int) or frames < 0:
        raise ValueError(f'handicap_frames must be an int >= 0, not {frames!r}')
    return frames


def table_seeds(seed: int | Sequence[int] | None, count: int) -> list[int | None]:
    """Per-table reset seeds of a vector env: none, seed + i for one int, or one each."""
    if seed is None:
        return [None] * count
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(count)]
    seeds = list(seed)
    if len(seeds) != count:
        raise ValueError(f'{len(seeds)} seeds for {count} tables')
    return seeds


def next_seed(rng: np.random.Generator) -> int:
    return int(rng.integers(0, _SEED_LIMIT))

