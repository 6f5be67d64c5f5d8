# A smaller network for `guided` (issue 27): DAgger from the learned agent's own network
# (models/learned.npz played as `dqn`) into one of 256 x 128, a fifth of its weights, so
# that a decision streams 0.8 MB of weights, not 3 MB, after the opponent's turn has
# emptied the caches (docs/learning.md, "A smaller network for guided").
#   foosball train config/train/guided_student.yaml --run-dir runs/train/guided_student
algorithm: dagger
seed: 1

# the teacher and the games it labels
expert: dqn                   # the 512 x 256 network alone (foosball_agents.learned)
expert_params:
  checkpoint: models/learned.npz
opponents: [ea, ib, ea, sb, ea]   # the teacher's own (config/train/learned_ea.yaml)
iterations: 5
games_per_iteration: 15
game_seconds: 30.0
# probability that the teacher acts in a step, per iteration (the last repeats)
expert_share: [1.0, 0.5, 0.3, 0.1, 0.0]

network:
  layers: [256, 128]
  action_mode: absolute
  output: regression
  own_targets: false
  intercepts: true

epochs: 6
batch_size: 512
learning_rate: 0.001
slide_loss_weight: 20.0
mirror: true

# evaluation after each iteration: games per opponent (SB, IB)
eval_games: 2
eval_seconds: 120.0
workers: 2
torch_threads: 2
