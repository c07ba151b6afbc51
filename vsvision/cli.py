"""The ``vsvision`` command: thin subcommands over library functions.

Exit codes: 0 done, 2 bad input, 3 safe stop, 130 interrupted. Every error the package raises
on purpose is a :class:`~vsvision.errors.VsvisionError`, printed as one line.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence

from ._version import __version__
from .errors import EXIT_INTERRUPTED, EXIT_OK, VsvisionError


def _camera(path: str | None):
    from .files.camera import default_camera, load_camera

    return load_camera(path) if path else default_camera()


def _progress(args: argparse.Namespace):
    """The progress setting of ``-q`` / ``-v`` (:mod:`vsvision.progress`)."""
    return False if args.quiet else ("always" if args.verbose else True)


def _say(args: argparse.Namespace, text: str) -> None:
    """An informational line on stdout (not with ``-q``)."""
    if not args.quiet:
        print(text)


def cmd_extract(args: argparse.Namespace) -> int:
    from .files.target import load_cube
    from .io import check_output_file
    from .resources import resource
    from .vision.pipeline import extract

    inputs = args.inputs or [str(resource("data", "sample"))]
    check_output_file(args.out, tuple(inputs))
    n = extract(inputs, args.out, _camera(args.camera), load_cube(args.cube), field=args.field,
                face=args.face, overlay_dir=args.overlay, progress=_progress(args))
    _say(args, f"{n} images -> {args.out}")
    return EXIT_OK


_BARE = re.compile(r"[A-Za-z_./~][A-Za-z0-9_.\-/~]*")


def parse_sets(items: list[str] | None, unsets: list[str] | None = None) -> dict:
    """``--set a.b=VALUE`` pairs → {dotted key: value}, VALUE a TOML literal or a bare word
    (a string: ``--set controller.latency_compensation=aligned``); ``--unset a.b`` keys →
    :data:`~vsvision.files.experiment.UNSET` (the key removed, its default applies)."""
    import tomllib

    from .errors import ConfigError
    from .files.experiment import UNSET

    out: dict = {}
    for key in unsets or []:
        if not key.strip():
            raise ConfigError("--unset: expected a dotted KEY")
        out[key.strip()] = UNSET
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            if _BARE.fullmatch(value.strip()) is None:
                raise ConfigError(f"--set {item!r}: {value!r} is not a TOML value "
                                  f"(quote strings with spaces: key='some text')") from None
            out[key.strip()] = value.strip()
    return out


def cmd_render(args: argparse.Namespace) -> int:
    from .app.render import render_sequence
    from .files.experiment import load_experiment
    from .servo.setup import build_setup

    sets = parse_sets(args.set, args.unset)
    # a test set is rendered at full fidelity unless asked otherwise (the experiments' own
    # sensor.fast serves the closed loop, whose pipeline looks only around the LEDs)
    sets.setdefault("sensor.fast", bool(args.fast))
    cfg, path = load_experiment(args.experiment, sets)
    n = render_sequence(build_setup(cfg, path), args.out, args.frames, args.interlaced,
                        args.seed, progress=_progress(args), overwrite=args.overwrite)
    _say(args, f"{n} frames -> {args.out}")
    return EXIT_OK


def cmd_score(args: argparse.Namespace) -> int:
    from .io import check_output_file
    from .vision.score import score_files

    if args.json:
        check_output_file(args.json, (args.extracted, args.truth), "--json")
    sc = score_files(args.extracted, args.truth, args.match_px)
    print(sc.format())
    if args.json:
        import json

        from .io import write_text_atomic

        write_text_atomic(args.json, json.dumps(sc.to_dict(), indent=2) + "\n")
    return EXIT_OK


def _run_status(metrics) -> int:
    from .errors import EXIT_SAFE_STOP

    if metrics.status == "stopped":
        print(f"vsvision: safe stop: {metrics.stop_reason}", file=sys.stderr)
        return EXIT_SAFE_STOP
    if metrics.status == "diverged":
        print(f"vsvision: diverged: {metrics.stop_reason}", file=sys.stderr)
        return EXIT_SAFE_STOP
    if metrics.status == "interrupted":
        word = "terminated" if metrics.stop_reason.startswith("terminated") else "interrupted"
        print(f"vsvision: {word} (outputs written for the steps done)", file=sys.stderr)
        from .errors import EXIT_TERMINATED

        return EXIT_TERMINATED if word == "terminated" else EXIT_INTERRUPTED
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    from .app.run import run_experiment

    sets = parse_sets(args.set, args.unset)
    for key, value in parse_sets(args.fault).items():
        sets[f"faults.{key}"] = value
    res = run_experiment(args.experiment, args.out, args.renderer, args.seed, sets,
                         video=args.video, progress=_progress(args), overwrite=args.overwrite,
                         figure_format=args.figure_format)
    from .paper import fmt

    m = res.metrics
    v = m.velocity_mae
    _say(args, f"{res.cfg.name}: {m.status}, {m.steps} steps in {m.wall_s:.2f} s "
         f"({m.sim_s / max(m.wall_s, 1e-9):.0f}x real time); velocity MAE vx {fmt(v['vx'])} "
         f"vy {fmt(v['vy'])} vz {fmt(v['vz'])} mm/s; image RMS {fmt(m.image_rms_px, 3)} px; "
         f"position error max {fmt(m.position_max_mm)} mm -> {args.out}")
    return _run_status(m)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .app.reproduce import headline, reproduce

    report = reproduce(args.out, renderer=args.renderer, seed=args.seed,
                       progress=_progress(args), overwrite=args.overwrite,
                       figure_format=args.figure_format, fit=args.fit)
    if not args.quiet:
        print(headline(report))
    _say(args, f"reproduction -> {report}")
    return EXIT_OK


def cmd_calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .errors import ConfigError
    from .files.target import load_cube
    from .io import check_output_file

    if args.perturb is not None:
        from .calib.perturb import write_perturbed
        from .outdir import claim_folder

        if args.perturb < 1:
            raise ConfigError(f"--perturb must be at least 1, got {args.perturb}")
        claim_folder(args.out, overwrite=True)             # a folder (it may hold others)
        paths = write_perturbed(_camera(args.camera), args.perturb, args.seed, args.out,
                                args.f_sd, args.c_sd)
        _say(args, f"{len(paths)} perturbed camera files -> {args.out}")
        return EXIT_OK
    from .app.calibrate import calibrate, load_truth, simulate_views

    check_output_file(args.out, tuple(args.images))
    if args.hand_eye_out:
        check_output_file(args.hand_eye_out, tuple(args.images), "--hand-eye-out")
    inputs, poses = list(args.images), args.poses
    if args.simulate is not None:
        if inputs or poses:
            raise ConfigError("--simulate renders its own views: give no IMAGES or --poses")
        folder = Path(args.out).with_name(Path(args.out).stem + "_views")
        simulate_views(folder, args.simulate, args.seed)
        inputs, poses = [str(folder)], str(folder / "poses.csv")
        max_views = args.views or args.simulate
    else:
        if not inputs:
            raise ConfigError("give the calibration IMAGES (or --simulate N)")
        max_views = args.views
    truth = load_truth(Path(inputs[0])) if len(inputs) == 1 and Path(inputs[0]).is_dir() \
        else None
    rep = calibrate(inputs, args.out, poses, _camera(args.camera), load_cube(args.cube),
                    args.field, args.face, args.distortion, max_views, args.hand_eye_out, truth)
    for line in rep.lines():
        print(line)
    _say(args, f"-> {args.out}")
    return EXIT_OK


def cmd_study(args: argparse.Namespace) -> int:
    from .errors import ConfigError
    from .studies.named import run_named

    if args.dask:
        executor = "dask"
    elif args.workers == 1:
        executor = "serial"
    else:       # analytic runs that differ by seed and noise are stepped together
        executor = "batch" if args.renderer == "analytic" else "processes"
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    path = run_named(args.name, args.out, args.quick, executor, args.workers, args.dask,
                     args.renderer, progress=_progress(args), force=args.force,
                     figure_format=args.figure_format)
    _say(args, f"{args.name} -> {path}")
    return EXIT_OK


def cmd_config(args: argparse.Namespace) -> int:
    import tomli_w

    from .files.experiment import load_experiment

    cfg, path = load_experiment(args.experiment, parse_sets(args.set, args.unset))
    print(f"# {path}" + (" with overrides" if args.set or args.unset else ""))
    print(tomli_w.dumps(cfg.model_dump(mode="json", exclude_none=True, exclude={"run"})),
          end="")
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    from .app.bench import run_benchmarks

    for line in run_benchmarks(args.what, repeat=args.repeat):
        print(line)
    return EXIT_OK


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), like every other bad input."""

    def error(self, message: str):
        self.exit(2, f"vsvision: error: {self.prog}: {message} (see {self.prog} --help)\n")


def _count(text: str) -> int:
    """A positive integer (argparse type)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


def _seed(text: str) -> int:
    """A seed: an integer >= 0 (argparse type)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"a seed is an integer >= 0, got {v}")
    return v


def _positive(text: str) -> float:
    """A finite number > 0 (argparse type)."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``vsvision``."""
    p = _Parser(
        prog="vsvision",
        description="Image-based visual servoing that tracks camera trajectories in image "
                    "space: the LED vision pipeline, a PyBullet simulator, the closed loop of "
                    "Berry, Martinet & Gallice and studies.",
        epilog="Exit codes: 0 done, 2 bad input (one line naming the file, key or value), "
               "3 safe stop or diverged loop, 130 interrupted.")
    p.add_argument("--version", action="version", version=f"vsvision {__version__}")
    common = _Parser(add_help=False)
    talk = common.add_mutually_exclusive_group()
    talk.add_argument("-q", "--quiet", action="store_true",
                      help="no progress bars, no informational lines (errors still)")
    talk.add_argument("-v", "--verbose", action="store_true",
                      help="progress bars also when the output is not a terminal")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND",
                           parser_class=_Parser)

    def command(name: str, **kw) -> argparse.ArgumentParser:
        return sub.add_parser(name, parents=[common], **kw)     # every command: -q / -v

    e = command("extract", help="LED centroids from recorded or rendered images -> CSV")
    e.add_argument("inputs", nargs="*", metavar="INPUT",
                   help="image folders, image files, videos, .npy/.npz stacks "
                        "(default: the embedded sample sequence in data/)")
    e.add_argument("--out", required=True, help="CSV file written")
    e.add_argument("--field", default="auto", choices=["auto", "even", "odd", "frame"],
                   help="which field of an interlaced frame to measure (default: auto)")
    e.add_argument("--camera", help="camera TOML (default: calibration/camera.toml)")
    e.add_argument("--cube", help="cube TOML (default: sim/cube.toml)")
    e.add_argument("--face", default="front", choices=["front", "right", "back", "left"],
                   help="the cube side faced in the first image (default: front)")
    e.add_argument("--overlay", metavar="DIR", help="write each image with centroids drawn")
    e.set_defaults(func=cmd_extract)

    r = command("render", help="render an experiment's camera motion open-loop, "
                                      "with ground truth")
    r.add_argument("experiment", help="experiment name (helix) or TOML file")
    r.add_argument("--out", required=True, metavar="DIR", help="folder written")
    r.add_argument("--frames", type=_count, help="number of frames (default: the duration's)")
    r.add_argument("--interlaced", action="store_true",
                   help="write interlaced 512x512 frames instead of separate fields")
    r.add_argument("--seed", type=_seed, default=0, help="seed of the sensor noise")
    r.add_argument("--fast", action="store_true",
                   help="render the scene only around the LEDs, as the closed loop does "
                        "(default: whole fields at full fidelity)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a setting, e.g. --set sensor.read_noise=2.0 (repeatable)")
    r.add_argument("--unset", action="append", metavar="KEY",
                   help="remove a setting of the file (its default applies; repeatable)")
    r.add_argument("--overwrite", action="store_true",
                   help="write into OUT even if it holds files vsvision did not write")
    r.set_defaults(func=cmd_render)

    x = command("run", help="run a closed-loop experiment: log, metrics, figures, report")
    x.add_argument("experiment", help="experiment name (helix, cube_edge) or TOML file")
    x.add_argument("--out", required=True, metavar="DIR", help="folder written")
    x.add_argument("--renderer", default="pybullet", choices=["pybullet", "analytic"],
                   help="pybullet: rendered fields through the vision pipeline (default); "
                        "analytic: projected LEDs with a noise model")
    x.add_argument("--seed", type=_seed, default=0, help="seed of every random draw")
    x.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a setting, VALUE a TOML literal or a bare word, e.g. "
                        "--set controller.latency_compensation=aligned (repeatable)")
    x.add_argument("--unset", action="append", metavar="KEY",
                   help="remove a setting of the file (its default applies), e.g. "
                        "--unset controller.gain_per_sample --set controller.gain_per_s=5.0")
    x.add_argument("--video", action="store_true", help="also write a video of the camera view")
    x.add_argument("--figure-format", default="png", choices=["png", "svg", "pdf"],
                   help="the figures' file format (default: png)")
    x.add_argument("--fault", action="append", metavar="NAME=VALUE",
                   help="inject a fault (repeatable): dropout=0.2, spurious=2, drop_frames=0.1, "
                        "jitter_s=0.04, occlusion=[[0,2.0,3.0]], freeze=[3.0,3.5], "
                        "noise_burst=[2.0,4.0,10.0]")
    x.add_argument("--overwrite", action="store_true",
                   help="write into OUT even if it holds files vsvision did not write")
    x.set_defaults(func=cmd_run)

    q = command("reproduce", help="the paper's two experiments, figures and tables")
    q.add_argument("--out", default="results", metavar="DIR", help="folder (default: results)")
    q.add_argument("--renderer", default="pybullet", choices=["pybullet", "analytic"])
    q.add_argument("--seed", type=_seed, default=0)
    q.add_argument("--overwrite", action="store_true",
                   help="write into OUT even if it holds files vsvision did not write")
    q.add_argument("--figure-format", default="png", choices=["png", "svg", "pdf"],
                   help="the figures' file format (default: png)")
    q.add_argument("--fit", action="store_true",
                   help="also fit the choices the paper leaves open (delay, the unit of the "
                        "gain, centroid noise) to its Table 1 and run the best fit")
    q.set_defaults(func=cmd_reproduce)

    c = command("calibrate", help="intrinsics (and hand-eye) from LED images at known "
                                         "robot poses; --simulate renders the views first")
    c.add_argument("images", nargs="*", metavar="IMAGES",
                   help="image folders/files/stacks of the cube (fields as 'vsvision render' "
                        "writes them)")
    c.add_argument("--poses", help="poses.csv of the robot (the format 'vsvision render' "
                                   "writes); gives the hand-eye transform")
    c.add_argument("--out", required=True, help="camera TOML written (with --perturb: a folder)")
    c.add_argument("--hand-eye-out", help="hand-eye TOML written (default: OUT_hand_eye.toml)")
    c.add_argument("--simulate", type=int, metavar="N",
                   help="render N views of a simulated camera first (into OUT_views/)")
    c.add_argument("--perturb", type=int, metavar="N",
                   help="instead: write N perturbed copies of --camera into the folder OUT")
    c.add_argument("--f-sd", type=float, default=0.03, help="--perturb: focal sd, relative")
    c.add_argument("--c-sd", type=float, default=5.0, help="--perturb: principal point sd, px")
    c.add_argument("--seed", type=_seed, default=0)
    c.add_argument("--views", type=int, help="use at most N views, spread over the sequence")
    c.add_argument("--distortion", action="store_true", help="also estimate k1, k2")
    c.add_argument("--camera", help="initial guess / camera to perturb (default: "
                                    "calibration/camera.toml)")
    c.add_argument("--cube", help="cube TOML (default: sim/cube.toml)")
    c.add_argument("--field", default="even", choices=["even", "odd"])
    c.add_argument("--face", default="front", choices=["front", "right", "back", "left"],
                   help="the side faced in the first image")
    c.set_defaults(func=cmd_calibrate)

    y = command("study", help="a named study: many runs, results.csv, summary, plots")
    y.add_argument("name", choices=["anisotropy", "latency", "calibration", "faults"])
    y.add_argument("--out", required=True, metavar="DIR", help="folder written (resumable)")
    y.add_argument("--quick", action="store_true", help="a small version (tests, CI)")
    y.add_argument("--workers", type=int, help="parallel processes (default: all cores; 1: "
                                               "in this process)")
    y.add_argument("--dask", metavar="ADDRESS", help="run on this dask.distributed scheduler")
    y.add_argument("--renderer", default="analytic", choices=["analytic", "pybullet"])
    y.add_argument("--force", action="store_true",
                   help="rerun the finished runs in OUT that were made with other settings "
                        "(another renderer, --quick, changed files) instead of refusing them")
    y.add_argument("--figure-format", default="png", choices=["png", "svg", "pdf"],
                   help="the plots' file format (default: png)")
    y.set_defaults(func=cmd_study)

    s = command("score", help="judge an extraction CSV against rendered ground truth")
    s.add_argument("extracted", help="CSV written by 'vsvision extract'")
    s.add_argument("truth", help="truth.csv written by 'vsvision render'")
    s.add_argument("--match-px", type=_positive, default=3.0,
                   help="a blob this close to a true LED image is taken to be it (px)")
    s.add_argument("--json", help="also write the scores to this JSON file")
    s.set_defaults(func=cmd_score)

    g = command("config", help="print an experiment's resolved settings (TOML)")
    g.add_argument("experiment", help="experiment name (helix, cube_edge) or TOML file")
    g.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a setting")
    g.add_argument("--unset", action="append", metavar="KEY", help="remove a setting")
    g.set_defaults(func=cmd_config)

    b = command("bench", help="measure the speed of the pipeline's stages (medians)")
    b.add_argument("what", nargs="?", default="vision",
                   choices=["vision", "sim", "loop", "batch", "all"])
    b.add_argument("--repeat", type=_count, default=2000, help="calls per measurement")
    b.set_defaults(func=cmd_bench)
    return p


def _on_sigterm(signum, frame):
    from .errors import Terminated

    _on_sigterm.hit = True
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 done, 2 bad input, 3 safe stop or diverged,
    130 interrupted, 143 terminated, 1 an internal error)."""
    import signal

    from .errors import EXIT_TERMINATED, Terminated, interrupted_by

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        old = signal.signal(signal.SIGTERM, _on_sigterm)   # SIGTERM as Ctrl-C: outputs kept
    except ValueError:                                     # not the main thread
        old = None
    try:
        code = int(args.func(args) or EXIT_OK)
        if code == EXIT_INTERRUPTED and getattr(_on_sigterm, "hit", False):
            code = EXIT_TERMINATED
        return code
    except VsvisionError as exc:
        print(f"vsvision: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except (KeyboardInterrupt, SystemError) as exc:
        why = interrupted_by(exc)
        if why is None:
            raise
        terminated = isinstance(why, Terminated)
        print(f"vsvision: {'terminated' if terminated else 'interrupted'} (outputs written "
              f"for what was done)", file=sys.stderr)
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_OK
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["build_parser", "main"]
