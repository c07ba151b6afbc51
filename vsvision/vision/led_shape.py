"""What an LED's measurement by its coverage (:func:`._kernels_led.led_centroids`) must look
like to be an LED, and the image lines of the cube's edges moved with the LEDs on them."""

from __future__ import annotations

import numpy as np

#: A spot that runs into something wider (an LED half in front of an over-exposed window) is an
#: LED only if its coverage's area is within these factors of the LED's image and an ellipse of
#: that size explains its coverage to this RMS.
LED_AREA_RANGE = (0.5, 2.0)
LED_SHAPE_RMS = 0.12
#: The same for an LED tracked (measured within the gate of the labeller's prediction).
LED_TRACKED_SHAPE_RMS = 0.3
#: An LED measured by its coverage alone (half in front of a window's glare) whose ellipse
#: explains the coverage only to more than this RMS is doubtful: its centre may be up to ~1 px
#: off (a window's edge or frame through it), where the others place it well (a servo loop
#: had better predict it from them: :attr:`.pipeline.FieldResult.doubtful`).
LED_DOUBT_SHAPE_RMS = 0.15


def moved_lines(lines: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Image lines (M, 3) ``a·u + b·v + c`` moved by ``d`` (M, 2) px (NaN moves: not moved)."""
    d = np.nan_to_num(d)
    out = lines.copy()
    out[:, 2] -= lines[:, 0] * d[:, 0] + lines[:, 1] * d[:, 1]
    return out


def led_like(fine: np.ndarray, radii: np.ndarray, max_rms: float = LED_SHAPE_RMS,
             area_col: int = 2) -> np.ndarray:
    """(M,) bool: measurements (M, 6) of :func:`._kernels_led.led_centroids` whose coverage
    has an LED's area (radii (M, 2) px; :data:`LED_AREA_RANGE`; column ``area_col``: 5 counts
    the pixels of unknown coverage as the ellipse covers them) and shape (an ellipse's within
    ``max_rms``)."""
    ratio = fine[:, area_col] / (np.pi * radii[:, 0] * radii[:, 1])
    with np.errstate(invalid="ignore"):
        return (ratio >= LED_AREA_RANGE[0]) & (ratio <= LED_AREA_RANGE[1]) & \
            (fine[:, 4] <= max_rms)


__all__ = ["LED_AREA_RANGE", "LED_SHAPE_RMS", "LED_TRACKED_SHAPE_RMS", "led_like", "moved_lines"]
