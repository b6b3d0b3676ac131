"""The clip data pipeline.

Entry points: `dataset.build_dataset` / `dataset.build_loader` (clips for training and evaluation,
batched by `dataset.collate_clips`), `clips.clip_indices` (the causal clip rule shared with
streaming), `sources.load_split` (the videos of a data YAML split), `synthetic.write_synthetic`.
"""
