"""`transvisdrone detect`: stream a video, frame folder, camera or URL through the detector."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ..stream.writers import FORMATS
from .options import TILE_SCALE_HELP, device, img_size, positive_int, probability, tile_scale
from .run_summary import run_settings
from .threads_args import add_threads_argument, apply_threads
from .verifier_args import add_verifier_arguments, verifier_choice

if TYPE_CHECKING:
    from collections.abc import Iterator

    from ..stream.engine import FrameResult, StreamingDetector
    from ..stream.sources import FrameSource
    from ..stream.tiled import TiledStreamingDetector
    from ..stream.tracker import ByteTracker


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="detect (and track) drones in a video, frames, camera or stream",
                              description="Each frame is scored on its causal clip as it arrives (one backbone pass "
                                          "per frame); writes per-frame detections and optionally an annotated mp4.")
    p.add_argument("source", help="video file, frame folder, glob of frames ('clip/*.png'), camera index or URL; "
                                  "a folder or glob of videos ('videos/*.mp4'): each video, one output each")
    p.add_argument("--weights",
                   help="weights (.safetensors; default: the weights shipped with the package); with --backend "
                        "onnxruntime or openvino, an export's .onnx.json or its folder")
    p.add_argument("--img", type=img_size,
                   help="network input size, longer side (default: the size the weights were trained at; "
                        "each frame's own size for weights trained on native windows)")
    p.add_argument("--tile-scale", type=tile_scale, default="auto", metavar="S",
                   help=TILE_SCALE_HELP + "; an export (--backend onnxruntime or openvino) runs tiles on the tile "
                                          "parts `export --frame-size` wrote for the weights' scales")
    p.add_argument("--conf", type=probability, default=0.25,
                   help="score threshold: only detections scored at least this are written (default 0.25)")
    p.add_argument("--iou", type=probability, default=0.45, help="NMS IoU threshold (default 0.45)")
    p.add_argument("--classes", nargs="+", help="report only these classes, by name or index (e.g. drone)")
    p.add_argument("--out", default="runs/detect", help="output folder (default runs/detect)")
    p.add_argument("--format", choices=FORMATS, default="jsonl", help="detections file format (default jsonl)")
    p.add_argument("--save-video", action="store_true", help="also write <out>/<source>.mp4 with boxes drawn")
    p.add_argument("--track", action="store_true",
                   help="link detections into tracks (ByteTrack-style; detections down to min(0.1, --conf) keep "
                        "tracks alive but only those at or above --conf are written)")
    p.add_argument("--camera-motion", action="store_true",
                   help="with --track, move the predicted tracks with the camera's own motion (pan, tilt, roll, "
                        "zoom), estimated per frame by optical flow (BoT-SORT's camera-motion compensation)")
    p.add_argument("--track-low-conf", type=probability, metavar="CONF",
                   help="with --track, also write the low-score detections scored at least CONF (below --conf) "
                        "that continue a track")
    p.add_argument("--device", type=device, default="cpu", help="cpu, cuda, cuda:N or mps (default cpu)")
    p.add_argument("--backend", choices=("torch", "onnxruntime", "openvino"), default="torch",
                   help="run the PyTorch weights or an ONNX export on onnxruntime or OpenVINO (default torch); an "
                        "export runs the frames "
                        "it was exported for (export --frame-size) and the verifier it names")
    p.add_argument("--cache-layers", action="store_true",
                   help="causal models: cache every temporal layer (faster; not identical to the clip model)")
    p.add_argument("--augment", action="store_true",
                   help="horizontal-flip test-time augmentation (each frame and its mirror; twice the compute; "
                        "--backend torch)")
    add_verifier_arguments(p)
    p.add_argument("--on-bad-frame", choices=("stop", "skip"), default="stop",
                   help="an image of a frame folder that cannot be read: stop with an error naming it (default), "
                        "or skip it (each skipped frame is named, and counted in the summary)")
    p.add_argument("--max-frames", type=positive_int, default=None, help="stop after this many frames")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_threads_argument(p, "stream")
    p.set_defaults(func=run)


def _prepare(args: argparse.Namespace) -> tuple[StreamingDetector | TiledStreamingDetector, ByteTracker | None,
                                                list[str], Path | None]:
    """Load the model and check every option against it before any frame is read or file opened:
    (the streaming engine, the tracker or None, the class names, the verifier file or None)."""
    from ..stream.tracker import ByteTracker
    from ..weights.verifier_file import load_verifier

    choice = verifier_choice(args)
    if args.backend == "torch":
        from ..api import Detector
        from ..weights.format import inference_setup, weights_or_shipped
        from ..weights.verifier_file import chosen_verifier

        weights = weights_or_shipped(args.weights)
        verifier = chosen_verifier(weights, inference_setup(weights), choice)
        detector = Detector.from_weights(weights, args.device, verifier or False)
        engine, tracker = detector.stream_engine(args.img, args.conf, args.iou, track=args.track,
                                                 cache_layers=args.cache_layers, classes=args.classes,
                                                 augment=args.augment, track_low_conf=args.track_low_conf,
                                                 tile_scale=args.tile_scale, camera_motion=args.camera_motion)
        return engine, tracker, detector.cfg.names, verifier
    from ..errors import ConfigError
    from ..export.onnx_backend import OnnxStreamBackend
    from ..export.openvino_backend import OpenVinoStreamBackend
    from ..export.stream_engine import export_stream_engine
    from ..inference.scale_choice import tile_option

    if args.weights is None:
        raise ConfigError(f"--backend {args.backend} needs --weights: an export's .onnx.json or its folder")
    for flag, given in (("--augment", args.augment), ("--cache-layers", args.cache_layers)):
        if given:
            raise ConfigError(f"{flag} runs on --backend torch only")
    runtime = OpenVinoStreamBackend if args.backend == "openvino" else OnnxStreamBackend

    def open_parts(tiles: str | None) -> OnnxStreamBackend | OpenVinoStreamBackend:
        return runtime(args.weights, args.device, tiles=tiles)

    backend = open_parts(None)
    if args.img is not None and args.img != max(backend.input_size):
        raise ConfigError(f"{args.weights}: this export runs at {max(backend.input_size)} px; --img {args.img} needs "
                          f"an export at that size (transvisdrone export --img {args.img})")
    verifier = backend.verifier_file if choice is True else choice or None
    tracker = ByteTracker.for_threshold(args.conf, args.track_low_conf, args.camera_motion) if args.track else None
    engine = export_stream_engine(open_parts, backend, tile_option(args.tile_scale, args.img),
                                  conf=tracker.low if tracker else args.conf, iou=args.iou,
                                  classes=backend.cfg.class_indices(args.classes),
                                  verifier=load_verifier(verifier, args.device) if verifier else None)
    return engine, tracker, backend.cfg.names, verifier


def _first(results: Iterator[FrameResult], source: FrameSource) -> FrameResult | None:
    """The first result, before any output is opened: a frame the engine refuses stops the run cleanly."""
    from ..errors import ConfigError

    try:
        return next(results, None)
    except ConfigError as err:
        source.close()
        raise ConfigError(f"{source.name}: {err}") from None
    except BaseException:
        source.close()
        raise


def _written_threshold(args: argparse.Namespace) -> float:
    """The lowest score written: `--conf`, or `--track-low-conf` (checked against `--track` and `--conf`)."""
    from ..errors import ConfigError

    if args.camera_motion and not args.track:
        raise ConfigError("--camera-motion compensates tracks: it needs --track")
    if args.track_low_conf is None:
        return args.conf
    if not args.track:
        raise ConfigError("--track-low-conf needs --track")
    if args.track_low_conf > args.conf:
        raise ConfigError(f"--track-low-conf {args.track_low_conf:g} must be at most --conf {args.conf:g}")
    return args.track_low_conf


def run(args: argparse.Namespace) -> int:
    from ..engine.distributed import launched_by_torchrun
    from ..stream.video_list import video_files

    videos = video_files(args.source)
    if videos is None and not launched_by_torchrun():
        return _detect_source(args)
    return _detect_videos(args, videos or [args.source])


def _detect_videos(args: argparse.Namespace, sources: list) -> int:
    """Each of `sources` detected as a source of its own (one output each), in order; under torchrun shared
    out by whole videos over the processes (`engine.sharding`), a rerun skipping the videos already done."""
    from ..engine.distributed import launched_by_torchrun
    from ..engine.sharding import PartFolder, parts_folder, process_device, run_key, share_videos
    from ..stream.video_list import frame_count

    def detect(index: int) -> dict[str, object]:
        if _detect_source(argparse.Namespace(**{**vars(args), "source": str(sources[index])})):
            raise KeyboardInterrupt  # the only failure `_detect_source` returns rather than raises
        return {}

    if not launched_by_torchrun():
        for index in range(len(sources)):
            detect(index)
        return 0
    args.device = process_device(args.device)
    parts = PartFolder(parts_folder(Path(args.out)), run_key(vars(args)))
    counts = [frame_count(Path(s)) if Path(s).is_file() else 1 for s in sources]
    if share_videos([Path(s).stem for s in sources], counts, parts, detect) is not None:
        parts.remove()
        print(f"{len(sources)} sources detected: {args.out}")
    return 0


def _detect_source(args: argparse.Namespace) -> int:
    from itertools import chain, islice

    from tqdm import tqdm

    from ..inference.scale_check import scale_warning
    from ..stream.engine import stream_frames
    from ..stream.sources import open_source
    from ..stream.video_writer import AnnotatedVideo
    from ..stream.writers import open_writer

    written = _written_threshold(args)
    apply_threads(args.threads, "stream")
    engine, tracker, names, verifier = _prepare(args)
    source = open_source(args.source, on_bad_frame=args.on_bad_frame)
    results = stream_frames(engine, source, tracker, args.track_low_conf)
    first = _first(results, source)
    warning = None if first is None or engine.tiling else scale_warning(first.image.shape[:2], engine.img_size,
                                                                         source.name)
    if warning:
        print(warning, file=sys.stderr)
    out = Path(args.out)
    writer = open_writer(args.format, out, source.name, names)
    video = AnnotatedVideo(out / f"{source.name}.mp4", source.fps, names) if args.save_video else None
    total = source.num_frames if args.max_frames is None else min(args.max_frames, source.num_frames or args.max_frames)
    bar = tqdm(total=total, unit="frame", desc=source.name, disable=args.no_progress, file=sys.stderr)
    count, start, interrupted = 0, time.perf_counter(), False
    try:
        for result in islice(chain([first] if first is not None else [], results), args.max_frames):
            writer.write(result)
            if video is not None:
                video.write(result)
            count += 1
            bar.update(1)
            if source.live:
                bar.set_postfix(dropped=source.dropped)
    except KeyboardInterrupt:
        interrupted = True  # Ctrl-C is how a live stream is stopped: finish the files
    finally:
        bar.close()
        source.close()
        writer.close()
        if video is not None:
            video.close()
    elapsed = time.perf_counter() - start
    dropped = f", {source.dropped} dropped" if source.live else ""
    skipped = f", {len(source.unreadable)} unreadable skipped" if source.unreadable else ""
    rate = f"{count / max(elapsed, 1e-9):.1f} FPS{dropped}{skipped}"
    ran = run_settings(args.backend, engine.img_size, verifier, engine.input_size(),
                       engine.tiling)
    print(f"{source.name}: {count} frames in {elapsed:.1f} s ({rate})"
          f"{' (interrupted)' if interrupted else ''}; {ran}; "
          f"detections scored >= {written:g}: {writer.path}" + (f"; video: {video.path}" if video is not None else ""))
    return 130 if interrupted and not source.live else 0
