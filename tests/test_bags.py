"""ROS bags as inputs: ROS 1 and rosbag2 written here, read back pixel for pixel."""

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags")

from rosbags.typesys import Stores, get_typestore  # noqa: E402

from vsvision.errors import InputError  # noqa: E402
from vsvision.vision.bags import iter_bag  # noqa: E402

TS = get_typestore(Stores.ROS2_HUMBLE)
Image = TS.types["sensor_msgs/msg/Image"]
Compressed = TS.types["sensor_msgs/msg/CompressedImage"]
Header = TS.types["std_msgs/msg/Header"]
Time = TS.types["builtin_interfaces/msg/Time"]


def _grey(k: int) -> np.ndarray:
    g = np.random.default_rng(k).integers(0, 255, (24, 40)).astype(np.uint8)
    return g


def _image_msg(g: np.ndarray, enc: str, stamp_s: float, pad: int = 0, big: bool = False):
    import cv2

    if enc == "mono16":
        px = (g.astype(np.uint16) * 257)
        raw = px.astype(">u2" if big else "<u2").tobytes()
        row = g.shape[1] * 2
    elif enc in ("rgb8", "bgr8"):
        bgr = cv2.cvtColor(g, cv2.COLOR_GRAY2BGR)
        px = bgr[:, :, ::-1] if enc == "rgb8" else bgr
        raw, row = np.ascontiguousarray(px).tobytes(), g.shape[1] * 3
    else:
        raw, row = g.tobytes(), g.shape[1]
    rows = np.frombuffer(raw, np.uint8).reshape(g.shape[0], row)
    padded = np.concatenate([rows, np.full((g.shape[0], pad), 7, np.uint8)], axis=1)
    sec = int(stamp_s)
    header = Header(stamp=Time(sec=sec, nanosec=int(round((stamp_s - sec) * 1e9))),
                    frame_id="cam")
    return Image(header=header, height=g.shape[0], width=g.shape[1], encoding=enc,
                 is_bigendian=int(big), step=row + pad, data=padded.ravel())


def _compressed_msg(g: np.ndarray, fmt: str, stamp_s: float):
    import cv2

    ok, buf = cv2.imencode(f".{fmt}", g)
    assert ok
    sec = int(stamp_s)
    header = Header(stamp=Time(sec=sec, nanosec=int(round((stamp_s - sec) * 1e9))),
                    frame_id="cam")
    return Compressed(header=header, format=fmt, data=np.frombuffer(buf.tobytes(), np.uint8))


def _write(path, version, msgs, topic="/camera/image", msgtype="sensor_msgs/msg/Image"):
    if version == 1:
        from rosbags.rosbag1 import Writer

        ser = TS.serialize_ros1
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import Writer

        ser = TS.serialize_cdr
        writer = Writer(path, version=9)
    with writer:
        conn = writer.add_connection(topic, msgtype, typestore=TS)
        for k, m in enumerate(msgs):
            writer.write(conn, 1_000_000_000 + k * 40_000_000, ser(m, msgtype))
    return path


@pytest.mark.parametrize("version", [1, 2])
@pytest.mark.parametrize("enc, pad, big", [("mono8", 0, False), ("mono8", 8, False),
                                           ("mono16", 0, False), ("mono16", 4, True),
                                           ("rgb8", 0, False), ("bgr8", 2, False)])
def test_image_messages_pixel_for_pixel(tmp_path, version, enc, pad, big):
    import cv2

    frames = [_grey(k) for k in range(3)]
    path = tmp_path / ("b.bag" if version == 1 else "b2")
    _write(path, version, [_image_msg(g, enc, 5.0 + 0.04 * k, pad, big)
                           for k, g in enumerate(frames)])
    got = list(iter_bag(path))
    assert [round(t, 6) for _, _, t in got] == [5.0, 5.04, 5.08]
    for (_, img, _), g in zip(got, frames, strict=True):
        if enc == "mono16":
            np.testing.assert_array_equal(img, g.astype(np.uint16) * 257)
        elif enc in ("rgb8", "bgr8"):
            np.testing.assert_array_equal(img, cv2.cvtColor(cv2.cvtColor(
                g, cv2.COLOR_GRAY2BGR), cv2.COLOR_BGR2GRAY))
        else:
            np.testing.assert_array_equal(img, g)


@pytest.mark.parametrize("fmt", ["png", "jpg"])
def test_compressed_images_and_zero_stamps(tmp_path, fmt, capsys):
    frames = [_grey(k) for k in range(2)]
    path = _write(tmp_path / "c.bag", 1, [_compressed_msg(g, fmt, 0.0) for g in frames],
                  msgtype="sensor_msgs/msg/CompressedImage")
    got = list(iter_bag(path))
    assert "receive time is used" in capsys.readouterr().err
    assert [round(t, 3) for _, _, t in got] == [1.0, 1.04]          # the receive times
    if fmt == "png":
        np.testing.assert_array_equal(got[0][1], frames[0])
    else:
        assert np.abs(got[0][1].astype(int) - frames[0]).mean() < 40


def test_bad_bags_are_one_line(tmp_path):
    (tmp_path / "junk.bag").write_bytes(b"not a bag")
    with pytest.raises(InputError, match="not a readable ROS bag"):
        list(iter_bag(tmp_path / "junk.bag"))
    Str = TS.types["std_msgs/msg/String"]
    path = _write(tmp_path / "s.bag", 1, [Str(data="x")], topic="/chatter",
                  msgtype="std_msgs/msg/String")
    with pytest.raises(InputError, match="no image topic"):
        list(iter_bag(path))
    bad = _image_msg(_grey(0), "mono8", 1.0)
    bad.encoding = "yuv422"
    path = _write(tmp_path / "e.bag", 1, [bad])
    with pytest.raises(InputError, match="encoding 'yuv422' not supported"):
        list(iter_bag(path))


def test_extract_reads_a_bag_with_its_stamps(tmp_path):
    """The CLI: a rosbag2 of rendered fields, t_s from the headers."""
    import subprocess
    import sys

    import cv2

    from vsvision.resources import resource

    fs = sorted(resource("data", "sample").glob("f*_even.png"))[:3]
    frames = [cv2.imread(str(f), cv2.IMREAD_UNCHANGED) for f in fs]
    path = _write(tmp_path / "r2", 2, [_image_msg(g, "mono8", 10.0 + 0.04 * k)
                                      for k, g in enumerate(frames)])
    out = tmp_path / "x.csv"
    r = subprocess.run([sys.executable, "-m", "vsvision", "extract", str(path), "--out",
                        str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = out.read_text().splitlines()[1:]
    assert {row.split(",")[2] for row in rows} == {"10.000000", "10.040000", "10.080000"}
    assert sum(",ok" in row for row in rows) >= 12
