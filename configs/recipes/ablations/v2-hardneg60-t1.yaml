# Experiment "v2-hardneg60-t1", the single-frame control of v2-hardneg60: the same start (the
# stage-2 weights' backbone, neck and head; a T = 1 model has no temporal blocks), the same
# hard-negative list (mined with the stage-2 weights), shares of clips, learning rate and 5 epochs,
# and the same 15,000 frames through the loss, as T = 1 (40 frames per step, as in every arm:
# benchmarks/NOTEBOOK.md). Alone at two threads, after mining as in configs/recipes/shipped/3-hardneg-r1.yaml:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-t1.yaml --weights runs/v2-stage2-t5/best.safetensors \
#       --device cpu --out runs/ablation/v2-hardneg60-t1
epochs: 5  # the epochs of v2-hardneg60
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
  hard_negatives: runs/mine-stage2/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
