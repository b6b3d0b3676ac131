# Shipped detector, stage 1 of 5 (row "v2-stage1-t1"; configs/recipes/shipped/README.md): TransVisDrone-n as a single-frame detector
# (T = 1, 320 px) from scratch on the Svanström development train split (real IR + visible drones,
# bird/airplane/helicopter negatives), alone on a 2-core CPU at two threads. The ablation arm
# configs/recipes/ablations/t1.yaml with the whole machine for 72 minutes instead of half a core for 60.
#   python tools/make_svanstrom_yaml.py                                  # configs/svanstrom.yaml
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom.yaml \
#       --config configs/recipes/shipped/1-t1.yaml --time 1.2 --device cpu --out runs/v2-stage1-t1
# Stage 2 (configs/recipes/shipped/2-t5.yaml) turns these weights into the T = 5 detector.
epochs: 30  # re-planned to the wall-clock budget (--time) after the first epoch
batch: 40
nominal_batch: 40
lr0: 0.002
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 2
val_every: 1000  # only the final epoch validates
model: {scale: n, num_frames: 1, temporal: {temporal_dim: 32}}
data:
  img_size: 320
  max_skip: 1
  epoch_size: 3000
  negative_fraction: 0.3
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
