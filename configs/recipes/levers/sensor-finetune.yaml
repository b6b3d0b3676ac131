# Lever "other cameras" (benchmarks/protocol.py, NOTEBOOK item 26): the stage-5 soup (runs/ablation/soup-r123, the
# weights shipped before stage 6) trained on for half an hour with thermal polarity inversion (half the grey clips
# black-hot) and random gamma (log2 g in +-0.6) on top of the stage-5 recipe (configs/recipes/shipped/5-hardneg-r3.yaml,
# random negatives instead of a mined list). Scored on val and on the camera-shift copy of val, averaged with its
# start and with a verifier trained with the same augmentations (the commands of item 26):
#   transvisdrone train --data configs/svanstrom-3way.yaml --config configs/recipes/levers/sensor-finetune.yaml \
#       --weights runs/ablation/soup-r123/best.safetensors \
#       --time 0.5 --threads 1 --device cpu --out runs/levers/sensor-finetune
# On train + validation (configs/svanstrom-3way-final.yaml) it is stage 6 of the shipped detector
# (configs/recipes/shipped/README.md).
epochs: 5  # re-planned to the wall-clock budget (--time) after the first epoch
batch: 8
nominal_batch: 8
lr0: 0.0005
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 2
autoanchor: false  # keep the anchors of the starting weights
val_every: 1000  # only the final epoch validates
model: {scale: n, num_frames: 5, temporal: {temporal_dim: 32}}
data:
  img_size: 320
  max_skip: 1
  epoch_size: 600
  negative_fraction: 0.6
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true, invert: 0.5, gamma: 0.6}
