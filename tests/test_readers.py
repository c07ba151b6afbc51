import cv2
import numpy as np
import pytest

from vsvision.errors import InputError
from vsvision.vision.readers import count_images, iter_images, read_image


def write(path, img):
    assert cv2.imwrite(str(path), img)
    return path


def test_folder_of_mixed_formats(tmp_path, rng):
    img = rng.integers(0, 255, (16, 24), dtype=np.uint8)
    write(tmp_path / "a.png", img)
    write(tmp_path / "b.tif", (img.astype(np.uint16) * 256))
    write(tmp_path / "c.png", cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    write(tmp_path / "d.jpg", img)
    (tmp_path / "notes.txt").write_text("ignored")
    out = list(iter_images([tmp_path]))
    assert [s.split("/")[-1] for s, _ in out] == ["a.png", "b.tif", "c.png", "d.jpg"]
    assert (out[0][1] == img).all()
    assert out[1][1].dtype == np.uint16 and (out[1][1] == img.astype(np.uint16) * 256).all()
    assert out[2][1].ndim == 2 and np.abs(out[2][1].astype(int) - img).max() <= 1
    assert count_images([tmp_path]) == 4


def test_folder_frames_numbered_without_leading_zeros_keep_their_order(tmp_path):
    for k in (1, 2, 9, 10, 11, 100):
        write(tmp_path / f"frame{k}.pgm", np.full((4, 5), k, np.uint8))
    write(tmp_path / "frame_b.png", np.zeros((4, 5), np.uint8))
    out = list(iter_images([tmp_path]))
    names = [s.split("/")[-1] for s, _ in out]
    assert names == ["frame1.pgm", "frame2.pgm", "frame9.pgm", "frame10.pgm", "frame11.pgm",
                     "frame100.pgm", "frame_b.png"]
    assert [int(img[0, 0]) for _, img in out[:6]] == [1, 2, 9, 10, 11, 100]


def test_stacks(tmp_path, rng):
    stack = rng.integers(0, 255, (3, 8, 10), dtype=np.uint8)
    np.save(tmp_path / "s.npy", stack)
    np.savez(tmp_path / "s.npz", frames=stack)
    assert len(list(iter_images([tmp_path / "s.npy", tmp_path / "s.npz"]))) == 6
    assert count_images([tmp_path / "s.npy"]) == 3
    np.save(tmp_path / "bad.npy", np.zeros((2, 2, 2, 2)))
    with pytest.raises(InputError, match="bad.npy"):
        list(iter_images([tmp_path / "bad.npy"]))


def test_video(tmp_path, rng):
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (32, 16), isColor=False)
    assert w.isOpened()
    for _ in range(4):
        w.write(rng.integers(0, 255, (16, 32), dtype=np.uint8))
    w.release()
    frames = list(iter_images([path]))
    assert len(frames) == 4 and frames[0][1].shape == (16, 32)
    (tmp_path / "broken.mp4").write_bytes(b"not a video")
    with pytest.raises(InputError, match="broken.mp4"):
        list(iter_images([tmp_path / "broken.mp4"]))


def test_bad_inputs(tmp_path, rng):
    with pytest.raises(InputError, match="no such file"):
        list(iter_images([tmp_path / "nope"]))
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="holds no images"):
        list(iter_images([tmp_path / "empty"]))
    img = rng.integers(0, 255, (16, 24), dtype=np.uint8)
    good = write(tmp_path / "good.png", img)
    data = good.read_bytes()
    (tmp_path / "trunc.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="trunc.png"):
        read_image(tmp_path / "trunc.png")
    (tmp_path / "junk.png").write_bytes(b"\x00" * 100)
    with pytest.raises(InputError, match="junk.png"):
        read_image(tmp_path / "junk.png")
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    write(mixed / "a.png", img)
    write(mixed / "b.png", img[:8])
    got = []
    with pytest.raises(InputError, match="b.png: image size 24x8 differs"):
        for item in iter_images([mixed]):
            got.append(item)
    assert len(got) == 1


def test_float_images_in_unit_range_are_read_as_fractions_of_8_bits(tmp_path):
    """A float stack in [0, 1] (its first image with a pixel above 0 decides, for the whole
    stack) reads × 255, so that grey-level settings (a spot's least contrast) mean the same;
    one in 0–255 reads as it is; a float TIFF in [0, 1] too."""
    rng = np.random.default_rng(0)
    frames = rng.uniform(0, 1, (3, 20, 30)).astype(np.float32)
    frames[0] = 0.0                                   # a black first image decides nothing
    np.save(tmp_path / "unit.npy", frames)
    got = [img for _, img in iter_images([tmp_path / "unit.npy"])]
    assert np.allclose(got[1], frames[1] * 255) and np.allclose(got[2], frames[2] * 255)
    np.save(tmp_path / "raw.npy", frames * 200)
    got = [img for _, img in iter_images([tmp_path / "raw.npy"])]
    assert np.allclose(got[1], frames[1] * 200)
    cv2.imwrite(str(tmp_path / "unit.tiff"), frames[1])
    (_, img), = iter_images([tmp_path / "unit.tiff"])
    assert img.dtype == np.float32 and np.allclose(img, frames[1] * 255)
