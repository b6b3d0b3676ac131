# Experiment "v2-continue-4class" (not shipped): the stage-2 weights (configs/recipes/shipped/2-t5.yaml)
# trained on as a four-class TransVisDrone-n (drone, bird, airplane, helicopter; the head's class
# outputs start fresh), T = 5, 320 px on the real Svanström train split (no synthetic video) with
# each confuser video's own object labelled as its class (configs/svanstrom-4class.yaml), at half
# the learning rate of stage 2 and with its anchors kept. Of the clips about 40 % are centred on
# drone frames and 55 % on confuser objects, with 5 % on frames known to be empty: the shares of
# drone and confuser clips of v2-continue-neg60, run beside it (one thread each, same budget):
#   OMP_NUM_THREADS=1 transvisdrone train --data configs/svanstrom-4class.yaml \
#       --config configs/recipes/ablations/v2-continue-4class.yaml --weights runs/v2-stage2-t5/best.safetensors \
#       --time 1.2 --device cpu --out runs/ablation/v2-continue-4class
epochs: 30  # re-planned to the wall-clock budget (--time) after the first epoch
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
  negative_fraction: 0.05
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
