"""Speed benchmarks (``vsvision bench``): medians of repeated calls on fixed inputs.

A benchmark measures; it never asserts. Results depend on the machine: run it where you compare.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import numpy as np


def median_time(fn: Callable[[], object], repeat: int, rounds: int = 7) -> float:
    """Median over ``rounds`` of the mean time of ``repeat`` calls of ``fn``, in seconds."""
    fn()
    per: list[float] = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        per.append((time.perf_counter() - t0) / repeat)
    return float(np.median(per))


def _vision(repeat: int) -> Iterator[tuple[str, float]]:
    import tempfile
    from pathlib import Path

    from ..files.camera import default_camera
    from ..files.target import load_cube
    from ..vision.detect import detect
    from ..vision.extract import extract
    from ..vision.label import LedLabeller
    from ..vision.synthetic import draw_spots, random_layout
    from ..vision.track import track_windows

    rng = np.random.default_rng(0)
    centers = random_layout(rng, 8, (256, 512), 30)
    img = draw_spots((256, 512), centers, [(3.0, 2.0)] * 8, 220, 0, 2.0, rng)
    yield "detect 8 LEDs, whole 512x256 field", median_time(lambda: detect(img), repeat)
    cam, cube = default_camera(), load_cube()
    from ..geometry import invert_pose
    from ..vision.synthetic import render_cube_view

    view, _, _ = render_cube_view(cam, cube, invert_pose(cube.nominal_view("front")), rng)
    lab = LedLabeller(cam, cube)
    lab.update(detect(view).uv)

    def detect_label() -> None:
        b = detect(view)
        lab.update(b.uv)

    yield "detect + label from prediction (Hungarian) 4 LEDs", median_time(detect_label, repeat)
    lab8 = LedLabeller(cam, cube)
    pred8 = centers + 0.3

    def detect_label8() -> None:
        b = detect(img)
        lab8.predicted = pred8          # the 8 spots' predicted positions, every frame
        lab8.update(b.uv)

    yield "detect + label from prediction (Hungarian) 8 LEDs", median_time(detect_label8, repeat)

    def detect_cold() -> None:
        b = detect(view)
        lab.reset()
        lab.update(b.uv)

    yield "detect + cold-start label (pose-checked) 4 LEDs", median_time(detect_cold, repeat)
    pred = centers + 0.4
    yield "window tracking of 8 LEDs", median_time(
        lambda: track_windows(img, pred, noise_sigma=1.5), repeat)
    with tempfile.TemporaryDirectory() as tmp:
        stack = np.stack([view] * 200)
        np.save(Path(tmp) / "s.npy", stack)
        n = max(1, repeat // 400)
        t = median_time(lambda: extract([Path(tmp) / "s.npy"], Path(tmp) / "o.csv", cam, cube,
                                        progress=False), n, rounds=3)
        yield "vsvision extract on a .npy stack, per field", t / 200


def _targets(repeat: int) -> Iterator[str]:
    """Any target in clutter: point tracking, acquisition, ``extract`` per field."""
    import contextlib
    import io
    import tempfile
    from pathlib import Path

    from ..camera import CameraIntrinsics
    from ..files.camera import default_camera
    from ..files.target import load_target, parse_target
    from ..resources import resource
    from ..vision.acquire import acquire_planar
    from ..vision.candidates import find_candidates
    from ..vision.extract import extract
    from ..vision.point_pipeline import PointPipeline
    from ..vision.points import PointTracker
    from ..vision.synthetic import draw_spots, lab_wall, planar_sequence, random_layout

    rng = np.random.default_rng(0)
    # 8 field-sized LEDs (3x2 px) of a planar 8-point target, tracked in place
    grid = np.array([[x, y, 0.0] for y in (-0.05, 0.05) for x in (-0.15, -0.05, 0.05, 0.15)])
    doc = {"name": "board", "points": [{"id": i, "xyz_m": p.tolist(),
                                         "normals": [[0.0, 0.0, -1.0]]}
                                        for i, p in enumerate(grid)]}
    board = parse_target(doc, "board")
    uv = np.c_[256 + grid[:, 0] * 1000, 128 + grid[:, 1] * 700]
    img = draw_spots((256, 512), uv, (3.0, 2.0), 220, 0, 2.0, rng)
    tr = PointTracker(board)
    tr.start(img, uv)
    tr.step(img, 2.0)
    yield f"{'point tracking, 8 field LEDs (3x2 px)':48s} " \
          f"{median_time(lambda: tr.step(img, 2.0), repeat) * 1e6:9.1f} us"
    plate = load_target(resource("sim", "targets/dot_plate.toml"))
    cam = CameraIntrinsics(fx=450.0, fy=450.0, u0=191.5, v0=143.5, width=384, height=288)
    wall = lab_wall(rng, n_windows=6, n_spots=500)
    frames = [f[1] for f in planar_sequence(plate, cam, rng, 180, "sweep", wall)]
    tr4 = PointTracker(plate)
    seq = list(planar_sequence(plate, cam, np.random.default_rng(1), 2, "still", wall))
    tr4.start(seq[0][1], seq[0][2])
    tr4.step(seq[1][1], 1.5)
    yield f"{'point tracking, 4 dots in clutter (384x288)':48s} " \
          f"{median_time(lambda: tr4.step(seq[1][1], 1.5), repeat) * 1e6:9.1f} us"
    # tracked frames of the plate's sweep in clutter: their spread (a whole-field search, the
    # frames it runs on, is the acquisition's, timed below); each frame's time is its best of
    # three runs of the sequence (the same work each run: a busy machine's pauses are not the
    # tracker's)
    runs = []
    for _ in range(3):
        pipe = PointPipeline(plate, cam)
        per = []
        for f in frames:
            before = pipe.n_searches
            t0 = time.perf_counter()
            pipe.process(f)
            dt = time.perf_counter() - t0
            per.append(dt if pipe.n_searches == before else np.nan)
        runs.append(per[1:])
    per = np.nanmin(np.array(runs), axis=0)
    per = per[np.isfinite(per)] * 1e6
    yield (f"tracked frames, 4-dot plate sweep in clutter ({len(per)} frames, each its best "
           f"of 3 runs): median {np.median(per):.1f} us, p99 {np.percentile(per, 99):.1f} us "
           f"({np.percentile(per, 99) / np.median(per):.1f}x the median)")
    busy = lab_wall(np.random.default_rng(7), n_windows=6, n_spots=600)
    crowded = [f[1] for f in planar_sequence(plate, cam, np.random.default_rng(8), 41,
                                             "sweep", busy)]
    for label, seq_, k in (("", frames[:60], None), ("busy wall, ", crowded, None),
                           ("busy wall, with intrinsics, ", crowded, cam)):
        times, search, counts = [], [], []
        for f in seq_:
            t0 = time.perf_counter()
            c = find_candidates(f, "bright")
            t1 = time.perf_counter()
            acquire_planar(c, plate, k, image=f)
            times.append(time.perf_counter() - t0)
            search.append(time.perf_counter() - t1)
            counts.append(len(c))
        t, ts = np.array(times[1:]) * 1e6, np.array(search[1:]) * 1e6
        yield (f"acquisition in clutter ({label}{min(counts)}-{max(counts)} candidate blobs, "
               f"{len(t)} fields): median {np.median(t):.0f} us (the search alone "
               f"{np.median(ts):.0f} us), p99 {np.percentile(t, 99):.0f} us, "
               f"max {t.max():.0f} us")
    with tempfile.TemporaryDirectory() as tmp:
        blobs = [draw_spots((256, 512), random_layout(rng, 8, (256, 512), 30), 4.0, 220, 0,
                            2.0, rng) for _ in range(200)]
        cases = [("non-cube blob images (cube default)", blobs, None),
                 ("non-cube blob images, --target none", blobs, "none"),
                 ("4-dot plate in clutter (384x288)", frames, plate)]
        for name, imgs, tgt in cases:
            np.save(Path(tmp) / "s.npy", np.stack(imgs))
            n = len(imgs)
            # (no cube in the blob images: extract's warning each round is not the bench's)
            with contextlib.redirect_stderr(io.StringIO()):
                t = median_time(lambda tgt=tgt: extract([Path(tmp) / "s.npy"],
                                                        Path(tmp) / "o.csv", default_camera(),
                                                        progress=False, target=tgt),
                                1, rounds=3)
            yield f"{'extract .npy, ' + name + ', per field':60s} {t / n * 1e6:9.1f} us"


def _sim(repeat: int) -> Iterator[tuple[str, float]]:
    from ..files.experiment import load_experiment
    from ..servo.setup import build_setup

    cfg, path = load_experiment("helix")
    setup = build_setup(cfg, path)
    world = setup.make_world(np.random.default_rng(0))
    n = max(3, repeat // 100)
    try:
        world.fast = False
        yield "render full-fidelity 512x256 field, helix start", median_time(
            lambda: world.render_field("even"), n, rounds=5)
        world.fast = True
        yield "render fast mode (regions of interest)", median_time(
            lambda: world.render_field("even"), n, rounds=5)
        screw = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
        yield "plant step of 40 ms (8 substeps)", median_time(
            lambda: world.step(screw, 0.04), n, rounds=5)
    finally:
        world.close()


def loop_speed(rounds: int = 5) -> Iterator[str]:
    """Closed-loop speed on the helix (10 s of motion at 25 Hz): the loop alone (``wall_s``),
    the loop with its plan (reference, weights, L̂⁺ along the run), and for the rendered mode
    the whole ``run`` (figures and outputs included); medians of ``rounds`` runs, as multiples
    of real time. Peers for scale (same machine kind): Corke's toolbox ~150 µs per IBVS step
    without rendering, ViSP's ``computeControlLaw`` ~6.4 µs."""
    import tempfile

    from ..files.experiment import load_experiment
    from ..servo.loop import run_loop
    from ..servo.plants import make_plant
    from ..servo.setup import build_setup

    cfg, path = load_experiment("helix")
    setup = build_setup(cfg, path)
    sim_s = setup.n_frames() * cfg.timing.frame_period_s
    for renderer, n in (("analytic", rounds * 4), ("pybullet", rounds)):
        plant = make_plant(setup, renderer, np.random.default_rng(0))
        loop, total = [], []
        try:
            for _ in range(n):
                t0 = time.perf_counter()
                log = run_loop(setup, plant, progress=False)
                total.append(time.perf_counter() - t0)
                loop.append(log.wall_s)
        finally:
            plant.close()
        lm, tm = float(np.median(loop)), float(np.median(total))
        yield (f"helix loop, {renderer:8s} {lm * 1e3:8.1f} ms = {sim_s / lm:6.0f}x real time "
               f"({lm / log.n * 1e6:.0f} us/step); with its plan {tm * 1e3:.1f} ms = "
               f"{sim_s / tm:.0f}x")
    with tempfile.TemporaryDirectory() as tmp:
        import subprocess
        import sys

        cmd = []
        for _ in range(max(1, rounds // 2)):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "vsvision", "run", "helix", "--out", tmp],
                           check=True, capture_output=True)
            cmd.append(time.perf_counter() - t0)
        c = float(np.median(cmd))
        yield (f"vsvision run helix (new process, pybullet, figures, outputs) {c:.2f} s = "
               f"{sim_s / c:.1f}x real time")


def batch_speed(runs: int = 4000, workers: int | None = None) -> Iterator[str]:
    """Run-steps per second of the vectorised analytic path (:mod:`vsvision.studies.batch`)
    on the helix, its ``runs`` split over the machine's cores: stepping alone, and end to end
    (processes, plans, noise draws, metrics). Corke's toolbox: ~7·10³ IBVS steps per second."""
    from ..studies.batch import run_batch_parallel

    ov = {"controller.intrinsics": "camera.toml", "controller.reference_anchor": "model"}
    seeds = np.arange(runs)
    _, t = run_batch_parallel("helix", ov, seeds, np.full((runs, 2), 0.05), workers=workers)
    yield (f"batch path, {runs} helix runs x 251 steps: stepping "
           f"{t['run_steps'] / t['step_s'] / 1e6:.2f}e6 run-steps/s, end to end "
           f"{t['run_steps'] / t['wall_s'] / 1e6:.2f}e6 run-steps/s ({t['wall_s']:.1f} s)")


def centroid_accuracy(n_fields: int = 100, seed: int = 1) -> Iterator[str]:
    """Centroid error of whole-field detection on synthetic fields of 8 anti-aliased spots
    (peak 220 on black, Gaussian noise σ = 2 grey levels): RMS and max distance, px."""
    from ..vision.detect import detect
    from ..vision.synthetic import draw_spots, random_layout

    rng = np.random.default_rng(seed)
    for name, radii in (("discs r = 3 px", 3.0), ("field ellipses 3x2 px", (3.0, 2.0))):
        errs = []
        for _ in range(n_fields):
            truth = random_layout(rng, 8, (256, 512), 30)
            blobs = detect(draw_spots((256, 512), truth, radii, 220, 0, 2.0, rng))
            d = np.linalg.norm(blobs.uv[:, None] - truth[None], axis=2)
            errs.extend(d.min(axis=1))
        e = np.array(errs)
        yield (f"centroid error, {name:22s} RMS {np.sqrt(np.mean(e**2)):.4f} px, "
               f"max {e.max():.4f} px ({len(e)} spots)")


def robustness(n_frames: int = 80, seed: int = 3) -> Iterator[str]:
    """The 4-dot plate's sweep in clutter (384×288, ~15 px per frame) under what real cameras
    do (:func:`.synthetic.camera_effect`), with a bright-rimmed plate, dark dots on a white
    plate, flickering light, a shadow edge sweeping the plate, a dark bar passing in front of it
    (dots partly covered), and an 8-LED board:
    visible points found with their id, rows reported more than 3 px off, centroid RMS of the
    ``ok`` rows, per image cost (automatic acquisition; ``seeded``: ``--init``)."""
    from ..camera import CameraIntrinsics
    from ..files.target import parse_target
    from ..io import read_toml
    from ..resources import resource
    from ..vision.detect import OK
    from ..vision.point_pipeline import PointPipeline
    from ..vision.synthetic import (
        CAMERA_EFFECTS,
        camera_effect,
        occluding_bar,
        planar_sequence,
        shadow_edge,
    )

    cam = CameraIntrinsics(fx=450.0, fy=450.0, u0=191.5, v0=143.5, width=384, height=288)
    doc = read_toml(resource("sim", "targets/dot_plate.toml"))
    doc["body"]["size_m"] = [0.135, 0.135, 0.005]
    plate = parse_target(doc, "dot_plate")
    doc["body"]["size_m"] = [0.125, 0.125, 0.005]
    tight = parse_target(doc, "dot_plate")
    doc["body"]["size_m"], doc["polarity"] = [0.135, 0.135, 0.005], "dark"
    dark = parse_target(doc, "dot_plate")
    board = parse_target({"name": "board", "polarity": "bright",
                          "body": {"kind": "plate", "size_m": [0.18, 0.12, 0.005]},
                          "points": [{"id": i, "xyz_m": [x, y, 0.0],
                                      "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.003,
                                      "kind": "emitter"}
                                     for i, (x, y) in enumerate(
                                         [(-0.06, -0.04), (-0.02, -0.04), (0.02, -0.04),
                                          (0.07, 0.0), (-0.06, 0.04), (-0.02, 0.04),
                                          (0.02, 0.04), (0.06, 0.04)])]}, "board")

    def case(name, target, effects=(), rim=None, seeded=False, distance_m=0.55, led=False,
             plate_level=15.0, scene=None, motion="sweep", frames_n=None):
        rng = np.random.default_rng(seed)
        frames = list(planar_sequence(target, cam, rng, frames_n or n_frames, motion, rim=rim,
                                      distance_m=distance_m, plate_level=plate_level,
                                      big_disc_m=None if led or plate_level > 128 else
                                      (0.0, 0.0, 0.025)))
        fx = np.random.default_rng(seed + 100)
        imgs = []
        for k, img, _, _ in frames:
            for e in effects:
                img = camera_effect(img, e, fx)
            imgs.append(img if scene is None else scene(k, img))
        pipe = PointPipeline(target, cam, init=frames[0][2] if seeded else None)
        res = []
        t0 = time.perf_counter()
        for img in imgs:
            res += pipe.process(img)
        res += pipe.flush()
        dt = (time.perf_counter() - t0) / len(imgs)
        vis = found = wrong = 0
        err, err_all = [], []
        for (_, _, uv, v), r in zip(frames, res, strict=True):
            vis += int(v.sum())
            for i, p, q in zip(r.ids, r.blobs.uv, r.blobs.quality, strict=True):
                j = int(np.flatnonzero(target.ids == i)[0])
                e = float(np.hypot(*(uv[j] - p)))
                if e > 3.0:
                    wrong += 1
                elif v[j]:
                    found += 1
                    err_all.append(e)
                    if q == OK:
                        err.append(e)
        rms = f"{np.sqrt(np.mean(np.square(err))):.3f}" if err else "-"
        rms_all = f"{np.sqrt(np.mean(np.square(err_all))):.3f}" if err_all else "-"
        return (f"{name:34s} found {100 * found / max(vis, 1):5.1f} % of {vis:3d}, "
                f"{wrong:2d} rows > 3 px off, RMS ok {rms} / all {rms_all} px, "
                f"{dt * 1e6:6.0f} us/image")

    yield f"# plate sweep in clutter, {n_frames} frames, scene seed {seed}"
    case("(warm-up)", plate)                       # the compiled kernels loaded once
    yield case("plain", plate)
    for e in CAMERA_EFFECTS:
        yield case(e.replace("_", " "), plate, (e,))
    yield case("jpeg + motion blur + noise", plate, ("motion_blur", "noise", "jpeg"))
    yield case("bright rim 4 mm", plate, rim=(0.004, 250.0))
    yield case("bright rim 4 mm, seeded", plate, rim=(0.004, 250.0), seeded=True)
    yield case("rim 2 px from the dots", tight, rim=(0.002, 250.0))
    yield case("rim 2 px from the dots, seeded", tight, rim=(0.002, 250.0), seeded=True)
    yield case("dark dots on a white plate", dark, plate_level=225.0)
    gains = np.random.default_rng(seed + 200).uniform(0.6, 1.3, n_frames)
    yield case("light flicker (gain 0.6-1.3)", plate,
               scene=lambda k, img: np.clip(img * gains[k], 0, 255).astype(np.uint8))
    yield case("a shadow edge sweeping the plate", plate,
               scene=lambda k, img: shadow_edge(img, 60.0 + 3.0 * k))
    yield case("a dark bar passing in front of it", plate,
               scene=lambda k, img: occluding_bar(img, 20.0 + 4.0 * k, 9.0))
    for d in (0.6, 1.2):
        yield case(f"8-LED board at {d} m", board, distance_m=d, led=True)
    # sliding out of the image's side and back (the dots cut by its edge: their disc's centres)
    yield case("plate leaving the image and back", plate, motion="exit", frames_n=2 * n_frames)
    yield case("8-LED board leaving and back", board, distance_m=0.6, led=True, motion="exit",
               frames_n=2 * n_frames)


def run_benchmarks(what: str = "vision", repeat: int = 2000) -> Iterator[str]:
    """Run the named benchmarks; yield one formatted line each (median, µs)."""
    import cv2


    yield f"# median times; OpenCV threads {cv2.getNumThreads()}, numpy {np.__version__}"
    if what in ("vision", "all"):
        for name, t in _vision(repeat):
            yield f"{name:48s} {t * 1e6:9.1f} us"
        yield from centroid_accuracy()
    if what in ("targets", "all"):
        yield from _targets(repeat)
    if what in ("sim", "all"):
        for name, t in _sim(repeat):
            yield f"{name:48s} {t * 1e6:9.1f} us"
    if what in ("loop", "all"):
        yield from loop_speed()
    if what in ("batch", "all"):
        yield from batch_speed()
    if what == "robustness":
        yield from robustness()
