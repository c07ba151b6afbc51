"""Perturbed camera files for studies."""

import numpy as np

from vsvision.calib.perturb import perturbed_camera, write_perturbed
from vsvision.files.camera import default_camera, load_camera


def test_reproducible_from_a_seed(tmp_path):
    a = write_perturbed(default_camera(), 3, 7, tmp_path / "a")
    b = write_perturbed(default_camera(), 3, 7, tmp_path / "b")
    c = write_perturbed(default_camera(), 3, 8, tmp_path / "c")
    assert [p.name for p in a] == ["coarse_000.toml", "coarse_001.toml", "coarse_002.toml"]
    assert [p.read_text() for p in a] == [p.read_text() for p in b]
    assert a[0].read_text() != c[0].read_text()
    cam = load_camera(a[1])
    assert cam.width == 512 and cam.fx != default_camera().fx
    assert "seed = 7" in a[1].read_text() and "index = 1" in a[1].read_text()


def test_spread_matches_the_settings():
    rng = np.random.default_rng(0)
    d = np.array([list(perturbed_camera(default_camera(), rng, 0.02, 4.0)[1].values())
                  for _ in range(2000)])
    np.testing.assert_allclose(d.std(axis=0), [0.02, 0.02, 4.0, 4.0], rtol=0.08)
