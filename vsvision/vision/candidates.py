"""Candidate blobs of a cluttered image, for acquisition and unlabelled tracking.

A real camera's field holds more than the target: bright windows, over-exposed areas, posters,
reflections. Candidates are the spots *smaller than a structuring element*: the white top-hat
(image minus its morphological opening with a square of side ``tophat_px``; for dark spots the
black top-hat) removes every structure wider than that — bright areas, edges, large discs — and
keeps dots and LEDs whatever the level around them. Its connected regions above
``max(min_contrast, 6·noise)`` of the right size and compactness are candidates, each measured
by the point kernel (:func:`.spot_measure.measure_at`): centroid, half-contrast area, peak,
contrast, elongation and the background of its surround. With ``crowded``, a spot-like region
much larger than the spot measured in it (two LEDs whose blooms touch) is cut again for the
others it holds.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import cv2
import numpy as np

from . import _kernels as _k
from . import _kernels_candidates as _kc
from .detect import _TYPE_MAX, check_image, field_stats
from .spot_measure import measure_at

#: A spot-like region of the top-hat this many times the area of the spot measured in it is
#: cut again for other spots in it (:func:`_crowded`; an LED's bloom alone: about 6).
CROWDED_AREA_RATIO = 3.0


@dataclass(frozen=True)
class CandidateParams:
    """Settings of candidate search.

    Attributes
    ----------
    tophat_px : int
        Side of the square structuring element, px: spots narrower than it are kept.
    min_contrast : float
        Grey levels a spot must rise above its surround by.
    min_area_px, max_area_px : float
        Accepted region area above the top-hat threshold, px².
    min_fill : float
        Smallest ratio of a region's area to its bounding box's (a disc: 0.785; a sliver of
        an edge: small); a box more than three times (plus 2 px) longer than wide is a sliver
        too.
    max_candidates : int
        At most this many candidates are kept (the first by ``rank_by``).
    rank_by : str
        ``contrast`` (over the surround: painted marks) or ``peak`` (the brightest or darkest:
        emitters, whatever lies behind them).
    keep_touching : bool
        Also keep the spots whose region runs into something wider (an LED half in front of an
        over-exposed window), at their region's centre and flagged ``touching``, for a caller
        that measures them otherwise.
    attempts : int
        Measurements tried per candidate whose region runs out of its window (see
        :func:`.spot_measure.measure_at`: 2 for dots, 4 for LEDs on the cube's silhouette).
    split : bool
        Cut regions that are not spot-like again at each of ``split_fractions`` of their peak
        (an LED touching a bright panel or strip; more clutter candidates too, so only where
        the intrinsics' check follows).
    split_fractions : tuple of float
        The levels of those cuts, fractions of the region's peak.
    crowded : bool
        Cut a spot-like region :data:`CROWDED_AREA_RATIO` times the spot measured in it again
        for the other spots it holds (two LEDs whose blooms touch make one region).
    flat_shortcut : bool
        Bright spots on a dark, flat field (every region above the field's median plus the
        threshold spot-like, and none touching another: nothing wide for the top-hat to
        remove) are found on the image itself, without the top-hat (about 150 us of a
        512x256 field); any other field takes the top-hat.
    downscale : int
        Find the regions on the image averaged down by this factor (its top-hat's element
        ``tophat_px`` times as wide in the image: dots seen close, or by a camera of many
        pixels, wider than any element that is quick at full size), then measure them on the
        image itself; no ``split`` or ``crowded`` cut then. Areas are full-size px² all the same.
    """

    tophat_px: int = 41
    min_contrast: float = 20.0
    min_area_px: float = 2.0
    max_area_px: float = 900.0
    min_fill: float = 0.35
    max_candidates: int = 150
    attempts: int = 2
    split: bool = False
    split_fractions: tuple[float, ...] = (0.5, 0.75)
    rank_by: str = "contrast"
    keep_touching: bool = False
    crowded: bool = False
    flat_shortcut: bool = False
    downscale: int = 1

    def __post_init__(self) -> None:
        if self.downscale < 1:
            raise ValueError(f"downscale must be >= 1, got {self.downscale}")
        if self.tophat_px < 3:
            raise ValueError(f"tophat_px must be >= 3, got {self.tophat_px}")
        if not 0 < self.min_area_px <= self.max_area_px:
            raise ValueError("need 0 < min_area_px <= max_area_px")
        if self.rank_by not in ("contrast", "peak"):
            raise ValueError(f"rank_by must be contrast or peak, got {self.rank_by!r}")


@dataclass
class Candidates:
    """Candidate spots of one image (K of them), measured by the point kernel.

    Attributes
    ----------
    uv : (K, 2) centroids, px.
    area : (K,) half-contrast area, px².
    peak : (K,) extreme grey level of the spot (the brightest, or darkest for dark spots).
    contrast : (K,) grey levels above (below) the surround.
    elongation : (K,) ratio of principal standard deviations.
    background : (K,) grey level of the surround.
    saturated : (K,) bool.
    clipped : (K,) bool, at the image border.
    touching : (K,) bool, a spot run into something wider, measured at its region's centre
        only (``keep_touching``; None otherwise).
    """

    uv: np.ndarray
    area: np.ndarray
    peak: np.ndarray
    contrast: np.ndarray
    elongation: np.ndarray
    background: np.ndarray
    saturated: np.ndarray
    clipped: np.ndarray
    touching: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.uv)

    @staticmethod
    def concat(parts: list[Candidates]) -> Candidates:
        """The candidates of ``parts`` in turn (``touching`` dropped); one part: itself."""
        if len(parts) == 1:
            return parts[0]
        return Candidates(*[np.concatenate([getattr(c, f) for c in parts])
                            for f in ("uv", "area", "peak", "contrast", "elongation",
                                      "background", "saturated", "clipped")])

    def placed(self, cand_of: np.ndarray) -> np.ndarray:
        """(N, 2) the positions an acquisition (``cand_of`` (N,) indices, -1 where it places
        none) gives the points, px (NaN rows where none)."""
        return np.where((cand_of >= 0)[:, None], self.uv[np.maximum(cand_of, 0)], np.nan)

    def grow_to(self, cand_of: np.ndarray) -> np.ndarray:
        """(N,) half-sides a start's windows on an acquisition's candidates (``cand_of``, as
        :meth:`placed`) may grow to: twice the candidates' radii plus 8, px."""
        area = np.where(cand_of >= 0, self.area[np.maximum(cand_of, 0)], 0.0)
        return 2.0 * np.sqrt(np.nan_to_num(area) / np.pi) + 8.0

    def away_from(self, uv: np.ndarray, radius_px: float) -> Candidates:
        """The candidates farther than ``radius_px`` from every point of ``uv`` (K, 2) px."""
        if not len(uv) or not len(self):
            return self
        d = np.hypot(*(self.uv[:, None] - uv[None]).transpose(2, 0, 1))
        far = ~(d <= radius_px).any(axis=1)
        return self if far.all() else self.subset(np.flatnonzero(far))

    def subset(self, keep: np.ndarray) -> Candidates:
        """The candidates ``keep`` (an index or bool array), in its order."""
        return Candidates(*(None if getattr(self, f.name) is None else getattr(self, f.name)[keep]
                            for f in fields(self)))


def find_candidates(image: np.ndarray, polarity: str = "bright",
                    params: CandidateParams | None = None,
                    noise_sigma: float | None = None, memo: dict | None = None) -> Candidates:
    """Candidate spots of one polarity in a whole image.

    Parameters
    ----------
    image : (H, W) grey array (uint8, uint16, float32).
    polarity : ``bright`` or ``dark`` spots.
    params : search settings.
    noise_sigma : the image's noise, grey levels (default: :func:`.detect.auto_threshold`'s).
    memo : an empty dict for each new image, passed to every search of that image: the
        top-hat, its regions and the measurements of its spot-like ones are kept there for
        the next search with the same element and thresholds (a search with ``split`` then
        measures only the regions cut again). The same candidates as without it.

    Returns
    -------
    Candidates, highest contrast (or peak, see ``rank_by``) first.
    """
    params = params or CandidateParams()
    image = check_image(image)
    if polarity not in ("bright", "dark"):
        raise ValueError(f"polarity must be bright or dark, got {polarity!r}")
    flat = params.flat_shortcut and not params.keep_touching and polarity == "bright" \
        and params.downscale == 1
    stats = field_stats(image) if flat or noise_sigma is None else None
    if noise_sigma is None:
        noise_sigma = stats[3]
    level = max(params.min_contrast * 0.5, 6.0 * float(noise_sigma))
    if flat:
        found = _flat_candidates(image, level, params, stats, float(noise_sigma))
        if found is not None:
            return found
    memo = {} if memo is None else memo

    s = int(params.downscale)

    def measure(st: np.ndarray) -> dict:
        # each region's box centre seeds its measurement, searched over the whole box (and
        # the pixels a box found averaged down may miss)
        half = np.maximum(st[:, 2], st[:, 3]) // 2 + 4 + (s if s > 1 else 0)
        return measure_at(image, st[:, :2] + (st[:, 2:4] - 1) / 2.0,
                          np.stack([half, half], 1), polarity,
                          np.maximum(st[:, 2], st[:, 3]) / 2.0 + 0.5, params.min_contrast,
                          float(noise_sigma), attempts=params.attempts)

    small = image if s == 1 else cv2.resize(
        image, (image.shape[1] // s, image.shape[0] // s), interpolation=cv2.INTER_AREA)
    k = int(min(params.tophat_px, max(3, min(small.shape) | 1)))
    key = (polarity, k, level, s)
    if key not in memo:
        ker = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
        op = cv2.MORPH_TOPHAT if polarity == "bright" else cv2.MORPH_BLACKHAT
        hat = np.ascontiguousarray(cv2.morphologyEx(small, op, ker))
        # regions of the top-hat (a compiled scan that skips empty rows and blocks)
        regions = _k.find_regions_area(hat, hat.dtype.type(level), _k._row_maxima(hat))
        if s > 1:                       # boxes and areas in the image's own pixels
            regions[:, :4] *= s
            regions[:, 4] *= s * s
        memo[key] = hat, regions
    hat, regions = memo[key]
    ok = _spot_like(regions, params)
    if s > 1:
        params = replace(params, split=False, crowded=False, keep_touching=False)
    key = key + (params.min_area_px, params.max_area_px, params.min_fill,
                 params.min_contrast, params.attempts, float(noise_sigma))
    if key not in memo:                 # the spot-like regions, measured
        memo[key] = regions[ok], measure(regions[ok]) if ok.any() else None
    st, m = memo[key]
    more = _split(regions, ok, hat, level, params)
    if m is not None and params.crowded:      # the spots beside those measured
        more = np.concatenate([more, _crowded(st, m, hat, level, params)])
    if len(more):                       # and those cut again
        st, m2 = np.concatenate([st, more]), measure(more)
        m = m2 if m is None else {name: np.concatenate([m[name], m2[name]]) for name in m}
    if m is None:
        return _empty()
    seeds = st[:, :2] + (st[:, 2:4] - 1) / 2.0
    m = dict(m)                             # (a memo's measurement stays as it is)
    # a spot is whole: its region in the image (not only in the top-hat) must fit its window
    # and its size — the rim of a disc wider than the element is no candidate
    ok = np.isfinite(m["uv"][:, 0]) & ~m["touches"] & (m["area"] <= params.max_area_px)
    touching = np.zeros(len(ok), bool)
    if params.keep_touching:
        touching = ~ok & (m["touches"] | ~np.isfinite(m["uv"][:, 0]))
        # such a spot is placed at the centroid of its region's top quarter in the top-hat
        # (its box centre may lie on the wider area it runs into)
        for r in np.flatnonzero(touching):
            x0, y0, bw, bh = (int(v) for v in st[r, :4])
            crop = hat[y0:y0 + bh, x0:x0 + bw].astype(float)
            top = crop >= 0.75 * float(st[r, 5])
            if top.any():
                yy, xx = np.nonzero(top)
                seeds[r] = (x0 + xx.mean(), y0 + yy.mean())
        m["uv"] = np.where(touching[:, None], seeds, m["uv"])
        m["area"] = np.where(touching, st[:, 4].astype(float), m["area"])
        ok = ok | touching
    key = m["contrast"] if params.rank_by == "contrast" else \
        (m["peak"] if polarity == "bright" else -m["peak"])
    key = np.where(touching | ~np.isfinite(key), -np.inf, key)     # measured ones first
    order = np.flatnonzero(ok)[np.argsort(-key[ok], kind="stable")]
    if len(order) > 1:                      # one candidate per spot (regions may share one)
        order = order[~_k.later_duplicates(np.ascontiguousarray(m["uv"][order]), 1.0)]
    order = order[: params.max_candidates]
    return Candidates(m["uv"][order], m["area"][order], m["peak"][order],
                      m["contrast"][order], m["elongation"][order], m["background"][order],
                      m["saturated"][order], m["clipped"][order],
                      touching[order] if params.keep_touching else None)


def _flat_candidates(image: np.ndarray, level: float, params: CandidateParams,
                     stats: tuple, noise_sigma: float) -> Candidates | None:
    """The candidates of a dark, flat field — every region above the field's median ``med``
    plus ``level`` spot-like, none touching another (a gap of a pixel between boxes): a
    top-hat would remove nothing — found and measured on ``image`` itself in one compiled
    call (:func:`._kernels_candidates.flat_candidates`); None if the field is not such.
    ``stats``: :func:`.detect.field_stats`'s."""
    rowmax, _, med, _ = stats
    t = med + level
    if t >= _TYPE_MAX.get(image.dtype, np.inf):
        return None
    flat, out = _kc.flat_candidates(image, image.dtype.type(t), rowmax, float(med),
                                    float(params.min_area_px), float(params.max_area_px),
                                    float(params.min_fill), float(params.min_contrast),
                                    int(params.max_candidates), noise_sigma,
                                    _TYPE_MAX.get(image.dtype, np.inf), int(params.attempts),
                                    params.rank_by == "peak")
    if not flat:
        return None
    return Candidates(out[:, :2], out[:, 2], out[:, 3], out[:, 4], out[:, 5], out[:, 6],
                      out[:, 7] > 0, out[:, 8] > 0)


def _split(st: np.ndarray, ok: np.ndarray, hat: np.ndarray, level: float,
           params: CandidateParams) -> np.ndarray:
    """The regions (K', 6) cut again from those of the top-hat ``hat``'s regions ``st`` that
    are not spot-like (``~ok``) with ``params.split``: a spot joined to a narrow bright
    structure (a strip of the wall beside an LED, a panel it touches) makes one region too
    large or too thin, so such a region is cut again at ``split_fractions`` of its peak (its
    spot-like parts are kept; duplicates go after the measurement)."""
    redo = np.flatnonzero(~ok & (st[:, 5] >= 2 * level)) if params.split else np.empty(0, int)
    return _cut(st[redo[:50]], hat, level, params)


def _crowded(st: np.ndarray, m: dict, hat: np.ndarray, level: float,
             params: CandidateParams) -> np.ndarray:
    """The other spots (K', 6) of spot-like regions ``st`` (measured: ``m``) that hold more
    than the spot measured: two LEDs whose blooms touch, a dot beside a glint, make one
    region of the top-hat, and its measurement finds the spot nearest the box's centre. A
    region :data:`CROWDED_AREA_RATIO` times the spot's area or more is cut again at
    ``split_fractions`` of its peak; its spot-like parts that do not hold the measured
    centroid are the others."""
    found = np.isfinite(m["uv"][:, 0])
    redo = np.flatnonzero(found & (st[:, 4] >= CROWDED_AREA_RATIO * np.where(found, m["area"],
                                                                            np.inf))
                          & (st[:, 5] >= 2 * level))
    if not len(redo):
        return st[:0]
    sub, parent = _cut(st[redo[:50]], hat, level, params, parents=True)
    uv = np.floor(m["uv"][redo[:50]][parent] + 0.5)
    inside = (uv[:, 0] >= sub[:, 0]) & (uv[:, 0] < sub[:, 0] + sub[:, 2]) & \
        (uv[:, 1] >= sub[:, 1]) & (uv[:, 1] < sub[:, 1] + sub[:, 3])
    return sub[~inside]


def _cut(st: np.ndarray, hat: np.ndarray, level: float, params: CandidateParams,
         parents: bool = False):
    """The spot-like regions (K', 6) of the top-hat ``hat`` within each region of ``st``'s
    box, cut at each of ``split_fractions`` of its peak (and, with ``parents``, (K',) the
    row of ``st`` each comes from)."""
    more, rows = [], []
    for r in range(len(st)):
        x0, y0, bw, bh = st[r, :4]
        crop = np.ascontiguousarray(hat[y0:y0 + bh, x0:x0 + bw])
        rowmax = _k._row_maxima(crop)
        for frac in params.split_fractions:
            sub = _k.find_regions_area(crop, hat.dtype.type(max(level, frac * st[r, 5])),
                                       rowmax)
            sub[:, 0] += x0
            sub[:, 1] += y0
            more.append(sub[_spot_like(sub, params)])
            rows.append(np.full(len(more[-1]), r))
    out = np.concatenate(more) if more else st[:0]
    return (out, np.concatenate(rows) if rows else np.zeros(0, int)) if parents else out


def _spot_like(st: np.ndarray, params: CandidateParams) -> np.ndarray:
    """(K,) bool: regions (K, 6) of a spot's size and compactness, and contrast
    (:func:`._kernels.spot_like`)."""
    return _k.spot_like(np.ascontiguousarray(st, np.int64), float(params.min_area_px),
                        float(params.max_area_px), float(params.min_fill),
                        float(params.min_contrast))


def _empty() -> Candidates:
    z = np.empty(0)
    return Candidates(np.empty((0, 2)), z, z, z, z, z, np.empty(0, bool), np.empty(0, bool))


__all__ = ["CandidateParams", "Candidates", "find_candidates"]
