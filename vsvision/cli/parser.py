"""The ``vsvision`` command line's parser: subcommands, their arguments, one-line errors."""

from __future__ import annotations

import argparse

from .._version import __version__


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), like every other bad input."""

    def error(self, message: str):
        self.exit(2, f"vsvision: error: {self.prog}: {message} (see {self.prog} --help)\n")


def _number(kind: type, lowest: float, what: str):
    """An argparse type: a finite ``kind`` number >= ``lowest`` (``what`` names the rule)."""
    import math

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            noun = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {noun}") from None
        if not (math.isfinite(v) and v >= lowest) or (what == "> 0" and v <= 0):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return v

    return parse


_count = _number(int, 1, "at least 1")
_seed = _number(int, 0, "an integer >= 0 (a seed)")
_positive = _number(float, 0.0, "> 0")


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

    e = command("extract", help="target point (or blob) centroids from recorded or rendered "
                                "images -> CSV")
    e.add_argument("inputs", nargs="*", metavar="INPUT",
                   help="image folders, image files, videos, .npy/.npz stacks, ROS bags "
                        "(default: the embedded sample sequence in data/)")
    e.add_argument("-o", "--out", required=True, help="CSV file written")
    e.add_argument("--field", default="auto", choices=["auto", "even", "odd", "frame"],
                   help="which field of an interlaced frame to measure (default: auto: "
                        "the even field of the camera's frames; images of another size "
                        "are progressive frames unless even or odd is given)")
    e.add_argument("--camera", help="camera TOML (default: calibration/camera.toml)")
    e.add_argument("--target", "--cube", dest="target", metavar="FILE|none",
                   help="target file (TOML; e.g. sim/targets/dot_plate.toml), or 'none' for "
                        "unlabelled blobs with track ids (default: the LED cube sim/cube.toml "
                        "for images of the camera's size, unlabelled blobs otherwise)")
    e.add_argument("--init", metavar="POINTS",
                   help="the target's points in the first image: 'u,v;u,v;...' in id order, "
                        "or a CSV file led_id,u_px,v_px (default: acquired automatically)")
    e.add_argument("--stills", action="store_true",
                   help="the images are no sequence (calibration shots, separate views): "
                        "each is searched on its own, an acquisition standing without the "
                        "next images' confirmation, nothing tracked between them")
    e.add_argument("--face", default="front", choices=["front", "right", "back", "left"],
                   help="the cube side faced in the first image (default: front)")
    e.add_argument("--overlay", metavar="DIR", help="write each image with centroids drawn")
    e.add_argument("--topic", help="a ROS bag's image topic (needed where it has several)")

    r = command("render", help="render an experiment's camera motion open-loop, "
                                      "with ground truth")
    r.add_argument("experiment", help="experiment name (helix) or TOML file")
    r.add_argument("-o", "--out", required=True, metavar="DIR", help="folder written")
    r.add_argument("--frames", type=_count, help="number of frames (default: the duration's)")
    r.add_argument("--interlaced", action="store_true",
                   help="write interlaced 512x512 frames instead of separate fields")
    r.add_argument("--seed", type=_seed, default=0, help="seed of the sensor noise")
    r.add_argument("--fast", action="store_true",
                   help="render the scene only around the LEDs, as the closed loop does "
                        "(default: whole fields at full fidelity)")
    r.add_argument("--target", metavar="FILE",
                   help="the target file the world holds (as --set world.target=FILE; the "
                        "simulator renders LED cubes)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a setting, e.g. --set sensor.read_noise=2.0 (repeatable)")
    r.add_argument("--unset", action="append", metavar="KEY",
                   help="remove a setting of the file (its default applies; repeatable)")
    r.add_argument("--overwrite", action="store_true",
                   help="write into OUT even if it holds files vsvision did not write")

    x = command("run", help="run a closed-loop experiment: log, metrics, figures, report")
    x.add_argument("experiment", help="experiment name (helix, cube_edge) or TOML file")
    x.add_argument("-o", "--out", required=True, metavar="DIR", help="folder written")
    x.add_argument("--renderer", default="pybullet", choices=["pybullet", "analytic"],
                   help="pybullet: rendered fields through the vision pipeline (default); "
                        "analytic: projected LEDs with a noise model")
    x.add_argument("--seed", type=_seed, default=0, help="seed of every random draw")
    x.add_argument("--target", metavar="FILE",
                   help="the target file the world holds (as --set world.target=FILE; the "
                        "simulator renders LED cubes)")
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

    q = command("reproduce", help="the paper's two experiments, figures and tables")
    q.add_argument("-o", "--out", default="results", metavar="DIR",
                   help="folder (default: results)")
    q.add_argument("--renderer", default="pybullet", choices=["pybullet", "analytic"])
    q.add_argument("--seed", type=_seed, default=0)
    q.add_argument("--overwrite", action="store_true",
                   help="write into OUT even if it holds files vsvision did not write")
    q.add_argument("--figure-format", default="png", choices=["png", "svg", "pdf"],
                   help="the figures' file format (default: png)")
    q.add_argument("--fit", action="store_true",
                   help="also fit the choices the paper leaves open (delay, the unit of the "
                        "gain, centroid noise) to its Table 1 and run the best fit")

    c = command("calibrate", help="intrinsics (and hand-eye) from LED images at known "
                                         "robot poses; --simulate renders the views first")
    c.add_argument("images", nargs="*", metavar="IMAGES",
                   help="image folders/files/stacks of the cube (fields as 'vsvision render' "
                        "writes them)")
    c.add_argument("--poses", help="poses.csv of the robot (the format 'vsvision render' "
                                   "writes); gives the hand-eye transform")
    c.add_argument("-o", "--out", required=True,
                   help="camera TOML written (with --perturb: a folder)")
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
    c.add_argument("--camera", help="initial guess / camera to perturb / with --simulate, "
                                    "the nominal simulated camera, its [distortion] rendered "
                                    "(default: calibration/camera.toml)")
    c.add_argument("--target", "--cube", dest="cube", metavar="FILE",
                   help="the LED cube's target file (default: sim/cube.toml)")
    c.add_argument("--field", default="even", choices=["even", "odd"])
    c.add_argument("--face", default="front", choices=["front", "right", "back", "left"],
                   help="the side faced in the first image")

    y = command("study", help="a named study: many runs, results.csv, summary, plots")
    y.add_argument("name", choices=["anisotropy", "latency", "calibration", "faults"])
    y.add_argument("-o", "--out", required=True, metavar="DIR", help="folder written (resumable)")
    y.add_argument("--quick", action="store_true", help="a small version (tests, CI)")
    y.add_argument("--workers", type=int, help="parallel processes (default: all cores; 1: "
                                               "in this process)")
    y.add_argument("--dask", metavar="ADDRESS", help="run on this dask.distributed scheduler")
    y.add_argument("--dask-timeout", type=_positive, default=30.0, metavar="S",
                   help="how long to wait for the scheduler to answer, or for a worker when "
                        "it has none, s (default: 30)")
    y.add_argument("--renderer", default="analytic", choices=["analytic", "pybullet"])
    y.add_argument("--force", action="store_true",
                   help="rerun the finished runs in OUT that were made with other settings "
                        "(another renderer, --quick, changed files) instead of refusing them")
    y.add_argument("--figure-format", default="png", choices=["png", "svg", "pdf"],
                   help="the plots' file format (default: png)")

    s = command("score", help="judge an extraction CSV against rendered ground truth")
    s.add_argument("extracted", help="CSV written by 'vsvision extract'")
    s.add_argument("truth", help="truth.csv written by 'vsvision render'")
    s.add_argument("--match-px", type=_positive, default=3.0,
                   help="a blob this close to a true LED image is taken to be it (px)")
    s.add_argument("--json", help="also write the scores to this JSON file")

    g = command("config", help="print an experiment's resolved settings (TOML)")
    g.add_argument("experiment", help="experiment name (helix, cube_edge) or TOML file")
    g.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a setting")
    g.add_argument("--unset", action="append", metavar="KEY", help="remove a setting")

    b = command("bench", help="measure the speed of the pipeline's stages (medians)")
    b.add_argument("what", nargs="?", default="vision",
                   choices=["vision", "targets", "sim", "loop", "batch", "robustness", "all"])
    b.add_argument("--repeat", type=_count, default=2000, help="calls per measurement")
    return p


__all__ = ["build_parser"]
