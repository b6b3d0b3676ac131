# Experiment "v2-hardneg60-s1": v2-hardneg60 again with another seed of the data draws and augmentation
# (`seed: 1`; every other setting, the start and the hard-negative list are v2-hardneg60's), to
# measure the spread between training runs of one recipe (benchmarks/RESULTS.md). After mining as
# in configs/recipes/shipped/3-hardneg-r1.yaml, alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-s1.yaml --weights runs/v2-stage2-t5/best.safetensors \
#       --device cpu --out runs/ablation/v2-hardneg60-s1
seed: 1  # the runs before used seed 0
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
  num_frames: 5
  img_size: 320
  max_skip: 1
  epoch_size: 600
  negative_fraction: 0.6
  hard_negatives: runs/mine-stage2/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
