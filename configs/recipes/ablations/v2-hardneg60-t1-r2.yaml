# Experiment "v2-hardneg60-t1-r2", the single-frame control of v2-hardneg60-r2: the second round of
# hard-negative mining done as in configs/recipes/shipped/4-hardneg-r2.yaml, on the T = 1 weights of v2-hardneg60-t1
# (their own false alarms at confidence >= 0.25, 10 frames either side), 5 more epochs as T = 1
# (benchmarks/NOTEBOOK.md). Alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone val --weights runs/ablation/v2-hardneg60-t1/best.safetensors \
#       --data configs/svanstrom.yaml --split train --every 30 --conf 0.05 --cache-max-side 320 \
#       --out runs/mine-hardneg60-t1
#   transvisdrone data hard-negatives runs/mine-hardneg60-t1/predictions.json --conf 0.25 --radius 10 \
#       --out runs/mine-hardneg60-t1/hard_negatives.csv
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-t1-r2.yaml --weights runs/ablation/v2-hardneg60-t1/best.safetensors \
#       --device cpu --out runs/ablation/v2-hardneg60-t1-r2
epochs: 5  # as round 1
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
  img_size: 320
  max_skip: 1
  epoch_size: 3000
  negative_fraction: 0.6
  hard_negatives: runs/mine-hardneg60-t1/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
