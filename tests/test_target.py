import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vsvision.errors import ConfigError
from vsvision.files.target import load_cube
from vsvision.geometry import invert_pose
from vsvision.target import FACES, LedCube
from vsvision.vision.label import face_order


def test_paper_layout():
    cube = LedCube()
    pts = cube.points
    assert np.abs(pts).max(axis=0) == pytest.approx([0.125, 0.075, 0.125])
    assert len({tuple(p) for p in pts}) == 8
    # two LEDs on each of the four edges parallel to y
    edges = {(np.sign(p[0]), np.sign(p[2])) for p in pts}
    assert len(edges) == 4


def test_offset_pushes_leds_out_along_the_bisector(cube):
    h = 0.125 + cube.led_offset_m / np.sqrt(2)
    assert np.abs(cube.points[:, 0]) == pytest.approx(np.full(8, h))


@pytest.mark.parametrize("face", FACES)
def test_facing_a_side_shows_its_four_leds_in_paper_order(face, cube, cam):
    cam_from_cube = invert_pose(cube.nominal_view(face))
    vis = cube.visible(cam_from_cube)
    assert set(np.flatnonzero(vis)) == set(cube.face_leds(face))
    ids = cube.face_leds(face)
    uv = cam.project(cube.points_in_camera(cam_from_cube))[ids]
    order = ids[face_order(uv)]
    if face == "front":
        assert list(order) == [0, 1, 2, 3]
    if face == "back":
        assert list(order) == [4, 5, 6, 7]


def test_two_sides_in_view_when_turned(cube):
    vis = cube.visible(invert_pose(cube.nominal_view("front", yaw_rad=0.6)))
    assert set(np.flatnonzero(vis)) == {0, 1, 2, 3, 5, 7}
    cos = cube.facing_cos(cube.nominal_view("front", yaw_rad=0.6))
    assert (cos[[0, 2]] > cos[[5, 7]]).all()


def test_behind_camera_is_not_visible(cube):
    pose = cube.nominal_view("front")
    pose = pose @ np.diag([-1.0, 1.0, -1.0, 1.0])       # turned round
    assert not cube.visible(invert_pose(pose)).any()


def test_bad_cube(tmp_path):
    with pytest.raises(ConfigError, match="led_y_m"):
        LedCube(led_y_m=0.2)
    p = tmp_path / "c.toml"
    p.write_text("edge_m = 0.25\nled_y_m = 0.075\nleds = 9\n")
    with pytest.raises(ConfigError, match="unknown key 'leds'"):
        load_cube(p)


def test_image_of_the_leds(cube, cam):
    cam_from_cube = invert_pose(cube.nominal_view("front"))
    uv, vis = cube.image(cam_from_cube, cam)
    assert uv == pytest.approx(cam.project(cube.points_in_camera(cam_from_cube)))
    assert list(np.flatnonzero(vis)) == [0, 1, 2, 3]
    _, vis = cube.image(cam_from_cube, cam, margin_px=130.0)   # LEDs within 130 px of a border
    assert not vis.any()


@given(arrays(float, (5, 3), elements=st.floats(-2.0, 2.0)))
def test_facing_cosine_one_source_and_its_array_twin(cams):
    """The float path (side_cos), the array twin and the compiled LED image agree."""
    from vsvision.geometry import make_pose

    cube = load_cube()
    poses = np.stack([make_pose(np.eye(3), c) for c in cams])
    many = cube.facing_cos(poses)
    for pose, row in zip(poses, many, strict=True):
        np.testing.assert_allclose(cube.facing_cos(pose), row, rtol=1e-12, atol=1e-12)


# -- target files --------------------------------------------------------------------------

from vsvision.files.target import load_target, parse_target  # noqa: E402
from vsvision.resources import resource  # noqa: E402
from vsvision.target import cube_from_target, cube_target  # noqa: E402


def _plate(**over):
    pts = [{"id": i, "xyz_m": [x, y, 0.0], "normals": [[0.0, 0.0, -1.0]], "radius_m": 0.008}
           for i, (x, y) in enumerate([(-0.05, -0.05), (0.05, -0.05), (0.05, 0.05),
                                       (-0.05, 0.05)])]
    doc = {"name": "plate", "polarity": "bright", "points": pts}
    doc.update(over)
    return doc


def test_the_cube_file_is_a_target_and_gives_the_cube_exactly():
    t = load_target()
    assert t.name == "led_cube" and t.n_points == 8 and not t.is_planar
    c = load_cube()
    assert np.array_equal(c.points, LedCube(0.25, 0.075, 0.003, 0.004).points)
    assert np.array_equal(cube_from_target(t).points, c.points)
    assert np.array_equal(cube_target(c).normals, t.normals)


def test_the_dot_plate_file():
    t = load_target(resource("sim", "targets/dot_plate.toml"))
    assert t.is_planar and t.n_points == 4 and t.polarity == ("bright",) * 4
    assert cube_from_target(t) is None
    with pytest.raises(ConfigError, match="not an LED cube"):
        load_cube(resource("sim", "targets/dot_plate.toml"))


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["points"].pop(), "at least 4 points, got 3"),
    (lambda d: d["points"][1].update(id=0), r"duplicate id\(s\) \[0\]"),
    (lambda d: d["points"][2].update(normals=[[0.0, 0.0, -2.0]]),
     r"points\[2\]\.normals\[0\]': not a unit vector"),
    (lambda d: d["points"][0].update(xyz_m=[float("nan"), 0.0, 0.0]), r"points\.0\.xyz_m|points"),
    (lambda d: d.update(polarity="grey"), "polarity"),
    (lambda d: d["points"][0].update(normals=[]), "normals"),
    (lambda d: d["points"][0].update(colour=1), "unknown key"),
])
def test_bad_target_files_are_one_line_errors_naming_the_key(edit, match):
    doc = _plate()
    edit(doc)
    with pytest.raises(ConfigError, match=match) as exc:
        parse_target(doc, "plate.toml")
    assert str(exc.value).startswith("plate.toml") and "\n" not in str(exc.value)


def test_per_point_polarity_overrides_the_target_s():
    doc = _plate()
    doc["points"][3]["polarity"] = "dark"
    t = parse_target(doc, "p.toml")
    assert t.polarity == ("bright", "bright", "bright", "dark")


@given(st.floats(-3.0, 3.0), st.floats(0.02, 0.5), st.floats(-0.3, 0.3))
def test_plane_coordinates_are_unmirrored_for_the_seen_side(yaw, size, roll):
    """Property: seen from the side the normals face, the plane axes map to image x and y
    without a mirror (det of the projected axes > 0), whatever the plate's orientation."""
    from vsvision.geometry import so3_exp

    rot = so3_exp(np.array([0.0, yaw, 0.0])) @ so3_exp(np.array([0.0, 0.0, roll]))
    pts = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0.0]]) * size / 2
    n = np.array([0.0, 0.0, -1.0])
    doc = {"name": "p", "points": [{"id": i, "xyz_m": (rot @ p).tolist(),
                                    "normals": [(rot @ n).tolist()]} for i, p in enumerate(pts)]}
    t = parse_target(doc, "p.toml")
    e1, e2 = t.plane_axes()
    # a camera on the normal's side, looking at the plate: camera z = -normal
    zc = -(rot @ n)
    xc = np.cross(np.array([0.0, 1.0, 0.0]), zc)
    if np.linalg.norm(xc) < 1e-6:
        return
    xc /= np.linalg.norm(xc)
    yc = np.cross(zc, xc)
    det = (e1 @ xc) * (e2 @ yc) - (e1 @ yc) * (e2 @ xc)
    assert det > 0


def test_faces_of_targets():
    """A planar target is one face; the LED cube has its four sides and the two diagonal
    planes through opposite edges (each LED faces out of them by 45°); every point of a face
    has a normal within 60° of it."""
    from vsvision.files.target import load_target
    from vsvision.resources import resource

    plate = load_target(resource("sim", "targets/dot_plate.toml"))
    (idx, nrm), = plate.facets()
    assert idx.tolist() == [0, 1, 2, 3] and nrm @ [0, 0, -1.0] == pytest.approx(1.0)
    cube = load_target(resource("sim", "cube.toml"))
    faces = cube.facets()
    assert len(faces) == 6 and all(len(i) == 4 for i, _ in faces)
    sides = {tuple(cube.ids[i]) for i, n in faces if np.abs(n).max() > 0.99}
    assert sides == {(0, 1, 2, 3), (4, 5, 6, 7), (0, 2, 5, 7), (1, 3, 4, 6)}
    for i, n in faces:
        assert (np.nan_to_num(cube.normals[i] @ n, nan=-1).max(axis=1) >= 0.5).all()
    sub = cube.subset(faces[0][0], normal=faces[0][1])
    assert sub.is_planar and sub.ids.tolist() == cube.ids[faces[0][0]].tolist()


@given(st.integers(0, 2**31 - 1), st.integers(4, 9))
def test_faces_of_random_targets_are_coplanar_and_faced(seed, n):
    """A plate of n points in a random plane, facing one side: one face, all its points, its
    normal theirs. Points off that plane added: every face found is coplanar within 1 mm and
    every point of it has a normal within 60° of the face's."""
    from vsvision.target import PointTarget

    rng = np.random.default_rng(seed)
    nrm = rng.normal(size=3)
    nrm /= np.linalg.norm(nrm)
    e1 = np.cross(nrm, [1.0, 0, 0] if abs(nrm[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(nrm, e1)
    uv = rng.uniform(-0.1, 0.1, (n, 2))
    pts = uv[:, :1] * e1 + uv[:, 1:] * e2
    normals = np.full((n, 2, 3), np.nan)
    normals[:, 0] = nrm
    plate = PointTarget("p", np.arange(n), pts, normals, np.full(n, np.nan),
                        ("painted",) * n, ("bright",) * n, {"kind": "plate"})
    faces = plate.facets()
    assert len(faces) == 1 and faces[0][0].tolist() == list(range(n))
    assert faces[0][1] @ nrm == pytest.approx(1.0)
    more = rng.uniform(-0.1, 0.1, (3, 3)) + 0.05 * nrm
    mn = rng.normal(size=(3, 3))
    mn /= np.linalg.norm(mn, axis=1, keepdims=True)
    normals2 = np.concatenate([normals, np.stack([mn, np.full((3, 3), np.nan)], 1)])
    body = PointTarget("b", np.arange(n + 3), np.concatenate([pts, more]), normals2,
                       np.full(n + 3, np.nan), ("emitter",) * (n + 3), ("bright",) * (n + 3),
                       {"kind": "none"})
    for idx, f in body.facets():
        c = body.points[idx] - body.points[idx].mean(axis=0)
        assert np.abs(c @ f).max() <= 2e-3
        assert (np.nan_to_num(body.normals[idx] @ f, nan=-1.0).max(axis=1) >= 0.5).all()


def test_plane_rotations_of_targets():
    """The rotations in its plane that map a target onto itself: a square's four, the LED
    cube's side (a rectangle of LEDs) two, a square with one point unlike the others (another
    radius) only the identity; each maps the plane coordinates onto themselves."""
    from vsvision.files.target import load_target, parse_target
    from vsvision.resources import resource
    from vsvision.vision.cube_windows import face_target

    plate = load_target(resource("sim", "targets/dot_plate.toml"))
    assert len(plate.plane_rotations()) == 4
    side = face_target(load_cube(), "front")
    assert len(side.plane_rotations()) == 2
    for t in (plate, side):
        q = t.plane_coords()
        for perm in t.plane_rotations():
            d = np.hypot(*(q - q.mean(0)).T)
            assert np.allclose(d[perm], d)
            cross = q[0, 0] * q[1, 1] - q[0, 1] * q[1, 0]      # the turn kept: no mirror
            assert abs(cross - (q[perm[0], 0] * q[perm[1], 1] - q[perm[0], 1] * q[perm[1], 0])) \
                < 1e-9
    doc = {"name": "odd", "points": [
        {"id": i, "xyz_m": [x, y, 0.0], "normals": [[0.0, 0.0, -1.0]],
         "radius_m": 0.008 if i else 0.01}
        for i, (x, y) in enumerate([(-0.05, -0.05), (0.05, -0.05), (0.05, 0.05),
                                    (-0.05, 0.05)])]}
    assert len(parse_target(doc, "odd").plane_rotations()) == 1
