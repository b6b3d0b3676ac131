# Experiment "v2-hardneg60-r4-native-more": v2-hardneg60-r4-native trained 5 epochs more with the
# same recipe, from its own weights (new clip and augmentation draws: data.seed 1). Its start had
# learnt the visible drones at half their size for about 150 minutes and saw them at their own size
# for 44; this asks whether the native windows need more than one round to pay off. Alone at two
# threads, after v2-hardneg60-r4-native:
#   OMP_NUM_THREADS=2 transvisdrone train --data configs/svanstrom-train-only.yaml \
#       --config configs/recipes/ablations/v2-hardneg60-r4-native-more.yaml \
#       --weights runs/ablation/v2-hardneg60-r4-native/best.safetensors --device cpu \
#       --out runs/ablation/v2-hardneg60-r4-native-more
#   python benchmarks/ablation.py evaluate runs/ablation/v2-hardneg60-r4-native-more --threads 2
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
  native_windows: true
  seed: 1  # other draws than the first round's epochs
  augment: {consistent: true}
