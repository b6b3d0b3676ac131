# Experiment "v2-hardneg60-r4-visible2x": v2-hardneg60-r4 (same start, list, recipe and 5 epochs)
# with one change, the data: configs/svanstrom-visible2x.yaml lists every visible drone
# training video twice. On the validation split the shipped weights find 84 % of the thermal drones
# but 40 % of the visible ones at best F1, most of the missed ones with a low-score detection on
# them (benchmarks/NOTEBOOK.md). Mining as in the header of v2-hardneg60-r4.yaml, then, alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom-visible2x.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-r4-visible2x.yaml \
#       --weights runs/ablation/soup-r123/best.safetensors --device cpu --out runs/ablation/v2-hardneg60-r4-visible2x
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
  augment: {consistent: true}
