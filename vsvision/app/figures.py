"""Figures of a run (matplotlib, imported here only), ready for a paper.

Files are named by content; a figure carries the paper's figure number only for the experiment
that figure shows (:data:`PAPER_FIGURES`): the helix's right view of the path (Fig. 4) and its
translation velocities (Fig. 5), the 3-D path around the cube's edge (Fig. 7) and X1/X1*,
X4/X4* there (Fig. 8). Measured lines are solid, references dashed; points are named as in the
paper (X1 … X4 on the side faced, X5 … X8 on the back); every axis has one unit; an axis whose
data would span less than a readable range is widened to it (and says so), so that 0.03 px of
noise does not look like a wiggle; a trace that ends (a point leaving view) is annotated.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..io import write_bytes_atomic
from ..procs import stop_child

#: The figures of a run: file stem → what it shows.
FIGURES = {
    "image_trajectories": "measured and reference feature trajectories in the image",
    "velocities": "applied vs desired camera velocity screw",
    "velocity_errors": "velocity error T − T* per component (the quantity of Table 1)",
    "path_side": "camera path vs the desired one, seen from the right (world y–z)",
    "path_3d": "camera path vs the desired one in 3-D, with the cube",
    "x1_x4": "X1 vs X1* and X4 vs X4* over time",
}
#: The paper's figure numbers, per experiment name: only that experiment's figure cites one.
PAPER_FIGURES = {"helix": {"path_side": 4, "velocities": 5},
                 "cube_edge": {"path_3d": 7, "x1_x4": 8}}
FORMATS = ("png", "svg", "pdf")
LABELS = ("vx (mm/s)", "vy (mm/s)", "vz (mm/s)", "ωx (deg/s)", "ωy (deg/s)", "ωz (deg/s)")
#: The smallest span an axis shows, in its unit: px for image coordinates, mm/s and deg/s.
MIN_SPAN = {"px": 2.0, "mm/s": 1.0, "deg/s": 0.1}


@dataclass
class FigureData:
    """What the figures draw: the log's arrays (``t, s, s_ref, T, T_ref, pose, pose_ref,
    weights``), the experiment's ``name``, the field's ``size_px`` (w, h) and the cube's
    ``cube_corners_m`` (8, 3) and ``cube_edges`` in the world frame."""

    arrays: dict
    name: str
    size_px: tuple[int, int]
    cube_corners_m: np.ndarray | None = None
    cube_edges: list = field(default_factory=list)

    def __getattr__(self, key: str):
        try:
            return self.__dict__["arrays"][key]
        except KeyError:
            raise AttributeError(key) from None


LOG_FIELDS = ("t", "s", "s_ref", "T", "T_ref", "pose", "pose_ref", "weights")


def point_name(i: int) -> str:
    """The paper's name of point ``i`` (0-based): X1 …"""
    return f"X{i + 1}"


def figure_title(stem: str, name: str) -> str:
    """A figure's title: what it shows, the experiment, and the paper's number if it is one."""
    num = PAPER_FIGURES.get(name, {}).get(stem)
    return f"{name}: {FIGURES[stem]}" + (f" (paper, Fig. {num})" if num else "")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, fmt: str) -> None:
    buf = io.BytesIO()
    kw = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}
    fig.savefig(buf, format=fmt, dpi=110, **kw)
    write_bytes_atomic(path, buf.getvalue())


def _min_span(ax, values: np.ndarray, unit: str, axis: str = "y") -> bool:
    """Widen the axis to :data:`MIN_SPAN` of ``unit`` about the data's middle if the data span
    less; True if it did."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return False
    lo, hi, span = float(v.min()), float(v.max()), MIN_SPAN[unit]
    if hi - lo >= span:
        return False
    mid = (lo + hi) / 2
    (ax.set_ylim if axis == "y" else ax.set_xlim)(mid - span / 2, mid + span / 2)
    return True


def _ends(t: np.ndarray, x: np.ndarray) -> float | None:
    """The time a trace ends before the run does (None: it runs to the end or never starts)."""
    ok = np.isfinite(x)
    if not ok.any() or ok[-1]:
        return None
    return float(t[np.flatnonzero(ok)[-1]])


def _fig_image(d: FigureData, ax_fig):
    plt = _plt()
    colours = plt.get_cmap("tab10")(np.arange(10))
    fig, ax = plt.subplots(figsize=(7.5, 4.6), layout="constrained")
    for i in range(d.s.shape[1]):
        used = np.isfinite(d.s[:, i, 0])
        if not used.any():
            continue
        rr = np.where(used[:, None], d.s_ref[:, i], np.nan)
        ax.plot(rr[:, 0], rr[:, 1], "--", color=colours[i], lw=1.2)
        ax.plot(d.s[:, i, 0], d.s[:, i, 1], "-", color=colours[i], lw=1.2,
                label=point_name(i))
    ax.plot([], [], "k-", label="measured")
    ax.plot([], [], "k--", label="reference s*")
    ax.set_xlim(0, d.size_px[0])
    ax.set_ylim(d.size_px[1], 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(ax_fig, fontsize=10)
    ax.legend(fontsize=7, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    return fig


def _fig_velocities(d: FigureData, title: str):
    plt = _plt()
    fig, axes = plt.subplots(3, 2, figsize=(9, 6.5), sharex=True, layout="constrained")
    scale = np.array([1e3] * 3 + [180 / np.pi] * 3)
    for j in range(6):
        ax = axes[j % 3, j // 3]
        ax.plot(d.t, d.T_ref[:, j] * scale[j], "k--", lw=1.2, label="desired T*")
        ax.plot(d.t, d.T[:, j] * scale[j], "-", color="tab:blue", lw=1.0, label="applied T")
        ax.set_ylabel(LABELS[j], fontsize=9)
        _min_span(ax, np.concatenate([d.T_ref[:, j], d.T[:, j]]) * scale[j],
                  "mm/s" if j < 3 else "deg/s")
    axes[0, 0].legend(fontsize=8, loc="best")
    for ax in axes[2]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title + "\ncamera frame", fontsize=10)
    return fig


def _fig_velocity_errors(d: FigureData, title: str):
    plt = _plt()
    fig, axes = plt.subplots(3, 2, figsize=(9, 6.5), sharex=True, layout="constrained")
    scale = np.array([1e3] * 3 + [180 / np.pi] * 3)
    err = (d.T - d.T_ref) * scale
    for j in range(6):
        ax = axes[j % 3, j // 3]
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.plot(d.t, err[:, j], "-", color="tab:red", lw=1.0)
        mae = float(np.abs(err[:, j]).mean()) if len(err) else float("nan")
        ax.set_ylabel("Δ" + LABELS[j], fontsize=9)
        ax.text(0.99, 0.95, f"mean |Δ| {mae:.3g}", transform=ax.transAxes, ha="right",
                va="top", fontsize=8)
        _min_span(ax, err[:, j], "mm/s" if j < 3 else "deg/s")
    for ax in axes[2]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title + "\napplied minus desired, camera frame", fontsize=10)
    return fig


def _fig_path_side(d: FigureData, title: str):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 5), layout="constrained")
    p, pr = d.pose[:, :3, 3] * 100, d.pose_ref[:, :3, 3] * 100
    ax.plot(pr[:, 1], pr[:, 2], "k--", lw=1.2, label="desired")
    ax.plot(p[:, 1], p[:, 2], "-", color="tab:blue", lw=1.0, label="camera")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("y (cm, world)")
    ax.set_ylabel("z (cm, world)")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    return fig


def _fig_path_3d(d: FigureData, title: str):
    plt = _plt()
    fig = plt.figure(figsize=(6.5, 5.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    p, pr = d.pose[:, :3, 3] * 100, d.pose_ref[:, :3, 3] * 100
    ax.plot(*pr.T, "k--", lw=1.2, label="desired")
    ax.plot(*p.T, "-", color="tab:blue", lw=1.0, label="camera")
    pts = [p, pr]
    if d.cube_corners_m is not None:
        c = d.cube_corners_m * 100
        for a, b in d.cube_edges:
            ax.plot(*np.stack([c[a], c[b]]).T, "-", color="0.45", lw=0.9)
        ax.plot([], [], "-", color="0.45", label="cube")
        pts.append(c)
    both = np.concatenate(pts)
    mid, half = both.mean(axis=0), max(float(np.ptp(both, axis=0).max()) / 2, 1.0)
    for setter, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, strict=True):
        setter(m - half, m + half)                          # equal scales: the true shape
    ax.locator_params(nbins=5)
    ax.set_xlabel("x (cm)", labelpad=6)
    ax.set_ylabel("y (cm)", labelpad=6)
    ax.set_zlabel("z (cm)", labelpad=6)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(title, fontsize=10)
    return fig


def _fig_x1_x4(d: FigureData, title: str):
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(9, 5.5), sharex=True, layout="constrained")
    widened = False
    for col, led in enumerate((0, 3)):
        for row, (coord, c) in enumerate((("u", 0), ("v", 1))):
            ax = axes[row, col]
            ax.plot(d.t, d.s_ref[:, led, c], "k--", lw=1.2, label=f"{point_name(led)}*")
            ax.plot(d.t, d.s[:, led, c], "-", color="tab:blue", lw=1.0,
                    label=point_name(led))
            ax.set_ylabel(f"{point_name(led)} {coord} (px)")
            widened |= _min_span(ax, np.concatenate([d.s_ref[:, led, c], d.s[:, led, c]]),
                                 "px")
            end = _ends(d.t, d.s[:, led, c])
            if end is not None:
                ax.axvline(end, color="0.5", lw=0.8, ls=":")
                ax.annotate(f"{point_name(led)} leaves view ({end:.2f} s)", (end, 0.05),
                            xycoords=("data", "axes fraction"), fontsize=7, ha="right",
                            rotation=90, va="bottom")
            ax.legend(fontsize=8, loc="best")
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title + (f"\naxes at least {MIN_SPAN['px']:g} px tall" if widened else ""),
                 fontsize=10)
    return fig


_DRAW = {"image_trajectories": _fig_image, "velocities": _fig_velocities,
         "velocity_errors": _fig_velocity_errors, "path_side": _fig_path_side,
         "path_3d": _fig_path_3d, "x1_x4": _fig_x1_x4}


def figure_data(log, name: str, size_px: tuple[int, int], setup=None) -> FigureData:
    """The :class:`FigureData` of a :class:`~vsvision.servo.log.RunLog` (``setup``: the cube
    drawn where the experiment puts it)."""
    corners, edges = None, []
    if setup is not None:
        h = setup.cube.edge_m / 2
        sign = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        cube = sign * h
        corners = cube @ setup.world_from_cube[:3, :3].T + setup.world_from_cube[:3, 3]
        edges = [(a, b) for a in range(8) for b in range(a + 1, 8)
                 if np.abs(sign[a] - sign[b]).sum() == 2]
    return FigureData({k: np.asarray(getattr(log, k)) for k in LOG_FIELDS}, name,
                      tuple(size_px), corners, edges)


def write_figures(data: FigureData, out_dir: str | Path, fmt: str = "png",
                  names: list[str] | None = None) -> list[Path]:
    """Write the figures of :data:`FIGURES` (or those ``names``) as ``fmt`` files into
    ``out_dir``, in :data:`FIGURES` order; returns their paths."""
    if fmt not in FORMATS:
        from ..errors import ConfigError

        raise ConfigError(f"figure format {fmt!r}: choose {', '.join(FORMATS)}")
    plt = _plt()
    out = Path(out_dir)
    paths = []
    for stem in FIGURES:
        if names is None or stem in names:
            fig = _DRAW[stem](data, figure_title(stem, data.name))
            _save(fig, out / f"{stem}.{fmt}", fmt)
            plt.close(fig)
            paths.append(out / f"{stem}.{fmt}")
    return paths


#: How the figure process shares the work with a process it forks once matplotlib is
#: imported (the figures' drawing times are about equal in halves).
_SPLIT = (("image_trajectories", "x1_x4", "path_side"),
          ("velocities", "velocity_errors", "path_3d"))


def _figure_child(conn) -> None:
    """The figure process: import matplotlib now (while the parent runs the loop), then draw
    what the parent sends — half the figures itself, half in a process it forks then (which
    inherits the imported matplotlib: the two halves use both cores)."""
    import signal

    from ..errors import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)      # Ctrl-C is the parent's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent()
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot
        from mpl_toolkits.mplot3d import Axes3D  # noqa: F401
    except Exception:
        pass
    try:
        job = conn.recv()
    except EOFError:
        return
    if job is None:
        return
    import os

    try:
        data, out, fmt = job
        pid = os.fork() if hasattr(os, "fork") else -1
        if pid == 0:                                   # the helper: its half, then exit
            code = 1
            try:
                write_figures(data, out, fmt, list(_SPLIT[1]))
                code = 0
            finally:
                os._exit(code)
        write_figures(data, out, fmt, list(_SPLIT[0]))
        ok = pid > 0 and os.waitpid(pid, 0)[1] == 0
        if not ok:
            write_figures(data, out, fmt, list(_SPLIT[1]))
        conn.send(("ok", [str(Path(out) / f"{stem}.{fmt}") for stem in FIGURES]))
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))


class FigureWorker:
    """Draws a run's figures in a forked process that imports matplotlib while the loop runs
    (a second core; ~1 s of a short run). Where ``fork`` is unavailable, or the child fails,
    :meth:`draw` draws in this process: the same figures either way."""

    def __init__(self) -> None:
        import multiprocessing as mp

        self._proc = self._conn = None
        if "fork" in mp.get_all_start_methods():
            ctx = mp.get_context("fork")
            self._conn, child = ctx.Pipe()
            self._proc = ctx.Process(target=_figure_child, args=(child,), daemon=True)
            self._proc.start()
            child.close()

    def draw(self, data: FigureData, out_dir: str | Path, fmt: str = "png",
             timeout_s: float = 120.0) -> list[Path]:
        """The figures of :data:`FIGURES` for ``data``, written into ``out_dir``."""
        if fmt not in FORMATS:
            return write_figures(data, out_dir, fmt)       # the one-line error
        if self._proc is not None:
            try:
                self._conn.send((data, Path(out_dir), fmt))
                if self._conn.poll(timeout_s):
                    status, value = self._conn.recv()
                    if status == "ok":
                        return [Path(p) for p in value]
            except (OSError, EOFError, BrokenPipeError):
                pass
            finally:
                self.close()
        return write_figures(data, out_dir, fmt)

    def close(self) -> None:
        """Stop the figure process (if it is still waiting)."""
        if self._proc is not None:
            try:
                stop_child(self._proc, self._conn)
            finally:
                self._proc = None


__all__ = ["FIGURES", "FORMATS", "PAPER_FIGURES", "FigureData", "FigureWorker", "figure_data",
           "figure_title", "point_name", "write_figures"]
