"""The single-view depth camera: placement, raycasting with Open3D, Kinect-like sensor effects.

Camera frame: OpenCV (x right, y down, z forward), metres. Pinhole 640 x 480, fx = fy = 570,
cx = 320, cy = 240; pixel (u, v) looks along ((u - cx) / fx, (v - cy) / fy, 1), images are
flattened row-major (index v * W + u). World frame: +y up, the support plane is y = its height.

All parts sit in ONE ``RaycastingScene``, so they occlude each other, and the geometry id of a
hit tells which part a pixel sees; the support plane under the object is intersected in closed
form where no part is hit (seen from above, it can never hide a part), and so are optional
background planes (a floor, a wall) where neither a part nor the support plane is.

Ground-truth labels follow the ray: a pixel is labelled with the surface its ray hits, whatever
the sensor does to its depth. A flying pixel (an edge pixel whose depth is pulled towards the
farther surface behind it) thus keeps the label of the nearer surface, the one it belongs to.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage
from scipy.special import ndtr

from .meshes import Mesh

H, W = 480, 640
FX = FY = 570.0
CX, CY = 320.0, 240.0
INTRINSICS = np.array([[FX, 0.0, CX], [0.0, FY, CY], [0.0, 0.0, 1.0]])
MIN_RANGE, MAX_RANGE = 0.25, 5.0  # metres; nearer or farther returns are invalid, like a Kinect


@dataclass(frozen=True)
class SensorParams:
    """Sensor effects; defaults follow a Kinect-class structured-light camera.

    noise_a, noise_b     depth noise sigma(z) = a + b (z - 0.4)^2 metres (Nguyen et al. 2012)
    dropout              (lo, hi) range of the per-scan rate of randomly missing pixels
    grazing_cos          returns whose |cos incidence| is below this are mostly lost
    edge_jump            a depth step (metres) to a neighbour that marks an edge pixel
    edge_drop, edge_mix  chance that an edge pixel is lost / becomes a "flying pixel" between
                         the two surfaces
    dark_albedo          surfaces darker than this albedo (luminance 0..1) lose returns ...
    dark_loss            ... with a chance up to this (lo, hi) per-scan range at albedo 0
    gloss_loss           (lo, hi) per-scan chance that a fully glossy surface loses a return,
                         times 1 - |cos incidence| (the pattern is reflected away)
    highlight_cos        glossy returns with |cos incidence| above this saturate: lost with a
                         chance equal to the gloss
    loss_patch           pixels; dark and glossy losses come in patches about this size
    dilation             (lo, hi) pixels by which the detector's mask overgrows the object
    holes                (max count, min radius px, max radius px) of holes in that mask
    table_leak           chance per scan that the mask also spreads onto the table below the
                         object in the image ...
    table_leak_rows      ... by (lo, hi) pixel rows, varying smoothly along the silhouette
    """

    noise_a: float = 0.0012
    noise_b: float = 0.0019
    dropout: tuple[float, float] = (0.003, 0.02)
    grazing_cos: float = 0.1
    edge_jump: float = 0.03
    edge_drop: float = 0.35
    edge_mix: float = 0.25
    dark_albedo: float = 0.12
    dark_loss: tuple[float, float] = (0.2, 0.8)
    gloss_loss: tuple[float, float] = (0.2, 0.6)
    highlight_cos: float = 0.985
    loss_patch: float = 8.0
    dilation: tuple[int, int] = (2, 5)
    holes: tuple[int, int, int] = (4, 2, 6)
    table_leak: float = 0.5
    table_leak_rows: tuple[int, int] = (3, 20)

    def sigma(self, z: np.ndarray) -> np.ndarray:
        """Depth noise standard deviation (metres) at depth z (metres), same shape as z."""
        return self.noise_a + self.noise_b * (z - 0.4) ** 2


@dataclass(frozen=True)
class Camera:
    """A camera pose: ``R_cam_world`` (3, 3) and the camera centre ``position_world`` (3,).

    A world point X maps to the camera frame as R_cam_world (X - position_world).
    """

    R_cam_world: np.ndarray
    position_world: np.ndarray

    @property
    def t_cam_world(self) -> np.ndarray:
        return -self.R_cam_world @ self.position_world


@lru_cache(maxsize=1)
def pixel_directions() -> np.ndarray:
    """(H*W, 3) float32: each pixel's ray direction in the camera frame, z component 1."""
    v, u = np.mgrid[0:H, 0:W]
    d = np.stack([(u - CX) / FX, (v - CY) / FY, np.ones_like(u, float)], -1).reshape(-1, 3)
    return d.astype(np.float32)


def look_at(position, target, roll: float = 0.0, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(3, 3) R_cam_world of an OpenCV camera at ``position`` looking at ``target`` (world (3,)).

    Image "down" is world -``up``; ``roll`` (radians) then turns the camera about its optical axis.
    """
    z = np.asarray(target, float) - np.asarray(position, float)
    z /= np.linalg.norm(z)
    down = -np.asarray(up, float)
    y = down - (down @ z) * z
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    R = np.stack([x, y, z])
    c, s = np.cos(roll), np.sin(roll)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R


def _extent(points_rel_cam: np.ndarray, distance: float):
    """Projected (u min, u max, v min, v max) of points (N, 3) given relative to the look-at
    point in camera axes, with the camera ``distance`` behind that point."""
    z = points_rel_cam[:, 2] + distance
    u = FX * points_rel_cam[:, 0] / z + CX
    v = FY * points_rel_cam[:, 1] / z + CY
    return u.min(), u.max(), v.min(), v.max()


def fit_distance(points_world: np.ndarray, target: np.ndarray, R_cam_world: np.ndarray,
                 fill: float, margin_px: float = 8.0) -> float:
    """Camera distance from ``target`` so that the points (N, 3) span ``fill`` of the image width.

    The distance grows further when the object would leave the image (or come nearer than
    MIN_RANGE + 5 cm), so a tall object may fill less than ``fill`` of the width.
    """
    rel = (points_world - target) @ R_cam_world.T
    lo = max(MIN_RANGE + 0.05 + max(float(np.max(-rel[:, 2])), 0.0), 0.05)

    def width(d):
        u0, u1, _, _ = _extent(rel, d)
        return u1 - u0

    goal = fill * W
    if width(lo) <= goal:
        d = lo
    else:
        hi = lo * 2
        while width(hi) > goal:
            hi *= 2
        for _ in range(40):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if width(mid) > goal else (lo, mid)
        d = hi
    for _ in range(60):
        u0, u1, v0, v1 = _extent(rel, d)
        if u0 >= margin_px and u1 <= W - margin_px and v0 >= margin_px and v1 <= H - margin_px:
            break
        d *= 1.04
    return float(d)


@dataclass
class RayHits:
    """Raycast results per pixel, row-major (H*W,).

    depth      float32, z in the camera frame (inf where nothing is hit)
    geometry   int32, index of the hit mesh in the list given to :func:`raycast`, -1 on a miss
    primitive  int32, triangle index within that mesh (undefined on a miss)
    cos_inc    float32, |cos| of the angle between the ray and the hit triangle's normal
    """

    depth: np.ndarray
    geometry: np.ndarray
    primitive: np.ndarray
    cos_inc: np.ndarray


@lru_cache(maxsize=1)
def _inverse_ray_lengths() -> np.ndarray:
    """(H*W,) float32: 1 / |d| of each pixel's :func:`pixel_directions` d."""
    return (1.0 / np.linalg.norm(pixel_directions().astype(np.float64), axis=1)).astype(np.float32)


@lru_cache(maxsize=1)
def _rays() -> np.ndarray:
    """(H*W, 6) float32: Open3D rays (origin, direction) of every pixel, camera frame."""
    dirs = pixel_directions()
    return np.ascontiguousarray(np.concatenate([np.zeros_like(dirs), dirs], 1))


def coverage(meshes_cam: list[Mesh]) -> np.ndarray:
    """(H*W,) bool: pixels inside the image bounding box of some projected triangle.

    Every pixel whose ray can hit a mesh (camera frame, all vertices in front of the camera) is
    marked, so casting only these rays loses nothing; on a typical object this is a third to a
    half of the object's bounding window.
    """
    boxes = []
    for m in meshes_cam:
        v = m.vertices
        u_px = FX * v[:, 0] / v[:, 2] + CX
        v_px = FY * v[:, 1] / v[:, 2] + CY
        tu, tv = u_px[m.triangles], v_px[m.triangles]  # (T, 3)
        boxes.append(np.stack([
            np.clip(np.ceil(tv.min(1) - 0.5), 0, H), np.clip(np.floor(tv.max(1) + 0.5) + 1, 0, H),
            np.clip(np.ceil(tu.min(1) - 0.5), 0, W), np.clip(np.floor(tu.max(1) + 0.5) + 1, 0, W),
        ], 1).astype(np.int64))  # rows r0..r1-1, columns c0..c1-1 (pixel centres at integers)
    mask = np.zeros((H, W), bool)
    if not boxes:
        return mask.reshape(-1)
    r0, r1, c0, c1 = np.concatenate(boxes).T
    keep = (r1 > r0) & (c1 > c0)
    if not keep.any():
        return mask.reshape(-1)
    r0, r1, c0, c1 = r0[keep], r1[keep], c0[keep], c1[keep]
    # Mark the boxes with a 2D difference array, summed over the window that holds them all.
    top, bottom, left, right = r0.min(), r1.max(), c0.min(), c1.max()
    diff = np.zeros((bottom - top + 1, right - left + 1), np.int32)
    np.add.at(diff, (r0 - top, c0 - left), 1)
    np.add.at(diff, (r0 - top, c1 - left), -1)
    np.add.at(diff, (r1 - top, c0 - left), -1)
    np.add.at(diff, (r1 - top, c1 - left), 1)
    mask[top:bottom, left:right] = diff.cumsum(0).cumsum(1)[:-1, :-1] > 0
    return mask.reshape(-1)


@dataclass(frozen=True)
class Plane:
    """A square support plane (a table top) in the camera frame.

    centre (3,), normal (3,) unit, axes (2, 3) two unit in-plane directions, half_size metres
    (``np.inf``: an unbounded plane, such as a floor or a wall)
    """

    centre: np.ndarray
    normal: np.ndarray
    axes: np.ndarray
    half_size: float


def raycast(meshes_cam: list[Mesh], plane: Plane, nthreads: int = 0,
            background: tuple[Plane, ...] = ()) -> RayHits:
    """Cast every pixel's ray into one scene of all ``meshes_cam`` (camera frame) and a plane.

    The meshes (geometry 0..P-1) share one Open3D ``RaycastingScene`` and occlude each other;
    the support plane (geometry P) is intersected in closed form where no mesh is hit: it lies
    below the object and faces a camera above it, so it never hides a mesh. Only the rays that
    :func:`coverage` marks are cast into the scene. The ``background`` planes (geometry P + 1
    ..., behind the object and the support plane) are intersected where nothing nearer is hit;
    where two of them are, the nearer wins.
    """
    import open3d as o3d
    import open3d.core as o3c

    P = len(meshes_cam)
    n = H * W
    depth = np.full(n, np.inf, np.float32)
    geometry = np.full(n, -1, np.int32)
    primitive = np.zeros(n, np.int32)
    cos_inc = np.zeros(n, np.float32)
    inv_norm = _inverse_ray_lengths()

    pix = np.flatnonzero(coverage(meshes_cam))
    if pix.size:
        scene = o3d.t.geometry.RaycastingScene()
        for m in meshes_cam:
            scene.add_triangles(o3c.Tensor(np.ascontiguousarray(m.vertices, np.float32)),
                                o3c.Tensor(np.ascontiguousarray(m.triangles, np.uint32)))
        rays = _rays()[pix]
        ans = scene.cast_rays(o3c.Tensor(rays), nthreads=nthreads)
        t_hit = ans["t_hit"].numpy()
        hit = np.isfinite(t_hit)
        sel = pix[hit]
        depth[sel] = t_hit[hit]
        geometry[sel] = ans["geometry_ids"].numpy()[hit]
        primitive[sel] = ans["primitive_ids"].numpy()[hit]
        nrm, d = ans["primitive_normals"].numpy()[hit], rays[hit, 3:]
        cos_inc[sel] = np.abs(np.sum(nrm * d, axis=1)) * inv_norm[sel]

    # The plane in closed form on the (H, W) grid of normalised image coordinates: along the
    # ray of pixel (u, v), a . d = a_x x_u + a_y y_v + a_z for any 3-vector a.
    xs = ((np.arange(W) - CX) / FX).astype(np.float32)[None, :]
    ys = ((np.arange(H) - CY) / FY).astype(np.float32)[:, None]

    def dot_dir(a):
        return (np.float32(a[0]) * xs + np.float32(a[1]) * ys + np.float32(a[2])).reshape(-1)

    for k, flat in enumerate((plane, *background)):
        denom = dot_dir(flat.normal)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.float32(np.dot(flat.normal, flat.centre)) / denom
        # The support plane fills what no mesh hides; a background plane also what a farther
        # background plane took.
        free = (geometry < 0) if k == 0 else (geometry < 0) | ((geometry > P) & (s < depth))
        on_plane = free & (s > 0) & np.isfinite(s)
        if np.isfinite(flat.half_size):
            for axis in flat.axes:
                on_plane &= np.abs(s * dot_dir(axis) - np.float32(np.dot(axis, flat.centre))) <= flat.half_size
        idx = np.flatnonzero(on_plane)
        depth[idx] = s[idx]
        geometry[idx] = P + k
        cos_inc[idx] = np.abs(denom[idx]) * inv_norm[idx]
    return RayHits(depth, geometry, primitive, cos_inc)


def _hit_rows(hits: RayHits, triangle_counts: list[int], num_planes: int = 1) -> np.ndarray:
    """(H*W,) int32: each pixel's row in a table of every mesh's triangles (mesh by mesh, in the
    order of ``triangle_counts``), then one row per plane (the support plane, then any background
    planes, :func:`raycast`'s geometry order) and one for the background."""
    P = len(triangle_counts)
    offsets = np.cumsum([0] + list(triangle_counts)).astype(np.int32)
    geom = hits.geometry
    index = np.full(geom.shape[0], offsets[-1] + num_planes, np.int32)  # background
    on_plane = np.flatnonzero(geom >= P)
    index[on_plane] = offsets[-1] + geom[on_plane] - P
    on_mesh = np.flatnonzero((geom >= 0) & (geom < P))
    index[on_mesh] = offsets[geom[on_mesh]] + hits.primitive[on_mesh]
    return index


@dataclass
class Surface:
    """What each pixel's ray hits, as the depth sensor cares about it; row-major (H*W,) float32.

    albedo  luminance 0..1 of the hit surface's albedo (1 where nothing is hit)
    gloss   0 matte .. 1 mirror-like (0 on the support plane and where nothing is hit)
    """

    albedo: np.ndarray
    gloss: np.ndarray


def surface_at(hits: RayHits, meshes: list[Mesh], plane_color) -> Surface:
    """The :class:`Surface` of every pixel, from the hit triangle of ``meshes`` (the list given to
    :func:`raycast`) or a plane: the support plane of albedo ``plane_color`` (3,), or (K, 3) of
    it and the background planes after it."""
    plane_colors = np.asarray(plane_color, np.float32).reshape(-1, 3)
    rows = _hit_rows(hits, [m.num_triangles for m in meshes], len(plane_colors))
    luma = np.array([0.299, 0.587, 0.114], np.float32)
    albedo = np.concatenate([m.colors @ luma for m in meshes] + [plane_colors @ luma, np.float32([1.0])])
    gloss = np.concatenate([m.gloss for m in meshes] + [np.zeros(len(plane_colors) + 1, np.float32)])
    return Surface(albedo[rows].astype(np.float32), gloss[rows].astype(np.float32))


def patch_field(rng: np.random.Generator, pixels: np.ndarray, patch: float) -> np.ndarray:
    """(M,) float64 in (0, 1) at the row-major ``pixels`` (M,) of one smooth random image.

    A grid of standard normals one node per ``patch`` pixels, interpolated bilinearly and divided
    by the interpolation's own standard deviation, is normal at every pixel; its normal CDF is
    then uniform on (0, 1) at every pixel, and correlated over about ``patch`` pixels. So
    ``patch_field(...) < p`` loses a share p of the pixels, in patches.
    """
    g = rng.standard_normal((int(H / patch) + 2, int(W / patch) + 2))
    v, u = np.divmod(np.asarray(pixels, np.int64), W)
    y, x = (v + 0.5) / patch, (u + 0.5) / patch
    i, j = y.astype(np.int64), x.astype(np.int64)
    a, b = y - i, x - j
    f = (g[i, j] * (1 - a) * (1 - b) + g[i + 1, j] * a * (1 - b)
         + g[i, j + 1] * (1 - a) * b + g[i + 1, j + 1] * a * b)
    var = ((1 - a) ** 2 + a**2) * ((1 - b) ** 2 + b**2)
    return ndtr(f / np.sqrt(var))


def material_loss(hits: RayHits, surface: Surface, rng: np.random.Generator, params: SensorParams) -> np.ndarray:
    """(H*W,) bool: returns lost on dark or glossy surfaces, in patches (:func:`patch_field`).

    The chance of a loss is dark * max(0, 1 - albedo / dark_albedo) + gloss * (shine * (1 - |cos|)
    + [|cos| > highlight_cos]), with the scan's dark and shine drawn from ``dark_loss`` and
    ``gloss_loss``: dark surfaces absorb the projected pattern, glossy ones reflect it away or,
    facing the camera, saturate.
    """
    dark = rng.uniform(*params.dark_loss)
    shine = rng.uniform(*params.gloss_loss)
    cos = hits.cos_inc
    chance = dark * np.clip(1.0 - surface.albedo / params.dark_albedo, 0.0, 1.0)
    chance += surface.gloss * (shine * (1.0 - cos) + (cos > params.highlight_cos))
    lost = np.zeros(cos.shape[0], bool)
    at = np.flatnonzero(chance > 0)
    lost[at] = patch_field(rng, at, params.loss_patch) < chance[at]
    return lost


def sensor_depth(hits: RayHits, rng: np.random.Generator, params: SensorParams,
                 surface: Surface | None = None) -> np.ndarray:
    """(H*W,) float32 measured depth: noise, dropout, grazing loss, edge effects, and with a
    ``surface`` the losses on dark and glossy surfaces (:func:`material_loss`); 0 = no return."""
    z = hits.depth.copy()
    valid = (z >= MIN_RANGE) & (z <= MAX_RANGE)  # false on misses (inf)
    # An edge pixel has a 4-neighbour much farther away (the far side of a silhouette).
    img = np.where(valid, z, -np.inf).reshape(H, W)
    far = np.full((H, W), -np.inf, np.float32)
    np.maximum(far[1:], img[:-1], out=far[1:])
    np.maximum(far[:-1], img[1:], out=far[:-1])
    np.maximum(far[:, 1:], img[:, :-1], out=far[:, 1:])
    np.maximum(far[:, :-1], img[:, 1:], out=far[:, :-1])
    far = far.reshape(-1)
    edge = np.flatnonzero(valid & (far - z > params.edge_jump))
    draw = rng.random(edge.size)
    flying = edge[(draw >= params.edge_drop) & (draw < params.edge_drop + params.edge_mix)]
    z[flying] += rng.uniform(0.2, 0.8, flying.size).astype(np.float32) * (far[flying] - z[flying])
    valid[edge[draw < params.edge_drop]] = False
    grazing = np.flatnonzero(valid & (hits.cos_inc < params.grazing_cos))
    valid[grazing[rng.random(grazing.size) < 0.85]] = False
    if surface is not None:
        valid &= ~material_loss(hits, surface, rng, params)
    valid &= rng.random(z.size, dtype=np.float32) >= rng.uniform(*params.dropout)
    zv = np.where(valid, z, np.float32(0.0))
    sigma = params.sigma(zv) * (1.0 + 1.5 * (1.0 - hits.cos_inc) ** 2)
    zv += rng.standard_normal(z.size, dtype=np.float32) * sigma
    return np.where(valid & (zv > 0), zv, np.float32(0.0)).astype(np.float32)


def table_leak(object_img: np.ndarray, table_img: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(H, W) bool: table pixels within ``rows[u]`` rows below an object pixel of their column u.

    object_img, table_img  (H, W) bool; rows (W,) int >= 0
    """
    count = np.concatenate([np.zeros((1, W), np.int64), np.cumsum(object_img, 0)])  # (H + 1, W)
    top = np.clip(np.arange(H)[:, None] - rows[None, :], 0, H)
    # Object pixels in rows top..v-1 of the column: count[v] - count[top].
    above = count[:-1] - np.take_along_axis(count, top, 0)
    return table_img & (above > 0)


def detection_mask(object_mask: np.ndarray, rng: np.random.Generator, params: SensorParams,
                   table_mask: np.ndarray | None = None) -> np.ndarray:
    """(H*W,) uint8 detector output: the true object mask (H*W,) bool grown by a few pixels,
    with a few small holes, so background pixels next to the object leak in as outliers.

    With ``table_mask`` (H*W,) bool, the pixels that see the table, the mask spreads onto the
    table below the object in the image in a share ``table_leak`` of the scans, as detectors
    often take in the surface an object stands on.
    """
    img = object_mask.reshape(H, W)
    grown = ndimage.binary_dilation(img, np.ones((3, 3), bool), iterations=int(rng.integers(params.dilation[0], params.dilation[1] + 1)))
    if table_mask is not None and rng.random() < params.table_leak:
        lo, hi = params.table_leak_rows
        # The depth of the leak varies along the silhouette: a smooth field over the columns.
        reach = patch_field(rng, np.arange(W), 40.0)
        grown |= table_leak(img, table_mask.reshape(H, W), np.round(lo + (hi - lo) * reach).astype(np.int64))
    inside = np.flatnonzero(img)
    n_holes = int(rng.integers(0, params.holes[0] + 1)) if inside.size else 0
    if n_holes:
        vv, uu = np.mgrid[0:H, 0:W]
        for centre in rng.choice(inside, n_holes):
            cv, cu = divmod(int(centre), W)
            radius = rng.uniform(params.holes[1], params.holes[2])
            win = (slice(max(cv - 8, 0), cv + 9), slice(max(cu - 8, 0), cu + 9))
            grown[win] &= (vv[win] - cv) ** 2 + (uu[win] - cu) ** 2 > radius**2
    return grown.reshape(-1).astype(np.uint8)


def shade_colors(hits: RayHits, albedo_per_mesh: list[np.ndarray], plane_color, background,
                 rng: np.random.Generator) -> np.ndarray:
    """(H*W, 3) uint8 image: the hit triangle's albedo under a diffuse light plus camera noise.

    albedo_per_mesh  per mesh of the scene, (T, 3) float albedo of its triangles
    plane_color      (3,) albedo of the support plane (geometry index len(albedo_per_mesh)), or
                     (K, 3): of it and the background planes after it (:func:`raycast`)
    background       (3,) colour of pixels that hit nothing
    """
    plane_colors = np.asarray(plane_color, np.float32).reshape(-1, 3)
    table = np.concatenate(list(albedo_per_mesh) + [plane_colors, np.asarray(background, np.float32).reshape(1, 3)])
    table = (table * 255).astype(np.float32)
    geom = hits.geometry
    index = _hit_rows(hits, [a.shape[0] for a in albedo_per_mesh], len(plane_colors))
    diffuse, ambient = np.float32(rng.uniform(0.55, 0.75)), np.float32(rng.uniform(0.3, 0.45))
    gain = np.float32(rng.uniform(0.85, 1.15))
    light = np.where(geom >= 0, diffuse * hits.cos_inc + ambient, np.float32(1.0)) * gain
    # Sensor noise, mostly in brightness: one draw per pixel shared by the channels.
    light += rng.standard_normal(geom.shape[0], dtype=np.float32) * np.float32(0.015)
    rgb = table[index]
    rgb *= light[:, None]
    np.clip(rgb, 0.0, 254.5, out=rgb)
    rgb += 0.5
    return rgb.astype(np.uint8)
