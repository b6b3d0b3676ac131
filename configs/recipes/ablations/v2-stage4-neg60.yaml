# Experiment "v2-stage4-neg60": the shipped stage-3 weights (configs/recipes/ablations/v2-continue-neg60.yaml)
# trained on with the same recipe (TransVisDrone-n, T = 5, 320 px, real Svanström train split, 60 % of
# the clips centred on frames known to hold no drone, lr0 0.0005, anchors kept) for a longer budget,
# alone on a 2-core CPU at two threads:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-stage4-neg60.yaml \
#       --weights src/transvisdrone/assets/transvisdrone-n-t5-svanstrom.safetensors \
#       --time 1.7 --device cpu --out runs/ablation/v2-stage4-neg60
epochs: 40  # re-planned to the wall-clock budget (--time) after the first epoch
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
  augment: {consistent: true}
