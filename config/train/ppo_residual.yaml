# PPO from scratch against Simple Block with residual actions (foosball_learning.ppo;
# docs/learning.md, "PPO from scratch (issue 16)"): the actor's slide choices offset
# Interpolated Block's slide targets by 0, +-1/2 or +-1 foot width, and it picks every spin.
# The weights start random: nothing is imitated. ppo_sb.yaml, with the thesis' relative
# moves, did not learn to beat SB in 58 min.
#   taskset -c 1 foosball train config/train/ppo_residual.yaml --run-dir runs/train/ppo_residual
#   foosball evaluate runs/train/ppo_residual/checkpoints/final.pt --opponents sb ib
algorithm: ppo
seed: 0

# the actor: the four rod networks, their outputs the Categorical logits (played by `dqn`)
network:
  layers: [256, 256]
  dueling: false
  batch_norm: false
  action_mode: residual       # 15 choices per rod: 5 offsets from IB's slide x 3 spins
  intercepts: true            # IB's slide and spin targets appended to the 44 inputs
critic_layers: [256, 256]

# the games: 16 tables against SB, shaped reward, 30 s episodes (a goal ends one)
opponent: sb
reward: shaped
num_envs: 16
action_repeat: 8              # a decision every 8 frames (15 per second) in training

# PPO
total_steps: 10000000         # learner frames over all tables
rollout_steps: 64             # decisions per table per update: 16 x 64 = 1024 a batch
learning_rate: 0.0005         # annealed linearly to 0
gamma: 0.98                   # per decision (0.9975 per frame)
gae_lambda: 0.95
update_epochs: 4
minibatches: 4
clip_coef: 0.2
entropy_coef: 0.005
value_coef: 0.5
max_grad_norm: 0.5

# evaluation during training: greedy every-frame play of the checkpoint by the `dqn` agent
eval_interval: 1000000
eval_games: 10
eval_seconds: 60.0
eval_opponents: [sb]
eval_seed: 20000              # games 20000-20009 each time (held-out: 900000-900999)
save_interval: 1000000
threads: 1
