import numpy as np
import pytest

from vsvision.vision.candidates import CandidateParams, find_candidates
from vsvision.vision.synthetic import draw_spots


def test_dots_are_found_beside_bright_areas_and_large_discs_are_not(rng):
    img = draw_spots((200, 300), [[50.3, 60.7], [250.2, 150.4]], 5.0, 200.0, 20.0, 1.0, rng)
    img[:, 150:] = 255                      # an over-exposed half
    img[100:200, 0:100] = np.maximum(img[100:200, 0:100], 0)
    big = draw_spots((200, 300), [[60.0, 150.0]], 30.0, 200.0, 0.0)
    img = np.maximum(img, big)
    c = find_candidates(img, "bright", noise_sigma=1.0)
    assert len(c) == 1                       # the dot on the dark side; not the big disc
    assert c.uv[0] == pytest.approx([50.3, 60.7], abs=0.05)
    assert c.area[0] == pytest.approx(np.pi * 25, rel=0.15)


def test_dark_dots_on_a_white_plate(rng):
    img = 230 - draw_spots((120, 160), [[40.4, 50.6], [120.0, 70.2]], 4.0, 200.0, 0.0, 1.0, rng)
    c = find_candidates(img.astype(np.uint8), "dark", noise_sigma=1.0)
    assert len(c) == 2
    got = c.uv[np.argsort(c.uv[:, 0])]
    assert got == pytest.approx(np.array([[40.4, 50.6], [120.0, 70.2]]), abs=0.05)
    assert len(find_candidates(img.astype(np.uint8), "bright", noise_sigma=1.0)) == 0


def test_settings_are_checked():
    with pytest.raises(ValueError, match="tophat_px"):
        CandidateParams(tophat_px=1)
    with pytest.raises(ValueError, match="polarity"):
        find_candidates(np.zeros((10, 10), np.uint8), "grey")
