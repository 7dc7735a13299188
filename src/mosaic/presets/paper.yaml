# The paper's settings (`--paper`, mosaic.config.with_preset(cfg, "paper")): applied over the defaults and under
# `--config FILE` and the flags. Every option not named here keeps its default.
train:
  model:
    dim: 512
    hidden: 512
  epochs: 50
  batch_size: 10
  lr: 1.0e-4
  weight_decay: 0.0
  loss: infonce
  descriptions_recipe: paper
  n_descriptions: 100
  stack_behaviors: false
probe:
  kind: mlp
  hidden: 256
  epochs: 50
  lr: 1.0e-4
  batch_size: 10
  combine: train-accuracy
  features: unified
fetch_centre: false
fetch_scorer: sum
policy: all
dataset:
  transforms: {}
