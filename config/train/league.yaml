# The league (foosball_learning.league; docs/learning.md, "The league (issue 27)"): PPO with
# residual actions on 16 tables, each table's opponent drawn at every episode start from a
# pool of the thesis' agents and frozen copies of the learner, weighted by prioritised
# fictitious self-play towards the members it loses to. It starts from the PPO actor of
# config/train/ppo_residual.yaml. The full run has not been made yet: its length on this
# machine is not measured (RS, EA, RHEA and CS plan on every frame of their tables).
#   taskset -c 1 foosball train config/train/league.yaml --run-dir runs/train/league
#   foosball train config/train/league.yaml --run-dir runs/train/league --resume
#   foosball train config/train/league.yaml --backend ray --address HOST:6379   (evaluations)
#   foosball evaluate runs/train/league/checkpoints/final.pt --opponents sb ib rs ea rhea cs
algorithm: league
seed: 0

# the actor: as models/ppo_residual.pt has it (a different network is refused)
network:
  layers: [256, 256]
  dueling: false
  batch_norm: false
  action_mode: residual       # 15 choices per rod: 5 offsets from IB's slide x 3 spins
  intercepts: true            # IB's slide and spin targets appended to the 44 inputs
critic_layers: [256, 256]     # the critic starts fresh (the checkpoint has none) ...
critic_warmup: 200000         # ... and learns alone for the first 200k frames
init_checkpoint: models/ppo_residual.pt

# the league
pool: [sb, ib, rs, ea, rhea, cs]
snapshot_interval: 1000000    # a frozen copy of the learner joins the pool every 1M frames
max_snapshots: 5              # the oldest one leaves past 5
pfsp_power: 2.0               # member weight (1 - p)^2, p the moving win rate against it
pfsp_floor: 0.1               # 10 % of the draws spread evenly: nobody starves
win_rate_rate: 0.05           # p: the mean of the first 20 episodes, then a moving average

# the games: shaped reward, 30 s episodes (a goal ends one), a decision every 8 frames
reward: shaped
episode_seconds: 30.0
num_envs: 16
action_repeat: 8

# PPO (ppo_residual.yaml's, a lower learning rate: it fine-tunes a trained actor)
total_steps: 20000000         # learner frames over all tables
rollout_steps: 64             # 16 x 64 = 1024 decisions a batch
learning_rate: 0.0002         # annealed linearly to 0
gamma: 0.98
gae_lambda: 0.95
update_epochs: 4
minibatches: 4
clip_coef: 0.2
entropy_coef: 0.005
value_coef: 0.5
max_grad_norm: 0.5

# evaluation: greedy every-frame play of the actor by `dqn` against every member, snapshots too
eval_interval: 1000000
eval_games: 10
eval_seconds: 60.0
eval_seed: 20000              # games 20000-20009 each time (held-out: 900000-900999)
eval_snapshots: true
eval_workers: 1
save_interval: 1000000        # state.pt, after which every table starts fresh games
threads: 1
