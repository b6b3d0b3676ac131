# Shipped detector, stage 3 of 5 (row "v2-hardneg60"; configs/recipes/shipped/README.md): the recipe of
# v2-continue-neg60 (configs/recipes/ablations/v2-continue-neg60.yaml) with hard-negative mining.
# The stage-2 weights (configs/recipes/shipped/2-t5.yaml) first score every 30th frame of
# the train split; the drone-free frames where they fire at confidence >= 0.5, with the 10 frames
# either side, form the hard-negative list, and half of the 60 % negative clips are drawn from it
# (the other half from all drone-free frames, as in v2-continue-neg60). Same start, recipe and 5
# epochs as v2-continue-neg60 and its control v2-continue-neg30 (benchmarks/NOTEBOOK.md). Alone at
# two threads:
#   OMP_NUM_THREADS=2 transvisdrone val --weights runs/v2-stage2-t5/best.safetensors \
#       --data configs/svanstrom.yaml --split train --every 30 --conf 0.05 --cache-max-side 320 \
#       --out runs/mine-stage2
#   transvisdrone data hard-negatives runs/mine-stage2/predictions.json --conf 0.5 --radius 10 \
#       --out runs/mine-stage2/hard_negatives.csv
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/shipped/3-hardneg-r1.yaml --weights runs/v2-stage2-t5/best.safetensors \
#       --device cpu --out runs/ablation/v2-hardneg60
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
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
