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


def test_reproduce_fit_finds_the_open_choices_that_match_table_1(tmp_path):
    """The fit (delay, λ's unit, centroid noise against Table 1) lands far closer to the
    paper than the stated reading, says what it implies, and runs its best point."""
    from vsvision.app.fit import score
    from vsvision.app.reproduce import VARIANTS, reproduce

    report = reproduce(tmp_path, renderer="analytic", progress=False, fit=True,
                       variants=tuple(v for v in VARIANTS if v.name == "helix"))
    text = report.read_text()
    assert "## Table 1: the open choices fitted" in text and "Reading:" in text
    import json

    summary = json.loads((tmp_path / "summary.json").read_text())
    fit = {k: summary["helix_fit"]["velocity_mae"][k] for k in ("vx", "vy", "vz")}
    head = {k: summary["helix"]["velocity_mae"][k] for k in ("vx", "vy", "vz")}
    assert score(fit) < 0.25 * score(head)
    assert (tmp_path / "fit" / "results.csv").exists() and (tmp_path / "helix_fit").is_dir()
