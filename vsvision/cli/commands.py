"""The ``vsvision`` command: thin subcommands over library functions.

Exit codes: 0 done, 2 bad input, 3 safe stop, 130 interrupted. Every error the package raises
on purpose is a :class:`~vsvision.errors.VsvisionError`, printed as one line.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence

from ..errors import EXIT_INTERRUPTED, EXIT_OK, VsvisionError
from .parser import build_parser


def _camera(path: str | None):
    from ..files.camera import default_camera, load_camera

    return load_camera(path) if path else default_camera()


def _progress(args: argparse.Namespace):
    """The progress setting of ``-q`` / ``-v`` (:mod:`vsvision.progress`)."""
    return False if args.quiet else ("always" if args.verbose else True)


def _say(args: argparse.Namespace, text: str) -> None:
    """An informational line on stdout (not with ``-q``)."""
    if not args.quiet:
        print(text)


def cmd_extract(args: argparse.Namespace) -> int:
    from ..files.target import load_target
    from ..io import check_output_file
    from ..resources import resource
    from ..vision.extract import extract

    inputs = args.inputs or [str(resource("data", "sample"))]
    check_output_file(args.out, tuple(inputs))
    target = args.target if args.target in (None, "none") else load_target(args.target)
    tally = _ExtractTally()
    n = extract(inputs, args.out, _camera(args.camera), field=args.field, face=args.face,
                overlay_dir=args.overlay, progress=_progress(args), topic=args.topic,
                target=target, init=args.init, stills=args.stills, on_result=tally)
    _say(args, f"{n} images -> {args.out}{tally.summary()}")
    return EXIT_OK


class _ExtractTally:
    """What ``extract`` found, for its closing line: images with a labelled point, and the
    labelled rows by quality (unlabelled blobs counted apart)."""

    def __init__(self) -> None:
        from collections import Counter

        self.images = self.found = self.blobs = self.missing = 0
        self.quality: Counter = Counter()

    def __call__(self, res) -> None:
        from ..vision.detect import QUALITY_NAMES

        self.images += 1
        lab = res.ids >= 0
        self.found += bool(lab.any())
        self.blobs += int((~lab).sum())
        self.missing += len(res.missing)
        self.quality.update(QUALITY_NAMES[q] for q in res.blobs.quality[lab])

    def summary(self) -> str:
        if not self.images:
            return ""
        counts = sorted(self.quality.items(), key=lambda kv: (kv[0] != "ok", kv[0]))
        counts.append(("missing", self.missing))
        parts = []
        if self.found or self.missing:
            parts.append(f"target in {self.found} of {self.images} image(s), points "
                         + ", ".join(f"{k} {v}" for k, v in counts))
        if self.blobs:
            parts.append(f"{self.blobs} unlabelled blob row(s)")
        return ": " + "; ".join(parts) if parts else ""



_BARE = re.compile(r"[A-Za-z_./~][A-Za-z0-9_.\-/~]*")


def parse_sets(items: list[str] | None, unsets: list[str] | None = None) -> dict:
    """``--set a.b=VALUE`` pairs → {dotted key: value}, VALUE a TOML literal or a bare word
    (a string: ``--set controller.latency_compensation=aligned``); ``--unset a.b`` keys →
    :data:`~vsvision.files.experiment.UNSET` (the key removed, its default applies)."""
    import tomllib

    from ..errors import ConfigError
    from ..files.experiment import UNSET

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


def _with_target(args: argparse.Namespace, sets: dict) -> dict:
    """``--target FILE`` as the override ``world.target`` (an absolute path)."""
    if getattr(args, "target", None):
        from pathlib import Path

        sets["world.target"] = str(Path(args.target).expanduser().absolute())
    return sets


def cmd_render(args: argparse.Namespace) -> int:
    from ..app.render import render_sequence
    from ..files.experiment import load_experiment
    from ..servo.setup import build_setup

    sets = _with_target(args, parse_sets(args.set, args.unset))
    # a test set is rendered at full fidelity unless asked otherwise (the experiments' own
    # sensor.fast serves the closed loop, whose pipeline looks only around the LEDs)
    sets.setdefault("sensor.fast", bool(args.fast))
    cfg, path = load_experiment(args.experiment, sets)
    n = render_sequence(build_setup(cfg, path), args.out, args.frames, args.interlaced,
                        args.seed, progress=_progress(args), overwrite=args.overwrite)
    _say(args, f"{n} frames -> {args.out}")
    return EXIT_OK


def cmd_score(args: argparse.Namespace) -> int:
    from ..io import check_output_file
    from ..vision.score import score_files

    if args.json:
        check_output_file(args.json, (args.extracted, args.truth), "--json")
    sc = score_files(args.extracted, args.truth, args.match_px)
    print(sc.format())
    if args.json:
        import json

        from ..io import write_text_atomic

        write_text_atomic(args.json, json.dumps(sc.to_dict(), indent=2) + "\n")
    return EXIT_OK


def _run_status(metrics) -> int:
    from ..errors import EXIT_SAFE_STOP

    if metrics.status == "stopped":
        print(f"vsvision: safe stop: {metrics.stop_reason}", file=sys.stderr)
        return EXIT_SAFE_STOP
    if metrics.status == "diverged":
        print(f"vsvision: diverged: {metrics.stop_reason}", file=sys.stderr)
        return EXIT_SAFE_STOP
    if metrics.status == "interrupted":
        word = "terminated" if metrics.stop_reason.startswith("terminated") else "interrupted"
        print(f"vsvision: {word} (outputs written for the steps done)", file=sys.stderr)
        from ..errors import EXIT_TERMINATED

        return EXIT_TERMINATED if word == "terminated" else EXIT_INTERRUPTED
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    from ..app.run import run_experiment

    sets = _with_target(args, parse_sets(args.set, args.unset))
    for key, value in parse_sets(args.fault).items():
        sets[f"faults.{key}"] = value
    res = run_experiment(args.experiment, args.out, args.renderer, args.seed, sets,
                         video=args.video, progress=_progress(args), overwrite=args.overwrite,
                         figure_format=args.figure_format)
    from ..paper import fmt

    m = res.metrics
    v = m.velocity_mae
    _say(args, f"{res.cfg.name}: {m.status}, {m.steps} steps in {m.wall_s:.2f} s "
         f"({m.sim_s / max(m.wall_s, 1e-9):.0f}x real time); velocity MAE vx {fmt(v['vx'])} "
         f"vy {fmt(v['vy'])} vz {fmt(v['vz'])} mm/s; image RMS {fmt(m.image_rms_px, 3)} px; "
         f"position error max {fmt(m.position_max_mm)} mm -> {args.out}")
    return _run_status(m)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from ..app.reproduce import headline, reproduce

    report = reproduce(args.out, renderer=args.renderer, seed=args.seed,
                       progress=_progress(args), overwrite=args.overwrite,
                       figure_format=args.figure_format, fit=args.fit)
    if not args.quiet:
        print(headline(report))
    _say(args, f"reproduction -> {report}")
    return EXIT_OK


def cmd_calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..errors import ConfigError
    from ..files.target import load_cube
    from ..io import check_output_file

    if args.perturb is not None:
        from ..calib.perturb import write_perturbed
        from ..outdir import claim_folder

        if args.perturb < 1:
            raise ConfigError(f"--perturb must be at least 1, got {args.perturb}")
        claim_folder(args.out, overwrite=True)             # a folder (it may hold others)
        paths = write_perturbed(_camera(args.camera), args.perturb, args.seed, args.out,
                                args.f_sd, args.c_sd)
        _say(args, f"{len(paths)} perturbed camera files -> {args.out}")
        return EXIT_OK
    from ..app.calibrate import calibrate, load_truth, simulate_views

    check_output_file(args.out, tuple(args.images))
    if args.hand_eye_out:
        check_output_file(args.hand_eye_out, tuple(args.images), "--hand-eye-out")
    inputs, poses = list(args.images), args.poses
    if args.simulate is not None:
        if inputs or poses:
            raise ConfigError("--simulate renders its own views: give no IMAGES or --poses")
        folder = Path(args.out).with_name(Path(args.out).stem + "_views")
        simulate_views(folder, args.simulate, args.seed,
                       camera=None if args.camera is None else _camera(args.camera))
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
    from ..errors import ConfigError
    from ..studies.named import run_named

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
                     figure_format=args.figure_format, dask_timeout_s=args.dask_timeout)
    _say(args, f"{args.name} -> {path}")
    return EXIT_OK


def cmd_config(args: argparse.Namespace) -> int:
    import tomli_w

    from ..files.experiment import load_experiment

    cfg, path = load_experiment(args.experiment, parse_sets(args.set, args.unset))
    print(f"# {path}" + (" with overrides" if args.set or args.unset else ""))
    print(tomli_w.dumps(cfg.model_dump(mode="json", exclude_none=True, exclude={"run"})),
          end="")
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    from ..app.bench import run_benchmarks

    for line in run_benchmarks(args.what, repeat=args.repeat):
        print(line)
    return EXIT_OK


def _on_sigterm(signum, frame):
    """SIGTERM as Ctrl-C; once an interruption is unwinding (a first SIGTERM or a Ctrl-C), a
    further signal is ignored: raised inside the unwinding's cleanup (a progress bar's
    ``__del__``), it would only print an ignored exception."""
    from ..errors import Terminated

    if getattr(_on_sigterm, "hit", False) or getattr(_on_sigint, "hit", False):
        return
    _on_sigterm.hit = True
    raise Terminated()


def _on_sigint(signum, frame):
    """Ctrl-C: a KeyboardInterrupt, once (see :func:`_on_sigterm`)."""
    if getattr(_on_sigint, "hit", False) or getattr(_on_sigterm, "hit", False):
        return
    _on_sigint.hit = True
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 done, 2 bad input, 3 safe stop or diverged,
    130 interrupted, 143 terminated, 1 an internal error)."""
    import signal

    from ..errors import EXIT_TERMINATED, Terminated, interrupted_by

    parser = build_parser()
    args = parser.parse_args(argv)
    _on_sigterm.hit = _on_sigint.hit = False
    try:
        old = signal.signal(signal.SIGTERM, _on_sigterm)   # SIGTERM as Ctrl-C: outputs kept
        old_int = signal.signal(signal.SIGINT, _on_sigint)
    except ValueError:                                     # not the main thread
        old = old_int = None
    try:
        code = int(COMMANDS[args.command](args) or EXIT_OK)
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
            signal.signal(signal.SIGINT, old_int)


if __name__ == "__main__":
    sys.exit(main())


#: The subcommands: name → function of the parsed arguments, returning the exit code.
COMMANDS = {"extract": cmd_extract, "render": cmd_render, "run": cmd_run,
            "reproduce": cmd_reproduce, "calibrate": cmd_calibrate, "study": cmd_study,
            "score": cmd_score, "config": cmd_config, "bench": cmd_bench}

__all__ = ["COMMANDS", "main", "parse_sets"]
