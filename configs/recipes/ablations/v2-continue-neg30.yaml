# Experiment "v2-continue-neg30", the control of v2-continue-neg60 (not shipped): the stage-2
# weights (configs/recipes/shipped/2-t5.yaml) trained on with the recipe of
# v2-continue-neg60 for its 5 epochs, but with stage 2's 30 % of clips on drone-free frames, so
# that the two differ only in the share of negatives (benchmarks/NOTEBOOK.md). Alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-continue-neg30.yaml --weights runs/v2-stage2-t5/best.safetensors \
#       --device cpu --out runs/ablation/v2-continue-neg30
epochs: 5  # the epochs v2-continue-neg60 ended with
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
  negative_fraction: 0.3
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
