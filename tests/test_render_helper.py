"""The render helper process: regions rendered by the forked copy of the PyBullet client are
those the world renders itself; where no helper can start, the world renders alone."""

import multiprocessing as mp

import numpy as np
import pytest

from vsvision.files.experiment import load_experiment
from vsvision.plant.gl import projection_matrix, view_matrix
from vsvision.plant.render_helper import RegionHelper, render_region
from vsvision.servo.setup import build_setup


@pytest.fixture(scope="module")
def setup():
    cfg, path = load_experiment("helix", {"sensor.read_noise": 0.0})
    return build_setup(cfg, path)


def test_helper_renders_the_regions_the_world_renders(setup):
    world = setup.make_world(np.random.default_rng(0), parallel=False)
    helper = RegionHelper(world.cid, 512 * 256)
    try:
        cam = world.field_cams["even"]
        view = view_matrix(world.world_from_cam)
        for roi in ((150, 60, 200, 130), (0, 0, 512, 256), (300, 100, 7, 5)):
            proj = projection_matrix(cam, roi=roi)
            helper.submit(view, proj, roi[2], roi[3])
            rgba, depth = helper.collect()
            ref_rgba, ref_depth = render_region(world.cid, view, proj, roi[2], roi[3])
            assert np.array_equal(rgba, ref_rgba) and np.array_equal(depth, ref_depth)
            del rgba, depth
        with pytest.raises(ValueError, match="exceeds"):
            helper.submit(view, projection_matrix(cam), 600, 256)
    finally:
        helper.close()
        world.close()
    helper.close()                                  # closing twice is harmless


def _render_in_daemon(queue):
    cfg, path = load_experiment("helix", {"sensor.read_noise": 0.0})
    world = build_setup(cfg, path).make_world(np.random.default_rng(0), parallel=True)
    world.fast = False
    queue.put((world.render_field("even").sum(), world.parallel))
    world.close()


def test_a_daemonic_process_renders_alone(setup):
    """Pool workers are daemonic and may not fork: the world falls back to one process."""
    world = setup.make_world(np.random.default_rng(0), parallel=False)
    world.fast = False
    expected = world.render_field("even").sum()
    world.close()
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_render_in_daemon, args=(queue,), daemon=True)
    proc.start()
    total, parallel = queue.get(timeout=120)
    proc.join()
    assert total == expected and parallel is False
