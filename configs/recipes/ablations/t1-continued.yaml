# Ablation arm "t1-continued": the t1 arm trained on as T = 1 for the budget that t5-from-t1 adds on top of t1.
# Together with t5-from-t1 this compares the T = 1 -> T = 5 schedule with T = 1 alone under one total budget
# (t1's hour + the same extra wall-clock on the idle machine; see benchmarks/NOTEBOOK.md).
epochs: 10  # re-planned to the wall-clock budget after the first epoch
batch: 40  # about 40 frames per step in every arm
nominal_batch: 40
lr0: 0.001
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 2
autoanchor: false  # keep the anchors of the t1 weights
val_every: 1000  # only the final epoch validates (on a sparse grid; the table uses its own)
model: {scale: n, num_frames: 1, temporal: {temporal_dim: 32}}
data:
  img_size: 320
  max_skip: 1
  epoch_size: 3000
  negative_fraction: 0.3
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
