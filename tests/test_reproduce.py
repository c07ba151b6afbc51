"""``vsvision reproduce``: the paper's tables side by side with ours."""

from vsvision.app.reproduce import VARIANTS, Variant, reproduce


def test_reproduce_writes_tables_and_runs(tmp_path):
    keep = [v for v in VARIANTS if v.name in ("helix", "cube_edge", "cube_edge_perfect")]
    short = tuple(Variant(v.name, v.experiment, v.overrides, v.why, False) for v in keep)
    report = reproduce(tmp_path, "analytic", 0, progress=False, variants=short)
    text = report.read_text()
    assert "Table 1" in text and "| paper | 5.510 | 7.200" in text
    assert "±1 cm" in text and "`cube_edge_perfect`" in text
    for v in short:
        assert (tmp_path / v.name / "metrics.json").exists()
    assert (tmp_path / "summary.json").exists()


def test_variants_cover_the_open_choices():
    names = {v.name for v in VARIANTS}
    assert {"helix", "helix_gain_per_s", "cube_edge", "cube_edge_gain_per_s"} <= names
    assert all(v.why for v in VARIANTS)
