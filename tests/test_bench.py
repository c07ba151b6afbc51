import re

from vsvision.app.bench import robustness


def test_the_robustness_study_reports_every_case():
    """A short run (12 frames): one line per case, the plain plate and the LED board found
    with no row off (the numbers, not the times, are the study's)."""
    lines = list(robustness(n_frames=12))
    assert lines[0].startswith("# plate sweep in clutter, 12 frames")
    rows = {ln[:34].strip(): ln for ln in lines[1:]}
    assert {"plain", "jpeg", "bright rim 4 mm", "8-LED board at 0.6 m"} <= set(rows)
    for name in ("plain", "8-LED board at 0.6 m"):
        found, off = re.search(r"found\s+([\d.]+) % of\s+\d+,\s+(\d+) rows", rows[name]).groups()
        assert float(found) >= 90.0 and int(off) == 0
