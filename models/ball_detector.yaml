ball_diameter: 10.0
stride: 4
input_mean: 127.5
input_scale: 0.015625
outputs: score logit, du, dv (cells)
trained: foosball train, 18000 steps, 79813 patches, 1576 s
validation:
  loss: 0.7604798674583435
  found: 0.5142857142857142
  'false': 0.02497027348394768
  error_px: 0.5602893829345703
config:
  algorithm: ball_detector
  seed: 1
  ball_diameter: 10.0
  channels:
  - 16
  - 24
  - 24
  - 24
  - 24
  dilations:
  - 1
  - 2
  - 4
  sim_frames: 3000
  footage_clips: 36
  footage_frames: 30
  real:
  - images: data/foosball-dataset/data/leonhart/black-green/01/pictures
    labels: data/foosball-dataset/data/leonhart/black-green/01/out/YOLO_darknet
    ball_class: 0
    copies: 16
  - images: data/foosball-dataset/data/vector/black-white/01/pictures
    labels: data/foosball-dataset/data/vector/black-white/01/out/YOLO_darknet
    ball_class: 0
    copies: 2
  min_visible: 0.4
  steps: 18000
  batch_size: 128
  learning_rate: 0.003
  weight_decay: 0.0005
  heat_sigma: 0.6
  offset_weight: 1.0
  validation_share: 0.05
  mining_every: 3000
  mining_per_frame: 4
  mining_copies: 2
  threads: 1
