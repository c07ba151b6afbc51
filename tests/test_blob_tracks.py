import numpy as np

from vsvision.vision.blob_tracks import BlobTracks
from vsvision.vision.synthetic import draw_spots, planar_sequence


def test_unlabelled_blobs_keep_their_track_ids():
    rng = np.random.default_rng(2)
    tracks = BlobTracks()
    ids_of: dict[int, set] = {}
    for k in range(30):
        uv = [[40 + 3 * k, 50.0], [200.0, 60 + 2 * k], [300.0 - 4 * k, 200.0]]
        if k >= 10:
            uv.append([100.0, 220.0])            # a blob appears
        img = draw_spots((288, 384), uv, 3.0, 200.0, 10.0, 1.0, rng)
        (r,) = tracks.process(img)
        assert (r.ids == -1).all() and len(r.track_ids) == len(uv)
        for p, t in zip(r.blobs.uv, r.track_ids, strict=True):
            j = int(np.argmin(np.hypot(*(np.array(uv) - p).T)))
            ids_of.setdefault(j, set()).add(int(t))
    assert all(len(v) == 1 for v in ids_of.values())        # one id per blob, throughout
    assert len({next(iter(v)) for v in ids_of.values()}) == 4


def test_unlabelled_dots_beside_a_plates_bright_rim_keep_one_track_each(cam384):
    """``--target none``: the plate with a bright rim 2 mm wide, its dots 2 px from it, swept
    through clutter. A dot's top-hat region runs into the rim's; cut again at fractions of its
    peak, each dot is a blob of its own image after image, one track id throughout (without
    the cut: 22 of its 240 rows missed, two dots' tracks broken)."""
    from vsvision.files.target import parse_target
    from vsvision.io import read_toml
    from vsvision.resources import resource

    doc = read_toml(resource("sim", "targets/dot_plate.toml"))
    doc["body"]["size_m"] = [0.125, 0.125, 0.005]
    tight = parse_target(doc, "dot_plate.toml")
    frames = list(planar_sequence(tight, cam384, np.random.default_rng(3), 60, "sweep",
                                  rim=(0.002, 250.0)))
    bt = BlobTracks()
    ids: list[list[int]] = [[] for _ in range(4)]
    vis = found = 0
    for _, img, uv, v in frames:
        (r,) = bt.process(img)
        for i in np.flatnonzero(v):
            vis += 1
            d = np.hypot(*(r.blobs.uv - uv[i]).T)
            if len(d) and d.min() < 1.5:
                found += 1
                ids[i].append(int(r.track_ids[d.argmin()]))
    assert found >= 0.98 * vis
    assert all(len(set(t)) == 1 for t in ids)
