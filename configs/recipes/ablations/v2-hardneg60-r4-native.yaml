# Experiment "v2-hardneg60-r4-native": v2-hardneg60-r4 (same start soup-r123, list, recipe and 5
# epochs) with one change: the frames keep their own scale. Training cuts 320 px windows out of the
# frames at the camera's resolution (data.native_windows; the thermal 320x256 frames whole, the
# visible 640x512 ones as a 320x320 window around the drone) instead of shrinking the visible frames
# to half, and the run is scored at each video's own resolution. The visible drones, which the
# shipped weights see as dots of a few pixels, keep twice their size (benchmarks/NOTEBOOK.md).
# Mining as in the header of v2-hardneg60-r4.yaml, then, alone at two threads (the 640 px cache
# of the train split takes about 33 GB):
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom-train-only.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-r4-native.yaml \
#       --weights runs/ablation/soup-r123/best.safetensors --device cpu --out runs/ablation/v2-hardneg60-r4-native
#   python benchmarks/ablation.py evaluate runs/ablation/v2-hardneg60-r4-native --threads 2
epochs: 5  # as rounds 1 and 2
batch: 8
nominal_batch: 8
lr0: 0.0005
warmup_min_iters: 50
warmup_epochs: 0.5
workers: 2
autoanchor: false  # keep the anchors of the starting weights
model: {scale: n, num_frames: 5, temporal: {temporal_dim: 32}}
data:
  img_size: 320
  max_skip: 1
  epoch_size: 600
  negative_fraction: 0.6
  hard_negatives: runs/mine-soup-r123/hard_negatives.csv
  hard_negative_share: 0.5
  eval_every: 300
  cache_max_side: 640  # the visible 640x512 frames at their own size
  native_windows: true  # the one change against v2-hardneg60-r4
  augment: {consistent: true}
