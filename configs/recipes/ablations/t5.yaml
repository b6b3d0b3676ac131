# Ablation arm "t5": TransVisDrone-n, T = 5, 320 px, consistent augmentation: true.
# Run by benchmarks/ablation.py (train --time budget; see benchmarks/NOTEBOOK.md).
epochs: 10  # re-planned to the wall-clock budget after the first epoch
batch: 8  # about 40 frames per step in every arm
nominal_batch: 8
lr0: 0.002
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 1
val_every: 1000  # only the final epoch validates (on a sparse grid; the table uses its own)
model: {scale: n, num_frames: 5, temporal: {temporal_dim: 32}}
data:
  img_size: 320
  max_skip: 1
  epoch_size: 600
  negative_fraction: 0.3
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
