"""Frame sources for `detect`: video files, frame folders and globs, live sources, clear errors."""

import time

import cv2
import numpy as np
import pytest

from transvisdrone.errors import DataError
from transvisdrone.stream.sources import ArraySource, ImageFilesSource, LiveSource, VideoFileSource, open_source


def write_video(path, count: int = 12, size=(64, 48)) -> list[np.ndarray]:
    """An mp4 whose frame i is a uniform grey level 10 * (i % 25) (survives lossy coding); returns the frames."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, size)
    frames = [np.full((size[1], size[0], 3), 10 * (i % 25), np.uint8) for i in range(count)]
    for frame in frames:
        writer.write(frame)
    writer.release()
    return frames


def test_video_file_yields_every_frame_in_order(tmp_path):
    write_video(tmp_path / "clip.mp4")
    with open_source(tmp_path / "clip.mp4") as source:
        assert isinstance(source, VideoFileSource) and source.name == "clip" and source.fps == 25.0
        frames = list(source)
    assert [f.index for f in frames] == list(range(12))
    assert [round(float(f.image.mean()) / 10) for f in frames] == list(range(12))
    assert frames[3].name == "clip_000003"


def test_frame_folder_and_glob_sort_by_frame_number(tmp_path):
    folder = tmp_path / "seq"
    folder.mkdir()
    for i in (10, 2, 1):
        cv2.imwrite(str(folder / f"img_{i}.png"), np.full((8, 8), i, np.uint8))  # grey on disk
    for source in (open_source(folder), open_source(str(folder / "*.png"))):
        assert isinstance(source, ImageFilesSource)
        frames = list(source)
        assert [f.name for f in frames] == ["img_1.png", "img_2.png", "img_10.png"]
        assert frames[0].image.shape == (8, 8, 3)


def test_arrays_and_grey_frames(tmp_path):
    frames = list(open_source([np.zeros((4, 6), np.uint8), np.ones((4, 6, 3), np.uint8)]))
    assert isinstance(open_source([]), ArraySource)
    assert [f.image.shape for f in frames] == [(4, 6, 3), (4, 6, 3)]


def test_live_source_keeps_the_latest_frame_and_ends_with_the_stream(tmp_path):
    write_video(tmp_path / "live.mp4", count=40)
    source = LiveSource(str(tmp_path / "live.mp4"), "live", timeout_s=0.5)
    seen = []
    for frame in source:
        seen.append(frame.index)
        if len(seen) == 1:
            time.sleep(0.3)  # a slow consumer: the reader drops what it cannot deliver
    source.close()
    assert seen == sorted(seen) and seen[-1] <= 39
    assert len(seen) + source.dropped == 40 and source.dropped > 0


@pytest.mark.parametrize("spec,match", [("missing.mp4", "no such file"), ("nothing/*.png", "matches no file"),
                                        ("notes.txt", "not a video")])
def test_bad_sources_name_the_problem(tmp_path, spec, match):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(DataError, match=match):
        open_source(str(tmp_path / spec))


def test_camera_that_does_not_open_is_a_data_error():
    with pytest.raises(DataError, match="cannot open camera"):
        LiveSource(97, "camera97")


def _messy_folder(tmp_path):
    """frame_0 .. frame_12 (frame_9 as webp with a space in its name), a stray `broken.png`, a notes file, and
    a corrupt frame_13.png."""
    folder = tmp_path / "messy"
    folder.mkdir()
    for i in range(13):
        name = "frame 9.webp" if i == 9 else f"frame_{i}.png"
        cv2.imwrite(str(folder / name), np.full((8, 8, 3), i, np.uint8))
    cv2.imwrite(str(folder / "broken.png"), np.zeros((8, 8, 3), np.uint8))
    (folder / "notes.txt").write_text("x")
    (folder / "frame_13.png").write_bytes(b"\x89PNG not really")
    return folder


def test_a_frame_folder_names_what_it_skips_and_stops_or_skips_an_unreadable_frame(tmp_path, capsys):
    folder = _messy_folder(tmp_path)
    source = open_source(folder)
    err = capsys.readouterr().err
    assert "skipped 2 of 16 files: broken.png (no frame number in its name), notes.txt (not an image" in err
    assert source.num_frames == 14
    with pytest.raises(DataError, match=r"frame_13.png: cannot read image .*--on-bad-frame skip"):
        list(source)
    skipping = open_source(folder, on_bad_frame="skip")
    seen = [f.name for f in skipping]
    assert seen == [f"frame_{i}.png" if i != 9 else "frame 9.webp" for i in range(13)]
    assert skipping.unreadable == ("frame_13.png",)
    assert "WARNING skipped" in capsys.readouterr().err


def test_images_without_any_frame_number_keep_their_name_order(tmp_path):
    for name in ("b.png", "a.png"):
        cv2.imwrite(str(tmp_path / name), np.zeros((8, 8, 3), np.uint8))
    assert [f.name for f in open_source(tmp_path)] == ["a.png", "b.png"]
    assert [f.name for f in open_source(tmp_path / "b.png")] == ["b.png"]
