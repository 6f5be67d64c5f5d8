ball_diameter: 10.0
stride: 8
input_mean: 127.5
input_scale: 0.015625
receptive_field: 63
outputs: score logit, du, dv (cells)
trained: foosball train, 10000 steps, 81403 patches, 456 s
validation:
  loss: 0.385580837726593
  found: 0.691358024691358
  'false': 0.022367194780987885
  error_px: 0.975509524345398
config:
  algorithm: ball_detector
  seed: 1
  ball_diameter: 10.0
  channels:
  - 8
  - 16
  - 24
  - 24
  - 24
  strided: 3
  dilations:
  - 1
  - 2
  sim_frames: 3000
  footage_clips: 36
  footage_frames: 30
  real:
  - images: data/foosball-dataset/data/leonhart/black-green/01/pictures
    labels: data/foosball-dataset/data/leonhart/black-green/01/out/YOLO_darknet
    ball_class: 0
    player_class: 1
    copies: 24
    augment: mild
  - images: data/foosball-dataset/data/vector/black-white/01/pictures
    labels: data/foosball-dataset/data/vector/black-white/01/out/YOLO_darknet
    ball_class: 0
    player_class: 1
    copies: 2
    augment: mild
  min_visible: 0.4
  steps: 10000
  batch_size: 128
  learning_rate: 0.003
  weight_decay: 0.0005
  heat_sigma: 0.6
  offset_weight: 1.0
  validation_share: 0.05
  mining_every: 2000
  mining_per_frame: 6
  mining_copies: 2
  threads: 1
