# Shipped detector, stage 7 (configs/recipes/shipped/README.md): the hard-negative round of
# configs/recipes/levers/hardneg-after-sensor.yaml (chosen on validation, NOTEBOOK item 27) on train + validation,
# from the stage-6 weights (runs/final/wise-ft-trainval), with the list mined by those weights.
#   transvisdrone val --weights runs/final/wise-ft-trainval/best.safetensors --no-verifier \
#       --data configs/svanstrom-3way-final.yaml --split train --every 30 --conf 0.05 --cache-max-side 320 \
#       --threads 1 --out runs/hardneg/mine-wise-ft-trainval
#   transvisdrone data hard-negatives runs/hardneg/mine-wise-ft-trainval/predictions.json --conf 0.25 --radius 10 \
#       --out runs/hardneg/mine-wise-ft-trainval/hard_negatives.csv
#   transvisdrone train --data configs/svanstrom-3way-final.yaml --config configs/recipes/shipped/7-hardneg-r4.yaml \
#       --weights runs/final/wise-ft-trainval/best.safetensors --threads 1 --device cpu --out runs/final/hardneg-r4
epochs: 5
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
  hard_negatives: runs/hardneg/mine-wise-ft-trainval/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true, invert: 0.5, gamma: 0.6}
