"""How fast the environments step: one FoosballEnv, Gymnasium's SyncVectorEnv and
VectorFoosballEnv on the same tables (`python -m foosball_learning.envs [tables]`)."""

from __future__ import annotations

from foosball_learning.envs.config import EnvConfig
from foosball_learning.envs.gymnasium_env import FoosballEnv
from foosball_learning.envs.vector import VectorFoosballEnv, make_sync_vector_env


def benchmark(num_envs: int = 8, steps: int = 4000, config: EnvConfig | None = None,
              seed: int = 0) -> dict[str, float]:
    """Environment steps per second on the calling core, random actions, all three forms
    playing the same tables (seeds seed ... seed + num_envs - 1) with the same actions:
    'single' one FoosballEnv through the tables one after another, 'sync_vector'
    make_sync_vector_env and 'vector' VectorFoosballEnv with num_envs tables. Timed in
    this process's CPU time (time.process_time), so other load on the machine distorts
    the rates less than wall-clock timing would."""
    import time

    config = config or EnvConfig()
    vector = VectorFoosballEnv(num_envs, config)
    vector.action_space.seed(seed)
    batches = [vector.action_space.sample() for _ in range(max(1, steps // num_envs))]
    total = len(batches) * num_envs
    result = {}
    single = FoosballEnv(config)
    started = time.process_time()
    for index in range(num_envs):
        single.reset(seed=seed + index)
        for batch in batches:
            _, _, terminated, truncated, _ = single.step(batch[index])
            if terminated or truncated:
                single.reset()
    result['single'] = total / (time.process_time() - started)
    for name, env in (('sync_vector', make_sync_vector_env(num_envs, config)),
                      ('vector', vector)):
        env.reset(seed=seed)
        started = time.process_time()
        for batch in batches:
            env.step(batch)
        result[name] = total / (time.process_time() - started)
        env.close()
    return result
