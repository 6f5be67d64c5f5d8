"""Registered environment ids, so that standard tools make them by name.

- Gymnasium `Foosball-v0`: FoosballEnv, one learner against a project agent. Keyword
  arguments are EnvConfig's fields (team, opponent, opponent_params, handicap_frames,
  action_mode, reward, frames, episode_seconds, action_repeat, intercepts) and render_mode.
  The registered defaults (FOOSBALL_V0_DEFAULTS) are the ones off-the-shelf PPO learns from:
  residual actions, the shaped reward, a decision every 8 frames, Interpolated Block's targets
  in the observation. The thesis' every-frame relative actions on the state alone are keyword
  arguments away (THESIS_OPTIONS): `gymnasium.make('Foosball-v0', action_mode='relative',
  action_repeat=1, intercepts=False)`.
  `gymnasium.make_vec('Foosball-v0', num_envs=n)` builds VectorFoosballEnv (the vector entry
  point, NEXT_STEP autoreset; `autoreset_mode='same-step'` for the other). Registered when
  foosball_learning is imported; `gymnasium.make('foosball_learning:Foosball-v0')` imports it
  by itself.
- PettingZoo `foosball_v0` (foosball_learning.foosball_v0): `parallel_env(**options)` and
  `env(**options)` (the AEC form through PettingZoo's parallel_to_aec), as PettingZoo's
  own environments are made.
"""

from __future__ import annotations

from typing import Any

import gymnasium

ENV_ID = 'Foosball-v0'
# What `gymnasium.make('Foosball-v0')` plays when no keyword says otherwise: the action mode,
# reward, decision rate and inputs (Interpolated Block's targets after the state) that SB3
# PPO learns to beat SB from (docs/learning.md, "The default environment");
# EnvConfig's own defaults stay the thesis' (every frame, relative actions, the state alone),
# which the project's trainers and tests build directly.
FOOSBALL_V0_DEFAULTS: dict[str, Any] = {
    'action_mode': 'residual', 'reward': 'shaped', 'action_repeat': 8, 'intercepts': True}
# The thesis' action space, decision rate (Figure 4.2, one decision per frame) and inputs, as
# kwargs.
THESIS_OPTIONS: dict[str, Any] = {'action_mode': 'relative', 'action_repeat': 1,
                                  'intercepts': False}


def make_foosball_env(render_mode: str | None = None, **options: Any):
    """FoosballEnv from EnvConfig's fields as keyword arguments (gymnasium.make's kwargs)."""
    from foosball_learning.envs import EnvConfig, FoosballEnv

    return FoosballEnv(EnvConfig(**options), render_mode=render_mode)


def make_vector_foosball_env(num_envs: int = 1, autoreset_mode: Any = None,
                             render_mode: str | None = None, **options: Any):
    """VectorFoosballEnv of num_envs tables (gymnasium.make_vec's vector entry point): the
    same kwargs as make_foosball_env, plus autoreset_mode (default NEXT_STEP)."""
    from gymnasium.vector import AutoresetMode

    from foosball_learning.envs import EnvConfig, VectorFoosballEnv

    options.pop('max_episode_steps', None)  # make_vec's, None here: episodes end themselves
    return VectorFoosballEnv(num_envs, EnvConfig(**options),
                             autoreset_mode=autoreset_mode or AutoresetMode.NEXT_STEP,
                             render_mode=render_mode)


def register() -> None:
    """Register Foosball-v0 with Gymnasium (once)."""
    if ENV_ID not in gymnasium.registry:
        # 30 s episodes at 120 steps per second; the env truncates them itself.
        gymnasium.register(ENV_ID, entry_point=make_foosball_env,
                           vector_entry_point=make_vector_foosball_env,
                           disable_env_checker=False, max_episode_steps=None,
                           kwargs=dict(FOOSBALL_V0_DEFAULTS))
