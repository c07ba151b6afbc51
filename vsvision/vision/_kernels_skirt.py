"""Compiled skirt of a spot's measurement (numba): the two rings of pixels below the level
grown around a spot's region (:func:`._kernels_points._measure_spot`), on its box's rows as
bit masks, or pixel by pixel where the box is too wide for them."""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = {"cache": True, "nogil": True}


#: The widest box whose skirt is grown on rows as bit masks (:func:`skirt_bits`), px.
SKIRT_BITS_MAX_WIDTH = 62


@nb.njit(**_JIT)
def _dilated(rows, more, r):
    """The 8-neighbourhood of row ``r``'s bits and its two neighbour rows', of the bit masks
    ``rows | more``."""
    a, b, c = rows[r - 1] | more[r - 1], rows[r] | more[r], rows[r + 1] | more[r + 1]
    return a | (a << 1) | (a >> 1) | b | (b << 1) | (b >> 1) | c | (c << 1) | (c >> 1)


@nb.njit(**_JIT)
def skirt_bits(image, rows, gx0, gx1, gy0, gy1, x0, y0, sign, bg, floor, rise, other):
    """:func:`skirt_raster` on the box's rows as bit masks (bit ``j``: column ``gx0 + j``;
    the box at most :data:`SKIRT_BITS_MAX_WIDTH` wide): ``rows`` (2·(gy1 - gy0), 2) int64,
    the region's rows and other regions' (marks 1, 3) in ``rows[:gh]``; the two rings
    (marks 2) go to ``rows[gh:]``."""
    gw, gh = gx1 - gx0, gy1 - gy0
    own, oth = rows[:gh, 0], rows[:gh, 1]
    ring1, ring2 = rows[gh:, 0], rows[gh:, 1]
    inner = ((np.int64(1) << (gw - 1)) - 1) & ~np.int64(1) if gw >= 2 else np.int64(0)
    for r in range(1, gh - 1):                       # the first ring: beside the region
        n = _dilated(own, own, r) & inner & ~own[r] & ~oth[r]
        if other:
            n &= ~_dilated(oth, oth, r)              # never beside another region
        ring1[r] = n
    for r in range(1, gh - 1):                       # the second ring: beside either
        n = _dilated(own, ring1, r) & inner & ~(own[r] | ring1[r] | oth[r])
        if other:
            n &= ~_dilated(oth, oth, r)
        # pruned: a pixel with weight above all its first-ring neighbours (by more than the
        # noise), the rise of something else
        y = gy0 + r
        for j in range(1, gw - 1):
            if not (n >> j) & 1:
                continue
            x = gx0 + j
            val = sign * np.float64(image[y0 + y, x0 + x])
            if val - bg <= floor:
                continue
            rim = True
            for dy in range(-1, 2):
                row = ring1[r + dy]
                for dx in range(-1, 2):
                    if (row >> (j + dx)) & 1 and sign * np.float64(
                            image[y0 + y + dy, x0 + x + dx]) >= val - rise:
                        rim = False
            if rim:
                n &= ~(np.int64(1) << j)
        ring2[r] = n


@nb.njit(**_JIT)
def skirt_raster(image, mark, gx0, gx1, gy0, gy1, x0, y0, sign, bg, floor, rise, other):
    """The skirt (marks 2) around the region (mark 1) in the box ``[gx0, gx1) × [gy0, gy1)``
    of ``mark`` (the window's, at ``x0``, ``y0`` in ``image``), scanned pixel by pixel: the
    box's inner pixels beside the region, then beside it or that first ring; never beside
    another region (mark 3, where ``other``); of the second ring, not a pixel whose signed
    excess over ``bg`` exceeds ``floor`` while no first-ring neighbour is within ``rise``
    of it or above (the rise of something else)."""
    for g in range(2):
        for y in range(gy0 + 1, gy1 - 1):
            for x in range(gx0 + 1, gx1 - 1):
                if mark[y, x] != 0:
                    continue
                grow = False
                for dy in range(-1, 2):
                    for dx in range(-1, 2):
                        m = mark[y + dy, x + dx]
                        if m == 1 or (g == 1 and m == 2):
                            grow = True
                if grow:
                    mark[y, x] = 4
        if other or g == 1:
            # pruned: beside another region; on the second ring, a pixel with weight above
            # all its first-ring neighbours (by more than the noise)
            for y in range(gy0 + 1, gy1 - 1):
                for x in range(gx0 + 1, gx1 - 1):
                    if mark[y, x] != 4:
                        continue
                    val = sign * np.float64(image[y0 + y, x0 + x])
                    rim = g == 1 and val - bg > floor
                    if not (rim or other):
                        continue
                    for dy in range(-1, 2):
                        for dx in range(-1, 2):
                            m = mark[y + dy, x + dx]
                            if m == 3:
                                mark[y, x] = 0
                            elif rim and m == 2 and sign * np.float64(
                                    image[y0 + y + dy, x0 + x + dx]) >= val - rise:
                                rim = False
                    if rim:
                        mark[y, x] = 0
        for y in range(gy0, gy1):
            for x in range(gx0, gx1):
                if mark[y, x] == 4:
                    mark[y, x] = 2
