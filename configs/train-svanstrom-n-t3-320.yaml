# Recipe of the shipped weights: TransVisDrone-n, T = 3, 320 px, from scratch on the CPU.
# transvisdrone train --data configs/svanstrom.yaml --config configs/train-svanstrom-n-t3-320.yaml \
#     --epochs 6 --out runs/svanstrom-n-t3-320
epochs: 6
batch: 8
nominal_batch: 8
lr0: 0.002
warmup_min_iters: 100
warmup_epochs: 1.0
workers: 2
val_every: 3
model: {scale: n, num_frames: 3}
data:
  num_frames: 3
  img_size: 320
  max_skip: 1
  epoch_size: 1000
  negative_fraction: 0.25
  eval_every: 30
  cache_dir: null  # decode on the fly: a full-resolution cache of these videos needs ~64 GB
