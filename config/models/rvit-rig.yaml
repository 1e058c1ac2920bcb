data:
  visual:
    size: 32
  val_fraction: 0.1
  test_clips: 5
  sources:
  - path: data/rig/scenes
    name: dafoes
  split: random
  occlude: []
  seed: 0
model:
  name: rvit
  vit_patch_size: 8
  vit_dim: 64
  vit_depth: 1
  vit_heads: 2
  vit_mlp_dim: 128
  feature_dim: 128
  lstm_hidden: 64
train:
  epochs: 12
  patience: 3
  samples_per_epoch: 9600
  lr: 0.001
  batch_size: 32
  num_workers: 0
  device: cpu
  seed: 0
