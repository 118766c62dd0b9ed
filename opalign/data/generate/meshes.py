"""Triangle-mesh primitives in numpy: boxes, bevelled superellipse prisms, trays, lofts, tubes.

Units are metres. A :class:`Mesh` holds vertices (V, 3) float64, triangles (T, 3) int32, one
albedo per triangle (T, 3) float32 in 0..1 and one gloss per triangle (T,) float32 in 0..1 (how
mirror-like the surface is: the depth sensor loses returns on glossy surfaces). Triangle winding
is not kept consistent: the renderer hits both sides of a face and shades by ``|n . v|``, so no
primitive needs outward normals.

Most shapes are *lofts*: a stack of closed rings with the same vertex count, joined strip by
strip. Rings that are all sampled along the same rays from one centre (see :func:`superellipse`)
join into valid surfaces even when their outlines differ (a rounded rectangle joined to a circle
makes a plate with a round hole), which is how bevels, recesses and hollow shells are built
without boolean operations.

Plane axes: a prism or tray ``along`` an axis has its outline in the other two axes, written
(u, v) below: along "y" -> (u, v) = (x, z); along "z" -> (x, y); along "x" -> (z, y).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

# Columns are the world directions of the outline's u, v and of the extrusion height h.
_FRAMES = {
    "x": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]).T,
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]).T,
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).T,
}
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Mesh:
    """A triangle soup with per-triangle albedo and gloss.

    vertices  (V, 3) float64, metres
    triangles (T, 3) int32, indices into vertices
    colors    (T, 3) float32, albedo 0..1
    gloss     (T,) float32, 0 matte .. 1 mirror-like; matte (zeros) when not given
    """

    vertices: np.ndarray
    triangles: np.ndarray
    colors: np.ndarray
    gloss: np.ndarray | None = None

    def __post_init__(self):
        if self.gloss is None:
            object.__setattr__(self, "gloss", np.zeros(self.triangles.shape[0], np.float32))

    def transformed(self, R: np.ndarray, t) -> "Mesh":
        """The mesh with every vertex q moved to ``R q + t``; R (3, 3), t (3,)."""
        return replace(self, vertices=self.vertices @ np.asarray(R, float).T + np.asarray(t, float))

    def translated(self, t) -> "Mesh":
        return replace(self, vertices=self.vertices + np.asarray(t, float))

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: the axis-aligned bounding box, min row then max row."""
        return np.stack([self.vertices.min(0), self.vertices.max(0)])

    @property
    def num_triangles(self) -> int:
        return int(self.triangles.shape[0])


def _color_rows(color, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(color, np.float32).reshape(1, 3), (n, 3)).copy()


def merge(meshes) -> Mesh:
    """One mesh holding every triangle of ``meshes`` (a non-empty sequence of Mesh)."""
    meshes = list(meshes)
    offsets = np.cumsum([0] + [m.vertices.shape[0] for m in meshes[:-1]])
    return Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.triangles + o for m, o in zip(meshes, offsets)]).astype(np.int32),
        np.concatenate([m.colors for m in meshes]),
        np.concatenate([m.gloss for m in meshes]),
    )


def glossy(mesh: Mesh, gloss: float) -> Mesh:
    """``mesh`` with every triangle's gloss set to ``gloss`` (0 matte .. 1 mirror-like)."""
    return replace(mesh, gloss=np.full(mesh.num_triangles, gloss, np.float32))


def box(size, center=(0.0, 0.0, 0.0), color=(0.7, 0.7, 0.7)) -> Mesh:
    """An axis-aligned box with extents ``size`` (3,) centred at ``center`` (3,); 12 triangles."""
    half = np.asarray(size, float) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    faces = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
        np.int32,
    )
    return Mesh(corners * half + np.asarray(center, float), faces, _color_rows(color, 12))


def loft(rings, colors, cap_start: bool = False, cap_end: bool = False, closed: bool = False) -> Mesh:
    """Join a stack of rings into a surface.

    rings   (S, K, 3) float: S closed rings of K points each, point k of one ring joined to point
            k of the next
    colors  (3,) one albedo for all, or (S - 1 + closed, 3) one per strip between rings (the
            caps take the colour of the ring's neighbouring strip)
    cap_*   close the first / last ring with a fan from its centroid (convex rings only)
    closed  also join the last ring back to the first (a torus-like surface)
    """
    rings = np.asarray(rings, float)
    S, K = rings.shape[:2]
    n_strips = S - 1 + int(closed)
    colors = np.asarray(colors, np.float32).reshape(-1, 3)
    if colors.shape[0] == 1:
        colors = np.repeat(colors, n_strips, 0)
    s = np.arange(n_strips)[:, None]
    k = np.arange(K)[None, :]
    a = s * K + k
    b = s * K + (k + 1) % K
    c = ((s + 1) % S) * K + (k + 1) % K
    d = ((s + 1) % S) * K + k
    tris = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)], 1).reshape(-1, 3)
    tri_colors = np.repeat(colors, 2 * K, 0)
    verts = [rings.reshape(-1, 3)]
    parts_tris, parts_cols = [tris], [tri_colors]
    n_verts = S * K
    for use, ring_index, col in ((cap_start, 0, colors[0]), (cap_end, S - 1, colors[-1])):
        if not use:
            continue
        verts.append(rings[ring_index].mean(0, keepdims=True))
        centre = n_verts
        n_verts += 1
        ring_ids = ring_index * K + np.arange(K)
        parts_tris.append(np.stack([np.full(K, centre), ring_ids, np.roll(ring_ids, -1)], -1))
        parts_cols.append(_color_rows(col, K))
    return Mesh(
        np.concatenate(verts),
        np.concatenate(parts_tris).astype(np.int32),
        np.concatenate(parts_cols).astype(np.float32),
    )


def ray_directions(k: int) -> np.ndarray:
    """(K, 2) float64: unit directions at angles 2 pi i / K, i = 0..K-1."""
    ang = 2 * np.pi * np.arange(k) / k
    return np.stack([np.cos(ang), np.sin(ang)], -1)


def superellipse(a: float, b: float, exponent: float, k: int = 48, centre=(0.0, 0.0),
                 origin=None) -> np.ndarray:
    """(K, 2) float64 points of the curve |u/a|^n + |v/b|^n = 1 shifted to ``centre``.

    Points lie on the K rays of :func:`ray_directions` cast from ``origin`` (default: the centre),
    which must lie inside the curve; from the centre, with K a multiple of 4, the points include
    the four extremes, so the curve's bounding box is exactly 2a x 2b. Exponent 2 is an ellipse; large exponents approach the
    rectangle 2a x 2b with rounded corners. Rings sampled from one origin join into valid lofts.
    """
    dirs = ray_directions(k)
    centre = np.asarray(centre, float)
    origin = centre if origin is None else np.asarray(origin, float)
    o = origin - centre
    a, b = max(a, 1e-6), max(b, 1e-6)

    def inside(s):
        p = o + s[:, None] * dirs
        return np.abs(p[:, 0] / a) ** exponent + np.abs(p[:, 1] / b) ** exponent <= 1.0

    if not np.any(o):
        # Closed form along rays from the centre (only exactly there: an origin a hair off the
        # centre must still cast its rays from itself).
        r = (np.abs(dirs[:, 0] / a) ** exponent + np.abs(dirs[:, 1] / b) ** exponent) ** (-1.0 / exponent)
        return centre + r[:, None] * dirs
    lo = np.zeros(k)
    hi = np.full(k, 2.0 * (a + b) + np.linalg.norm(o))
    for _ in range(40):
        mid = (lo + hi) / 2
        ins = inside(mid)
        lo = np.where(ins, mid, lo)
        hi = np.where(ins, hi, mid)
    return origin + lo[:, None] * dirs


def place(points_uv: np.ndarray, h: float, along: str, center) -> np.ndarray:
    """(K, 3): outline points (K, 2) in the (u, v) plane of axis ``along``, at height ``h``."""
    frame = _FRAMES[along]
    uvh = np.concatenate([points_uv, np.full((points_uv.shape[0], 1), h)], 1)
    return uvh @ frame.T + np.asarray(center, float)


def _in_plane(size, along: str) -> tuple[float, float, float]:
    """(u extent, v extent, height) of a 3D ``size`` for a prism along ``along``."""
    size = np.asarray(size, float)
    frame = _FRAMES[along]
    u, v, h = (float(np.abs(frame[:, i]) @ size) for i in range(3))
    return u, v, h


def prism(size, along: str = "y", exponent: float = 2.0, bevel: float = 0.0, center=(0.0, 0.0, 0.0),
          color=(0.7, 0.7, 0.7), k: int = 48, top_scale: float = 1.0, side_color=None) -> Mesh:
    """A superellipse prism filling the box ``size`` (3,) at ``center``, extruded along ``along``.

    exponent   2: elliptic cylinder; 4..30: rounded rectangle, sharper as it grows
    bevel      chamfer width (metres) on both end edges, at most a third of the height
    top_scale  the +h end outline is scaled by this (a frustum when != 1)
    side_color albedo of the side wall (default ``color``); the end faces take ``color``
    """
    a, b, height = (x / 2 for x in _in_plane(size, along))
    bevel = float(np.clip(bevel, 0.0, min(height * 2 / 3, a * 0.9, b * 0.9)))
    side = color if side_color is None else side_color
    scales = [1.0, top_scale]
    rings = []
    levels = [(-height, 0.0), (height, 0.0)]
    if bevel > 0:
        levels = [(-height, bevel), (-height + bevel, 0.0), (height - bevel, 0.0), (height, bevel)]
    for h, inset in levels:
        f = (h + height) / (2 * height)
        s = scales[0] + (scales[1] - scales[0]) * f
        rings.append(place(superellipse(a * s - inset, b * s - inset, exponent, k), h, along, center))
    strip_cols = [color, side, color] if bevel > 0 else [side]
    cols = np.array(strip_cols, np.float32)
    return loft(np.stack(rings), cols, cap_start=True, cap_end=True)


def dished_prism(size, dish_size, dish_depth: float, dish_offset=(0.0, 0.0), along: str = "y",
                 exponent: float = 12.0, dish_exponent: float = 30.0, bevel: float = 0.0,
                 dish_on_top: bool = True, center=(0.0, 0.0, 0.0), color=(0.7, 0.7, 0.7),
                 dish_color=None, side_color=None, k: int = 64) -> Mesh:
    """A :func:`prism` with a shallow recess sunk into one end face (a keyboard well, a screen).

    dish_size    (2,) the recess's (u, v) extents; dish_offset (2,) its centre's (u, v) offset
    dish_depth   metres below the end face; the recess must lie inside the outline
    dish_on_top  recess in the +``along`` end face, else in the -``along`` one
    """
    a, b, height = (x / 2 for x in _in_plane(size, along))
    da, db = dish_size[0] / 2, dish_size[1] / 2
    o = np.asarray(dish_offset, float)
    bevel = float(np.clip(bevel, 0.0, min(height * 2 / 3, 0.3 * a, 0.3 * b)))
    sgn = 1.0 if dish_on_top else -1.0
    side = color if side_color is None else side_color
    dish_color = color if dish_color is None else dish_color
    levels = [(-height, bevel), (-height + bevel, 0.0), (height - bevel, 0.0), (height, bevel)]
    rings = [place(superellipse(a - inset, b - inset, exponent, k, origin=o), sgn * h, along, center)
             for h, inset in levels]
    dish = superellipse(da, db, dish_exponent, k, centre=o)
    # Shrink the recess until it clears the rim by a margin (rounded corners cut into it).
    ra, rb = a - bevel, b - bevel
    for _ in range(60):
        level = np.abs(dish[:, 0] / ra) ** exponent + np.abs(dish[:, 1] / rb) ** exponent
        if level.max() <= 0.9:
            break
        dish = o + (dish - o) * 0.98
    rings.append(place(dish, sgn * height, along, center))
    rings.append(place(dish, sgn * (height - dish_depth), along, center))
    cols = np.array([color, side, color, color, dish_color], np.float32)
    return loft(np.stack(rings), cols, cap_start=True, cap_end=True)


def extrude(outline, h0: float, h1: float, along: str = "z", center=(0.0, 0.0, 0.0),
            color=(0.7, 0.7, 0.7)) -> Mesh:
    """A prism of the convex outline (K, 2) in the (u, v) plane of ``along``, from height h0 to h1."""
    outline = np.asarray(outline, float)
    rings = np.stack([place(outline, h0, along, center), place(outline, h1, along, center)])
    return loft(rings, color, cap_start=True, cap_end=True)


def cylinder(radius: float, height: float, along: str = "y", center=(0.0, 0.0, 0.0),
             color=(0.7, 0.7, 0.7), k: int = 32, bevel: float = 0.0) -> Mesh:
    """A circular cylinder of ``radius`` and ``height`` along ``along`` centred at ``center``."""
    size = np.zeros(3)
    size[_AXIS_INDEX[along]] = height
    size[[i for i in range(3) if i != _AXIS_INDEX[along]]] = 2 * radius
    return prism(size, along, 2.0, bevel, center, color, k)


def tray(size, along: str = "y", wall: float = 0.01, floor: float | None = None,
         exponent: float = 20.0, center=(0.0, 0.0, 0.0), color=(0.7, 0.7, 0.7), inner_color=None,
         k: int = 64, top_scale: float = 1.0, bevel: float = 0.0, bands: int = 1,
         band_color=None) -> Mesh:
    """An open shell (a box without its +``along`` face) filling ``size`` (3,) at ``center``.

    wall / floor   thicknesses in metres (floor defaults to wall)
    top_scale      scale of the open end's outline (a basket's flared wall when > 1)
    bevel          chamfer on the closed end's outer edge
    bands          the outer wall split into this many strips, alternating ``color`` and
                   ``band_color`` (woven or ribbed looks)
    """
    floor = wall if floor is None else floor
    a, b, height = (x / 2 for x in _in_plane(size, along))
    inner = color if inner_color is None else inner_color
    band_color = color if band_color is None else band_color
    bevel = float(np.clip(bevel, 0.0, min(height, a, b) * 0.5))

    def ring(h, inset):
        s = 1.0 + (top_scale - 1.0) * (h + height) / (2 * height)
        return place(superellipse(a * s - inset, b * s - inset, exponent, k), h, along, center)

    rings, cols = [], []
    if bevel > 0:
        rings.append(ring(-height, bevel))
        cols.append(color)
    heights = np.linspace(-height + bevel, height, bands + 1)
    for i, h in enumerate(heights):
        rings.append(ring(h, 0.0))
        if i < bands:
            cols.append(color if i % 2 == 0 else band_color)
    rings.append(ring(height, wall))  # rim
    cols.append(inner)
    # The inner floor sits above the bevel, or the chamfer would show through it.
    rings.append(ring(-height + max(floor, bevel + floor / 2), wall))
    cols.append(inner)
    return loft(np.stack(rings), np.array(cols, np.float32), cap_start=True, cap_end=True)


def plate_with_hole(size, hole_radius: float, hole_centre=(0.0, 0.0), along: str = "z",
                    exponent: float = 30.0, center=(0.0, 0.0, 0.0), color=(0.8, 0.8, 0.8),
                    hole_color=None, k: int = 96) -> Mesh:
    """A plate filling ``size`` (3,) with a round through-hole, thickness along ``along``.

    hole_centre (2,) is the hole's (u, v) offset from the plate centre; the hole must lie inside.
    """
    a, b, height = (x / 2 for x in _in_plane(size, along))
    hc = np.asarray(hole_centre, float)
    outer = superellipse(a, b, exponent, k, origin=hc)
    hole = hc + hole_radius * ray_directions(k)
    rings = np.stack([
        place(outer, height, along, center), place(hole, height, along, center),
        place(hole, -height, along, center), place(outer, -height, along, center),
    ])
    hole_color = color if hole_color is None else hole_color
    cols = np.array([color, hole_color, color, color], np.float32)
    return loft(rings, cols, closed=True)


def frames_along(path: np.ndarray, up=None, closed: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parallel-transported frames along a polyline.

    path (M, 3) float64; returns tangents, normals, binormals, each (M, 3) unit. ``up`` (3,) picks
    the first normal (its part orthogonal to the first tangent); for a planar path pass the
    plane's normal and the frame never twists.
    """
    path = np.asarray(path, float)
    if closed:
        tang = np.roll(path, -1, 0) - np.roll(path, 1, 0)
    else:
        tang = np.gradient(path, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
    n = up - (up @ tang[0]) * tang[0]
    if np.linalg.norm(n) < 1e-8:
        n = np.cross(tang[0], [1.0, 0.0, 0.0])
        if np.linalg.norm(n) < 1e-8:
            n = np.cross(tang[0], [0.0, 1.0, 0.0])
    n /= np.linalg.norm(n)
    normals = np.empty_like(path)
    for i in range(path.shape[0]):
        n = n - (n @ tang[i]) * tang[i]
        n /= np.linalg.norm(n)
        normals[i] = n
    return tang, normals, np.cross(tang, normals)


def tube(path, radius: float | None = None, profile=None, color=(0.6, 0.6, 0.6), closed: bool = False,
         up=None, k: int = 12, caps: bool = True) -> Mesh:
    """A tube swept along ``path`` (M, 3).

    radius   a circular cross-section of this radius, or
    profile  (K, 2) cross-section in (normal, binormal) coordinates of the path frame
    closed   the path is a loop (last point joined to the first); no caps then
    up       see :func:`frames_along`
    """
    path = np.asarray(path, float)
    if profile is None:
        profile = radius * ray_directions(k)
    profile = np.asarray(profile, float)
    _, normals, binormals = frames_along(path, up, closed)
    rings = path[:, None, :] + profile[None, :, :1] * normals[:, None, :] + profile[None, :, 1:] * binormals[:, None, :]
    return loft(rings, color, cap_start=caps and not closed, cap_end=caps and not closed, closed=closed)


def torus(major: float, minor: float, along: str = "y", center=(0.0, 0.0, 0.0), color=(0.6, 0.6, 0.6),
          k_major: int = 48, k_minor: int = 12) -> Mesh:
    """A torus of radii ``major`` and ``minor`` whose symmetry axis is ``along``."""
    loop = place(major * ray_directions(k_major), 0.0, along, center)
    return tube(loop, minor, color=color, closed=True, up=_FRAMES[along][:, 2], k=k_minor)


def arc(center, radius_u: float, radius_v: float, start: float, end: float, along: str = "z",
        m: int = 24) -> np.ndarray:
    """(M, 3) points of an elliptic arc in the (u, v) plane of ``along`` from angle start to end."""
    ang = np.linspace(start, end, m)
    uv = np.stack([radius_u * np.cos(ang), radius_v * np.sin(ang)], -1)
    return place(uv, 0.0, along, center)


def polyline(points, m_per_segment: int = 6) -> np.ndarray:
    """(M, 3): the corner points (C, 3) joined by straight segments, each cut in m pieces."""
    points = np.asarray(points, float)
    out = [points[0]]
    for p, q in zip(points[:-1], points[1:]):
        for s in np.linspace(0, 1, m_per_segment + 1)[1:]:
            out.append(p + (q - p) * s)
    return np.array(out)


def rounded_polyline(points, radius: float, m_corner: int = 6) -> np.ndarray:
    """(M, 3): a polyline through corner points (C, 3) with every inner corner rounded.

    Each corner is replaced by a quadratic Bezier curve starting and ending ``radius`` (at most
    half the shorter neighbouring segment) from the corner.
    """
    points = np.asarray(points, float)
    out = [points[0]]
    for i in range(1, len(points) - 1):
        p, c, q = points[i - 1], points[i], points[i + 1]
        r = min(radius, np.linalg.norm(c - p) / 2, np.linalg.norm(q - c) / 2)
        a = c + (p - c) / np.linalg.norm(p - c) * r
        b = c + (q - c) / np.linalg.norm(q - c) * r
        for s in np.linspace(0, 1, m_corner):
            out.append((1 - s) ** 2 * a + 2 * (1 - s) * s * c + s**2 * b)
    out.append(points[-1])
    return polyline(out, 2)


def rotation_about(axis, angle: float) -> np.ndarray:
    """(3, 3) float64 rotation by ``angle`` radians about the unit-normalised ``axis`` (Rodrigues)."""
    axis = np.asarray(axis, float)
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)
