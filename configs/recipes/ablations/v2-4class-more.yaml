# Experiment "v2-4class-more" (not shipped): v2-continue-4class (configs/recipes/ablations/v2-continue-4class.yaml)
# trained on with its own recipe (four classes, configs/svanstrom-4class.yaml, lr0 0.0005, anchors
# kept, the same shares of drone and confuser clips) for 27 more minutes alone at two threads, to see
# whether its class outputs, which started from nothing, were still learning:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom-4class.yaml \
#       --config configs/recipes/ablations/v2-4class-more.yaml --weights runs/ablation/v2-continue-4class/best.safetensors \
#       --time 0.45 --device cpu --out runs/ablation/v2-4class-more
epochs: 10  # re-planned to the wall-clock budget (--time) after the first epoch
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
  negative_fraction: 0.05
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
