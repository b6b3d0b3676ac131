# Experiment "v2-hardneg60-t1-r4-s2": v2-hardneg60-t1-r4 again with another seed of the data draws and
# augmentation (`seed: 2`; every other setting, the start and the hard-negative list are
# v2-hardneg60-t1-r4's), to measure the spread between training runs of one recipe
# (benchmarks/RESULTS.md). After mining as in v2-hardneg60-r4.yaml, alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-t1-r4-s2.yaml --weights runs/ablation/soup-r123/best.safetensors \
#       --device cpu --out runs/ablation/v2-hardneg60-t1-r4-s2
seed: 2  # the runs before used seeds 0 and 1
epochs: 5  # the epochs of v2-hardneg60-r4
batch: 40  # about 40 frames per step in every arm
nominal_batch: 40
lr0: 0.0005
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 2
autoanchor: false  # keep the anchors of the starting weights
val_every: 1000  # only the final epoch validates
model: {scale: n, num_frames: 1, temporal: {temporal_dim: 32}}
data:
  num_frames: 1
  img_size: 320
  max_skip: 1
  epoch_size: 3000
  negative_fraction: 0.6
  hard_negatives: runs/mine-soup-r123/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
