"""The camera model, raycasting and sensor effects against closed-form geometry and statistics."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from opalign.data.generate import meshes as M
from opalign.data.generate import render as R


def _plane(z: float, half: float = 100.0) -> R.Plane:
    """A fronto-parallel plane at depth z (camera frame), normal facing the camera."""
    return R.Plane(np.array([0.0, 0.0, z]), np.array([0.0, 0.0, -1.0]), np.array([[1.0, 0, 0], [0, 1.0, 0]]), half)


def _no_plane() -> R.Plane:
    """A plane behind the camera: no ray meets it."""
    return R.Plane(np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0]), np.eye(3)[:2], 100.0)


def test_pixel_directions_project_back_to_their_pixels():
    d = R.pixel_directions()
    assert d.shape == (R.H * R.W, 3) and d.dtype == np.float32
    u = R.FX * d[:, 0] / d[:, 2] + R.CX
    v = R.FY * d[:, 1] / d[:, 2] + R.CY
    vv, uu = np.divmod(np.arange(R.H * R.W), R.W)
    np.testing.assert_allclose(u, uu, atol=1e-3)
    np.testing.assert_allclose(v, vv, atol=1e-3)


@given(st.tuples(*[st.floats(-3, 3)] * 3), st.tuples(*[st.floats(-1, 1)] * 3), st.floats(-0.2, 0.2))
@settings(max_examples=50, deadline=None)
def test_look_at_is_a_proper_rotation_aimed_at_the_target(position, target, roll):
    position, target = np.array(position), np.array(target)
    forward = target - position
    if np.linalg.norm(forward) < 0.1 or np.linalg.norm(np.cross(forward, [0, 1, 0])) < 0.05 * np.linalg.norm(forward):
        return  # too close, or looking straight up / down
    R_cw = R.look_at(position, target, roll)
    np.testing.assert_allclose(R_cw @ R_cw.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R_cw) == pytest.approx(1.0)
    p = R_cw @ (target - position)
    assert p[2] > 0 and np.hypot(p[0], p[1]) < 1e-9 * np.linalg.norm(p)
    if roll == 0.0:
        assert R_cw[1] @ np.array([0.0, -1.0, 0.0]) > 0  # image down is world down


@pytest.mark.parametrize("fill", [0.35, 0.5, 0.7])
def test_fit_distance_gives_the_requested_width(fill):
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (500, 3)) * [0.3, 0.1, 0.2]
    R_cw = R.look_at([0.2, 0.5, 1.0], [0, 0, 0])
    d = R.fit_distance(pts, np.zeros(3), R_cw, fill)
    cam = pts @ R_cw.T + [0, 0, d]
    u = R.FX * cam[:, 0] / cam[:, 2] + R.CX
    assert (u.max() - u.min()) / R.W == pytest.approx(fill, rel=1e-3)


def test_fit_distance_backs_off_until_a_tall_object_fits():
    pts = np.array([[-0.1, -1.0, 0.0], [0.1, 1.0, 0.0]])
    R_cw = R.look_at([0.0, 0.0, 1.0], [0, 0, 0])
    d = R.fit_distance(pts, np.zeros(3), R_cw, 0.7)
    cam = pts @ R_cw.T + [0, 0, d]
    v = R.FY * cam[:, 1] / cam[:, 2] + R.CY
    assert v.min() >= 8 and v.max() <= R.H - 8


def test_raycast_box_depth_and_occlusion():
    far = M.box((0.4, 0.4, 0.02), (0.0, 0.0, 1.01))  # front face at z = 1.0
    near = M.box((0.1, 0.1, 0.02), (0.0, 0.0, 0.61))  # front face at z = 0.6, hides part of far
    hits = R.raycast([far, near], _no_plane(), nthreads=1)
    d = R.pixel_directions()
    x, y = d[:, 0], d[:, 1]
    in_near = (np.abs(x * 0.6) < 0.05) & (np.abs(y * 0.6) < 0.05)
    in_far = (np.abs(x * 1.0) < 0.2) & (np.abs(y * 1.0) < 0.2) & ~in_near
    # Away from the silhouettes (one pixel) the answer is unambiguous.
    interior_near = ndimage.binary_erosion(in_near.reshape(R.H, R.W), iterations=2).reshape(-1)
    interior_far = ndimage.binary_erosion(in_far.reshape(R.H, R.W), iterations=2).reshape(-1)
    assert (hits.geometry[interior_near] == 1).all()
    assert (hits.geometry[interior_far] == 0).all()
    np.testing.assert_allclose(hits.depth[interior_near], 0.6, atol=1e-5)
    np.testing.assert_allclose(hits.depth[interior_far], 1.0, atol=1e-5)
    outside = ~ndimage.binary_dilation((in_near | in_far).reshape(R.H, R.W), iterations=2).reshape(-1)
    assert (hits.geometry[outside] == -1).all() and np.isinf(hits.depth[outside]).all()
    np.testing.assert_allclose(hits.cos_inc[interior_near], 1.0 / np.linalg.norm(d[interior_near], axis=1), atol=1e-5)


def test_raycast_matches_casting_every_ray():
    """Casting only the covered pixels loses no hit: compare with Open3D on all 307200 rays."""
    import open3d as o3d
    import open3d.core as o3c

    rng = np.random.default_rng(3)
    meshes = []
    for _ in range(3):
        R_rand = M.rotation_about(rng.normal(size=3), rng.uniform(0, np.pi))
        tube = M.tube(M.arc((0, 0, 0), 0.1, 0.05, 0, 4.0, "z", 20), 0.004, k=8)
        meshes.append(M.merge([M.box(rng.uniform(0.01, 0.1, 3)), tube]).transformed(
            R_rand, rng.uniform(-0.2, 0.2, 3) + [0, 0, 0.9]))
    hits = R.raycast(meshes, _no_plane(), nthreads=1)
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3c.Tensor(m.vertices.astype(np.float32)), o3c.Tensor(m.triangles.astype(np.uint32)))
    d = R.pixel_directions()
    ans = scene.cast_rays(o3c.Tensor(np.concatenate([np.zeros_like(d), d], 1)), nthreads=1)
    gid = ans["geometry_ids"].numpy().astype(np.int64)
    gid[~np.isfinite(ans["t_hit"].numpy())] = -1
    np.testing.assert_array_equal(hits.geometry, gid)
    assert (gid >= 0).sum() > 1000


def test_plane_depth_is_the_ray_plane_intersection():
    normal = np.array([0.0, -np.cos(0.5), -np.sin(0.5)])  # tilted floor seen from above
    centre = np.array([0.0, 0.6, 1.5])
    axes = np.stack([[1.0, 0.0, 0.0], np.cross(normal, [1.0, 0.0, 0.0])])
    plane = R.Plane(centre, normal, axes, 0.5)
    hits = R.raycast([], plane, nthreads=1)
    d = R.pixel_directions().astype(np.float64)
    s = (normal @ centre) / (d @ normal)
    local = (d * s[:, None] - centre) @ axes.T
    expected = (s > 0) & (np.abs(local).max(1) <= 0.5)
    margin = np.abs(np.abs(local).max(1) - 0.5) > 1e-4  # pixels clearly inside or outside
    np.testing.assert_array_equal((hits.geometry == 0)[margin], expected[margin])
    np.testing.assert_allclose(hits.depth[expected & margin], s[expected & margin], rtol=1e-5)


def test_sensor_noise_follows_sigma_of_depth():
    params = R.SensorParams(dropout=(0.0, 0.0))
    for z in (0.6, 1.5, 3.0):
        hits = R.raycast([], _plane(z), nthreads=1)
        rng = np.random.default_rng(0)
        measured = R.sensor_depth(hits, rng, params)
        centre = (hits.cos_inc > 0.999) & (measured > 0)
        err = measured[centre] - hits.depth[centre]
        assert abs(err.mean()) < 3 * params.sigma(z) / np.sqrt(err.size) + 1e-6
        assert err.std() == pytest.approx(params.sigma(z), rel=0.05)


def test_sensor_range_dropout_and_flying_pixels():
    params = R.SensorParams(dropout=(0.02, 0.02), edge_drop=0.3, edge_mix=0.7)
    near = M.box((0.2, 0.2, 0.02), (0.0, 0.0, 0.81))  # front at 0.8 before a wall at 2.0
    hits = R.raycast([near], _plane(2.0), nthreads=1)
    measured = R.sensor_depth(hits, np.random.default_rng(1), params)
    valid = measured > 0
    assert measured[valid].min() >= R.MIN_RANGE - 0.05 and measured[valid].max() <= R.MAX_RANGE + 0.05
    flat = hits.cos_inc > 0.99
    assert 1 - valid[flat].mean() == pytest.approx(0.02, abs=0.006)
    # Every kept edge pixel of the box lies on the box or between the box and the wall.
    box_px = hits.geometry == 0
    between = valid & box_px & (measured > 0.8 + 0.02) & (measured < 2.0 - 0.02)
    assert between.sum() > 100
    assert (measured[valid & box_px] < 2.0 + 0.05).all()


def test_shade_colors_uses_albedo_plane_and_background():
    box = M.box((0.2, 0.2, 0.02), (0.0, 0.0, 0.81), color=(1.0, 0.0, 0.0))
    plane = R.Plane(np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, -1.0]), np.eye(3)[:2], 0.6)
    hits = R.raycast([box], plane, nthreads=1)
    rgb = R.shade_colors(hits, [box.colors], (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), np.random.default_rng(0))
    assert rgb.dtype == np.uint8 and rgb.shape == (R.H * R.W, 3)
    for g, channel in ((0, 0), (1, 1), (-1, 2)):
        sel = hits.geometry == g
        assert sel.any()
        dominant = np.argmax(rgb[sel].astype(int), axis=1)
        assert (dominant == channel).mean() > 0.99


def test_detection_mask_grows_the_object_and_punches_few_holes():
    mask = np.zeros((R.H, R.W), bool)
    mask[200:300, 250:400] = True
    params = R.SensorParams(dilation=(3, 3), holes=(4, 2, 6))
    det = R.detection_mask(mask.reshape(-1), np.random.default_rng(0), params).reshape(R.H, R.W).astype(bool)
    grown = ndimage.binary_dilation(mask, np.ones((3, 3), bool), iterations=3)
    assert not (det & ~grown).any()  # never farther than the dilation
    assert (det & ~mask).sum() > 0.9 * (grown & ~mask).sum()  # the ring around it leaks in
    lost = (mask & ~det).sum()
    assert lost <= 4 * np.pi * 6**2


def test_patch_field_is_the_normalised_bilinear_interpolation_of_its_grid():
    """The fast gather at chosen pixels against scipy's interpolation of the whole image."""
    from scipy.special import ndtr

    patch = 8.0
    pixels = np.random.default_rng(0).choice(R.H * R.W, 3000, replace=False)
    fast = R.patch_field(np.random.default_rng(5), pixels, patch)
    grid = np.random.default_rng(5).standard_normal((int(R.H / patch) + 2, int(R.W / patch) + 2))
    v, u = np.divmod(pixels, R.W)
    y, x = (v + 0.5) / patch, (u + 0.5) / patch
    slow = ndimage.map_coordinates(grid, [y, x], order=1)
    # The variance of a bilinear blend of unit normals: the sum of the squared weights.
    a, b = y - np.floor(y), x - np.floor(x)
    var = ((1 - a) ** 2 + a**2) * ((1 - b) ** 2 + b**2)
    np.testing.assert_allclose(fast, ndtr(slow / np.sqrt(var)), atol=1e-9)


def test_patch_field_is_uniform_at_every_pixel_and_smooth():
    # A pixel on a grid node, one between nodes, one at a cell centre; many independent fields.
    pixels = np.array([3 * R.W + 3, 100 * R.W + 205, 260 * R.W + 419])
    values = np.stack([R.patch_field(np.random.default_rng(s), pixels, 8.0) for s in range(600)])
    for q in (0.1, 0.25, 0.5, 0.9):
        np.testing.assert_allclose((values < q).mean(0), q, atol=0.06)
    # Neighbouring pixels agree far more than pixels a few patches apart.
    row = R.patch_field(np.random.default_rng(1), 240 * R.W + np.arange(R.W), 8.0)
    assert np.corrcoef(row[:-1], row[1:])[0, 1] > 0.9
    assert abs(np.corrcoef(row[:-40], row[40:])[0, 1]) < 0.3


def _wall(color, gloss: float = 0.0) -> M.Mesh:
    """A 0.8 m square facing the camera at 0.8 m: it fills most of the image."""
    return M.glossy(M.box((0.8, 0.8, 0.01), (0.0, 0.0, 0.805), color), gloss)


@pytest.mark.parametrize("albedo, expected", [(0.0, 0.6), (0.06, 0.3), (0.2, 0.0), (0.9, 0.0)])
def test_dark_surfaces_lose_returns_in_proportion_to_their_darkness(albedo, expected):
    params = R.SensorParams(dark_albedo=0.12, dark_loss=(0.6, 0.6), gloss_loss=(0.0, 0.0))
    wall = _wall((albedo,) * 3)
    hits = R.raycast([wall], _no_plane(), nthreads=1)
    surface = R.surface_at(hits, [wall], (0.5, 0.5, 0.5))
    np.testing.assert_allclose(surface.albedo[hits.geometry == 0], albedo, atol=1e-6)
    lost = R.material_loss(hits, surface, np.random.default_rng(2), params)
    assert lost[hits.geometry == 0].mean() == pytest.approx(expected, abs=0.05)
    assert not lost[hits.geometry < 0].any()


def test_glossy_surfaces_saturate_facing_the_camera_and_reflect_away_obliquely():
    params = R.SensorParams(dark_loss=(0.0, 0.0), gloss_loss=(0.5, 0.5), highlight_cos=0.985)
    wall = _wall((0.7, 0.7, 0.7), gloss=0.8)
    hits = R.raycast([wall], _no_plane(), nthreads=1)
    surface = R.surface_at(hits, [wall], (0.5, 0.5, 0.5))
    lost = R.material_loss(hits, surface, np.random.default_rng(3), params)
    on = hits.geometry == 0
    facing, oblique = on & (hits.cos_inc > 0.99), on & (hits.cos_inc < 0.97)
    # Facing: the highlight (0.8) plus the reflection term, at most 1; obliquely 0.8 * 0.5 * (1 - cos).
    assert lost[facing].mean() == pytest.approx(min(1.0, 0.8 + 0.8 * 0.5 * 0.005), abs=0.05)
    expected = np.mean(0.8 * 0.5 * (1 - hits.cos_inc[oblique]))
    assert lost[oblique].mean() == pytest.approx(expected, abs=0.03)
    matte = R.material_loss(hits, R.Surface(surface.albedo, np.zeros_like(surface.gloss)), np.random.default_rng(3),
                            params)
    assert not matte.any()


def test_table_leak_takes_the_table_rows_below_the_object():
    rng = np.random.default_rng(4)
    obj = np.zeros((R.H, R.W), bool)
    obj[100:180, 200:300] = True
    obj[150:260, 400:460] = True
    table = rng.random((R.H, R.W)) < 0.7
    table &= ~obj
    rows = rng.integers(0, 25, R.W)
    fast = R.table_leak(obj, table, rows)
    slow = np.zeros_like(fast)
    for u in range(R.W):
        for v in np.flatnonzero(table[:, u]):
            slow[v, u] = obj[max(v - rows[u], 0):v, u].any()
    np.testing.assert_array_equal(fast, slow)
    assert fast.any() and not (fast & ~table).any()


def test_detection_mask_leaks_onto_the_table_below_the_object_only():
    mask = np.zeros((R.H, R.W), bool)
    mask[200:300, 250:400] = True
    table = np.zeros((R.H, R.W), bool)
    table[150:, 100:550] = True
    table &= ~mask
    params = R.SensorParams(dilation=(2, 2), holes=(0, 2, 6), table_leak=1.0, table_leak_rows=(10, 20))
    det = R.detection_mask(mask.reshape(-1), np.random.default_rng(0), params, table.reshape(-1))
    det = det.reshape(R.H, R.W).astype(bool)
    ring = ndimage.binary_dilation(mask, np.ones((3, 3), bool), iterations=2)
    extra = det & ~ring
    assert extra.any() and not (extra & ~table).any()
    rows, cols = np.nonzero(extra)
    assert rows.min() >= 300 and rows.max() < 300 + 20 and cols.min() >= 250 and cols.max() < 400
    never = R.SensorParams(dilation=(2, 2), holes=(0, 2, 6), table_leak=0.0)
    det = R.detection_mask(mask.reshape(-1), np.random.default_rng(0), never, table.reshape(-1))
    np.testing.assert_array_equal(det.reshape(R.H, R.W).astype(bool), ring)


def test_background_planes_fill_only_what_nothing_nearer_hides():
    """A table square at 1.5 m, then two unbounded planes behind it: each background pixel holds
    the nearer of the two, at its ray-plane depth, and no table or mesh pixel changes."""
    near = M.box((0.2, 0.2, 0.02), (0.0, 0.0, 0.81))
    table = _plane(1.5, half=0.3)
    tilted_normal = np.array([0.0, -np.sin(0.4), -np.cos(0.4)])
    tilted = R.Plane(np.array([0.0, 0.0, 2.5]), tilted_normal, np.eye(3)[:2], np.inf)
    wall = _plane(3.0, half=np.inf)
    plain = R.raycast([near], table, nthreads=1)
    hits = R.raycast([near], table, nthreads=1, background=(wall, tilted))
    kept = plain.geometry >= 0
    np.testing.assert_array_equal(hits.geometry[kept], plain.geometry[kept])
    np.testing.assert_array_equal(hits.depth[kept], plain.depth[kept])
    d = R.pixel_directions().astype(np.float64)
    s_wall = np.full(len(d), 3.0)
    with np.errstate(divide="ignore"):
        s_tilted = (tilted_normal @ tilted.centre) / (d @ tilted_normal)
    s_tilted[s_tilted <= 0] = np.inf
    nearer_tilted = s_tilted < s_wall
    rest = ~kept & (np.abs(s_tilted - s_wall) > 1e-3)
    np.testing.assert_array_equal(hits.geometry[rest], np.where(nearer_tilted[rest], 3, 2))
    np.testing.assert_allclose(hits.depth[rest], np.minimum(s_wall, s_tilted)[rest], rtol=1e-5)
    assert (hits.geometry[rest] == 2).sum() > 1000 and (hits.geometry[rest] == 3).sum() > 1000
    rgb = R.shade_colors(hits, [near.colors], [(0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)], (1.0, 1.0, 1.0),
                         np.random.default_rng(0))
    for g, channel in ((1, 1), (2, 0), (3, 2)):
        assert (np.argmax(rgb[hits.geometry == g].astype(int), axis=1) == channel).mean() > 0.99
