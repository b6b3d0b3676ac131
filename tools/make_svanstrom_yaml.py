"""Write `configs/svanstrom.yaml`: the Svanström development videos split by video-id blocks.

Validation holds the videos whose id satisfies ((id - 1) // 10) % 3 == 1 (neighbouring ids can
come from one recording, so blocks of ten stay together), training the rest; drone videos and
the bird / airplane / helicopter confusers (empty drone label files: negatives) are split alike.

With `--three-way` (`configs/svanstrom-3way.yaml`) a third of those validation blocks becomes a
test split, fixed by the ids alone before any result on it was looked at: block b = (id - 1) // 10
is validation when b % 3 == 1 and (b // 3) % 3 != 1, and test when b % 3 == 1 and (b // 3) % 3 == 1
(ids 41-50, 131-140, 221-230, ...: 90 videos, 30 of them drone videos, against 133 and 60 left in
validation; of the three such rules this one was picked for giving test about 40% of the
validation videos while leaving ids 11-20, the demo's clips, in validation). Choices are made on
validation; test is scored once per candidate for shipping.

Usage: python tools/make_svanstrom_yaml.py [--root ../shared/data/svanstrom] [--synthetic DIR [DIR ...]]
           [--confuser-classes] [--three-way [--train-on-val]] [--out FILE]

With `--three-way --train-on-val` (`configs/svanstrom-3way-final.yaml`) the training split is train + val, for
the final model once the recipe is fixed on val, except the demo's two clips (`src/transvisdrone/assets/demo/`),
which stay out of training so that `transvisdrone demo` still scores videos the shipped weights never saw;
val and test are unchanged.

With `--synthetic DIR ...` (folders written by `transvisdrone synth`), their train and val videos are
added to the same splits, so real and synthetic clips train together. With `--confuser-classes`, the
classes are drone, bird, airplane and helicopter, and each confuser video's own object
(`NAME.objects.txt`) is a box of its class instead of the video being background only
(`configs/svanstrom-4class.yaml`).
"""

from __future__ import annotations

import argparse
import csv
import os
import re
from pathlib import Path

import yaml

CONFUSER_CLASSES = ["drone", "bird", "airplane", "helicopter"]
DEMO_CLIPS = Path(__file__).resolve().parents[1] / "src" / "transvisdrone" / "assets" / "demo"


def video_path(entry: str | dict) -> str:
    return entry if isinstance(entry, str) else entry["path"]


def split_of(video: str, three_way: bool) -> str:
    """`train`, `val` or (with `three_way`) `test`, from the video's id block (module docstring)."""
    block = (int(re.search(r"_(\d+)\.mp4$", video).group(1)) - 1) // 10
    if block % 3 != 1:
        return "train"
    return "test" if three_way and (block // 3) % 3 == 1 else "val"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--root", default="../shared/data/svanstrom", help="the dataset, relative to the repo")
    parser.add_argument("--out", default="configs/svanstrom.yaml")
    parser.add_argument("--synthetic", nargs="+", default=[],
                        help="`transvisdrone synth` folders whose train/val videos are added")
    parser.add_argument("--confuser-classes", action="store_true",
                        help="label the bird / airplane / helicopter objects as classes of their own")
    parser.add_argument("--three-way", action="store_true", help="also a test split: a third of the validation "
                        "id blocks")
    parser.add_argument("--train-on-val", action="store_true",
                        help="with --three-way: train on train + val (the final model, once the recipe is fixed on "
                             "val); val and test stay as they are")
    args = parser.parse_args()
    if args.train_on_val and not args.three_way:
        parser.error("--train-on-val needs --three-way: without a test split nothing would be left to score")
    with (Path(args.root) / "manifest.csv").open() as f:
        rows = list(csv.DictReader(f))
    splits = {"train": [], "val": [], **({"test": []} if args.three_way else {})}
    for row in rows:
        entry = row["video"]
        if args.confuser_classes and row["object_class"] != "drone":
            entry = {"path": row["video"], "label_suffix": ".objects.txt", "class": row["object_class"]}
        splits[split_of(row["video"], args.three_way)].append(entry)
    out = Path(args.out)
    for folder in args.synthetic:
        synthetic = yaml.safe_load((Path(folder) / "data.yaml").read_text())
        rel = os.path.relpath(Path(folder).resolve(), Path(args.root).resolve())
        for split in splits:
            splits[split] += [f"{rel}/{name}" for name in synthetic.get(split, [])]
    if args.train_on_val:
        demo = {p.name for p in DEMO_CLIPS.glob("*.mp4")}
        splits["train"] = splits["train"] + [v for v in splits["val"] if Path(video_path(v)).name not in demo]
    names = CONFUSER_CLASSES if args.confuser_classes else ["drone"]
    spec = {"format": "dogfight", "root": os.path.relpath(Path(args.root).resolve(), out.parent.resolve()),
            "names": names, **{k: sorted(v, key=video_path) for k, v in splits.items()}}
    flags = ((" --confuser-classes" if args.confuser_classes else "") + (" --three-way" if args.three_way else "")
             + (" --train-on-val" if args.train_on_val else ""))
    header = (f"# Generated by tools/make_svanstrom_yaml.py{flags}: Svanström development half, split by "
              "video-id blocks.\n")
    out.write_text(header + yaml.safe_dump(spec, sort_keys=False))
    for split, entries in splits.items():
        videos = [video_path(e) for e in entries]
        drones = sum("DRONE" in v for v in videos)
        synthetic = sum("synth_" in v for v in videos)
        print(f"{split}: {len(videos)} videos ({drones} drone, {synthetic} synthetic, "
              f"{len(videos) - drones - synthetic} confuser)")


if __name__ == "__main__":
    main()
