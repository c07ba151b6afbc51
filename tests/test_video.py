"""``--video``: frames with measured and reference features drawn."""

import numpy as np

from vsvision.app.video import video_frames, write_video
from vsvision.files.experiment import load_experiment
from vsvision.servo.loop import run_loop
from vsvision.servo.plants import make_plant
from vsvision.servo.setup import build_setup


def test_video_frames_and_file(tmp_path):
    import cv2

    cfg, path = load_experiment("helix", {"timing.duration_s": 0.4})
    setup = build_setup(cfg, path)
    log = run_loop(setup, make_plant(setup, "analytic", np.random.default_rng(0)),
                   progress=False)
    frames = list(video_frames(log, (512, 256)))
    assert len(frames) == log.n and frames[0].shape == (512, 512, 3)
    # reference crosses in red, measured circles in green, around LED 0
    f = frames[-1]
    u, v = np.rint(log.s_ref[-1, 0]).astype(int)
    patch = f[2 * v - 8:2 * v + 9, u - 8:u + 9]
    assert (patch[..., 2] > 200).any() and (patch[..., 1] > 200).any()
    out = write_video(log, tmp_path, (512, 256), 25.0)
    assert out.exists() and out.stat().st_size > 1000
    if out.suffix == ".mp4":
        cap = cv2.VideoCapture(str(out))
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == log.n


def test_video_of_a_rendered_run_is_full_fidelity_and_changes_nothing(tmp_path):
    """In fast mode the video's frames are rendered again at full fidelity (the cube's face,
    not grey patches on black), with noise of their own: the run's log is the same as without
    a video; only the features with a weight are drawn; the file has the outputs' mode."""
    import json
    import os

    from vsvision.app.run import run_experiment

    ov = {"timing.duration_s": 0.4}
    a = run_experiment("helix", tmp_path / "a", "pybullet", 0, ov, video=True, figures=False,
                       progress=False)
    b = run_experiment("helix", tmp_path / "b", "pybullet", 0, ov, video=False, figures=False,
                       progress=False)
    np.testing.assert_array_equal(a.log.T, b.log.T)
    assert json.loads((tmp_path / "a" / "metrics.json").read_text())["image_rms_px"] == \
        json.loads((tmp_path / "b" / "metrics.json").read_text())["image_rms_px"]
    img = a.log.images[-1]
    assert (img > 20).mean() > 0.1                    # the face, not patches around the LEDs
    frame = next(iter(video_frames(a.log, (512, 256))))
    unused = np.flatnonzero(a.log.weights[0] == 0)
    for i in unused:                                   # hidden LEDs: no reference cross drawn
        r = a.log.s_ref[0, i]
        if np.isfinite(r).all() and 10 < r[0] < 500 and 10 < r[1] < 245:
            u, v = int(round(r[0])), int(round(2 * r[1]))
            patch = frame[v - 4:v + 5, u - 4:u + 5]
            assert not ((patch[..., 2] > 200) & (patch[..., 1] < 80)).any()
    video = next(p for p in (tmp_path / "a").iterdir() if p.stem == "video")
    umask = os.umask(0)
    os.umask(umask)
    assert video.stat().st_mode & 0o777 == 0o666 & ~umask
