"""A second process that renders regions of the PyBullet scene, so that a full-fidelity field
uses both cores (TinyRenderer is single-threaded and holds the GIL).

The helper is forked from the process that built the world: it inherits a copy of the PyBullet
client, whose scene (the cube; the robot has no visual shapes) never changes, and renders the
regions it is sent into shared memory. A region renders pixel-identically to the same crop of a
larger render (measured), so a field split between the two
processes is the field one process renders.
"""

from __future__ import annotations

import multiprocessing as mp
from multiprocessing import shared_memory

import numpy as np

from ..procs import stop_child
from ._pybullet import pb


def render_region(cid: int, view: list, proj: list, w: int, h: int,
                  light: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """RGBA (h, w, 4) uint8 and OpenGL depth buffer (h, w) float32 of one region; ``light``:
    TinyRenderer lighting arguments (default: flat, ambient light only)."""
    lit = light or {"lightAmbientCoeff": 1.0, "lightDiffuseCoeff": 0.0,
                    "lightSpecularCoeff": 0.0}
    _, _, rgb, depth, _ = pb.getCameraImage(
        w, h, view, proj, renderer=pb.ER_TINY_RENDERER, flags=pb.ER_NO_SEGMENTATION_MASK,
        shadow=0, physicsClientId=cid, **lit)
    return (np.asarray(rgb, dtype=np.uint8).reshape(h, w, 4),
            np.asarray(depth, dtype=np.float32).reshape(h, w))


def _serve(conn, name: str, cid: int, max_px: int) -> None:
    """The helper's loop: render each region sent, into the shared buffers; ``None`` ends.
    Ctrl-C and SIGTERM are the parent's to handle; the helper dies with its parent."""
    import signal

    from ..errors import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent()
    shm = shared_memory.SharedMemory(name=name)
    try:
        while True:
            job = conn.recv()
            if job is None:
                return
            view, proj, w, h, light = job
            rgba, depth = render_region(cid, view, proj, w, h, light)
            np.frombuffer(shm.buf, np.uint8, w * h * 4).reshape(h, w, 4)[:] = rgba
            np.frombuffer(shm.buf, np.float32, w * h, offset=4 * max_px).reshape(h, w)[:] = depth
            conn.send((w, h))
    except (EOFError, OSError):
        return
    finally:
        shm.close()


class RegionHelper:
    """A forked process rendering regions of up to ``max_px`` pixels of client ``cid``'s scene.

    :meth:`submit` sends a region, :meth:`collect` waits for it and returns its RGBA and depth
    buffers (views into shared memory, valid until the next :meth:`submit`). Raises
    ``RuntimeError`` when the helper cannot be started or has died (the caller then renders
    alone)."""

    def __init__(self, cid: int, max_px: int) -> None:
        if "fork" not in mp.get_all_start_methods():
            raise RuntimeError("no fork on this platform")
        self.max_px = int(max_px)
        self._proc = None
        if mp.current_process().daemon:
            raise RuntimeError("a daemonic process cannot start the render helper")
        self._shm = shared_memory.SharedMemory(create=True, size=8 * self.max_px)
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        try:
            self._proc = ctx.Process(target=_serve, daemon=True,
                                     args=(child, self._shm.name, cid, self.max_px))
            self._proc.start()
        except Exception as exc:
            self._conn.close()
            self._shm.close()
            self._shm.unlink()
            raise RuntimeError(f"cannot start the render helper: {exc}") from None
        finally:
            child.close()

    def submit(self, view: list, proj: list, w: int, h: int, light: dict | None = None) -> None:
        """Start rendering a ``w × h`` region with OpenGL matrices ``view`` and ``proj`` (and
        TinyRenderer ``light`` arguments)."""
        if w * h > self.max_px:
            raise ValueError(f"region {w}×{h} exceeds the helper's {self.max_px} pixels")
        try:
            self._conn.send((view, proj, int(w), int(h), light))
        except (OSError, BrokenPipeError) as exc:
            raise RuntimeError(f"render helper gone: {exc}") from None

    def collect(self, timeout_s: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
        """The region submitted last: RGBA (h, w, 4) uint8 and depth buffer (h, w) float32."""
        try:
            if not self._conn.poll(timeout_s):
                raise RuntimeError("render helper timed out")
            w, h = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise RuntimeError(f"render helper gone: {exc}") from None
        rgba = np.frombuffer(self._shm.buf, np.uint8, w * h * 4).reshape(h, w, 4)
        depth = np.frombuffer(self._shm.buf, np.float32, w * h,
                              offset=4 * self.max_px).reshape(h, w)
        return rgba, depth

    def close(self) -> None:
        """Stop the helper and free the shared memory."""
        if self._proc is None:
            return
        stop_child(self._proc, self._conn)
        self._shm.close()
        try:
            self._shm.unlink()
        except FileNotFoundError:
            pass
        self._proc = None


__all__ = ["RegionHelper"]
