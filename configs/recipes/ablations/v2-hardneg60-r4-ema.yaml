# Experiment "v2-hardneg60-r4-ema": v2-hardneg60-r4 (same start, list, recipe and 5 epochs) with
# one change, the weight EMA's ramp: ema_tau 100 optimizer steps instead of YOLOv5's 2000. With 375
# steps per round the default ramp ends at a decay of 0.17, so the saved "EMA" weights are nearly
# the last step's; at tau 100 the decay ends at 0.98, an average over about the last half epoch
# (benchmarks/NOTEBOOK.md). Mining as in the header of v2-hardneg60-r4.yaml, then, alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-r4-ema.yaml --weights runs/ablation/soup-r123/best.safetensors \
#       --device cpu --out runs/ablation/v2-hardneg60-r4-ema
epochs: 5  # as rounds 1 and 2
batch: 8
nominal_batch: 8
lr0: 0.0005
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 2
ema_tau: 100  # the one change against v2-hardneg60-r4
autoanchor: false  # keep the anchors of the starting weights
val_every: 1000  # only the final epoch validates
model: {scale: n, num_frames: 5, temporal: {temporal_dim: 32}}
data:
  img_size: 320
  max_skip: 1
  epoch_size: 600
  negative_fraction: 0.6
  hard_negatives: runs/mine-soup-r123/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
