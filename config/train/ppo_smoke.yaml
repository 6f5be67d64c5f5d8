# A few hundred frames of PPO (foosball_learning.ppo) with tiny networks, for the tests and a
# quick check that training runs end to end:
#   foosball train config/train/ppo_smoke.yaml --run-dir /tmp/ppo_smoke
algorithm: ppo
seed: 1
network:
  layers: [32, 32]
  dueling: false
  batch_norm: false
  frames: 2
  intercepts: true
critic_layers: [32]
num_envs: 4
action_repeat: 2
episode_seconds: 0.5
total_steps: 1024
rollout_steps: 32
update_epochs: 2
minibatches: 2
eval_interval: 512
eval_games: 2
eval_seconds: 1.0
save_interval: 512
