"""Details that furniture and appliances share: handles, knobs, feet, plinths, carcasses, racks.

Canonical frame of the caller (metres, +y up, +z front). Every function returns a list of
meshes; a front face "at z" means the surface the detail stands out of, towards +z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import meshes as M
from .shape_rng import METAL, ShapeRng, shade

HANDLE_KINDS = ("bar", "knob", "arc", "edge", "recess", "none")
METAL_GLOSS = 0.6  # brushed or chromed hardware: reflects much of the projected pattern away


@dataclass(frozen=True)
class Handle:
    """One handle design, shared by every front of an object.

    kind      one of HANDLE_KINDS
    length    metres along the handle (bar, arc, edge, recess); the knob's radius for "knob"
    stand_off metres the handle stands out of the front
    radius    metres, the bar's (or strap's half-) thickness
    color     (3,) albedo; gloss 0..1
    pair      knobs come in pairs on wide fronts
    """

    kind: str
    length: float
    stand_off: float
    radius: float
    color: np.ndarray
    gloss: float
    pair: bool = False


def draw_handle(r: ShapeRng, kinds=HANDLE_KINDS, scale: float = 1.0, color=None) -> Handle:
    """A random handle design of one of ``kinds``; ``scale`` multiplies its size."""
    kind = r.choice(kinds)
    metal = color is None and r.chance(0.7)
    if color is None:
        color = r.color(METAL) if metal else r.color(((0.05, 0.05, 0.05), (0.3, 0.22, 0.15)))
    gloss = METAL_GLOSS * r.u(0.5, 1.0) if metal else 0.0
    if kind == "knob":
        return Handle(kind, r.u(0.01, 0.02) * scale, r.u(0.02, 0.035), 0.0, color, gloss, r.chance(0.4))
    if kind == "bar":
        return Handle(kind, r.u(0.08, 0.25) * scale, r.u(0.02, 0.035), r.u(0.004, 0.007), color, gloss)
    if kind == "arc":
        return Handle(kind, r.u(0.07, 0.12) * scale, r.u(0.02, 0.03), 0.005, color, gloss)
    if kind == "edge":
        return Handle(kind, r.u(0.15, 0.35) * scale, r.u(0.012, 0.02), r.u(0.006, 0.012), color, gloss)
    return Handle(kind, r.u(0.08, 0.18) * scale, 0.0, r.u(0.008, 0.015), shade(color, 0.3), 0.0)


def handle_meshes(h: Handle, centre, front_w: float, front_h: float, vertical: bool = False) -> list:
    """The meshes of handle ``h`` on a front of ``front_w`` x ``front_h`` metres centred at
    ``centre`` (x, y, z of the front's outer face); ``vertical`` turns bars and edges upright
    (a door's handle); an "edge" handle runs along the front's top (or, vertical, its side)."""
    x, y, z = centre
    length = min(h.length, 0.9 * (front_h if vertical else front_w))
    if h.kind == "bar":
        if vertical:
            pts = [(x, y - length / 2, z - 0.002), (x, y - length / 2, z + h.stand_off),
                   (x, y + length / 2, z + h.stand_off), (x, y + length / 2, z - 0.002)]
            up = (1.0, 0.0, 0.0)
        else:
            pts = [(x - length / 2, y, z - 0.002), (x - length / 2, y, z + h.stand_off),
                   (x + length / 2, y, z + h.stand_off), (x + length / 2, y, z - 0.002)]
            up = (0.0, 1.0, 0.0)
        tube = M.tube(M.rounded_polyline(pts, h.stand_off * 0.5), h.radius, color=h.color, up=up, k=10)
        return [M.glossy(tube, h.gloss)]
    if h.kind == "knob":
        xs = [x - front_w * 0.25, x + front_w * 0.25] if h.pair and not vertical else [x]
        out = []
        for xk in xs:
            out.append(M.cylinder(h.length * 0.45, h.stand_off * 0.6, "z", (xk, y, z + h.stand_off * 0.3), h.color, 16))
            out.append(M.cylinder(h.length, h.stand_off * 0.45, "z", (xk, y, z + h.stand_off * 0.75), h.color, 20,
                                  h.length * 0.3))
        return [M.glossy(m, h.gloss) for m in out]
    if h.kind == "arc":
        # A flat strap bent into a half-ellipse standing out of the front.
        if vertical:  # in the (z, y) plane: out of the front along z, long along y
            ring = M.arc((x, y, z + 0.0005), h.stand_off, length / 2, -np.pi / 2, np.pi / 2, "x", 16)
        else:  # in the (x, z) plane
            ring = M.arc((x, y, z + 0.0005), length / 2, h.stand_off, 0.0, np.pi, "y", 16)
        t = h.radius
        profile = np.array([[-t * 0.8, -t * 1.2], [t * 0.8, -t * 1.2], [t * 0.8, t * 1.2], [-t * 0.8, t * 1.2]])
        up = (1.0, 0.0, 0.0) if vertical else (0.0, 1.0, 0.0)
        return [M.glossy(M.tube(ring, profile=profile, color=h.color, up=up), h.gloss)]
    if h.kind == "edge":
        # A lip along the front's top edge (or its free side): an L of two thin plates.
        if vertical:
            size_a, size_b = (h.radius, length, h.stand_off), (h.radius * 2.5, length, 0.003)
            off_a, off_b = (0.0, 0.0, h.stand_off / 2), (0.0, 0.0, h.stand_off)
        else:
            size_a, size_b = (length, h.radius, h.stand_off), (length, h.radius * 2.5, 0.003)
            off_a, off_b = (0.0, 0.0, h.stand_off / 2), (0.0, -h.radius * 0.75, h.stand_off)
        return [M.glossy(M.box(size_a, np.add(centre, off_a), h.color), h.gloss),
                M.glossy(M.box(size_b, np.add(centre, off_b), h.color), h.gloss)]
    if h.kind == "recess":
        # A dark finger slot a hair proud of the front (no boolean cut-outs).
        size = (h.radius, length, 0.002) if vertical else (length, h.radius, 0.002)
        return [M.box(size, (x, y, z + 0.001), h.color)]
    return []


def feet(width: float, depth: float, height: float, color, r: ShapeRng, y0: float = 0.0,
         inset: float = 0.04, z_centre: float = 0.0) -> list:
    """Four feet under a footprint ``width`` x ``depth`` centred at (0, z_centre), from y0 to
    y0 + height: round pads, square blocks or tapered legs."""
    kind = r.choice(("round", "square", "tapered"))
    size = r.u(0.012, 0.03)
    out = []
    for sx in (-1, 1):
        for sz in (-1, 1):
            c = (sx * (width / 2 - inset), y0 + height / 2, z_centre + sz * (depth / 2 - inset))
            if kind == "round":
                out.append(M.cylinder(size, height, "y", c, color, 12))
            elif kind == "square":
                out.append(M.box((2 * size, height, 2 * size), c, color))
            else:
                out.append(M.prism((2 * size, height, 2 * size), "y", 2.0, 0.0, c, color, 12, top_scale=1.6))
    return out


def plinth(width: float, depth: float, height: float, recess: float, color, z_back: float) -> list:
    """A toe-kick plinth under a carcass whose back is at ``z_back``: a box from the back to
    ``recess`` metres behind the front, full width, from y = 0 to ``height``."""
    d = depth - recess
    return [M.box((width - 0.004, height, d), (0.0, height / 2, z_back + d / 2), color)]


def carcass(width: float, height: float, depth: float, panel: float, y0: float, color, inside,
            top_over: float = 0.0, top_t: float | None = None) -> list:
    """An open-front box of panels from y0 to y0 + height, centred on x and z: bottom, top (with
    an overhang ``top_over`` at the sides and front, thickness ``top_t``), two sides, a back."""
    top_t = panel if top_t is None else top_t
    body_h = height - top_t
    out = [M.box((width, panel, depth), (0, y0 + panel / 2, 0), color)]
    out.append(M.box((width + 2 * top_over, top_t, depth + top_over), (0, y0 + height - top_t / 2, top_over / 2),
                     color))
    for sx in (-1, 1):
        out.append(M.box((panel, body_h, depth), (sx * (width - panel) / 2, y0 + body_h / 2, 0), color))
    out.append(M.box((width - 2 * panel, body_h - panel, panel * 0.6),
                     (0, y0 + panel + (body_h - panel) / 2, -depth / 2 + panel * 0.3), inside))
    return out


def rack(width: float, depth: float, y: float, z_centre: float, color, rods: int = 8, radius: float = 0.003) -> list:
    """A wire shelf of ``rods`` rods along z inside a rectangular frame, at height y."""
    frame = M.place(M.superellipse(width / 2, depth / 2, 30.0, 32), 0.0, "y", (0.0, y, z_centre))
    out = [M.glossy(M.tube(frame, radius * 1.3, color=color, closed=True, up=(0.0, 1.0, 0.0), k=6), METAL_GLOSS)]
    for k in range(rods):
        x = -width / 2 + width * (k + 0.5) / rods
        out.append(M.glossy(M.cylinder(radius, depth * 0.96, "z", (x, y, z_centre), color, 6), METAL_GLOSS))
    return out


__all__ = ["HANDLE_KINDS", "Handle", "METAL_GLOSS", "carcass", "draw_handle", "feet", "handle_meshes", "plinth",
           "rack"]
