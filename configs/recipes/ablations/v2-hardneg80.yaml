# Experiment "v2-hardneg80": v2-hardneg60 with 80 % of the negative clips drawn from the same
# hard-negative list (mined with the stage-2 weights, see configs/recipes/shipped/3-hardneg-r1.yaml) instead of half:
# the same start, recipe and 5 epochs otherwise (benchmarks/NOTEBOOK.md). Alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-hardneg80.yaml --weights runs/v2-stage2-t5/best.safetensors \
#       --device cpu --out runs/ablation/v2-hardneg80
epochs: 5  # the epochs of v2-continue-neg60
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
  hard_negatives: runs/mine-stage2/hard_negatives.csv
  hard_negative_share: 0.8
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
