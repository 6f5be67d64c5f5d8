"""Registered environment ids, so that standard tools make them by name.

- Gymnasium `Foosball-v0`: FoosballEnv, one learner against a project agent. Keyword
  arguments are EnvConfig's fields (team, opponent, opponent_params, handicap_frames,
  action_mode, reward, frames, episode_seconds) and render_mode:
  `gymnasium.make('Foosball-v0', opponent='ib', frames=4, render_mode='rgb_array')`.
  Registered when foosball_learning is imported; `gymnasium.make('foosball_learning:Foosball-v0')`
  imports it by itself.
- PettingZoo `foosball_v0` (foosball_learning.foosball_v0): `parallel_env(**options)` and
  `env(**options)` (the AEC form through PettingZoo's parallel_to_aec), as PettingZoo's
  own environments are made.
"""

from __future__ import annotations

from typing import Any

import gymnasium

ENV_ID = 'Foosball-v0'


def make_foosball_env(render_mode: str | None = None, **options: Any):
    """FoosballEnv from EnvConfig's fields as keyword arguments (gymnasium.make's kwargs)."""
    from foosball_learning.envs import EnvConfig, FoosballEnv

    return FoosballEnv(EnvConfig(**options), render_mode=render_mode)


def register() -> None:
    """Register Foosball-v0 with Gymnasium (once)."""
    if ENV_ID not in gymnasium.registry:
        # 30 s episodes at 120 steps per second; the env truncates them itself.
        gymnasium.register(ENV_ID, entry_point=make_foosball_env, disable_env_checker=False,
                           max_episode_steps=None)
