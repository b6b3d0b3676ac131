# The training settings of configs/recipes/synthetic-recipe.yaml: configs/recipes/synthetic-demo.yaml
# shrunk to a few seconds of CPU per stage (an eighth-width TransVisDrone-n at 64 px, 16 clips an
# epoch, one epoch, no data workers, no frame cache), for checking a recipe end to end, not for
# detecting drones.
epochs: 1
batch: 4
nominal_batch: 4
lr0: 0.003
warmup_min_iters: 2
workers: 0
autoanchor: false  # keep the anchors, so that the rounds average (as the shipped stages after the first)
model: {scale: n, num_frames: 2, width_multiple: 0.125}
data: {img_size: 64, epoch_size: 16, eval_every: 3, negative_fraction: 0.1, cache_dir: null}
