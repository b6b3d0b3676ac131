# Experiment "v2-hardneg60-r4-scale90": v2-hardneg60-r4 (same start, list, recipe and 5 epochs) with
# one change, the scale augmentation: 1 +- 0.9 (YOLOv5's hyp.scratch-med/high) instead of 1 +- 0.4.
# The shipped weights miss drones larger than about 32 px at the input (recall by size, and AP50
# falling with the input size: benchmarks/NOTEBOOK.md), which the narrower jitter rarely shows them.
# Mining as in the header of v2-hardneg60-r4.yaml, then, alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-r4-scale90.yaml \
#       --weights runs/ablation/soup-r123/best.safetensors --device cpu --out runs/ablation/v2-hardneg60-r4-scale90
epochs: 5  # as rounds 1 and 2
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
  hard_negatives: runs/mine-soup-r123/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true, scale: 0.9}  # the one change against v2-hardneg60-r4
