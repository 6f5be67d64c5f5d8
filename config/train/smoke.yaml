# A few hundred steps of the thesis DQN with a tiny buffer and network, for the tests and a
# quick check that training runs end to end:
#   foosball train config/train/smoke.yaml --run-dir /tmp/smoke
algorithm: dqn
seed: 1
total_steps: 1440
buffer_size: 1200
learning_starts: 240
batch_size: 32
target_update_interval: 4
episode_seconds: 0.25
games_per_session: 2
train_steps_per_session: 6
num_envs: 4
network:
  layers: [32, 32]
  frames: 2
opponent: half
bootstrap: true
eval_interval: 720
eval_games: 2
eval_seconds: 1.0
save_interval: 720
