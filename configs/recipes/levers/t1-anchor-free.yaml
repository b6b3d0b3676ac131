# Lever screening on the three-way split (benchmarks/protocol.py): the twin of t1-yolov5.yaml with the
# anchor-free decoupled head (ModelConfig.head = anchor_free: task-aligned assignment, CIoU and
# distribution focal loss) instead of the YOLOv5 head; everything else, budget included, the same.
# Run the two side by side at one thread each, so that they share the machine alike, then score each
# on val every 4th frame:
#   transvisdrone train --data configs/svanstrom-3way.yaml --config configs/recipes/levers/t1-anchor-free.yaml \
#       --time 1.0 --threads 1 --device cpu --out runs/levers/t1-anchor-free
#   transvisdrone val --weights runs/levers/t1-anchor-free/best.safetensors --data configs/svanstrom-3way.yaml \
#       --split val --every 4 --no-cache --out runs/levers/t1-anchor-free-val
#   python benchmarks/protocol.py score t1-anchor-free runs/levers/t1-anchor-free-val/predictions.json --split val
epochs: 30  # re-planned to the wall-clock budget (--time) after the first epoch
batch: 40
nominal_batch: 40
lr0: 0.002
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 2
val_every: 1000  # only the final epoch validates
model: {scale: n, num_frames: 1, head: anchor_free, temporal: {temporal_dim: 32}}
data:
  img_size: 320
  max_skip: 1
  epoch_size: 3000
  negative_fraction: 0.3
  eval_every: 300
  cache_max_side: 320
  augment: {consistent: true}
