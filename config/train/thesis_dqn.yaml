# The thesis' DQN run (chapter 4): Table 4.1's training hyperparameters and Table 4.2's
# experiment defaults, two million training steps after a one-million-step warm-up.
#   foosball train config/train/thesis_dqn.yaml
# Each Table 4.2 experiment changes one option with --set (docs/learning.md, "The thesis
# DQN"), e.g. --set reward=goals or --set network.frames=1 --set network.convolution=false.
algorithm: dqn
seed: 0

# Table 4.1
learning_rate: 0.0001
epsilon_start: 0.9
epsilon_end: 0.1
gamma: 0.99
buffer_size: 1000000
total_steps: 2000000
batch_size: 512
target_update_interval: 512    # gradient steps
episode_seconds: 30.0
train_steps_per_session: 256
games_per_session: 16

# Table 4.2's experiment defaults (Table 4.3 layout 4 = 500-400-300-200-100)
network:
  layout: 4
  action_mode: relative        # absolute translation actions: False
  frames: 120                  # multi-frame / convolution: 120
  convolution: true
  dueling: true
  batch_norm: true
bootstrap: false
opponent: self                 # self | sb | half
reward: distance               # distance (eq. 4.5) | goals (eq. 4.6)
solo: false

# Algorithm 3
handicaps: [0, 3, 7, 36, 69]
decay_fraction: 0.1
learning_starts: null          # null: fill the whole buffer before training

# prioritized replay (eq. 4.4)
prioritized: true
priority_alpha: 0.6
priority_beta_start: 0.4
priority_beta_end: 1.0

double_q: true
loss: mse

num_envs: 16
threads: 1
eval_interval: 200000
eval_games: 8
eval_seconds: 60.0
eval_opponents: [sb, ib]
save_interval: 200000
