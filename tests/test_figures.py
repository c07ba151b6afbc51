"""The run figures: what they show, paper figure numbers only where they apply, readable."""

import numpy as np
import pytest

from vsvision.app.figures import (
    _DRAW,
    FIGURES,
    PAPER_FIGURES,
    figure_data,
    figure_title,
    write_figures,
)
from vsvision.servo.plants import run_on_plant
from vsvision.servo.setup import load_setup


@pytest.fixture(scope="module")
def runs():
    out = {}
    for name in ("helix", "cube_edge"):
        setup = load_setup(name)
        log, _ = run_on_plant(setup, "analytic", 0)
        out[name] = figure_data(log, name, (512, 256), setup)
    return out


def _overlaps(boxes) -> bool:
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            a, b = boxes[i], boxes[j]
            if a.width and b.width and a.overlaps(b):
                return True
    return False


@pytest.mark.parametrize("stem", list(FIGURES))
@pytest.mark.parametrize("name", ["helix", "cube_edge"])
def test_figures_are_labelled_and_their_tick_labels_never_overlap(runs, name, stem):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = _DRAW[stem](runs[name], figure_title(stem, name))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    fig_box = fig.bbox
    for ax in fig.axes:
        axes = [ax.xaxis, ax.yaxis] + ([ax.zaxis] if stem == "path_3d" else [])
        for axis in axes:
            lo, hi = sorted(axis.get_view_interval())
            span = hi - lo
            shown = [tk.label1 for tk in axis.get_major_ticks()
                     if tk.label1.get_visible() and tk.label1.get_text()
                     and lo - 1e-9 * span <= tk.get_loc() <= hi + 1e-9 * span]
            if shown:                                         # an axis with values: its unit
                label = axis.get_label().get_text()
                assert label and "(" in label, (stem, label)
            boxes = [t.get_window_extent(renderer) for t in shown]
            assert not _overlaps(boxes), (stem, [t.get_text() for t in axis.get_ticklabels()])
            for b in boxes:                                   # nothing clipped off the figure
                assert b.x0 >= fig_box.x0 - 1 and b.x1 <= fig_box.x1 + 1
                assert b.y0 >= fig_box.y0 - 1 and b.y1 <= fig_box.y1 + 1
    plt.close(fig)


def test_paper_figure_numbers_only_where_they_apply():
    assert figure_title("path_side", "helix").endswith("(paper, Fig. 4)")
    assert figure_title("velocities", "helix").endswith("(paper, Fig. 5)")
    assert figure_title("path_3d", "cube_edge").endswith("(paper, Fig. 7)")
    assert figure_title("x1_x4", "cube_edge").endswith("(paper, Fig. 8)")
    assert "Fig." not in figure_title("path_3d", "helix")
    assert "Fig." not in figure_title("velocities", "cube_edge")
    assert "Fig." not in figure_title("velocity_errors", "helix")
    assert {n for d in PAPER_FIGURES.values() for n in d.values()} == {4, 5, 7, 8}


def test_names_legends_annotations_and_the_cube(runs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = runs["cube_edge"]
    fig = _DRAW["x1_x4"](d, figure_title("x1_x4", "cube_edge"))
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    legends = [t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()]
    assert {"X1", "X1*", "X4", "X4*"} <= set(legends)
    assert any("X4 leaves view" in t for t in texts)       # the trace that ends, annotated
    # measured solid, reference dashed: told apart by style, not only colour
    styles = {line.get_label(): line.get_linestyle() for line in fig.axes[0].get_lines()}
    assert styles["X1"] == "-" and styles["X1*"] == "--"
    # 0.03 px of noise is not blown up: an axis spans at least 2 px
    assert all(np.ptp(ax.get_ylim()) >= 2.0 - 1e-9 for ax in fig.axes)
    plt.close(fig)
    fig = _DRAW["path_3d"](d, figure_title("path_3d", "cube_edge"))
    assert "cube" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert len(fig.axes[0].get_lines()) >= 2 + 12               # the paths and 12 cube edges
    plt.close(fig)


@pytest.mark.parametrize("fmt", ["svg", "pdf"])
def test_figure_formats(runs, fmt, tmp_path):
    paths = write_figures(runs["helix"], tmp_path, fmt, ["velocity_errors"])
    head = paths[0].read_bytes()[:5]
    assert paths[0].suffix == f".{fmt}" and (head.startswith(b"%PDF") if fmt == "pdf"
                                              else b"<" in head or head.startswith(b"<?xml"))
