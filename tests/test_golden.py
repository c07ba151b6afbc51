"""Golden runs: seeded closed-loop runs and the reproduction's tables against stored values.

A safety net for changes that must not change behaviour: the analytic helix and cube-edge
runs and a short rendered helix, ``log.npz`` and ``metrics.json`` (without its wall-clock
keys) equal to ``data/golden/`` to 1e-9 relative; the tables of ``vsvision reproduce
--renderer analytic`` equal byte for byte. A change that is meant to move them regenerates
the files with ``VSVISION_REGEN_GOLDEN=1 python -m pytest tests/test_golden.py`` (and says
what moved, and why, in its commit).
"""

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from vsvision.app.reproduce import reproduce
from vsvision.app.run import run_experiment

GOLDEN = Path(__file__).resolve().parent.parent / "data" / "golden"
REGEN = os.environ.get("VSVISION_REGEN_GOLDEN") == "1"
WALL_CLOCK = ("wall_s", "command_s")
RTOL = 1e-9

CASES = {
    "helix_analytic": ("helix", "analytic", {}),
    "cube_edge_analytic": ("cube_edge", "analytic", {}),
    "helix_pybullet_2s": ("helix", "pybullet", {"timing.duration_s": 2.0}),
}


def _strip(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in WALL_CLOCK}


def _close(a, b, where: str) -> None:
    """Nested JSON values equal, floats to RTOL relative (None for NaN on both sides)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{where}: keys {set(a) ^ set(b)}"
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, float) or isinstance(b, float):
        assert a is not None and b is not None, f"{where}: {a} != {b}"
        assert math.isclose(a, b, rel_tol=RTOL, abs_tol=1e-12), f"{where}: {a} != {b}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


@pytest.mark.parametrize("name", list(CASES))
def test_golden_run(name, tmp_path):
    experiment, renderer, overrides = CASES[name]
    run_experiment(experiment, tmp_path, renderer, 0, overrides, figures=False,
                   progress=False)
    metrics = _strip(json.loads((tmp_path / "metrics.json").read_text()))
    with np.load(tmp_path / "log.npz") as z:
        log = {k: z[k] for k in z.files}
    if REGEN:
        GOLDEN.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(GOLDEN / f"{name}.npz", **log)
        (GOLDEN / f"{name}.json").write_text(json.dumps(metrics, indent=1) + "\n")
        pytest.skip("golden files written")
    _close(metrics, json.loads((GOLDEN / f"{name}.json").read_text()), name)
    with np.load(GOLDEN / f"{name}.npz") as z:
        assert set(z.files) == set(log)
        for k in z.files:
            ref = z[k]
            scale = float(np.nanmax(np.abs(ref))) if np.isfinite(ref).any() else 1.0
            np.testing.assert_allclose(log[k], ref, rtol=RTOL, atol=1e-12 * max(scale, 1.0),
                                       equal_nan=True, err_msg=f"{name}: log.npz '{k}'")


def test_golden_reproduction_tables(tmp_path):
    report = reproduce(tmp_path / "r", renderer="analytic", progress=False)
    tables = "".join(line + "\n" for line in report.read_text().splitlines()
                     if line.startswith("|"))
    path = GOLDEN / "reproduce_analytic_tables.md"
    if REGEN:
        GOLDEN.mkdir(parents=True, exist_ok=True)
        path.write_text(tables)
        pytest.skip("golden tables written")
    assert tables == path.read_text()
