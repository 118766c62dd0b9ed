"""Basket with two fold-down handles: 0 body, 1 handle A (front, +z), 2 handle B (back, -z).

Each handle spans the basket across x and turns about the x axis through its two pivots on the
left and right walls; upright is the rest state, a positive state folds a handle outwards (A to
+z, B to -z).

Families (:data:`FAMILIES`): a woven or moulded tray basket (oval to rectangular outline,
flare, bands, rim, feet), a slatted plastic crate (square, slots between horizontal slats,
corner posts), a round bucket basket (tall, smooth, rolled rim); held out: a wire basket (rims,
uprights and a bottom grid of steel wire, seen through). Sizes: 18-45 cm wide at the bottom,
8-30 cm tall. Within a family: proportions, handle height and squareness, round or strap
handles, grip sleeves, colours.
"""

from __future__ import annotations

import numpy as np

from .. import meshes as M
from .base import ArticulatedObject, finish
from .families import Family
from .parts import METAL_GLOSS
from .shape_rng import METAL, PLASTIC, WICKER, ShapeRng, shade


def _half_width(a: float, b: float, n: float, z: float) -> float:
    """x where the superellipse |x/a|^n + |z/b|^n = 1 crosses depth z (|z| < b)."""
    return a * (1 - abs(z / b) ** n) ** (1 / n)


def _handles(r: ShapeRng, instance, body, width, depth, height, n, flare, y_off, body_color,
             metal=None) -> ArticulatedObject:
    """Two handles pivoting on the walls of a body whose bottom outline is the superellipse
    width x depth (exponent n), flaring by ``flare`` to its top at ``height``, raised by y_off."""
    metal = r.chance(0.5) if metal is None else metal
    handle_color = r.color(METAL) if metal else shade(body_color, r.u(0.7, 1.0))
    gloss = METAL_GLOSS if metal else 0.0
    strap = not metal and r.chance(0.5)
    tube_r = r.u(0.003, 0.006) if metal else r.u(0.005, 0.009)
    z_off = depth / 2 * flare * r.u(0.1, 0.35)
    y_pivot = height * r.u(0.7, 0.95)
    s = 1.0 + (flare - 1.0) * y_pivot / height  # outline scale at the pivot height
    x_end = _half_width(width / 2 * s, depth / 2 * s, n, z_off) + tube_r + 0.002
    rise = max(width * r.u(0.25, 0.55), height - y_pivot + 0.05)
    square = r.u(2.0, 5.0)
    grip = r.chance(0.4)
    joints, handles = [], []
    for side in (1.0, -1.0):
        z = side * z_off
        ang = np.linspace(0.0, np.pi, 40)
        c, sn = np.cos(ang), np.sin(ang)
        xs = x_end * np.sign(c) * np.abs(c) ** (2 / square)
        ys = rise * np.abs(sn) ** (2 / square)
        path = np.stack([xs, y_pivot + y_off + ys, np.full_like(xs, z)], -1)
        path = np.concatenate([path[:1] - [0.0, 0.01, 0.0], path, path[-1:] - [0.0, 0.01, 0.0]])
        if strap:
            profile = np.array([[-0.0015, -0.008], [0.0015, -0.008], [0.0015, 0.008], [-0.0015, 0.008]])
            profile = profile * [1.0, r.u(0.8, 1.3)]
            mesh = [M.tube(path, profile=profile, color=handle_color, up=(0.0, 0.0, 1.0))]
        else:
            mesh = [M.glossy(M.tube(path, tube_r, color=handle_color, up=(0.0, 0.0, 1.0), k=10), gloss)]
        if grip:
            mesh.append(M.cylinder(tube_r * 2.2, x_end * 0.6, "x", (0.0, y_pivot + y_off + rise, z),
                                   r.color(PLASTIC) if metal else shade(handle_color, 0.8), 16))
        handles.append(mesh)
        for sx in (-1, 1):
            body.append(M.cylinder(tube_r * 1.8, 0.006, "x", (sx * (x_end - tube_r), y_pivot + y_off, z),
                                   shade(handle_color, 0.7), 12))
        joints.append(((0.0, y_pivot + y_off, z), (side, 0.0, 0.0), (-1.4, 1.4)))
    return finish("basket", instance, [body, handles[0], handles[1]], joints)


def _woven(instance: int, r: ShapeRng) -> ArticulatedObject:
    width = r.u(0.18, 0.42)
    depth = width * r.u(0.55, 1.0)
    height = r.u(0.08, 0.25)
    n = r.u(2.0, 8.0)
    flare = r.u(1.0, 1.25)
    wall = r.u(0.004, 0.01)
    woven = r.chance(0.6)
    body_color = r.color(WICKER if woven else PLASTIC)
    body = [M.tray((width, height, depth), "y", wall, wall * 1.5, n, (0.0, height / 2, 0.0), body_color,
                   shade(body_color, 0.8), 72, flare, height * r.u(0.0, 0.15),
                   r.integer(4, 12) if woven else 1, shade(body_color, 0.8))]
    a_top, b_top = width / 2 * flare, depth / 2 * flare
    if r.chance(0.6):
        rim_r = r.u(0.004, 0.01)
        rim = M.place(M.superellipse(a_top + rim_r * 0.3, b_top + rim_r * 0.3, n, 72), height, "y", (0, 0, 0))
        body.append(M.tube(rim, rim_r, color=shade(body_color, 0.9), closed=True, up=(0.0, 1.0, 0.0), k=10))
    if r.chance(0.3):
        foot_h = r.u(0.005, 0.015)
        body = [m.translated((0.0, foot_h, 0.0)) for m in body]
        for sx in (-1, 1):
            for sz in (-1, 1):
                body.append(M.cylinder(0.012, foot_h, "y", (sx * width * 0.3, foot_h / 2, sz * depth * 0.3),
                                       shade(body_color, 0.6), 12))
        height_off = foot_h
    else:
        height_off = 0.0

    return _handles(r, instance, body, width, depth, height, n, flare, height_off, body_color)


def _crate(instance: int, r: ShapeRng) -> ArticulatedObject:
    width = r.u(0.25, 0.45)
    depth = width * r.u(0.6, 1.0)
    height = r.u(0.12, 0.3)
    color = r.color(PLASTIC)
    wall = r.u(0.004, 0.007)
    post = r.u(0.015, 0.03)
    body = [M.box((width, wall, depth), (0.0, wall / 2, 0.0), color)]
    slats = r.integer(3, 6)
    slat_h = height / slats * r.u(0.45, 0.75)
    for k in range(slats):
        y = height - slat_h / 2 - k * height / slats  # the top slat is the rim
        for sz in (-1, 1):
            body.append(M.box((width - 2 * post, slat_h, wall), (0.0, y, sz * (depth - wall) / 2), color))
        for sx in (-1, 1):
            body.append(M.box((wall, slat_h, depth - 2 * post), (sx * (width - wall) / 2, y, 0.0), color))
    for sx in (-1, 1):
        for sz in (-1, 1):
            body.append(M.box((post, height, post), (sx * (width - post) / 2, height / 2, sz * (depth - post) / 2),
                              shade(color, 0.9)))
    return _handles(r, instance, body, width, depth, height, 40.0, 1.0, 0.0, color)


def _bucket(instance: int, r: ShapeRng) -> ArticulatedObject:
    width = r.u(0.2, 0.35)
    depth = width * r.u(0.85, 1.0)
    height = r.u(0.15, 0.3)
    flare = r.u(1.05, 1.3)
    color = r.color(PLASTIC + METAL[:2])
    wall = r.u(0.003, 0.006)
    body = [M.tray((width, height, depth), "y", wall, wall * 1.5, 2.0, (0.0, height / 2, 0.0), color,
                   shade(color, 0.8), 64, flare, height * r.u(0.0, 0.08), r.integer(1, 3), shade(color, 0.9))]
    rim_r = r.u(0.005, 0.012)
    rim = M.place(M.superellipse(width / 2 * flare + rim_r * 0.3, depth / 2 * flare + rim_r * 0.3, 2.0, 64), height,
                  "y", (0, 0, 0))
    body.append(M.tube(rim, rim_r, color=shade(color, 0.85), closed=True, up=(0.0, 1.0, 0.0), k=10))
    return _handles(r, instance, body, width, depth, height, 2.0, flare, 0.0, color)


def _wire(instance: int, r: ShapeRng) -> ArticulatedObject:
    width = r.u(0.22, 0.45)
    depth = width * r.u(0.55, 0.9)
    height = r.u(0.1, 0.25)
    n = r.u(4.0, 20.0)
    flare = r.u(1.0, 1.15)
    steel = r.color(METAL + ((0.1, 0.1, 0.1), (0.85, 0.85, 0.85)))
    wire = r.u(0.0015, 0.003)
    k = 64
    bottom = M.superellipse(width / 2, depth / 2, n, k)
    top = bottom * flare
    body = []
    for h, ring in ((0.0, bottom), (height * 0.5, (bottom + top) / 2), (height, top)):
        body.append(M.glossy(M.tube(M.place(ring, h, "y", (0, 0, 0)), wire * (1.6 if h == height else 1.0),
                                    color=steel, closed=True, up=(0.0, 1.0, 0.0), k=6), METAL_GLOSS))
    step = r.integer(2, 4)
    for i in range(0, k, step):  # uprights from the bottom ring to the top ring
        path = np.stack([M.place(bottom[i:i + 1], 0.0, "y", (0, 0, 0))[0],
                         M.place(top[i:i + 1], height, "y", (0, 0, 0))[0]])
        body.append(M.glossy(M.tube(path, wire, color=steel, k=6), METAL_GLOSS))
    grid = r.integer(5, 10)
    for x in np.linspace(-width / 2, width / 2, grid + 2)[1:-1]:  # the bottom grid, across z
        half = _half_width(depth / 2, width / 2, n, x) if abs(x) < width / 2 else 0.0
        body.append(M.glossy(M.cylinder(wire, 2 * half, "z", (x, 0.0, 0.0), steel, 6), METAL_GLOSS))
    return _handles(r, instance, body, width, depth, height, n, flare, 0.0, steel, metal=True)


FAMILIES = (
    Family("woven", _woven, "woven or moulded tray basket: oval to rectangular, flare, bands, rim, feet"),
    Family("crate", _crate, "slatted plastic crate: square, slots between slats, corner posts"),
    Family("bucket", _bucket, "round bucket basket: tall, smooth, rolled rim"),
    Family("wire", _wire, "wire basket: rims, uprights and a bottom grid of steel wire, seen through", held_out=True),
)
