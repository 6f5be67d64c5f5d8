"""The PettingZoo environment `foosball_v0`: two teams learn against each other (self-play).

    from foosball_learning import foosball_v0
    env = foosball_v0.parallel_env(frames=4, render_mode='rgb_array')

Keyword arguments: EnvConfig's table options (action_mode, reward, frames, episode_seconds)
and render_mode; see foosball_learning.envs.FoosballParallelEnv.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from foosball_learning.envs import EnvConfig, FoosballParallelEnv


def parallel_env(render_mode: str | None = None, **options: Any) -> FoosballParallelEnv:
    """The parallel API (both teams act at once, as on the table)."""
    return FoosballParallelEnv(EnvConfig(**options), render_mode=render_mode)


def env(render_mode: str | None = None, **options: Any):
    """The AEC API, converted from the parallel one by PettingZoo."""
    return parallel_to_aec(parallel_env(render_mode=render_mode, **options))
