# Experiment "v1-finetune-neg60" (not shipped: it scored a lower AP50 than its start, see
# benchmarks/NOTEBOOK.md): the first shipped weights (configs/recipes/ablations/shipped-n-t5-320.yaml, 1.75 h
# from scratch) fine-tuned as TransVisDrone-n, T = 5, 320 px on the Svanström development train split
# plus synthetic videos of both difficulties (so that the demo's generated clip would be in the
# weights' domain), with 60 % of the clips centred on frames known to hold no drone (mostly the
# bird / airplane / helicopter videos), as the single-frame peer trains, at half the learning rate
# and with the starting weights' anchors kept. Commands (CPU, 2 cores, alone on the machine):
#   transvisdrone synth runs/synth-mix --videos 48 --frames 90 --size 320x256 --seed 11 --difficulty normal
#   transvisdrone synth runs/synth-easy60 --videos 60 --frames 90 --size 320x256 --seed 12 --difficulty easy
#   python tools/make_svanstrom_yaml.py --synthetic runs/synth-mix runs/synth-easy60 --out runs/svanstrom-synthetic-v2.yaml
#   mkdir -p runs/v1 && cp src/transvisdrone/assets/transvisdrone-n-t5-svanstrom.safetensors runs/v1/best.safetensors
#   OMP_NUM_THREADS=2 transvisdrone train --data runs/svanstrom-synthetic-v2.yaml \
#       --config configs/recipes/ablations/v1-finetune-neg60.yaml --weights runs/v1/best.safetensors \
#       --time 1.25 --device cpu --out runs/ablation/v1-finetune-neg60
epochs: 30  # re-planned to the wall-clock budget (--time) after the first epoch
batch: 8
nominal_batch: 8
lr0: 0.001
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
