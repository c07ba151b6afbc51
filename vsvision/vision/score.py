"""Scoring an extraction against ground truth (``vsvision score``).

Truth rows (``truth.csv`` written by ``vsvision render``): ``frame, field, t_s, led_id, u_px,
v_px, visible``. Extraction rows: :data:`.pipeline.CSV_COLUMNS`. Both in the field's own grid.
A truth written by hand for a recorded sequence may leave out ``field`` (whole images:
``frame``), ``t_s`` (not scored) and ``visible`` (every row visible).
"""

from __future__ import annotations

import csv
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

TRUTH_COLUMNS = ("frame", "field", "t_s", "led_id", "u_px", "v_px", "visible")
#: The truth columns that must be there (the others have defaults: see the module's text).
TRUTH_REQUIRED = ("frame", "led_id", "u_px", "v_px")
_TRUTH_DEFAULTS = {"field": "frame", "t_s": "", "visible": "1"}


@dataclass
class Score:
    """Accuracy of an extraction.

    Attributes
    ----------
    n_truth : visible LED images in the truth.
    n_matched : of those, found with the right id (within ``match_px``).
    rms_px, max_px : centroid error (distance to the truth) over matched LEDs, px.
    bias_u_px, bias_v_px, rms_u_px, rms_v_px : per-axis error statistics, px.
    missed : visible LEDs with no blob within ``match_px``.
    spurious : blobs within ``match_px`` of no visible LED.
    label_errors : blobs near a visible LED but labelled with another id (or unlabelled).
    n_ok, rms_ok_px : matched LEDs whose row's quality is ``ok``, and their centroid error, px.
    """

    n_truth: int
    n_matched: int
    rms_px: float
    max_px: float
    bias_u_px: float
    bias_v_px: float
    rms_u_px: float
    rms_v_px: float
    missed: int
    spurious: int
    label_errors: int
    n_ok: int = 0
    rms_ok_px: float = float("nan")

    def to_dict(self) -> dict:
        """Plain mapping of the fields."""
        return asdict(self)

    def format(self) -> str:
        """Human-readable summary, one metric a line."""
        return "\n".join(f"{k:13s} {v:.4f}" if isinstance(v, float) else f"{k:13s} {v}"
                         for k, v in self.to_dict().items())


def _read(path: Path, columns: tuple[str, ...]) -> list[dict]:
    try:
        with path.open(newline="") as fh:
            r = csv.DictReader(fh)
            missing = [c for c in columns if c not in (r.fieldnames or ())]
            if missing:
                raise InputError(f"{path}: missing column(s) {', '.join(missing)}")
            return list(r)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None


def _num(row: dict, key: str, path: Path, kind: type = float):
    try:
        return kind(row[key])
    except (TypeError, ValueError):
        raise InputError(f"{path}: bad value {row[key]!r} in column '{key}'") from None


def score_files(extracted: str | os.PathLike, truth: str | os.PathLike,
                match_px: float = 3.0) -> Score:
    """Score an extraction CSV against a truth CSV.

    Only the fields the extraction measured count: an extraction of the even fields alone
    (``extract --field even``) is scored against the even fields of the truth; a frame or field
    of those parities it has no row for counts its LEDs missed. An extraction of whole frames
    (``--field frame``) is scored against the LEDs seen in both fields of a frame, at the
    middle of their two images in the frame's grid. A truth with no visible LED in those
    fields, or an extraction that matches none of them, is an
    :class:`~vsvision.errors.InputError` (nothing to score).

    Parameters
    ----------
    extracted, truth : CSV paths.
    match_px : a blob within this distance of a visible LED image is taken to be it, px.
    """
    ep, tp = Path(extracted), Path(truth)
    ext = _read(ep, ("frame", "field", "led_id", "u_px", "v_px", "quality"))
    tru = [{**_TRUTH_DEFAULTS, **{k: v for k, v in r.items() if v is not None}}
           for r in _read(tp, TRUTH_REQUIRED)]
    parities = {r["field"] for r in ext} or {r["field"] for r in tru}
    truth_by: dict[tuple, list[tuple[int, float, float]]] = {}
    fields: dict[tuple, dict[str, tuple[float, float]]] = {}
    for r in tru:
        if not _num(r, "visible", tp, int):
            continue
        frame, led = _num(r, "frame", tp, int), _num(r, "led_id", tp, int)
        uv = (_num(r, "u_px", tp), _num(r, "v_px", tp))
        if r["field"] in parities:
            truth_by.setdefault((frame, r["field"]), []).append((led, *uv))
        fields.setdefault((frame, led), {})[r["field"]] = uv
    if "frame" in parities:
        # a whole interlaced frame: an LED's image is where its two fields' images meet, in
        # the frame's grid (even field rows 2v, odd field rows 2v + 1)
        for (frame, led), f in sorted(fields.items()):
            if "even" in f and "odd" in f:
                (ue, ve), (uo, vo) = f["even"], f["odd"]
                truth_by.setdefault((frame, "frame"), []).append(
                    (led, (ue + uo) / 2, ve + vo + 0.5))
    blobs_by: dict[tuple, list[tuple[int, float, float]]] = {}
    for r in ext:
        if r["quality"] == "missing":
            continue
        key = (_num(r, "frame", ep, int), r["field"])
        blobs_by.setdefault(key, []).append((_num(r, "led_id", ep, int), _num(r, "u_px", ep),
                                             _num(r, "v_px", ep), r["quality"] == "ok"))
    errs: list[tuple[float, float]] = []
    ok_flags: list[bool] = []
    n_truth = missed = spurious = label_err = 0
    for key in sorted(set(truth_by) | set(blobs_by)):
        t = truth_by.get(key, [])
        b = blobs_by.get(key, [])
        n_truth += len(t)
        tuv = np.array([(u, v) for _, u, v in t]).reshape(-1, 2)
        buv = np.array([(u, v) for _, u, v, _ in b]).reshape(-1, 2)
        d = np.linalg.norm(tuv[:, None] - buv[None], axis=2) if len(t) and len(b) else \
            np.zeros((len(t), len(b)))
        for j, (bid, _, _, _) in enumerate(b):
            if not len(t) or d[:, j].min() > match_px:
                spurious += 1
                continue
            i = int(d[:, j].argmin())
            if t[i][0] != bid:
                label_err += 1
        for i, (tid, tu, tv) in enumerate(t):
            near = [j for j in range(len(b)) if d[i, j] <= match_px]
            if not near:
                missed += 1
                continue
            same = [j for j in near if b[j][0] == tid]
            if same:
                j = same[0]
                errs.append((b[j][1] - tu, b[j][2] - tv))
                ok_flags.append(b[j][3])
    if n_truth == 0:
        raise InputError(f"{ep}: nothing to score: {tp} has no visible LED in the "
                         f"{'/'.join(sorted(parities))} fields the extraction measured")
    if not errs:
        raise InputError(f"{ep}: nothing matched: none of the {n_truth} visible LEDs of {tp} has "
                         f"a blob of its id within {match_px:g} px (another sequence, or fields "
                         f"of another parity?)")
    e = np.array(errs).reshape(-1, 2)
    dist = np.hypot(e[:, 0], e[:, 1])
    nan = float("nan")
    return Score(
        n_truth=n_truth, n_matched=len(e),
        rms_px=float(np.sqrt(np.mean(dist**2))) if len(e) else nan,
        max_px=float(dist.max()) if len(e) else nan,
        bias_u_px=float(e[:, 0].mean()) if len(e) else nan,
        bias_v_px=float(e[:, 1].mean()) if len(e) else nan,
        rms_u_px=float(np.sqrt(np.mean(e[:, 0] ** 2))) if len(e) else nan,
        rms_v_px=float(np.sqrt(np.mean(e[:, 1] ** 2))) if len(e) else nan,
        missed=missed, spurious=spurious, label_errors=label_err,
        n_ok=int(np.count_nonzero(ok_flags)),
        rms_ok_px=float(np.sqrt(np.mean(dist[np.array(ok_flags, bool)] ** 2)))
        if any(ok_flags) else nan)
