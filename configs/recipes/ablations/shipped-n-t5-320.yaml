# Recipe of the first shipped weights (replaced by the two-stage recipe of
# configs/recipes/shipped/1-t1.yaml and configs/recipes/shipped/2-t5.yaml):
# TransVisDrone-n, T = 5, 320 px, from scratch on the CPU, on the
# Svanström development train split (real IR + visible drones, bird/airplane/helicopter negatives)
# plus 28 synthetic videos (so that the demo's generated clips are not out of domain):
#   transvisdrone synth runs/synth-mix --videos 48 --frames 90 --size 320x256 --seed 11 --difficulty normal
#   python tools/make_svanstrom_yaml.py --synthetic runs/synth-mix --out configs/svanstrom-synthetic.yaml
#   OMP_NUM_THREADS=1 transvisdrone train --data configs/svanstrom-synthetic.yaml \
#       --config configs/recipes/ablations/shipped-n-t5-320.yaml --time 1.75 --device cpu --out runs/shipped-n-t5-320
# The ablation arm configs/recipes/ablations/t5.yaml is the same recipe on the real videos only.
epochs: 10  # re-planned to the wall-clock budget (--time) after the first epoch
batch: 8
nominal_batch: 8
lr0: 0.002
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 1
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
