"""Running a study's runs on an executor, resumably.

A study is a list of :class:`RunSpec` (experiment, overrides, seed, renderer, and the swept
parameters to report). :func:`run_one` runs one in the calling process and returns its table
row; it is a pure function of the spec, so every executor — ``serial``, ``processes``
(default, :mod:`concurrent.futures`), or ``dask`` (an existing ``dask.distributed`` scheduler)
— gives the same rows. :func:`run_study` writes ``results.csv`` atomically after every finished
run and skips the runs already in it, so an interrupted study resumes and loses no finished run.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError, InputError
from ..io import write_csv_atomic

METRIC_COLUMNS = ("status", "stop_reason", "vx_mae", "vy_mae", "vz_mae", "wx_mae", "wy_mae",
                  "wz_mae",
                  "image_rms_px", "image_rms_true_px", "position_rms_mm", "position_max_mm",
                  "path_max_mm", "lag_mm", "saturated_steps", "growth", "depth_error_pct",
                  "wall_s")
EXECUTORS = ("serial", "processes", "dask", "batch")
#: Settings the batch executor varies per run within one group of runs.
PER_RUN_NOISE = ("analytic.noise_px", "measurement.noise_px")


@dataclass(frozen=True)
class RunSpec:
    """One run of a study.

    Attributes
    ----------
    id : unique within the study (the resume key).  experiment : name or path.
    overrides : dotted keys → values (``None`` unsets an optional key).
    seed : of every random draw.  renderer : ``analytic`` or ``pybullet``.
    params : the swept settings, as the table's leading columns.
    """

    id: str
    experiment: str
    overrides: dict = field(default_factory=dict)
    seed: int = 0
    renderer: str = "analytic"
    params: dict = field(default_factory=dict)


def growth(log) -> float:
    """Largest image error in the last quarter of a run over that in its second quarter (> 1:
    the error grows, as in an unstable loop); NaN for runs too short."""
    from ..servo.metrics import image_error_px

    e = image_error_px(log.s, log.s_ref) if log.n else np.zeros(0)
    q = len(e) // 4
    if q < 2:
        return float("nan")
    early, late = e[q:2 * q], e[3 * q:]
    if not (np.isfinite(early).any() and np.isfinite(late).any()):
        return float("nan")                     # no feature used there (a stopped run)
    early, late = np.nanmax(early), np.nanmax(late)
    return float(late / early) if early > 0 else float("nan")


def _row(spec: RunSpec, log) -> dict:
    """The table row of a finished run."""
    from ..servo.metrics import run_metrics

    m = run_metrics(log)
    v = m.velocity_mae
    return {"id": spec.id, **spec.params, "seed": spec.seed, "status": m.status,
            "stop_reason": m.stop_reason[:200],
            **{f"{k}_mae": v[k] for k in ("vx", "vy", "vz", "wx", "wy", "wz")},
            "image_rms_px": m.image_rms_px, "image_rms_true_px": m.image_rms_true_px,
            "position_rms_mm": m.position_rms_mm, "position_max_mm": m.position_max_mm,
            "path_max_mm": m.path_max_mm, "lag_mm": m.lag_mean_mm,
            "saturated_steps": m.saturated_steps, "growth": growth(log),
            "depth_error_pct": m.depth_error_pct, "wall_s": m.wall_s}


def run_one(spec: RunSpec) -> dict:
    """Run ``spec`` and return its row: ``id``, the params, ``seed``, then
    :data:`METRIC_COLUMNS` (velocity MAEs in mm/s and deg/s). A run that fails is a row too:
    status ``error`` (a :class:`~vsvision.errors.VsvisionError`, e.g. a bad setting) or
    ``crashed`` (anything else — a bug), so that a study records it and goes on."""
    from ..errors import VsvisionError, interrupted_by

    try:
        return _run_one(spec)
    except VsvisionError as exc:
        status, why = "error", str(exc)
    except Exception as exc:
        if interrupted_by(exc) is not None:      # Ctrl-C inside a compiled kernel
            raise interrupted_by(exc) from None
        status, why = "crashed", f"{type(exc).__name__}: {exc}"
    return {"id": spec.id, **spec.params, "seed": spec.seed, "status": status,
            "stop_reason": why.splitlines()[0][:200],
            **{c: math.nan for c in METRIC_COLUMNS if c != "status"}}


def _run_one(spec: RunSpec) -> dict:
    from ..errors import Terminated
    from ..files.experiment import load_experiment
    from ..servo.plants import run_on_plant
    from ..servo.setup import build_setup

    cfg, path = load_experiment(spec.experiment, dict(spec.overrides))
    log, _ = run_on_plant(build_setup(cfg, path), spec.renderer, spec.seed)
    if log.status == "interrupted":             # never a result: the study stops (a resume
        raise Terminated() if log.stop_reason.startswith("terminated") \
            else KeyboardInterrupt()            # runs it again)
    return _row(spec, log)


#: The settings that name files: a fingerprint hashes the file's content, not its path.
FILE_KEYS = (("world", "cube", "sim"), ("robot", "urdf", "sim"),
             ("camera", "intrinsics", "calibration"), ("camera", "hand_eye", "calibration"),
             ("controller", "intrinsics", "calibration"))


def fingerprint(spec: RunSpec) -> str:
    """A hash (16 hex digits) of everything a run's row depends on: its resolved, validated
    settings (the files they name by content), renderer, seed and the package version.
    A setting that does not validate is hashed as its error (the row is an ``error`` row)."""
    import hashlib
    import json

    from .._version import __version__
    from ..errors import VsvisionError
    from ..files.experiment import load_experiment, resolve

    try:
        cfg, path = load_experiment(spec.experiment, dict(spec.overrides))
        data = cfg.model_dump(mode="json", exclude={"run"})
        for section, key, embedded in FILE_KEYS:
            sec = data.get(section)
            if isinstance(sec, dict) and isinstance(sec.get(key), str):
                try:
                    f = resolve(sec[key], path.parent, embedded)
                    sec[key] = hashlib.sha256(f.read_bytes()).hexdigest()
                except (VsvisionError, OSError) as exc:
                    sec[key] = f"unreadable: {exc}"
    except VsvisionError as exc:
        data = {"error": str(exc), "experiment": spec.experiment,
                "overrides": repr(sorted(spec.overrides.items()))}
    blob = json.dumps({"settings": data, "renderer": spec.renderer, "seed": int(spec.seed),
                       "version": __version__}, sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


#: Columns read back as text (a fingerprint of digits is not a number).
TEXT_COLUMNS = ("fingerprint",)


def _worker_init() -> None:
    """A study's worker process: Ctrl-C is the parent's to handle (it stops the workers), and
    the worker dies with the parent."""
    import signal

    from ..errors import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()


def read_results(path: Path) -> list[dict]:
    """The rows of an existing ``results.csv`` (numbers parsed), or [] if there is none."""
    if not path.is_file():
        return []
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, csv.Error) as exc:
        raise InputError(f"{path}: cannot read the study's results: {exc}") from None
    if rows and "id" not in rows[0]:
        raise InputError(f"{path}: not a study's results.csv (no 'id' column)")
    return [{k: v if k in TEXT_COLUMNS else _parse(v) for k, v in r.items()} for r in rows]


def _parse(v: str):
    try:
        f = float(v)
    except (TypeError, ValueError):
        return v
    return int(f) if f.is_integer() and "." not in v and "e" not in v.lower() else f


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def write_results(path: Path, rows: list[dict], columns: list[str]) -> None:
    """Write ``rows`` (ordered as given) atomically."""
    write_csv_atomic(path, columns, [[_fmt(r.get(c, "")) for c in columns] for r in rows])


def _iter_batched(specs: list[RunSpec], workers: int | None) -> Iterable[dict]:
    """The ``batch`` executor: analytic runs that differ only by seed (and noise) are stepped
    together by :mod:`.batch`; runs it does not support, or whose features left the plan,
    run one by one (in processes)."""
    from ..files.experiment import load_experiment
    from ..servo.setup import build_setup
    from .batch import check_supported, run_batch, run_logs

    groups: dict[str, list[RunSpec]] = {}
    rest: list[RunSpec] = []
    for s in specs:
        if s.renderer != "analytic":
            rest.append(s)
            continue
        key = repr(sorted((k, repr(v)) for k, v in s.overrides.items()
                          if k not in PER_RUN_NOISE) + [("_exp", s.experiment)])
        groups.setdefault(key, []).append(s)
    for group in groups.values():
        ov = {k: v for k, v in group[0].overrides.items() if k not in PER_RUN_NOISE}
        try:
            cfg, path = load_experiment(group[0].experiment, ov)
            setup = build_setup(cfg, path)
            check_supported(setup)
            # each run's noise settings, validated as its own file would be
            own = [load_experiment(s.experiment, dict(s.overrides))[0] for s in group]
            res = run_batch(setup, np.array([s.seed for s in group]),
                            np.array([c.analytic.noise_px for c in own], float),
                            measurement_px=np.array([c.measurement.noise_px for c in own],
                                                    float))
        except ConfigError:
            rest.extend(group)      # run one by one: a bad setting becomes an 'error' row
            continue
        logs = run_logs(res, setup)
        for s, log, exact in zip(group, logs, res.exact, strict=True):
            if exact:
                yield _row(s, log)
            else:
                rest.append(s)
    yield from _iter_results(rest, "processes" if len(rest) > 1 else "serial", workers, None)


def _iter_results(specs: list[RunSpec], executor: str, workers: int | None,
                  dask_address: str | None, dask_timeout_s: float = 30.0) -> Iterable[dict]:
    if executor == "batch":
        yield from _iter_batched(specs, workers)
    elif executor == "serial" or not specs:
        for s in specs:
            yield run_one(s)
    elif executor == "processes":
        from concurrent.futures import ProcessPoolExecutor, as_completed

        n = workers or os.cpu_count() or 1
        pool = ProcessPoolExecutor(max_workers=n, initializer=_worker_init)
        futures = [pool.submit(run_one, s) for s in specs]
        try:
            for f in as_completed(futures):
                yield f.result()
        except BaseException:
            # Ctrl-C, SIGTERM, a failure: drop what has not run, stop the workers now (a
            # plain shutdown would wait for every queued run)
            procs = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                proc.terminate()
            raise
        pool.shutdown(wait=True)
    elif executor == "dask":
        if not dask_address:
            raise ConfigError("the dask executor needs --dask ADDRESS (a scheduler)")
        from ..errors import warn
        from .dask_exec import iter_dask

        yield from iter_dask(run_one, specs, dask_address, dask_timeout_s, say=warn)
    else:
        raise ConfigError(f"unknown executor {executor!r} (choose {', '.join(EXECUTORS)})")


def run_study(specs: list[RunSpec], out_dir: str | Path, executor: str = "processes",
              workers: int | None = None, dask_address: str | None = None,
              progress=True, on_row: Callable[[dict], None] | None = None,
              force: bool = False, dask_timeout_s: float = 30.0) -> list[dict]:
    """Run every spec not yet in ``out_dir/results.csv``; returns all rows in spec order.

    ``results.csv`` is rewritten (atomically) after each finished run, so a study stopped at
    any moment resumes from its finished runs. Each row carries the :func:`fingerprint` of
    its run; a resume reuses only rows whose fingerprint matches their spec's. Rows made with
    other settings (another renderer, ``--quick``, changed files or package version) or of
    runs this study does not have are refused (:class:`~vsvision.errors.ConfigError`) unless
    ``force``, which reruns them (and drops the rows of runs not in ``specs``).
    """
    from ..progress import progress_bar

    ids = [s.id for s in specs]
    if len(set(ids)) != len(ids):
        raise ConfigError("study run ids must be unique")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.csv"
    for stale in out.glob(".results.csv.*.tmp"):       # left by a process that was killed
        stale.unlink(missing_ok=True)
    prints = {s.id: fingerprint(s) for s in specs}
    known = {str(r["id"]): r for r in read_results(path)}
    stale = [i for i, r in known.items() if str(r.get("fingerprint", "")) != prints.get(i)]
    if stale and not force:
        what = ("made with other settings" if any(i in prints for i in stale) else
                "of runs this study does not have")
        raise ConfigError(f"{path}: {len(stale)} of its {len(known)} rows were {what} (e.g. "
                          f"'{stale[0]}'): rerun them with --force, or write to another --out")
    for i in stale:
        del known[i]
    todo = [s for s in specs if s.id not in known]
    param_cols: list[str] = []
    for s in specs:
        param_cols += [k for k in s.params if k not in param_cols]
    columns = ["id", *param_cols, "seed", *METRIC_COLUMNS, "fingerprint"]
    done = dict(known)
    order = {s.id: i for i, s in enumerate(specs)}

    def rows_sorted() -> list[dict]:
        return sorted(done.values(), key=lambda r: order.get(str(r["id"]), len(order)))

    bar = progress_bar(len(specs), f"study {out.name}", "run", progress,
                       initial=len(specs) - len(todo))
    try:
        for row in _iter_results(todo, executor, workers, dask_address, dask_timeout_s):
            row["fingerprint"] = prints[str(row["id"])]
            done[str(row["id"])] = row
            write_results(path, rows_sorted(), columns)
            if on_row is not None:
                on_row(row)
            bar.update()
    finally:
        bar.close()
        if done or stale:
            write_results(path, rows_sorted(), columns)
    return rows_sorted()


__all__ = ["EXECUTORS", "METRIC_COLUMNS", "RunSpec", "fingerprint", "growth", "read_results",
           "run_one", "run_study", "write_results"]
