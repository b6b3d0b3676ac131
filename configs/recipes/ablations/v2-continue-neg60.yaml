# Experiment "v2-continue-neg60", stage 3 of 3 of the weights shipped before the mining rounds: the stage-2 weights
# (configs/recipes/shipped/2-t5.yaml, shipped before these)
# trained on as TransVisDrone-n, T = 5, 320 px on the real Svanström train split (no synthetic
# video), with 60 % of the clips centred on frames known to hold no drone (mostly the bird /
# airplane / helicopter videos), at half the learning rate of stage 2 and with its anchors kept.
# Run beside v2-continue-4class (one thread each, same budget), which sees the same share of
# drone and confuser clips but with the confusers' objects labelled as classes of their own
# (benchmarks/NOTEBOOK.md):
#   OMP_NUM_THREADS=1 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/ablations/v2-continue-neg60.yaml --weights runs/v2-stage2-t5/best.safetensors \
#       --time 1.2 --device cpu --out runs/ablation/v2-continue-neg60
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
  negative_fraction: 0.6
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
