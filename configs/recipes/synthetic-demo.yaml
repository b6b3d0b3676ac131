# Recipe of the shipped demo weights (synthetic video only, not real footage):
#   transvisdrone synth runs/synth-demo --videos 24 --frames 60 --size 320x256 --seed 11 --difficulty easy
#   python benchmarks/learns.py --epochs 12 --img 160 --difficulty easy          # T = 3 arm: runs/learns/easy/T3
#   transvisdrone train --data runs/synth-demo/data.yaml --config configs/recipes/synthetic-demo.yaml \
#       --weights runs/learns/easy/T3/best.safetensors --out runs/synth-demo-n-t3
epochs: 8
batch: 8
nominal_batch: 8
lr0: 0.001
warmup_min_iters: 20
workers: 2
model: {scale: n, num_frames: 3}
data: {img_size: 160, epoch_size: 400, eval_every: 3, negative_fraction: 0.1}
