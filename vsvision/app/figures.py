"""Figures of a run (matplotlib, imported here only): the paper's Fig. 4, 5, 7 and 8."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..io import write_bytes_atomic
from ..procs import stop_child

FIGURES = {
    "image_trajectories.png": "measured and reference feature trajectories in the image (Fig. 4)",
    "velocities.png": "applied vs desired camera velocities (Fig. 5)",
    "path_3d.png": "camera path vs the desired one, world frame (Fig. 7)",
    "x1_x4.png": "X1 vs X1* and X4 vs X4* over time (Fig. 8)",
}
LABELS = ("vx (mm/s)", "vy (mm/s)", "vz (mm/s)", "ωx (deg/s)", "ωy (deg/s)", "ωz (deg/s)")


def _save(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, pil_kwargs={"compress_level": 1})
    write_bytes_atomic(path, buf.getvalue())


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fig_image(log, path: Path, title: str, size_px: tuple[int, int]) -> None:
    """Fig. 4: features used (solid) and s* (dashed) in the image, px."""
    plt = _plt()
    colours = plt.get_cmap("tab10")(np.arange(8))
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(8):
        ref = log.s_ref[:, i]
        used = np.isfinite(log.s[:, i, 0])
        if not used.any():
            continue
        rr = np.where(used[:, None], ref, np.nan)
        ax.plot(rr[:, 0], rr[:, 1], "--", color=colours[i], lw=1)
        ax.plot(log.s[:, i, 0], log.s[:, i, 1], "-", color=colours[i], lw=1, label=f"LED {i}")
    ax.set_xlim(0, size_px[0])
    ax.set_ylim(size_px[1], 0)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(f"{title}: features used (solid) and s* (dashed)")
    ax.legend(fontsize=6, ncol=4, loc="lower center")
    _save(fig, path)
    plt.close(fig)


def _fig_velocities(log, path: Path, title: str, size_px: tuple[int, int]) -> None:
    """Fig. 5: applied vs desired camera screw over time, camera frame."""
    plt = _plt()
    t = log.t
    fig, axes = plt.subplots(3, 2, figsize=(9, 6), sharex=True)
    scale = np.array([1e3] * 3 + [180 / np.pi] * 3)
    for j in range(6):
        ax = axes[j % 3, j // 3]
        ax.plot(t, log.T_ref[:, j] * scale[j], "k--", lw=1, label="desired")
        ax.plot(t, log.T[:, j] * scale[j], lw=1, label="applied")
        ax.set_ylabel(LABELS[j], fontsize=8)
    axes[0, 0].legend(fontsize=7)
    axes[2, 0].set_xlabel("t (s)")
    axes[2, 1].set_xlabel("t (s)")
    fig.suptitle(f"{title}: camera velocity screw (camera frame)")
    fig.subplots_adjust(left=0.08, right=0.98, top=0.92, bottom=0.08, hspace=0.25, wspace=0.25)
    _save(fig, path)
    plt.close(fig)


def _fig_path(log, path: Path, title: str, size_px: tuple[int, int]) -> None:
    """Fig. 7: the camera's path vs the desired one, world frame, cm, equal scales."""
    plt = _plt()
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    p, pr = log.pose[:, :3, 3] * 100, log.pose_ref[:, :3, 3] * 100
    ax.plot(*pr.T, "k--", lw=1, label="desired")
    ax.plot(*p.T, lw=1, label="camera")
    both = np.concatenate([p, pr])
    mid, half = both.mean(axis=0), max(float(np.ptp(both, axis=0).max()) / 2, 1.0)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, strict=True):
        setter(c - half, c + half)                          # equal scales: the true shape
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_zlabel("z (cm)")
    ax.legend(fontsize=7)
    ax.set_title(f"{title}: camera path (world frame)")
    _save(fig, path)
    plt.close(fig)


def _fig_x1_x4(log, path: Path, title: str, size_px: tuple[int, int]) -> None:
    """Fig. 8: X1 vs X1* and X4 vs X4* over time, px."""
    plt = _plt()
    t = log.t
    fig, axes = plt.subplots(2, 2, figsize=(9, 5), sharex=True)
    for col, led in enumerate((0, 3)):
        for row, (name, c) in enumerate((("u", 0), ("v", 1))):
            ax = axes[row, col]
            ax.plot(t, log.s_ref[:, led, c], "k--", lw=1, label=f"X{led + 1}*")
            ax.plot(t, log.s[:, led, c], lw=1, label=f"X{led + 1}")
            ax.set_ylabel(f"{name} (px)")
            ax.legend(fontsize=7)
    axes[1, 0].set_xlabel("t (s)")
    axes[1, 1].set_xlabel("t (s)")
    fig.suptitle(f"{title}: X1 (upper right) and X4 (lower left) over time")
    fig.subplots_adjust(left=0.08, right=0.98, top=0.9, bottom=0.1, hspace=0.2, wspace=0.2)
    _save(fig, path)
    plt.close(fig)


_DRAW = {"image_trajectories.png": _fig_image, "velocities.png": _fig_velocities,
         "path_3d.png": _fig_path, "x1_x4.png": _fig_x1_x4}


def write_figures(log, out_dir: str | Path, title: str, size_px: tuple[int, int],
                  names: list[str] | None = None) -> list[Path]:
    """Write the figures of :data:`FIGURES` (or those ``names``) for a
    :class:`~vsvision.servo.log.RunLog`, in :data:`FIGURES` order.

    ``size_px``: (width, height) of the field, px, for the image plot's axes.
    """
    out = Path(out_dir)
    paths = []
    for name in FIGURES:
        if names is None or name in names:
            _DRAW[name](log, out / name, title, size_px)
            paths.append(out / name)
    return paths


_LOG_FIELDS = ("t", "s", "s_ref", "T", "T_ref", "pose", "pose_ref")


#: How the figure process shares the work with a process it forks once matplotlib is
#: imported (the figures' drawing times are about equal in pairs).
_SPLIT = (("image_trajectories.png", "x1_x4.png"), ("velocities.png", "path_3d.png"))


def _figure_child(conn) -> None:
    """The figure process: import matplotlib now (while the parent runs the loop), then draw
    what the parent sends — half the figures itself, half in a process it forks then (which
    inherits the imported matplotlib: the two halves use both cores)."""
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
    from types import SimpleNamespace

    try:
        arrays, out, title, size = job
        log = SimpleNamespace(**arrays)
        pid = os.fork() if hasattr(os, "fork") else -1
        if pid == 0:                                   # the helper: its half, then exit
            code = 1
            try:
                write_figures(log, out, title, size, list(_SPLIT[1]))
                code = 0
            finally:
                os._exit(code)
        write_figures(log, out, title, size, list(_SPLIT[0]))
        ok = pid > 0 and os.waitpid(pid, 0)[1] == 0
        if not ok:
            write_figures(log, out, title, size, list(_SPLIT[1]))
        conn.send(("ok", [str(Path(out) / name) for name in FIGURES]))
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

    def draw(self, log, out_dir: str | Path, title: str, size_px: tuple[int, int],
             timeout_s: float = 120.0) -> list[Path]:
        """The figures of :data:`FIGURES` for ``log``, written into ``out_dir``."""
        if self._proc is not None:
            try:
                arrays = {k: getattr(log, k) for k in _LOG_FIELDS}
                self._conn.send((arrays, Path(out_dir), title, size_px))
                if self._conn.poll(timeout_s):
                    status, value = self._conn.recv()
                    if status == "ok":
                        return [Path(p) for p in value]
            except (OSError, EOFError, BrokenPipeError):
                pass
            finally:
                self.close()
        return write_figures(log, out_dir, title, size_px)

    def close(self) -> None:
        """Stop the figure process (if it is still waiting)."""
        if self._proc is not None:
            try:
                stop_child(self._proc, self._conn)
            finally:
                self._proc = None


__all__ = ["FIGURES", "FigureWorker", "write_figures"]
