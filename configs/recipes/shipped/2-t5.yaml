# Shipped detector, stage 2 of 5 (row "v2-stage2-t5"; configs/recipes/shipped/README.md): the stage-1 single-frame weights
# (configs/recipes/shipped/1-t1.yaml) trained on as TransVisDrone-n, T = 5, 320 px (the
# Video-Swin blocks start fresh), at half the learning rate and with the stage-1 anchors kept, on the
# same real train split, alone on a 2-core CPU at two threads. The ablation arm
# configs/recipes/ablations/t5-from-t1.yaml with a longer budget.
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/shipped/2-t5.yaml --weights runs/v2-stage1-t1/best.safetensors \
#       --time 0.45 --device cpu --out runs/v2-stage2-t5
epochs: 10  # re-planned to the wall-clock budget (--time) after the first epoch
batch: 8
nominal_batch: 8
lr0: 0.001
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 2
autoanchor: false  # keep the anchors of the stage-1 weights
val_every: 1000  # only the final epoch validates
model: {scale: n, num_frames: 5, temporal: {temporal_dim: 32}}
data:
  img_size: 320
  max_skip: 1
  epoch_size: 600
  negative_fraction: 0.3
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
