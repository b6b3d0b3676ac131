# Experiment "v2-hardneg60-r4": a fourth round of hard-negative mining, from the shipped average of
# the three rounds (soup-r123): those weights score every 30th frame of the train split, their
# drone-free frames at confidence >= 0.25 with the 10 frames either side form the list, and the
# round-2 recipe trains 5 more epochs from them (benchmarks/NOTEBOOK.md). Alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone val --weights runs/ablation/soup-r123/best.safetensors \
#       --data configs/svanstrom.yaml --split train --every 30 --conf 0.05 --cache-max-side 320 \
#       --out runs/mine-soup-r123
#   transvisdrone data hard-negatives runs/mine-soup-r123/predictions.json --conf 0.25 --radius 10 \
#       --out runs/mine-soup-r123/hard_negatives.csv
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-r4.yaml --weights runs/ablation/soup-r123/best.safetensors \
#       --device cpu --out runs/ablation/v2-hardneg60-r4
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
