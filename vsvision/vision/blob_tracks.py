"""Unlabelled blobs with track ids that persist from image to image (``extract --target
none``): every candidate blob of an image (:mod:`.candidates`), each continued by the nearest
track's prediction (compiled: :func:`._kernels_assign.continue_tracks`)."""

from __future__ import annotations

import numpy as np

from . import _kernels_assign as _ka
from .candidates import CandidateParams, find_candidates
from .detect import BORDER, OK, SATURATED, Blobs, PointResult


class BlobTracks:
    """Unlabelled blobs with persistent track ids.

    Parameters
    ----------
    polarity : ``bright`` or ``dark`` blobs.
    candidates : search settings (default: with the flat field's shortcut, and the regions
        that are no spot cut again at fractions of their peak — a dot near a plate's bright
        edge, whose top-hat region runs into it —, :class:`.candidates.CandidateParams`).
    gate_px : a blob within this distance (plus half its track's speed) of a track's
        prediction continues it.
    max_age : images a track is kept without a blob.
    max_speed_px : a track not continued within its gate may take a blob left over within
        this distance of its last position (plus the gate), px.
    """

    def __init__(self, polarity: str = "bright", candidates: CandidateParams | None = None,
                 gate_px: float = 6.0, max_age: int = 2, max_speed_px: float = 16.0) -> None:
        self.polarity = polarity
        self.params = candidates or CandidateParams(flat_shortcut=True, split=True)
        self.max_speed_px = float(max_speed_px)
        self.gate_px, self.max_age = float(gate_px), int(max_age)
        self._uv = np.empty((0, 2))
        self._vel = np.empty((0, 2))
        self._ids = np.empty(0, dtype=np.int64)
        self._age = np.empty(0, dtype=np.int64)
        self._next = 0

    def process(self, image: np.ndarray, source: str = "image") -> list[PointResult]:
        """Every candidate blob of ``image`` with its track id (``source``: unused, as
        :meth:`PointPipeline.process`)."""
        c = find_candidates(image, self.polarity, self.params)       # (checks the image)
        tid, self._uv, self._vel, self._ids, self._age, self._next = _ka.continue_tracks(
            self._uv, self._vel, self._ids, self._age, np.ascontiguousarray(c.uv, float),
            self.gate_px, self.max_speed_px, self.max_age, self._next)
        q = np.where(c.saturated, SATURATED, np.where(c.clipped, BORDER, OK)).astype(np.int8)
        order = np.lexsort((c.uv[:, 0], c.uv[:, 1]))
        blobs = Blobs(c.uv[order], c.area[order], c.peak[order], q[order])
        return [PointResult(blobs, np.full(len(c), -1), tid[order], np.empty(0, dtype=int))]

    def flush(self) -> list[PointResult]:
        """Nothing is held back."""
        return []


__all__ = ["BlobTracks"]
