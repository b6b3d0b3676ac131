# The shipped detector and its verifier (src/transvisdrone/assets/transvisdrone-n-t5-svanstrom*.safetensors),
# every stage of configs/recipes/shipped/README.md as one recipe:
#   transvisdrone recipe run configs/recipes/shipped/recipe.yaml --out runs/shipped
# Stages 1-5 ran alone on the 2-core CPU at two threads, 6-7 at one (about 5 hours of training and
# 2 of scoring and harvesting in all). The benchmark rows of the README (benchmarks/ablation.py
# evaluate, benchmarks/verifier.py evaluate) read these run folders and are left to be run by hand;
# the soup's own verifier (row soup-r123-verified) is made as it was, though the shipped verifier is
# stage 6's. The test split is scored once, by the final weights and verifier (stage 6's own test
# score, runs/final/test4 of the README, is not repeated), and its metrics.json gives the final
# weights' `scores`. Each stage's run folder is runs/shipped/NAME.
inputs:
  - {path: configs/svanstrom.yaml, made_by: python tools/make_svanstrom_yaml.py}
  - {path: configs/svanstrom-3way.yaml, made_by: python tools/make_svanstrom_yaml.py --three-way --out configs/svanstrom-3way.yaml}
  - {path: configs/svanstrom-3way-final.yaml,
     made_by: python tools/make_svanstrom_yaml.py --three-way --train-on-val --out configs/svanstrom-3way-final.yaml}
stages:
  # 1. T = 1 from scratch
  - name: v2-stage1-t1
    command: [train, --data, configs/svanstrom.yaml, --config, configs/recipes/shipped/1-t1.yaml,
              --time, 1.2, --threads, 2, --device, cpu, --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  # 2. T = 5 from stage 1 (the Video-Swin blocks start fresh)
  - name: v2-stage2-t5
    command: [train, --data, configs/svanstrom.yaml, --config, configs/recipes/shipped/2-t5.yaml,
              --weights, "{stage:v2-stage1-t1}/best.safetensors", --time, 0.45, --threads, 2, --device, cpu,
              --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  # 3. hard-negative round 1: mine with stage 2 (confidence 0.5), then train
  - name: mine-stage2
    command: [val, --weights, "{stage:v2-stage2-t5}/best.safetensors", --data, configs/svanstrom.yaml,
              --split, train, --every, 30, --conf, 0.05, --cache-max-side, 320, --threads, 2, --out, "{out}"]
    outputs: ["{out}/predictions.json"]
  - name: list-stage2
    command: [data, hard-negatives, "{stage:mine-stage2}/predictions.json", --conf, 0.5, --radius, 10,
              --out, "{out}/hard_negatives.csv"]
    outputs: ["{out}/hard_negatives.csv"]
  - name: v2-hardneg60
    command: [train, --data, configs/svanstrom.yaml, --config, configs/recipes/shipped/3-hardneg-r1.yaml,
              --weights, "{stage:v2-stage2-t5}/best.safetensors",
              --hard-negatives, "{stage:list-stage2}/hard_negatives.csv", --threads, 2, --device, cpu, --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  # 4. round 2: mine with stage 3 (confidence 0.25), then train
  - name: mine-hardneg60
    command: [val, --weights, "{stage:v2-hardneg60}/best.safetensors", --data, configs/svanstrom.yaml,
              --split, train, --every, 30, --conf, 0.05, --cache-max-side, 320, --threads, 2, --out, "{out}"]
    outputs: ["{out}/predictions.json"]
  - name: list-hardneg60
    command: [data, hard-negatives, "{stage:mine-hardneg60}/predictions.json", --conf, 0.25, --radius, 10,
              --out, "{out}/hard_negatives.csv"]
    outputs: ["{out}/hard_negatives.csv"]
  - name: v2-hardneg60-r2
    command: [train, --data, configs/svanstrom.yaml, --config, configs/recipes/shipped/4-hardneg-r2.yaml,
              --weights, "{stage:v2-hardneg60}/best.safetensors",
              --hard-negatives, "{stage:list-hardneg60}/hard_negatives.csv", --threads, 2, --device, cpu,
              --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  # 5. round 3: mine with stage 4 (confidence 0.25), then train
  - name: mine-hardneg60-r2
    command: [val, --weights, "{stage:v2-hardneg60-r2}/best.safetensors", --data, configs/svanstrom.yaml,
              --split, train, --every, 30, --conf, 0.05, --cache-max-side, 320, --threads, 2, --out, "{out}"]
    outputs: ["{out}/predictions.json"]
  - name: list-hardneg60-r2
    command: [data, hard-negatives, "{stage:mine-hardneg60-r2}/predictions.json", --conf, 0.25, --radius, 10,
              --out, "{out}/hard_negatives.csv"]
    outputs: ["{out}/hard_negatives.csv"]
  - name: v2-hardneg60-r3
    command: [train, --data, configs/svanstrom.yaml, --config, configs/recipes/shipped/5-hardneg-r3.yaml,
              --weights, "{stage:v2-hardneg60-r2}/best.safetensors",
              --hard-negatives, "{stage:list-hardneg60-r2}/hard_negatives.csv", --threads, 2, --device, cpu,
              --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  # the soup: the uniform average of the three rounds
  - name: soup-r123
    command: [average-weights, "{stage:v2-hardneg60}/best.safetensors", "{stage:v2-hardneg60-r2}/best.safetensors",
              "{stage:v2-hardneg60-r3}/best.safetensors", --out, "{out}/best.safetensors"]
    outputs: ["{out}/best.safetensors"]
  # the soup's verifier (row soup-r123-verified)
  - name: verifier-crops
    command: [verifier, harvest, --weights, "{stage:soup-r123}/best.safetensors", --data, configs/svanstrom.yaml,
              --every, 15, --threads, 2, --out, "{out}/crops.npz"]
    outputs: ["{out}/crops.npz"]
  - name: verifier
    command: [verifier, train, "{stage:verifier-crops}/crops.npz", --epochs, 10, --threads, 2,
              --out, "{out}/verifier.safetensors"]
    outputs: ["{out}/verifier.safetensors"]
  # 6. the final model, on train + validation: the sensor fine-tune, averaged with the soup (WiSE-FT)
  - name: sensor-finetune-trainval
    command: [train, --data, configs/svanstrom-3way-final.yaml, --config, configs/recipes/levers/sensor-finetune.yaml,
              --weights, "{stage:soup-r123}/best.safetensors", --time, 0.5, --threads, 1, --device, cpu,
              --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  - name: wise-ft-trainval
    command: [average-weights, "{stage:soup-r123}/best.safetensors",
              "{stage:sensor-finetune-trainval}/best.safetensors", --out, "{out}/best.safetensors"]
    outputs: ["{out}/best.safetensors"]
  # ... and a verifier trained with the same two augmentations on crops of the fine-tune's detections
  - name: verifier-final-crops
    command: [verifier, harvest, --weights, "{stage:sensor-finetune-trainval}/best.safetensors",
              --data, configs/svanstrom-3way-final.yaml, --every, 15, --threads, 1, --out, "{out}/crops.npz"]
    outputs: ["{out}/crops.npz"]
  - name: verifier-final
    command: [verifier, train, "{stage:verifier-final-crops}/crops.npz", --invert, 0.5, --gamma, 0.6,
              --epochs, 10, --threads, 1, --out, "{out}/verifier-invert.safetensors"]
    outputs: ["{out}/verifier-invert.safetensors"]
  # 7. one more hard-negative round from stage 6, averaged with it, and a stricter verifier
  - name: mine-wise-ft-trainval
    command: [val, --weights, "{stage:wise-ft-trainval}/best.safetensors", --no-verifier,
              --data, configs/svanstrom-3way-final.yaml, --split, train, --every, 30, --conf, 0.05,
              --cache-max-side, 320, --threads, 1, --out, "{out}"]
    outputs: ["{out}/predictions.json"]
  - name: list-wise-ft-trainval
    command: [data, hard-negatives, "{stage:mine-wise-ft-trainval}/predictions.json", --conf, 0.25, --radius, 10,
              --out, "{out}/hard_negatives.csv"]
    outputs: ["{out}/hard_negatives.csv"]
  - name: hardneg-r4
    command: [train, --data, configs/svanstrom-3way-final.yaml, --config, configs/recipes/shipped/7-hardneg-r4.yaml,
              --weights, "{stage:wise-ft-trainval}/best.safetensors",
              --hard-negatives, "{stage:list-wise-ft-trainval}/hard_negatives.csv", --threads, 1, --device, cpu,
              --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  - name: hardneg-r4-wise
    command: [average-weights, "{stage:hardneg-r4}/best.safetensors", "{stage:wise-ft-trainval}/best.safetensors",
              --out, "{out}/best.safetensors"]
    outputs: ["{out}/best.safetensors"]
  - name: verifier-final-p15
    command: [verifier, power, "{stage:verifier-final}/verifier-invert.safetensors", 1.5,
              --out, "{out}/verifier-invert-p15.safetensors"]
    outputs: ["{out}/verifier-invert-p15.safetensors"]
  # the test split, scored once, by the final weights and verifier
  - name: hardneg-test4
    command: [val, --weights, "{stage:hardneg-r4-wise}/best.safetensors",
              --verifier, "{stage:verifier-final-p15}/verifier-invert-p15.safetensors",
              --data, configs/svanstrom-3way.yaml, --split, test, --every, 4, --no-cache, --out, "{out}"]
    outputs: ["{out}/metrics.json", "{out}/predictions.json"]
ship:
  weights: "{stage:hardneg-r4-wise}/best.safetensors"
  verifier: "{stage:verifier-final-p15}/verifier-invert-p15.safetensors"
  metrics: "{stage:hardneg-test4}/metrics.json"
  name: transvisdrone-n-t5-svanstrom
  trained_on: >-
    Svanström drone-detection dataset, development half, train + validation splits of
    configs/svanstrom-3way-final.yaml (368 real IR and visible videos; bird, airplane and helicopter videos as
    negatives; the demo's two clips and the 90 test videos left out); not NPS-Drones, FL-Drones or AOT weights
  verifier_trained_on: >-
    crops of the detections of the stage-6 fine-tune and of the labelled drone boxes, every 15th frame of the
    train + validation splits of configs/svanstrom-3way-final.yaml, with --invert 0.5 --gamma 0.6; shipped with
    its probability at the power 1.5 in the fused score (stage 7, configs/recipes/shipped/README.md)
