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
