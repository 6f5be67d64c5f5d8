ball_diameter: 8.0
stride: 4
input_mean: 127.5
input_scale: 0.015625
outputs: score logit, du, dv (cells)
trained: foosball train, 12000 steps, 21541 patches, 556 s
validation:
  loss: 0.799977719783783
  found: 0.49198717948717946
  'false': 0.09037328094302555
  error_px: 0.538548469543457
config:
  algorithm: ball_detector
  seed: 1
  ball_diameter: 8.0
  channels:
  - 16
  - 16
  - 24
  - 24
  sim_frames: 3000
  footage_clips: 36
  footage_frames: 30
  real:
  - images: data/foosball-dataset/data/leonhart/black-green/01/pictures
    labels: data/foosball-dataset/data/leonhart/black-green/01/out/YOLO_darknet
    ball_class: 0
    copies: 10
  - images: data/foosball-dataset/data/vector/black-white/01/pictures
    labels: data/foosball-dataset/data/vector/black-white/01/out/YOLO_darknet
    ball_class: 0
    copies: 2
  min_visible: 0.4
  steps: 12000
  batch_size: 128
  learning_rate: 0.002
  weight_decay: 0.0001
  heat_sigma: 0.6
  offset_weight: 1.0
  validation_share: 0.05
  threads: 1
