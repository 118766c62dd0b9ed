"""Laptop: 0 base, 1 lid; the lid's hinge runs along x at the back edge of the base's top.

Families (:data:`FAMILIES`): a classic notebook (keyboard well, optional hinge barrel), a thin
ultrabook (wedge-shaped base, flush keys, large touchpad), a chunky older notebook (raised
keys, two hinge barrels, a battery bump); held out: a thick gaming laptop whose lid turns about
a full-width hinge bar (vents, number pad). Sizes: 25-42 cm wide, base 6-35 mm thick, lid
3.5-12 mm. Within a family: footprint roundness, bevels, keyboard, screen recess and bezel,
feet, colours.
"""

from __future__ import annotations

import numpy as np

from .. import meshes as M
from .base import ArticulatedObject, finish
from .families import Family
from .shape_rng import METAL, PLASTIC, DARK_GLASS, ShapeRng, shade

SCREEN_GLOSS = 0.8  # a glass screen reflects most of the projected pattern away


def _keys(r: ShapeRng, kb_w: float, kb_d: float, kb_z: float, y: float, key_h: float, color, cols=(13, 15)) -> list:
    """A grid of key caps over a keyboard area kb_w x kb_d centred at z = kb_z, bottoms at y."""
    rows, n = r.integer(5, 6), r.integer(*cols)
    pitch_x, pitch_z = kb_w / n, kb_d / rows
    return [M.box((pitch_x * 0.8, key_h, pitch_z * 0.8),
                  (-kb_w / 2 + (j + 0.5) * pitch_x, y + key_h / 2, kb_z - kb_d / 2 + (i + 0.5) * pitch_z), color)
            for i in range(rows) for j in range(n)]


def _screen_lid(r: ShapeRng, width, t_lid, lid_depth, roundness, y_bottom, z_back, color, bezel=(0.86, 0.95)) -> list:
    """A lid with its screen recessed into the underside, closed flat from z_back forwards."""
    screen_w, screen_d = width * r.u(*bezel), lid_depth * r.u(0.78, 0.9)
    screen_shift = lid_depth * r.u(0.0, 0.04)  # a wider bezel ("chin") at the hinge
    lid = M.dished_prism((width, t_lid, lid_depth), (screen_w, screen_d), t_lid * r.u(0.08, 0.2),
                         (0.0, screen_shift), "y", roundness, r.u(25, 80), t_lid * r.u(0.0, 0.3),
                         False, (0.0, y_bottom + t_lid / 2, z_back + lid_depth / 2), color, DARK_GLASS)
    # The recess floor (the screen) is the last strip of the loft: its triangles take the gloss.
    gloss = np.where(np.all(lid.colors == np.asarray(DARK_GLASS, np.float32), axis=1), SCREEN_GLOSS, 0.0)
    return [M.Mesh(lid.vertices, lid.triangles, lid.colors, gloss.astype(np.float32))]


def _classic(instance: int, r: ShapeRng) -> ArticulatedObject:
    width = r.u(0.28, 0.40)
    depth = width * r.u(0.62, 0.74)
    t_base = r.u(0.010, 0.022)
    t_lid = r.u(0.004, 0.009)
    roundness = r.u(8.0, 40.0)
    body = r.color(METAL if r.chance(0.6) else PLASTIC)
    lid_color = body if r.chance(0.8) else r.color(PLASTIC)
    feet = r.u(0.0015, 0.004) if r.chance(0.7) else 0.0
    y_top = feet + t_base

    base = []
    if r.chance(0.75):
        kb_w, kb_d = width * r.u(0.78, 0.9), depth * r.u(0.34, 0.46)
        kb_z = -depth / 2 + depth * r.u(0.06, 0.12) + kb_d / 2
        well = r.u(0.0008, 0.002)
        well_color = shade(body, r.u(0.6, 0.95))
        base.append(M.dished_prism((width, t_base, depth), (kb_w, kb_d), well, (0.0, kb_z), "y",
                                   roundness, r.u(20, 60), t_base * r.u(0.0, 0.3), True,
                                   (0.0, feet + t_base / 2, 0.0), body, well_color))
        if r.chance(0.65):
            key_color = r.color(((0.06, 0.06, 0.07), (0.9, 0.9, 0.9))) if r.chance(0.7) else shade(body, 0.8)
            base += _keys(r, kb_w, kb_d, kb_z, y_top - well, well * 0.6, key_color)
    else:
        base.append(M.prism((width, t_base, depth), "y", roundness, t_base * r.u(0.0, 0.3),
                            (0.0, feet + t_base / 2, 0.0), body))
    if feet > 0:
        foot_color = r.color(((0.1, 0.1, 0.1), (0.3, 0.3, 0.3)))
        if r.chance(0.5):
            for sx in (-1, 1):
                for sz in (-1, 1):
                    base.append(M.cylinder(width * 0.03, feet, "y",
                                           (sx * width * 0.38, feet / 2, sz * depth * 0.36), foot_color, 12))
        else:
            for sz in (-1, 1):
                base.append(M.prism((width * 0.7, feet, depth * 0.04), "y", 6.0, 0.0,
                                    (0.0, feet / 2, sz * depth * 0.38), foot_color, 24))
    if r.chance(0.4):
        barrel_r = min(t_base, t_lid) * r.u(0.5, 0.9)
        base.append(M.cylinder(barrel_r, width * r.u(0.45, 0.8), "x",
                               (0.0, y_top, -depth / 2 + barrel_r * 0.3), shade(body, 0.7), 16))

    lid = _screen_lid(r, width, t_lid, depth * r.u(0.97, 1.0), roundness, y_top, -depth / 2, lid_color)
    hinge = ((0.0, y_top, -depth / 2), (-1.0, 0.0, 0.0), (0.35, 2.4))
    return finish("laptop", instance, [base, lid], [hinge])


def _ultrabook(instance: int, r: ShapeRng) -> ArticulatedObject:
    width = r.u(0.29, 0.36)
    depth = width * r.u(0.63, 0.72)
    t_back, t_front = r.u(0.011, 0.017), r.u(0.005, 0.009)
    t_lid = r.u(0.0035, 0.006)
    roundness = r.u(10.0, 40.0)
    body = r.color(METAL + PLASTIC[:1])
    feet = r.u(0.001, 0.0025)
    y_top = feet + t_back
    # The base tapers towards the front from below: a wedge with a flat deck (outline in (z, y)).
    outline = np.array([(-depth / 2, y_top - t_back), (depth / 2, y_top - t_front), (depth / 2, y_top),
                        (-depth / 2, y_top)])
    base = [M.extrude(outline, -width / 2, width / 2, "x", color=body)]
    kb_w, kb_d = width * r.u(0.8, 0.9), depth * r.u(0.36, 0.44)
    kb_z = -depth / 2 + depth * r.u(0.06, 0.1) + kb_d / 2
    key_color = r.color(((0.06, 0.06, 0.07), (0.85, 0.85, 0.85))) if r.chance(0.7) else shade(body, 0.85)
    base += _keys(r, kb_w, kb_d, kb_z, y_top, r.u(0.0004, 0.0008), key_color)
    pad_w, pad_d = width * r.u(0.3, 0.45), depth * r.u(0.25, 0.35)
    pad_z = min(kb_z + kb_d / 2 + 0.01 + pad_d / 2, depth / 2 - 0.01 - pad_d / 2)
    base.append(M.box((pad_w, 0.0004, pad_d), (0.0, y_top + 0.0002, pad_z), shade(body, r.u(0.8, 0.95))))
    foot_color = (0.1, 0.1, 0.1)
    for sz, t in ((-1, t_back), (1, t_front)):
        base.append(M.box((width * 0.75, feet, depth * 0.05), (0.0, y_top - t + (-feet / 2),
                                                             sz * depth * 0.38), foot_color))
    lid = _screen_lid(r, width, t_lid, depth * r.u(0.98, 1.0), roundness, y_top, -depth / 2, body, bezel=(0.92, 0.97))
    hinge = ((0.0, y_top, -depth / 2), (-1.0, 0.0, 0.0), (0.35, 2.4))
    return finish("laptop", instance, [base, lid], [hinge])


def _chunky(instance: int, r: ShapeRng) -> ArticulatedObject:
    width = r.u(0.25, 0.38)
    depth = width * r.u(0.7, 0.8)
    t_base, t_lid = r.u(0.025, 0.035), r.u(0.008, 0.012)
    roundness = r.u(6.0, 14.0)
    body = r.color(PLASTIC[:3])
    feet = r.u(0.002, 0.004)
    y_top = feet + t_base
    base = [M.prism((width, t_base, depth), "y", roundness, t_base * r.u(0.1, 0.3), (0.0, feet + t_base / 2, 0.0),
                    body)]
    kb_w, kb_d = width * r.u(0.85, 0.92), depth * r.u(0.38, 0.45)
    kb_z = -depth / 2 + depth * r.u(0.08, 0.14) + kb_d / 2
    base += _keys(r, kb_w, kb_d, kb_z, y_top, r.u(0.002, 0.004), r.color(((0.08, 0.08, 0.09), (0.7, 0.7, 0.68))))
    pad_w, pad_d = width * r.u(0.22, 0.3), depth * r.u(0.18, 0.25)
    pad_z = kb_z + kb_d / 2 + 0.012 + pad_d / 2
    base.append(M.box((pad_w, 0.001, pad_d), (0.0, y_top - 0.0004, pad_z), shade(body, 0.7)))
    base.append(M.box((pad_w, 0.002, 0.012), (0.0, y_top, pad_z + pad_d / 2 + 0.009), shade(body, 0.5)))
    # A battery bump under the back edge, and two separate hinge barrels.
    bump_r = r.u(0.008, 0.014)
    base.append(M.cylinder(bump_r, width * r.u(0.5, 0.8), "x", (0.0, feet + bump_r * 0.8, -depth / 2 + bump_r * 1.4),
                           shade(body, 0.8), 16))
    barrel_r = t_lid * 0.6
    for sx in (-1, 1):
        base.append(M.cylinder(barrel_r, width * r.u(0.1, 0.2), "x",
                               (sx * width * r.u(0.25, 0.35), y_top, -depth / 2 + barrel_r * 0.4),
                               shade(body, 0.6), 16))
    for sx in (-1, 1):
        for sz in (-1, 1):
            base.append(M.cylinder(0.006, feet, "y", (sx * width * 0.4, feet / 2, sz * depth * 0.38),
                                   (0.1, 0.1, 0.1), 10))
    lid = _screen_lid(r, width, t_lid, depth * r.u(0.96, 0.99), roundness, y_top, -depth / 2, body, bezel=(0.78, 0.86))
    hinge = ((0.0, y_top, -depth / 2), (-1.0, 0.0, 0.0), (0.35, 2.4))
    return finish("laptop", instance, [base, lid], [hinge])


def _hinge_bar(instance: int, r: ShapeRng) -> ArticulatedObject:
    width = r.u(0.36, 0.42)
    depth = width * r.u(0.68, 0.76)
    t_base, t_lid = r.u(0.02, 0.03), r.u(0.007, 0.011)
    roundness = r.u(15.0, 60.0)
    body = r.color(((0.08, 0.08, 0.09), (0.2, 0.2, 0.22), (0.6, 0.6, 0.62)))
    accent = r.color(((0.7, 0.1, 0.1), (0.1, 0.6, 0.7), (0.8, 0.5, 0.1), (0.3, 0.3, 0.3)))
    feet = r.u(0.003, 0.006)
    y_top = feet + t_base
    bar_r = t_lid / 2 + r.u(0.002, 0.004)
    bar_z = -depth / 2 + bar_r
    # The deck ends in front of the hinge bar; the lid turns about the bar's axis.
    deck_d = depth - 2 * bar_r
    base = [M.prism((width, t_base, deck_d), "y", roundness, t_base * r.u(0.05, 0.2),
                    (0.0, feet + t_base / 2, -depth / 2 + 2 * bar_r + deck_d / 2), body)]
    base.append(M.box((width * r.u(0.9, 0.97), t_base - bar_r, 2 * bar_r), (0.0, feet + (t_base - bar_r) / 2, bar_z),
                      body))
    base.append(M.cylinder(bar_r, width * r.u(0.75, 0.92), "x", (0.0, y_top + t_lid / 2 - bar_r * 0.2, bar_z),
                           shade(body, 0.8), 20))
    kb_w, kb_d = width * r.u(0.88, 0.94), deck_d * r.u(0.38, 0.46)
    kb_z = -depth / 2 + 2 * bar_r + deck_d * r.u(0.05, 0.1) + kb_d / 2
    base += _keys(r, kb_w, kb_d, kb_z, y_top, r.u(0.001, 0.002), r.color(((0.05, 0.05, 0.05),)), cols=(17, 19))
    for sx in (-1, 1):  # side vents: dark slats standing out of the side faces
        for k in range(r.integer(4, 8)):
            z = -depth / 2 + 2 * bar_r + 0.02 + k * 0.012
            base.append(M.box((0.002, t_base * 0.5, 0.006), (sx * width / 2, feet + t_base * 0.5, z), (0.03,) * 3))
    base.append(M.box((width * 0.6, 0.002, 0.004), (0.0, feet + t_base * 0.15, depth / 2 - 0.001), accent))
    for sx in (-1, 1):
        for sz in (-1, 1):
            base.append(M.box((width * 0.12, feet, 0.012), (sx * width * 0.32, feet / 2, sz * depth * 0.36),
                              (0.08, 0.08, 0.08)))
    pivot_y = y_top + t_lid / 2 - bar_r * 0.2
    lid = _screen_lid(r, width, t_lid, depth - bar_r, roundness, y_top, -depth / 2 + bar_r * 1.05, body,
                      bezel=(0.9, 0.96))
    lid.append(M.box((width * 0.3, 0.0015, 0.01), (0.0, y_top + t_lid + 0.0007, 0.0), accent))
    hinge = ((0.0, pivot_y, bar_z), (-1.0, 0.0, 0.0), (0.35, 2.4))
    return finish("laptop", instance, [base, lid], [hinge])


FAMILIES = (
    Family("classic", _classic, "notebook: keyboard well with or without keys, optional hinge barrel"),
    Family("ultrabook", _ultrabook, "thin ultrabook: wedge base tapering to the front, flush keys, big touchpad"),
    Family("chunky", _chunky, "older thick notebook: raised keys, two hinge barrels, battery bump, wide bezel"),
    Family("hinge_bar", _hinge_bar, "thick gaming laptop: lid turns about a full-width hinge bar, vents, number pad",
           held_out=True),
)
