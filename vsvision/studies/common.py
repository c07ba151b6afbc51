"""What the named studies share: the row helpers, the plot writer, the stability test."""

from __future__ import annotations

import math
from collections.abc import Callable
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .runner import RunSpec

MAE_COLS = ("vx_mae", "vy_mae", "vz_mae", "wx_mae", "wy_mae", "wz_mae")
#: Settings that isolate what a study varies: a perfect calibration and the latency
#: compensated, so that the velocity errors come from what is swept.
CLEAN = {"controller.intrinsics": "camera.toml", "controller.latency_compensation": "aligned",
         "controller.reference_anchor": "model"}


@dataclass(frozen=True)
class Study:
    """A named study: its run specs and its summary."""

    name: str
    specs: Callable[[Path, bool, str], list[RunSpec]]
    summarize: Callable[[list[dict], Path, bool], str]


def seeds_for(quick: bool, n: int) -> range:
    return range(1 if quick else n)


def mean_of(rows: list[dict], key: str) -> float:
    vals = [float(r[key]) for r in rows if isinstance(r.get(key), int | float)
            and math.isfinite(float(r[key]))]
    return float(np.mean(vals)) if vals else float("nan")


def group_rows(rows: list[dict], keys: tuple[str, ...]) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        out.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return out


#: The studies' plot file format (``png``, ``svg``, ``pdf``), set per study by
#: :func:`vsvision.studies.named.run_named`.
PLOT_FORMAT: ContextVar[str] = ContextVar("plot_format", default="png")


def write_plot(out: Path, stem: str, draw: Callable) -> str:
    """Draw ``draw(plt)``'s figure into ``out/stem.<format>`` (:data:`PLOT_FORMAT`); returns
    the file's name."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io import write_bytes_atomic

    fmt = PLOT_FORMAT.get()
    fig = draw(plt)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=100)
    plt.close(fig)
    write_bytes_atomic(out / f"{stem}.{fmt}", buf.getvalue())
    return f"{stem}.{fmt}"


def spread_of(rows: list[dict], key: str) -> float:
    """The standard deviation of ``key`` over ``rows`` (the seeds), 0 for one row."""
    vals = [float(r[key]) for r in rows if isinstance(r.get(key), int | float)
            and math.isfinite(float(r[key]))]
    return float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0


def plant_words(rows: list[dict], own_noise: str = "its `analytic.noise_px`") -> str:
    """How the rows' plant measured: from their ``renderer`` column."""
    kinds = sorted({str(r.get("renderer", "analytic")) for r in rows})
    words = {"analytic": f"analytic plant (projected LEDs with {own_noise})",
             "pybullet": "rendered plant (PyBullet fields through the vision pipeline, whose "
                         "own centroid noise adds to the swept one)"}
    return " and ".join(words.get(k, k) for k in kinds) or "no runs"


def safe_ratio(a: float, b: float) -> float:
    return a / b if b and math.isfinite(a) and math.isfinite(b) else float("nan")


def unstable(row: dict) -> bool:
    """A run counts as unstable when its error grows (growth > 1.3), it saturates for 10 %
    of its steps, or it stopped."""
    g = row.get("growth")
    sat = row.get("saturated_steps", 0)
    return row.get("status") != "completed" or (isinstance(g, float) and g > 1.3) or sat > 10


__all__ = [
    "CLEAN",
    "MAE_COLS",
    "PLOT_FORMAT",
    "Study",
    "group_rows",
    "mean_of",
    "plant_words",
    "safe_ratio",
    "seeds_for",
    "spread_of",
    "unstable",
    "write_plot",
]
