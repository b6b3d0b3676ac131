# Shipped detector, stage 4 of 5 (row "v2-hardneg60-r2"; configs/recipes/shipped/README.md): a second
# round of hard-negative mining. The v2-hardneg60 weights
# score every 30th frame of the train split; the drone-free frames where they fire at confidence
# >= 0.25 (the FPPI threshold; at 0.5 only 21 frames are left), with the 10 frames either side,
# form the new list, and v2-hardneg60's recipe trains them on for 5 more epochs, half of the 60 %
# negative clips drawn from that list (benchmarks/NOTEBOOK.md). Alone at two threads:
#   OMP_NUM_THREADS=2 transvisdrone val --weights runs/ablation/v2-hardneg60/best.safetensors \
#       --data configs/svanstrom.yaml --split train --every 30 --conf 0.05 --cache-max-side 320 \
#       --out runs/mine-hardneg60
#   transvisdrone data hard-negatives runs/mine-hardneg60/predictions.json --conf 0.25 --radius 10 \
#       --out runs/mine-hardneg60/hard_negatives.csv
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/shipped/4-hardneg-r2.yaml --weights runs/ablation/v2-hardneg60/best.safetensors \
#       --device cpu --out runs/ablation/v2-hardneg60-r2
epochs: 5  # as round 1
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
  hard_negatives: runs/mine-hardneg60/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
