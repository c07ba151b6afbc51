"""The paper's published numbers (Berry, Martinet & Gallice), one source for every report.

Table 1: the helix (R = 3 cm, Vz = 2 cm/s, ω = 4π/5 rad/s, λ = 0.2): the desired maxima and
the mean absolute error of the applied velocity against the desired one, vx, vy, vz in mm/s
and ωx, ωy, ωz in deg/s. Around the cube's edge the camera follows the desired 3-D path
within ±1 cm.
"""

from __future__ import annotations

#: Table 1, mean absolute velocity error (mm/s, deg/s).
PAPER_TABLE1 = {"vx": 5.51, "vy": 7.20, "vz": 0.38, "wx": 0.31, "wy": 0.14, "wz": 0.006}
#: Table 1, the desired maxima (mm/s, deg/s).
PAPER_DESIRED = {"vx": 75.4, "vy": 75.4, "vz": 20.0, "wx": 0.0, "wy": 0.0, "wz": 0.0}
#: Table 1's Vy/Vx error ratio.
PAPER_VY_VX = PAPER_TABLE1["vy"] / PAPER_TABLE1["vx"]
#: The claim around the edge: within this distance of the desired path, mm.
PAPER_EDGE_PATH_MM = 10.0


def fmt(v, nd: int = 2) -> str:
    """A number for a report: ``nd`` decimals, "–" for None, NaN or infinity."""
    import math

    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


__all__ = ["PAPER_DESIRED", "PAPER_EDGE_PATH_MM", "PAPER_TABLE1", "PAPER_VY_VX", "fmt"]
