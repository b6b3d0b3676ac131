# Lever "false alarms" (benchmarks/protocol.py, NOTEBOOK item 27): one more hard-negative round after the sensor
# fine-tune, on train alone so that validation can choose. The start is the averaged fine-tune of item 26
# (runs/levers/wise-ft, train only); its false alarms at confidence >= 0.25 on every 30th training frame, 10 frames
# either side, are half of the negative clips; the polarity and tone-curve augmentations of the fine-tune stay on.
#   transvisdrone val --weights runs/levers/wise-ft/best.safetensors --no-verifier --data configs/svanstrom-3way.yaml \
#       --split train --every 30 --conf 0.05 --cache-max-side 320 --threads 1 --out runs/hardneg/mine-wise-ft
#   transvisdrone data hard-negatives runs/hardneg/mine-wise-ft/predictions.json --conf 0.25 --radius 10 \
#       --out runs/hardneg/mine-wise-ft/hard_negatives.csv
#   transvisdrone train --data configs/svanstrom-3way.yaml --config configs/recipes/levers/hardneg-after-sensor.yaml \
#       --weights runs/levers/wise-ft/best.safetensors --threads 1 --device cpu --out runs/levers/hardneg-r4
# On train + validation it is stage 7 of the shipped detector (configs/recipes/shipped/7-hardneg-r4.yaml).
epochs: 5  # as rounds 1-3 (configs/recipes/shipped/3-hardneg-r1.yaml ...)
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
  hard_negatives: runs/hardneg/mine-wise-ft/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true, invert: 0.5, gamma: 0.6}
