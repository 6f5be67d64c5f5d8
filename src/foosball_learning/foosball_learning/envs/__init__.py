"""Learning environments for the DQN of thesis chapter 4 (section 4.1): Gymnasium, PettingZoo
and a batched vector form over the simulator's Game.

- FoosballEnv: one team learns, the other is a project agent (registry name, default SB),
  optionally handicapped (thesis 4.1.12). Gymnasium API.
- FoosballParallelEnv: both teams learn ('home', 'away'): self-play. PettingZoo parallel API.
- VectorFoosballEnv: N tables stepped per call on batched numpy arrays, autoreset NEXT_STEP
  (Gymnasium's default) or SAME_STEP (the project's trainers); it equals N FoosballEnv
  stepped alike, minus their per-call overhead. `gymnasium.make_vec('Foosball-v0', n)`.

Per rod one discrete choice (gymnasium.spaces.MultiDiscrete with four entries), so the four
per-rod DQNs of the thesis (Figure 4.1) each own one entry:

- 'relative' actions (thesis 4.1.2, Figure 4.2): 15 per rod, `3 * move + spin`, move in
  (fast up, slow up, stay, slow down, fast down), spin in (AVOID, BLOCK, SHOOT). "Up" is a
  positive slide (the team's left). The slide target moves from the current target by
  ActionCodec.fast_step = slide speed / rate (16.7 mm: what the rod travels in one step
  at full speed) or slow_step = a fifth of that (3.3 mm), clamped to the rod's travel.
- 'absolute' actions: `3 * position + spin`, the slide target k * 1 cm for k = -K ... K
  (K = ceil(travel / 1 cm), the outermost clamped to the travel), so the count differs by
  rod: 67, 43, 19 and 27 positions, times 3 spins.
- 'residual' actions: `3 * offset + spin`, 15 per rod like 'relative', but the slide target
  is Interpolated Block's (thesis Algorithm 2, for the state the learner sees) offset by
  (+1, +1/2, 0, -1/2, -1) foot widths, clamped to the travel: the policy starts from IB's
  intercept geometry and learns its departures and its spins (residual RL).

Observation: FRAME_SIZE = 44 values per frame (thesis 4.1.3), float32, in the learner's team
frame (it attacks +x), `frames` frames stacked oldest first. One frame:

    [0:4]    ball x, y, vx, vy
    [4:24]   own rods, goalkeeper ... attack: 5 values each
    [24:44]  opponent rods, its goalkeeper ... attack: 5 values each
    per rod: translation target, rotation target, angle, rod x, vertical offset (slide)

The opponent's targets are not observable (not on the real table either), so its rod's
"targets" are its current slide and spin. Opponent rods are expressed in the learner's
frame: vertical offset = the rod's y offset in the learner's frame (minus the opponent's own
slide), angle positive with the feet towards the learner's attack direction (minus the
opponent's own spin). Scales, to roughly [-1, 1]: x -> (x - L/2) / (L/2), y -> (y - W/2) /
(W/2), velocities / VELOCITY_SCALE (5 m/s), slides and slide targets / the rod's travel,
spins / (pi / 2) (AVOID -1, BLOCK 0, SHOOT 0.32). Own targets are clamped to what the rods
can reach; the vector is clipped to the declared Box (a ball faster than 10 m/s).

Rewards, from the learner's view, once per step (docs/learning.md):
- 'distance': -sqrt((b.x - 1.2)^2 + (b.y - 0.34)^2) (eq. 4.5, negated: the thesis minimises
  the distance, Gymnasium maximises the reward), b the ball where the physics left it in this
  step, before the rules restart a scored or stalled ball at the centre;
- 'goals': +1 for a goal scored in this step, -1 for one received, else 0 (eq. 4.6).

Episodes (thesis 4.1: "from when the ball is placed in the middle until a goal is scored or
the game ends due to the time limit"): a goal terminates, `episode_seconds` (Table 4.1: 30 s)
truncates; a stall reset is no episode end. Every reset starts a fresh Game seeded with the
reset seed (without a seed: a draw from self.np_random); the opponent's seed derives from it.

The modules: config (EnvConfig, the reward names, seeds and reset options), match (one
table's episode, which every environment steps: observation, action decoding, rewards),
rendering, gymnasium_env (FoosballEnv), pettingzoo_env (FoosballParallelEnv), vector (the
vector forms) and throughput (`python -m foosball_learning.envs [n]`). Import the names
from here.
"""

from foosball_learning.envs.config import REWARDS, SHAPING_SCALE, EnvConfig, opponent_seed
from foosball_learning.envs.gymnasium_env import FoosballEnv
from foosball_learning.envs.match import NO_SCORER
from foosball_learning.envs.pettingzoo_env import FoosballParallelEnv
from foosball_learning.envs.rendering import RENDER_MODES, RENDER_WIDTH
from foosball_learning.envs.throughput import benchmark
from foosball_learning.envs.vector import (
    VectorFoosballEnv,
    VectorSelfPlayEnv,
    make_async_vector_env,
    make_sync_vector_env,
)

__all__ = [
    'NO_SCORER',
    'RENDER_MODES',
    'RENDER_WIDTH',
    'REWARDS',
    'SHAPING_SCALE',
    'EnvConfig',
    'FoosballEnv',
    'FoosballParallelEnv',
    'VectorFoosballEnv',
    'VectorSelfPlayEnv',
    'benchmark',
    'make_async_vector_env',
    'make_sync_vector_env',
    'opponent_seed',
]
