"""Frame readers: the decoded-frame cache, its invalidation, frame folders and bad files."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from transvisdrone.data import cache
from transvisdrone.data.cache import cache_folder
from transvisdrone.data.readers import ImageSequenceReader, VideoFileReader
from transvisdrone.errors import DataError


def _write_video(
    path: Path, frames: int, grey: bool = False, size: tuple[int, int] = (64, 48)
) -> list[np.ndarray]:
    """A video whose frame i carries i in its pixels (so frames can be told apart after decoding);
    `.avi` is written lossless (FFV1), `.mp4` lossy (mp4v)."""
    codec = "FFV1" if path.suffix == ".avi" else "mp4v"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), 30.0, size)
    written = []
    for i in range(frames):
        frame = np.full((size[1], size[0], 3), (i * 9) % 250, np.uint8)
        if not grey:
            frame[..., 2] = 255 - frame[..., 0]
        writer.write(frame)
        written.append(frame)
    writer.release()
    return written


def _decoded(path: Path) -> list[np.ndarray]:
    cap, out = cv2.VideoCapture(str(path)), []
    while True:
        ok, frame = cap.read()
        if not ok:
            return out
        out.append(frame)


def test_cache_gives_exact_decoded_frames_random_access(tmp_path: Path, cache_dir: str) -> None:
    path = tmp_path / "v.mp4"
    _write_video(path, 20)
    truth = _decoded(path)  # lossy: compare with what OpenCV decodes
    reader = VideoFileReader(path, cache_dir)
    assert (reader.num_frames, reader.frame_size, reader.fps) == (len(truth), (48, 64), 30.0)
    for i in (13, 2, 19, 0, 7):
        assert np.array_equal(reader.frame(i), truth[i])
    on_the_fly = VideoFileReader(path, None, recent=4)
    for i in (5, 6, 3, 19, 0):
        assert np.array_equal(on_the_fly.frame(i), truth[i])
    assert on_the_fly.num_frames == len(truth)
    on_the_fly.release()  # drops the decoder and the recent frames; reading goes on from a fresh decoder
    assert np.array_equal(on_the_fly.frame(7), truth[7]) and np.array_equal(reader.frame(7), truth[7])
    reader.release()
    assert np.array_equal(reader.frame(13), truth[13])


def test_grey_video_cached_as_one_channel_and_read_as_three(tmp_path: Path, cache_dir: str) -> None:
    path = tmp_path / "grey.avi"
    written = _write_video(path, 6, grey=True)
    reader = VideoFileReader(path, cache_dir)
    assert np.array_equal(reader.frame(3), written[3])
    assert (cache_folder(Path(cache_dir), path) / "frames.u8").stat().st_size == 6 * 48 * 64
    late_colour = tmp_path / "late.avi"
    written = _write_video(late_colour, 1, grey=True) + _write_video(tmp_path / "c.avi", 3)
    writer = cv2.VideoWriter(str(late_colour), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (64, 48))
    for frame in written:
        writer.write(frame)
    writer.release()
    reader = VideoFileReader(late_colour, cache_dir)  # grey first frame, colour later: cached as colour
    assert all(np.array_equal(reader.frame(i), f) for i, f in enumerate(written))


def test_cache_rebuilt_when_source_changes(tmp_path: Path, cache_dir: str) -> None:
    path = tmp_path / "v.mp4"
    _write_video(path, 8)
    assert VideoFileReader(path, cache_dir).num_frames == 8
    meta = cache_folder(Path(cache_dir), path) / "meta.json"
    built = meta.stat().st_mtime_ns
    assert VideoFileReader(path, cache_dir).num_frames == 8 and meta.stat().st_mtime_ns == built  # reused
    _write_video(path, 12)
    os.utime(path, ns=(built + 10**9, built + 10**9))
    reader = VideoFileReader(path, cache_dir)
    assert reader.num_frames == 12 and np.array_equal(reader.frame(11), _decoded(path)[11])


def test_reader_survives_pickling_after_use(tmp_path: Path, cache_dir: str) -> None:
    import pickle

    path = tmp_path / "v.mp4"
    _write_video(path, 5)
    reader = VideoFileReader(path, cache_dir)
    first = reader.frame(4)
    assert np.array_equal(pickle.loads(pickle.dumps(reader)).frame(4), first)


def test_corrupt_truncated_and_out_of_range(tmp_path: Path, cache_dir: str) -> None:
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(os.urandom(5000))
    with pytest.raises(DataError, match="junk.mp4: cannot open video"):
        VideoFileReader(junk, cache_dir).frame(0)
    good = tmp_path / "good.mp4"
    _write_video(good, 30, size=(160, 128))
    cut = tmp_path / "cut.mp4"  # mp4v writes its index last: a cut file cannot be opened
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(DataError, match="cut.mp4: cannot open video"):
        VideoFileReader(cut, cache_dir).frame(0)
    avi = tmp_path / "good.avi"
    _write_video(avi, 30, size=(160, 128))
    cut = tmp_path / "cut.avi"  # header first: opens, but the stream ends early
    cut.write_bytes(avi.read_bytes()[: avi.stat().st_size // 2])
    with pytest.raises(
        DataError, match=r"cut.avi: decoded only \d+ of the 30 frames .* \(truncated video\?\)"
    ):
        VideoFileReader(cut, cache_dir).frame(0)
    with pytest.raises(DataError, match="video file not found"):
        VideoFileReader(tmp_path / "absent.mp4", cache_dir).frame(0)
    with pytest.raises(DataError, match=r"frame 30 is beyond the video \(30 frames"):
        VideoFileReader(good, cache_dir).frame(30)


def test_full_disk_while_caching_is_an_error_naming_the_video(
    tmp_path: Path, cache_dir: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    video = tmp_path / "big.mp4"
    _write_video(video, 5)

    def no_space(*args: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(cache, "_decode", no_space)
    with pytest.raises(DataError, match=r"big.mp4: cannot write its decoded-frame cache .*: No space left"):
        VideoFileReader(video, cache_dir).frame(0)
    assert not list(Path(cache_dir).glob("big-*/frames.u8*"))  # no half-written entry left


def test_frame_folder_sorted_by_frame_number(tmp_path: Path) -> None:
    folder = tmp_path / "clip"
    folder.mkdir()
    for n in (10, 2, 1):
        cv2.imwrite(str(folder / f"frame_{n}.png"), np.full((6, 8), n, np.uint8))  # grey png
    (folder / "notes.txt").write_text("not a frame")
    reader = ImageSequenceReader.from_folder(folder)
    assert [p.name for p in reader.paths] == ["frame_1.png", "frame_2.png", "frame_10.png"]
    assert reader.frame(2).shape == (6, 8, 3) and reader.frame(2)[0, 0, 1] == 10
    (folder / "frame_2.png").write_bytes(b"broken")
    with pytest.raises(DataError, match="frame_2.png: cannot read image \\(frame 1 of clip"):
        reader.frame(1)
    with pytest.raises(DataError, match="no image files"):
        ImageSequenceReader.from_folder(tmp_path / "clip" / ".." / "clip" / "..")
