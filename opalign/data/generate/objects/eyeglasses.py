"""Eyeglasses: 0 frame, 1 left temple (+x, the wearer's left), 2 right temple (-x).

Canonical: the lenses face +z, the temples run back along -z at rest (unfolded, as worn) and
fold inwards about y at the end pieces: the left temple's direction is +y, the right one's -y,
so a positive state folds either temple towards the lenses.

Families (:data:`FAMILIES`): thick acetate frames, thin metal frames, rimless glasses (lenses
held by the bridge and end pieces), browline frames (a thick acetate brow over a thin metal
lower rim); held out: sport wraparounds (each lens turned back around the face, thick
rims). Sizes: 12.5-15 cm across, temples 12.5-15 cm. Within a family: lens size and shape
(round to rectangular), tinted or clear lenses (clear lenses are invisible to a depth camera
and are left out), bridge, nose pads, end-piece depth, temple profile and ear bend, colours.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from .. import meshes as M
from .base import ArticulatedObject, finish
from .families import Family
from .parts import METAL_GLOSS
from .shape_rng import METAL, PLASTIC, ShapeRng, shade

LENS_GLOSS = 0.7


def _glasses(instance: int, r: ShapeRng, style: str) -> ArticulatedObject:
    frame_w = r.u(0.125, 0.15)
    bridge = r.u(0.014, 0.022)
    end_w = r.u(0.005, 0.009)
    lens_w = (frame_w - bridge - 2 * end_w) / 2
    lens_h = lens_w * r.u(0.55, 0.9)
    n = r.u(2.0, 6.0)
    thick = style in ("acetate", "wrap")
    color = r.color(PLASTIC) if thick or style == "browline" else r.color(METAL)
    gloss = 0.0 if thick else METAL_GLOSS
    lenses = style in ("rimless", "wrap") or r.chance(0.55)
    lens_color = r.color(((0.05, 0.05, 0.06), (0.25, 0.18, 0.1), (0.15, 0.2, 0.15), (0.4, 0.42, 0.45)))
    rim_t = r.u(0.003, 0.006) if thick or style == "browline" else 0.002
    rim_w = r.u(0.003, 0.007) if thick else r.u(0.0008, 0.0013)
    brow_w = r.u(0.004, 0.008)
    steel = r.color(METAL)
    k = 48

    wrap = np.radians(r.u(12.0, 25.0)) if style == "wrap" else 0.0

    def turned(meshes, sx):
        """Meshes of one side turned back about y through the bridge edge (wraparounds only)."""
        if not wrap:
            return meshes
        R = M.rotation_about((0.0, 1.0, 0.0), sx * wrap)
        hinge = np.array([sx * bridge / 2, 0.0, 0.0])
        return [m.transformed(R, hinge - R @ hinge) for m in meshes]

    frame = []
    for sx in (-1, 1):
        cx = sx * (bridge / 2 + lens_w / 2)
        a, b = lens_w / 2, lens_h / 2
        side = []
        if thick:
            outer = M.superellipse(a + rim_w, b + rim_w, n, k, centre=(cx, 0.0), origin=(cx, 0.0))
            inner = M.superellipse(a, b, n, k, centre=(cx, 0.0), origin=(cx, 0.0))
            rings = np.stack([M.place(outer, rim_t / 2, "z", (0, 0, 0)), M.place(inner, rim_t / 2, "z", (0, 0, 0)),
                              M.place(inner, -rim_t / 2, "z", (0, 0, 0)), M.place(outer, -rim_t / 2, "z", (0, 0, 0))])
            side.append(M.loft(rings, color, closed=True))
        elif style == "metal":
            loop = M.place(M.superellipse(a + rim_w, b + rim_w, n, k, centre=(cx, 0.0)), 0.0, "z", (0, 0, 0))
            side.append(M.glossy(M.tube(loop, rim_w, color=color, closed=True, up=(0.0, 0.0, 1.0), k=8), gloss))
        elif style == "browline":
            # A thick brow along the upper half of the lens, a thin wire along the lower half.
            loop = M.place(M.superellipse(a + brow_w / 2, b + brow_w / 2, n, k, centre=(cx, 0.0)), 0.0, "z", (0, 0, 0))
            half = k // 2
            brow = np.array([[-rim_t / 2, -brow_w / 2], [rim_t / 2, -brow_w / 2], [rim_t / 2, brow_w / 2],
                             [-rim_t / 2, brow_w / 2]])
            side.append(M.tube(loop[:half + 1], profile=brow, color=color, up=(0.0, 0.0, 1.0)))
            rim = M.place(M.superellipse(a + 0.001, b + 0.001, n, k, centre=(cx, 0.0)), 0.0, "z", (0, 0, 0))
            wire = np.concatenate([rim[half:], rim[:1]])
            side.append(M.glossy(M.tube(wire, 0.0009, color=steel, up=(0.0, 0.0, 1.0), k=8), METAL_GLOSS))
        if lenses:
            outline = M.superellipse(a * 1.01, b * 1.01, n, k, centre=(cx, 0.0))
            side.append(M.glossy(M.extrude(outline, -0.0009, 0.0009, "z", color=lens_color), LENS_GLOSS))
        if r.chance(0.5) and not thick:
            side.append(M.cylinder(0.004, 0.0015, "x", (sx * (bridge / 2 + 0.002), -b * 0.3, -0.006),
                                   (0.8, 0.8, 0.78), 12))
        frame += turned(side, sx)
    y_bridge = lens_h * r.u(0.1, 0.3)
    x_b = bridge / 2 + rim_w * 0.5
    if thick:
        frame.append(M.box((2 * x_b + 0.004, lens_h * r.u(0.2, 0.35), rim_t), (0.0, y_bridge, 0.0), color))
    else:
        rise = r.u(0.002, 0.006)
        path = M.arc((0.0, y_bridge, 0.0), x_b + 0.002, rise, np.pi, 0.0, "z", 16)
        frame.append(M.glossy(M.tube(path, r.u(0.0008, 0.0015), color=steel if style == "browline" else color,
                                     up=(0.0, 0.0, 1.0), k=8), METAL_GLOSS))
    end_d = r.u(0.007, 0.013)
    y_end = lens_h * r.u(0.1, 0.3)
    end_h = r.u(0.004, 0.008)
    ends = []
    for sx in (-1, 1):
        end = turned([M.box((end_w, end_h, end_d + rim_t / 2), (sx * (frame_w / 2 - end_w / 2), y_end, -end_d / 2),
                            color)], sx)[0]
        frame.append(end)
        ends.append(end.bounds)

    temple_len = r.u(0.125, 0.15)
    bend = np.radians(r.u(15.0, 40.0))
    straight = temple_len * r.u(0.65, 0.78)
    tw = r.u(0.0015, 0.0035)
    th = r.u(0.0025, 0.008) if thick else r.u(0.002, 0.004)
    temple_color = color if r.chance(0.8) else shade(color, 0.6)
    profile = np.array([[-th / 2, -tw / 2], [th / 2, -tw / 2], [th / 2, tw / 2], [-th / 2, tw / 2]])
    temples, joints = [], []
    for sx, bounds in ((1, ends[1]), (-1, ends[0])):  # left (+x) first: label 1
        # The temple leaves the back of its end piece, at the end piece's outer face.
        x_out = bounds[1, 0] if sx > 0 else bounds[0, 0]
        z0 = bounds[0, 2]
        x = x_out - sx * tw / 2
        tail = temple_len - straight
        pts = [(x, y_end, z0), (x, y_end, z0 - straight),
               (x, y_end - tail * np.sin(bend), z0 - straight - tail * np.cos(bend))]
        path = M.rounded_polyline(pts, tail * 0.4, 8)
        # Profile axes: normal = up (temple height), binormal = across (temple width).
        temples.append([M.tube(path, profile=profile, color=temple_color, up=(0.0, 1.0, 0.0))])
        joints.append(((x_out, y_end, z0), (0.0, float(sx), 0.0), (0.0, 1.5)))
    return finish("eyeglasses", instance, [frame, temples[0], temples[1]], joints)


FAMILIES = (
    Family("acetate", partial(_glasses, style="acetate"), "thick acetate frames, round to rectangular"),
    Family("metal", partial(_glasses, style="metal"), "thin metal wire frames, nose pads"),
    Family("rimless", partial(_glasses, style="rimless"), "rimless: lenses held by the bridge and end pieces"),
    Family("browline", partial(_glasses, style="browline"),
           "browline: a thick acetate brow over a thin metal lower rim"),
    Family("wrap", partial(_glasses, style="wrap"),
           "sport wraparound: each lens turned back around the face, thick rims", held_out=True),
)
