"""What the GPU check runs: the full plan for a GPU, and the same steps at tiny sizes (`--smoke`).

The full plan is sized for one H100 within the default budget: the correctness checks on the
shipped weights at 320 px and on a fresh `l` at 256 px (their CPU references run on the host's
cores), 40 training steps of `l` at 640 px, T = 5, and the paper's speed table. The smoke plan runs
every step at 64 px, with models of width 0.125 where the plan has a fresh one.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The modes of the paper's speed table (`transvisdrone.bench.modes`): YOLOv5 (T = 1), the clip model
#: on each frame's sliding clip, exact streaming, and causal streaming with every layer cached.
TABLE_MODES = ("yolov5", "naive_sliding", "streaming", "streaming_causal_cached")
STREAM_MODES = ("yolov5", "streaming", "streaming_causal_cached")


@dataclass(frozen=True)
class ModelSize:
    """A model preset: scale, clip length T, width override (tiny test models) and input side."""

    scale: str
    num_frames: int
    img_size: int
    width_multiple: float | None = None


@dataclass(frozen=True)
class SpeedCase:
    """One `transvisdrone.bench.runner` run: a model size, streams batched, modes, and the seconds it needs."""

    size: ModelSize
    batch: int
    modes: tuple[str, ...]
    need_s: float

    @property
    def name(self) -> str:
        return f"{self.size.scale} T={self.size.num_frames} {self.size.img_size}px x{self.batch}"


@dataclass(frozen=True)
class Plan:
    """Sizes, step counts and time needs of every section.

    Attributes:
        check: Input of the correctness checks on the shipped weights (n, T = 5); check_frames: frames
            of the synthetic video they run on.
        fresh, fresh_frames: A fresh model (BatchNorm calibrated) for the device-vs-CPU checks, and its frames.
        conf: Score threshold of the compared detections (untrained models score low).
        train, train_fallback: Training model (and the smaller one if it runs out of memory);
            train_batch, train_steps, train_workers, train_lr: its run.
        ddp: Model of the torchrun run; ddp_steps: its steps at batch 2.
        speed: Benchmark cases in order of value; repeats, repeat_frames, warmup: per mode.
        compile_size: Model of the optional torch.compile run of streaming, last if time is left;
            compile_backend, compile_mode: its `torch.compile` arguments ("reduce-overhead" adds CUDA graphs).
        need_s: Seconds each section needs at least, or it is skipped.
    """

    check: ModelSize
    check_frames: int
    fresh: ModelSize
    fresh_frames: int
    conf: float
    train: ModelSize
    train_fallback: ModelSize
    train_batch: int
    train_steps: int
    train_workers: int
    train_lr: float
    ddp: ModelSize
    ddp_steps: int
    speed: tuple[SpeedCase, ...]
    repeats: int
    repeat_frames: int
    warmup: int
    compile_size: ModelSize
    compile_backend: str
    compile_mode: str | None
    need_s: dict[str, float]


def full_plan() -> Plan:
    """The plan for a GPU (about 5 minutes on an H100 with the CPU references on 16 cores)."""
    l640, l1280, n640, s640 = (ModelSize(scale, 5, img) for scale, img in (("l", 640), ("l", 1280), ("n", 640),
                                                                            ("s", 640)))
    speed = (SpeedCase(l640, 1, TABLE_MODES, 30), SpeedCase(l640, 8, STREAM_MODES, 30),
             SpeedCase(l1280, 8, ("yolov5", "streaming"), 35), SpeedCase(l1280, 1, TABLE_MODES, 35),
             SpeedCase(n640, 1, TABLE_MODES, 15), SpeedCase(s640, 1, TABLE_MODES, 15))
    return Plan(check=ModelSize("n", 5, 320), check_frames=8, fresh=ModelSize("l", 5, 256), fresh_frames=6,
                conf=0.02, train=l640,
                train_fallback=ModelSize("s", 5, 640), train_batch=4, train_steps=40, train_workers=8,
                train_lr=1e-3, ddp=ModelSize("n", 5, 320), ddp_steps=4, speed=speed, repeats=5,
                repeat_frames=20, warmup=10, compile_size=l640, compile_backend="inductor",
                compile_mode="reduce-overhead",
                need_s={"correctness": 60, "training": 75, "distributed": 40, "compile": 150})


def smoke_plan() -> Plan:
    """Every step at tiny sizes, for the CPU test suite (well under a minute on one thread)."""
    tiny = ModelSize("n", 3, 64, width_multiple=0.125)
    speed = (SpeedCase(tiny, 1, TABLE_MODES, 3), SpeedCase(tiny, 2, STREAM_MODES, 3))
    return Plan(check=ModelSize("n", 5, 64), check_frames=6, fresh=tiny, fresh_frames=4, conf=0.01,
                train=ModelSize("n", 2, 64, width_multiple=0.125),
                train_fallback=ModelSize("n", 2, 64, width_multiple=0.0625), train_batch=2, train_steps=4,
                train_workers=0, train_lr=1e-2, ddp=ModelSize("n", 2, 64, width_multiple=0.125), ddp_steps=2,
                speed=speed, repeats=2, repeat_frames=3, warmup=1, compile_size=tiny,
                compile_backend="eager", compile_mode=None,  # the code path without a compiler
                need_s={"correctness": 5, "training": 5, "distributed": 10, "compile": 3})
