# A recipe of the shape of the shipped one (configs/recipes/shipped/recipe.yaml) on a generated
# dataset, a few seconds a stage (configs/recipes/synthetic-tiny.yaml): T = 1, then T = 2 from it,
# one hard-negative round, the average of the two, a verifier harvested, trained and given a power,
# the test split scored once, the final weights written with their provenance. A drone is in every
# generated frame, so the mined list is empty and the round trains without it (`train` refuses a list
# that names no drone-free frame; the shipped recipe passes it with --hard-negatives).
#   transvisdrone recipe run configs/recipes/synthetic-recipe.yaml --out runs/synthetic-recipe
stages:
  - name: data
    command: [synth, "{out}", --videos, 4, --frames, 24, --size, 128x96, --seed, 7]
    outputs: ["{out}/data.yaml"]
  - name: t1
    command: [train, --data, "{stage:data}/data.yaml", --config, configs/recipes/synthetic-tiny.yaml,
              --frames, 1, --device, cpu, --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  - name: t2
    command: [train, --data, "{stage:data}/data.yaml", --config, configs/recipes/synthetic-tiny.yaml,
              --weights, "{stage:t1}/best.safetensors", --device, cpu, --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  - name: mine
    command: [val, --weights, "{stage:t2}/best.safetensors", --data, "{stage:data}/data.yaml", --split, train,
              --every, 3, --conf, 0.05, --no-cache, --no-progress, --out, "{out}"]
    outputs: ["{out}/predictions.json"]
  - name: negatives
    command: [data, hard-negatives, "{stage:mine}/predictions.json", --conf, 0.05, --radius, 1,
              --out, "{out}/hard_negatives.csv"]
    outputs: ["{out}/hard_negatives.csv"]
  - name: hardneg
    command: [train, --data, "{stage:data}/data.yaml", --config, configs/recipes/synthetic-tiny.yaml,
              --weights, "{stage:t2}/best.safetensors", --seed, 1, --device, cpu, --out, "{out}"]
    outputs: ["{out}/best.safetensors"]
  - name: soup
    command: [average-weights, "{stage:t2}/best.safetensors", "{stage:hardneg}/best.safetensors",
              --out, "{out}/best.safetensors"]
    outputs: ["{out}/best.safetensors"]
  - name: harvest
    command: [verifier, harvest, --weights, "{stage:soup}/best.safetensors", --data, "{stage:data}/data.yaml",
              --every, 12, --conf, 0.001, --frames, 2, --no-progress, --out, "{out}/crops.npz"]
    outputs: ["{out}/crops.npz"]
  - name: verifier
    command: [verifier, train, "{stage:harvest}/crops.npz", --frames, 2, --epochs, 1, --no-progress,
              --out, "{out}/verifier.safetensors"]
    outputs: ["{out}/verifier.safetensors"]
  - name: power
    command: [verifier, power, "{stage:verifier}/verifier.safetensors", 1.5, --out, "{out}/verifier-p15.safetensors"]
    outputs: ["{out}/verifier-p15.safetensors"]
  - name: test
    command: [val, --weights, "{stage:soup}/best.safetensors", --verifier, "{stage:power}/verifier-p15.safetensors",
              --data, "{stage:data}/data.yaml", --split, test, --every, 2, --no-cache, --no-progress, --out, "{out}"]
    outputs: ["{out}/metrics.json", "{out}/predictions.json"]
ship:
  weights: "{stage:soup}/best.safetensors"
  verifier: "{stage:power}/verifier-p15.safetensors"
  metrics: "{stage:test}/metrics.json"
  name: transvisdrone-synthetic
  trained_on: "4 generated videos of 24 frames, 128x96 (transvisdrone synth --seed 7): train split"
  verifier_trained_on: "crop clips of the averaged detector's detections of the generated train split"
