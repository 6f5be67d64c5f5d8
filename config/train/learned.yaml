# The project's learned agent (docs/learning.md, "The learned agent"): DAgger from
# Coordinate Search into the four rod networks. Produced models/learned.pt with
#   foosball train config/train/learned.yaml --run-dir runs/train/learned
# then cp runs/train/learned/checkpoints/latest.pt models/learned.pt
algorithm: dagger
seed: 0

# the teacher and the games it labels
expert: cs                    # Coordinate Search (foosball_agents.planners)
expert_params:
  min_gain: 0.1               # departures from IB only for clear gains: cleaner labels
opponents: [sb, ib]           # collection games alternate opponents and sides
iterations: 8
games_per_iteration: 12
game_seconds: 30.0
# probability that the teacher acts in a step, per iteration (the last repeats);
# iteration 1 is plain behaviour cloning
expert_share: [1.0, 0.5, 0.3, 0.2, 0.1, 0.0]

# the networks (foosball_agents.networks.NetworkConfig)
network:
  layers: [512, 256]
  action_mode: absolute       # 1 cm slide positions x 3 spins, as the thesis' option
  output: regression          # slide target + spin scores, played as choice scores
  own_targets: false          # hide the last command: no copying of it
  intercepts: true            # IB's targets as 8 extra inputs

# fitting after each iteration, on all data so far
epochs: 8
batch_size: 512
learning_rate: 0.001
slide_loss_weight: 20.0
mirror: true

# evaluation after each iteration: games per opponent (SB, IB)
eval_games: 6
eval_seconds: 120.0
workers: 2
torch_threads: 2
